"""Robot configurations: a TOML schema for a hexapod, loaded with validation.

Every rejection raises `ConfigError` naming the source, the table and key, the value
and what is wrong with it. Schema (SI units; per-rod entries take a scalar or a list
of six; see `data/prototype.toml` for a commented example):

    [model]     n_modes (int ≥ 1), kinematics ("linear" | "finite"),
                variant ("consistent" | "printed" | "static_correction")
    [geometry]  kind = "six_six": base_radius, platform_radius, height,
                       base_gap_deg, platform_gap_deg, [base_stretch = [sx, sy]]
                kind = "joints": base_joints (6×3), platform_joints (6×3), pole (3)
                kind = "octahedron": edge
    [platform]  mass, inertia (3×3, about the pole, platform axes)
    [rods]      density, area, joint_mass, hinge_stiffness, hinge_damping,
                drive_damping, modal_damping (scalar, list of n_modes, or 6 such
                lists, one per rod; each in [0, 1))
    [rods.stiffness]  kind = "linear": C
                      kind = "fuzzy": C_m, C_a, dC_m, dC_a, A_1, A_2, [smooth]
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .._base import _validation as check
from .._base._errors import ConfigError, InputError, RecordError
from .._physics._geometry import Geometry, jacobian_condition, octahedron, six_six_layout
from .._physics._model import Hexapod
from .._physics._platform import KINEMATICS, RigidPlatform
from .._physics._rods._rod import Rods
from .._physics._rods._rod_models import variant_names
from .._physics._stiffness import FuzzyStiffness, LinearStiffness
from ._io import read_input_bytes

# A Jacobian this ill-conditioned (dimensionless, see `jacobian_condition`) belongs to
# a mechanism or a layout next to one: its stiffness matrix is not usable.
MAX_JACOBIAN_CONDITION = 1e6


_SCHEMA: dict[str, set[str]] = {
    "": {"model", "geometry", "platform", "rods"},
    "model": {"n_modes", "kinematics", "variant"},
    "geometry.six_six": {
        "kind",
        "base_radius",
        "platform_radius",
        "height",
        "base_gap_deg",
        "platform_gap_deg",
        "base_stretch",
    },
    "geometry.joints": {"kind", "base_joints", "platform_joints", "pole"},
    "geometry.octahedron": {"kind", "edge"},
    "platform": {"mass", "inertia"},
    "rods": {
        "density",
        "area",
        "joint_mass",
        "hinge_stiffness",
        "hinge_damping",
        "drive_damping",
        "modal_damping",
        "stiffness",
    },
    "rods.stiffness.linear": {"kind", "C"},
    "rods.stiffness.fuzzy": {
        "kind",
        "C_m",
        "C_a",
        "dC_m",
        "dC_a",
        "A_1",
        "A_2",
        "smooth",
    },
}
_OPTIONAL = {"base_stretch", "smooth", "kinematics", "variant"}


class _Reader:
    def __init__(self, source: str):
        self.source = source

    def fail(self, table: str, key: str, value: Any, problem: str) -> ConfigError:
        where = f"[{table}] {key}" if table else key
        return ConfigError(f"{self.source}: {where} = {check.shorten(value)}: {problem}")

    def table(self, data: Mapping, name: str, schema: str) -> Mapping:
        parent, _, key = name.rpartition(".")
        if not isinstance(data, Mapping):
            raise self.fail(parent, key, data, "must be a table")
        allowed = _SCHEMA[schema]
        where = f"[{name}]"
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise ConfigError(
                f"{self.source}: {where} unknown key(s) {unknown}; allowed: {sorted(allowed)}"
            )
        missing = sorted(allowed - set(data) - _OPTIONAL)
        if missing:
            raise ConfigError(f"{self.source}: {where} missing key(s) {missing}")
        return data

    def where(self, table: str, key: str) -> str:
        return f"{self.source}: [{table}] {key}" if table else f"{self.source}: {key}"

    def check(self, fn, *args, **kwargs):
        """Run a `_validation` check, its `InputError` raised as a `ConfigError`."""
        try:
            return fn(*args, **kwargs)
        except InputError as e:
            raise ConfigError(str(e)) from None

    def number(self, table, key, value, *, positive=False, nonneg=False) -> float:
        domain = "positive" if positive else "nonnegative" if nonneg else "any"
        return self.check(check.real, value, self.where(table, key), domain)

    def per_rod(self, table, key, value, **checks) -> np.ndarray:
        if isinstance(value, list):
            if len(value) != 6:
                raise self.fail(table, key, value, f"needs 1 or 6 values, got {len(value)}")
            return np.array([self.number(table, key, v, **checks) for v in value])
        return np.full(6, self.number(table, key, value, **checks))

    def matrix(self, table, key, value, shape) -> np.ndarray:
        rows = value if isinstance(value, list) else None
        ok = rows is not None and len(shape) in (1, 2) and len(rows) == shape[0]
        if ok and len(shape) == 2:
            ok = all(isinstance(r, list) and len(r) == shape[1] for r in rows)
        if not ok:
            raise self.fail(table, key, value, f"must be a numeric array of shape {shape}")
        return self.check(check.array, value, self.where(table, key))


def _geometry(r: _Reader, data: Mapping) -> Geometry:
    if not isinstance(data, Mapping):
        raise r.fail("", "geometry", data, "must be a table")
    kind = data.get("kind")
    if kind not in ("six_six", "joints", "octahedron"):
        raise r.fail("geometry", "kind", kind, "must be 'six_six', 'joints' or 'octahedron'")
    g = r.table(data, "geometry", f"geometry.{kind}")
    if kind == "six_six":
        vals = {
            k: r.number("geometry", k, g[k], positive=True)
            for k in ("base_radius", "platform_radius", "height")
        }
        for k in ("base_gap_deg", "platform_gap_deg"):
            # the two joints of a pair lie within its 120° sector
            vals[k] = r.check(check.angle, g[k], r.where("geometry", k), 0.0, 120.0)
        stretch = g.get("base_stretch", [1.0, 1.0])
        if not (isinstance(stretch, list) and len(stretch) == 2):
            raise r.fail("geometry", "base_stretch", stretch, "must be a list [sx, sy]")
        stretch = tuple(r.number("geometry", "base_stretch", s, positive=True) for s in stretch)
        geom = six_six_layout(
            vals["base_radius"],
            vals["platform_radius"],
            vals["height"],
            np.deg2rad(vals["base_gap_deg"]),
            np.deg2rad(vals["platform_gap_deg"]),
            base_stretch=stretch,
        )
    elif kind == "joints":
        geom = Geometry(
            r.matrix("geometry", "base_joints", g["base_joints"], (6, 3)),
            r.matrix("geometry", "platform_joints", g["platform_joints"], (6, 3)),
            r.matrix("geometry", "pole", g["pole"], (3,)),
        )
    else:
        geom = octahedron(r.number("geometry", "edge", g["edge"], positive=True))
    lengths = np.asarray(geom.lengths)
    if np.any(lengths <= 0):
        raise r.fail("geometry", "rod lengths", lengths.tolist(), "must be > 0")
    cond = jacobian_condition(geom)
    if not cond < MAX_JACOBIAN_CONDITION:
        raise ConfigError(
            f"{r.source}: [geometry] is degenerate: the Jacobian is singular "
            f"(condition number {cond:.3g} ≥ {MAX_JACOBIAN_CONDITION:.0e}); the layout is a "
            "mechanism (e.g. all rods in planes through the vertical axis)"
        )
    return geom


def _platform(r: _Reader, data: Mapping) -> RigidPlatform:
    p = r.table(data, "platform", "platform")
    mass = r.number("platform", "mass", p["mass"], positive=True)
    r.matrix("platform", "inertia", p["inertia"], (3, 3))
    inertia = r.check(check.inertia, p["inertia"], r.where("platform", "inertia"))
    return RigidPlatform(mass, inertia)


def _stiffness(r: _Reader, data: Mapping):
    if not isinstance(data, Mapping):
        raise r.fail("rods", "stiffness", data, "must be a table")
    kind = data.get("kind")
    if kind not in ("linear", "fuzzy"):
        raise r.fail("rods.stiffness", "kind", kind, "must be 'linear' or 'fuzzy'")
    s = r.table(data, "rods.stiffness", f"rods.stiffness.{kind}")
    t = "rods.stiffness"
    if kind == "linear":
        return LinearStiffness(r.per_rod(t, "C", s["C"], positive=True))
    c_m = r.per_rod(t, "C_m", s["C_m"], positive=True)
    c_a = r.per_rod(t, "C_a", s["C_a"], positive=True)
    dc_m = r.per_rod(t, "dC_m", s["dC_m"], nonneg=True)
    dc_a = r.per_rod(t, "dC_a", s["dC_a"], nonneg=True)
    a1 = r.per_rod(t, "A_1", s["A_1"], nonneg=True)
    a2 = r.per_rod(t, "A_2", s["A_2"], positive=True)
    for name, dc, c in (("dC_m", dc_m, c_m), ("dC_a", dc_a, c_a)):
        if np.any(dc >= c):
            raise r.fail(t, name, s[name], "must be smaller than the peak stiffness")
    if np.any(a1 >= a2):
        raise r.fail(t, "A_1", s["A_1"], f"must be < A_2 = {s['A_2']!r}")
    smooth = s.get("smooth", False)
    if not isinstance(smooth, bool):
        raise r.fail(t, "smooth", smooth, "must be true or false")
    return FuzzyStiffness(c_m, c_a, dc_m, dc_a, a1, a2, smooth=smooth)


def _rods(r: _Reader, data: Mapping, n_modes: int) -> Rods:
    d = r.table(data, "rods", "rods")
    pos = {
        k: r.per_rod("rods", k, d[k], positive=True)
        for k in ("density", "area", "joint_mass", "hinge_stiffness")
    }
    nonneg = {
        k: r.per_rod("rods", k, d[k], nonneg=True) for k in ("hinge_damping", "drive_damping")
    }
    xi_raw = d["modal_damping"]
    if isinstance(xi_raw, list) and xi_raw and all(isinstance(row, list) for row in xi_raw):
        # One row of n_modes values per rod (as save_config writes rod-specific damping).
        if len(xi_raw) != 6 or any(len(row) != n_modes for row in xi_raw):
            raise r.fail(
                "rods", "modal_damping", xi_raw, f"per-rod form needs 6 rows of {n_modes} values"
            )
        xi = np.array([[r.number("rods", "modal_damping", x) for x in row] for row in xi_raw])
    else:
        xi_list = xi_raw if isinstance(xi_raw, list) else [xi_raw] * n_modes
        if len(xi_list) != n_modes:
            raise r.fail("rods", "modal_damping", xi_raw, f"needs 1 or n_modes = {n_modes} values")
        xi = np.array([r.number("rods", "modal_damping", x) for x in xi_list])
    if np.any((xi < 0) | (xi >= 1)):
        raise r.fail("rods", "modal_damping", xi_raw, "each ξ_i must lie in [0, 1)")
    return Rods(
        pos["density"],
        pos["area"],
        pos["joint_mass"],
        pos["hinge_stiffness"],
        nonneg["hinge_damping"],
        nonneg["drive_damping"],
        xi,
        _stiffness(r, d["stiffness"]),
    )


def config_from_dict(data: Mapping, source: str = "<config>") -> Hexapod:
    """Build a validated `Hexapod` from a parsed configuration (see module docstring)."""
    r = _Reader(source)
    top = r.table(data, "", "")
    m = r.table(top["model"], "model", "model")
    n_modes = r.check(check.n_modes, m["n_modes"], r.where("model", "n_modes"))
    kinematics = m.get("kinematics", "linear")
    if kinematics not in KINEMATICS:
        raise r.fail("model", "kinematics", kinematics, f"must be one of {list(KINEMATICS)}")
    variant = m.get("variant", "consistent")
    if variant not in variant_names():
        raise r.fail("model", "variant", variant, f"must be one of {list(variant_names())}")
    return Hexapod(
        _geometry(r, top["geometry"]),
        _platform(r, top["platform"]),
        _rods(r, top["rods"], n_modes),
        kinematics=kinematics,
        variant=variant,
    )


def load_config(path: str | Path) -> Hexapod:
    """Load and validate a robot configuration from a TOML file.

    Raises `ConfigError` (a `ValueError`) naming the file, field and value on bad input,
    and `FileNotFoundError` if the file does not exist.
    """
    path = Path(path)
    text = read_toml_text(path, "robot configuration")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None
    return config_from_dict(data, source=str(path))


def read_toml_text(path: Path, what: str) -> str:
    """The text of a TOML file (a leading UTF-8 byte-order mark dropped); a missing
    file is `FileNotFoundError`, a directory, an unreadable or a binary file a
    `ConfigError` naming the file."""
    raw = read_input_bytes(path, what, "TOML", ConfigError)
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise ConfigError(
            f"{path}: line {line}: not a UTF-8 text file (byte 0x{raw[e.start]:02x} at offset "
            f"{e.start}); give the {what}'s TOML file"
        ) from None


def prototype_path() -> Path:
    """Path of the shipped prototype configuration (`data/prototype.toml`)."""
    packaged = resources.files("jaxhex") / "data" / "prototype.toml"
    if packaged.is_file():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[2] / "data" / "prototype.toml"


def load_prototype() -> Hexapod:
    """The shipped laboratory prototype (see `data/prototype.toml` for every source)."""
    return load_config(prototype_path())


def record_model(record) -> Hexapod | None:
    """The robot a record's sidecar describes (its `config` path or inline `[config]`
    table), loaded and validated; None if the sidecar names none.

    Raises `RecordError` naming the sidecar, the line of `config` and the configuration's
    own error (`ConfigError`: file, field, value) when the configuration is invalid.
    """
    config = record.config
    if config is None:
        return None
    try:
        if isinstance(config, dict):
            return config_from_dict(config, source=f"{record.sidecar or record.path} [config]")
        return load_config(config)
    except (ConfigError, FileNotFoundError) as e:
        raise RecordError(f"{record.config_origin}: {e}") from e
