"""The TOML sidecar of a record: sensors, rod sensors, pose-channel noise, the rig,
excitation tables and where the robot is.

Every rejection raises `RecordError` naming the sidecar, the line and the key.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np

from .._base._errors import RecordError
from .._base._validation import shorten
from .._physics._excitation import AbstractSignal, Excitation, Sampled, Sum, Zero, signal_from_dict
from .._physics._observation import POSE_CHANNELS, ROD_KINDS, SENSOR_DEFAULTS, RodSensor, Sensor
from .._solution._rig import RigSetup, RobotSetup
from ._examples import PREFIX, example_config
from ._toml import TomlLines

DRIVE_CHANNELS = tuple(f"d{k}" for k in range(1, 7))
BASE_CHANNELS = tuple(f"u0{k}" for k in range(1, 7))
SENSOR_NAME = re.compile(r"s[1-9][0-9]*")
ROD_SENSOR_NAME = re.compile(r"r[1-9][0-9]*")
SIDECAR_KEYS = (
    "config",
    "description",
    "meta",
    "sensor",
    "rod_sensor",
    "pose",
    "rig",
    "excitation",
    "truth",
)
_SENSOR_KEYS = ("name", "point", "direction", "range", "noise", "resolution")
_ROD_SENSOR_KEYS = ("name", "rod", "kind", "position", "range", "noise", "resolution")
_POSE_KEYS = ("name", "noise", "range", "resolution")
_RIG_KEYS = ("stretch",)
NO_CONFIG = "no robot configuration ('config' in the sidecar): jaxhex.record_model(record) is None"


class Sidecar:
    def __init__(self, path: Path, text: str):
        self.path = path
        try:
            self.data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            msg = str(e)
            m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
            if m:
                line, col = int(m.group(1)), int(m.group(2))
            else:  # "(at end of document)"
                line = text.count("\n") + 1
                col = len(text.rsplit("\n", 1)[-1]) + 1
            problem = re.sub(r"\s*\(at [^)]*\)\s*$", "", msg)
            raise RecordError(
                f"{path}: line {line}, column {col}: not valid TOML: {problem}"
            ) from None
        self.lines = TomlLines(text)

    def where(self, problem: str, table: tuple = ("", None), key: str | None = None) -> str:
        """`problem` prefixed with the file and the line of `table`/`key`."""
        line = self.lines.find(table, key)
        if line is None and table == ("", None) and key is not None:
            line = self.lines.find((key, None)) or self.lines.find((key, 0))
        where = f"line {line}: " if line is not None else ""
        return f"{self.path}: {where}{problem}"

    def fail(self, problem: str, table: tuple = ("", None), key: str | None = None):
        return RecordError(self.where(problem, table, key))


def number(side: Sidecar, table, label, key, value, *, positive=False, nonneg=False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise side.fail(f"{label} {key} = {shorten(value)}: must be a number", table, key)
    x = float(value)
    if not math.isfinite(x):
        raise side.fail(f"{label} {key} = {shorten(value)}: must be finite", table, key)
    if positive and not x > 0:
        raise side.fail(f"{label} {key} = {shorten(value)}: must be > 0", table, key)
    if nonneg and not x >= 0:
        raise side.fail(f"{label} {key} = {shorten(value)}: must be >= 0", table, key)
    return x


def array_of_tables(side: Sidecar, name: str) -> list:
    tables = side.data.get(name, [])
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise side.fail(f"{name} must be an array of tables ([[{name}]])", key=name)
    return tables


def named_tables(side: Sidecar, name: str):
    """`(i, spec, table, label)` for each `[[name]]` table: its index, its content, its
    position for messages and its label, `[[name]] #k (its name)`."""
    for i, spec in enumerate(array_of_tables(side, name)):
        label = f"[[{name}]] #{i + 1}"
        if isinstance(spec.get("name"), str):
            label += f" ({spec['name']})"
        yield i, spec, (name, i), label


def read_sensors(side: Sidecar) -> dict[str, tuple[Sensor, int]]:
    sensors: dict[str, tuple[Sensor, int]] = {}
    for i, spec, table, label in named_tables(side, "sensor"):
        unknown = sorted(set(spec) - set(_SENSOR_KEYS))
        if unknown:
            raise side.fail(
                f"{label}: unknown key(s) {unknown}; allowed: {list(_SENSOR_KEYS)}",
                table,
                unknown[0],
            )
        missing = [k for k in ("name", "point", "direction") if k not in spec]
        if missing:
            raise side.fail(f"{label}: missing key(s) {missing}", table)
        name = spec["name"]
        if not isinstance(name, str) or not SENSOR_NAME.fullmatch(name):
            raise side.fail(
                f"{label}: name = {shorten(name)}: must be 's1', 's2', …", table, "name"
            )
        if name in sensors:
            raise side.fail(f"{label}: a second table for sensor {name!r}", table, "name")
        vectors = {}
        for key in ("point", "direction"):
            value = spec[key]
            if not isinstance(value, list) or len(value) != 3:
                raise side.fail(
                    f"{label} {key} = {shorten(value)}: must be a list of 3 numbers", table, key
                )
            vectors[key] = [number(side, table, label, key, v) for v in value]
        # scaled first: the norm of [1e300, 1e300, 0] overflows, its direction does not
        direction = np.asarray(vectors["direction"])
        scale = float(np.max(np.abs(direction)))
        if not scale > 0:
            raise side.fail(
                f"{label} direction = {shorten(spec['direction'])}: must be non-zero", table
            )
        vectors["direction"] = (direction / scale).tolist()
        scalars = {k: spec.get(k, SENSOR_DEFAULTS[k]) for k in SENSOR_DEFAULTS}
        rng = number(side, table, label, "range", scalars["range"], positive=True)
        noise = number(side, table, label, "noise", scalars["noise"], nonneg=True)
        res = number(side, table, label, "resolution", scalars["resolution"], nonneg=True)
        sensor = Sensor(name, vectors["point"], vectors["direction"], rng, noise, res)
        sensors[name] = (sensor, i)
    return sensors


def _check_keys(side, table, label, spec, allowed, required):
    unknown = sorted(set(spec) - set(allowed))
    if unknown:
        raise side.fail(
            f"{label}: unknown key(s) {unknown}; allowed: {list(allowed)}", table, unknown[0]
        )
    missing = [k for k in required if k not in spec]
    if missing:
        raise side.fail(f"{label}: missing key(s) {missing}", table)


def read_rod_sensors(side: Sidecar) -> dict[str, tuple[RodSensor, int]]:
    """The `[[rod_sensor]]` tables by channel name, with their index."""
    out: dict[str, tuple[RodSensor, int]] = {}
    for i, spec, table, label in named_tables(side, "rod_sensor"):
        kind = spec.get("kind")
        laser = kind == "displacement"
        required = ["name", "rod", "kind"] + ([] if laser else ["range", "noise"])
        if kind in ROD_KINDS:
            _check_keys(side, table, label, spec, _ROD_SENSOR_KEYS, required)
        else:
            _check_keys(side, table, label, spec, _ROD_SENSOR_KEYS, ["name", "rod", "kind"])
            raise side.fail(
                f"{label}: kind = {shorten(kind)}: must be one of {list(ROD_KINDS)}", table, "kind"
            )
        name = spec["name"]
        if not isinstance(name, str) or not ROD_SENSOR_NAME.fullmatch(name):
            raise side.fail(
                f"{label}: name = {shorten(name)}: must be 'r1', 'r2', …", table, "name"
            )
        if name in out:
            raise side.fail(f"{label}: a second table for rod sensor {name!r}", table, "name")
        rod = spec["rod"]
        if isinstance(rod, bool) or not isinstance(rod, int) or not 1 <= rod <= 6:
            raise side.fail(f"{label}: rod = {shorten(rod)}: must be an integer 1…6", table, "rod")
        position = number(side, table, label, "position", spec.get("position", 0.5))
        if not 0.0 <= position <= 1.0:
            raise side.fail(
                f"{label}: position = {shorten(spec['position'])}: must lie in [0, 1] (x/l from "
                "the rod's base end)",
                table,
                "position",
            )
        defaults = SENSOR_DEFAULTS if laser else {"resolution": 0.0}
        values = {k: spec.get(k, defaults.get(k)) for k in ("range", "noise", "resolution")}
        rng = number(side, table, label, "range", values["range"], positive=True)
        noise = number(side, table, label, "noise", values["noise"], positive=True)
        res = number(side, table, label, "resolution", values["resolution"], nonneg=True)
        out[name] = (RodSensor(name, rod, kind, position, rng, noise, res), i)
    return out


def read_pose_noise(side: Sidecar) -> dict[str, tuple[dict, int]]:
    """The `[[pose]]` tables (noise, range, resolution of a pose channel) by channel."""
    out: dict[str, tuple[dict, int]] = {}
    for i, spec, table, label in named_tables(side, "pose"):
        _check_keys(side, table, label, spec, _POSE_KEYS, ["name", "noise"])
        name = spec["name"]
        if name not in POSE_CHANNELS:
            raise side.fail(
                f"{label}: name = {shorten(name)}: must be a pose channel {list(POSE_CHANNELS)}",
                table,
                "name",
            )
        if name in out:
            raise side.fail(f"{label}: a second table for pose channel {name!r}", table, "name")
        entry = {"noise": number(side, table, label, "noise", spec["noise"], positive=True)}
        if "range" in spec:
            entry["range"] = number(side, table, label, "range", spec["range"], positive=True)
        entry["resolution"] = number(
            side, table, label, "resolution", spec.get("resolution", 0.0), nonneg=True
        )
        out[name] = (entry, i)
    return out


def read_setup(side: Sidecar | None, source: str = "", platform: tuple | list = ()):
    """`RigSetup` for a sidecar with a `[rig]` table (the rods on the test rig), else
    `RobotSetup`; a rig record (`source`) may have no `platform` channels."""
    if side is None or "rig" not in side.data:
        return RobotSetup()
    rig = side.data["rig"]
    table = ("rig", None)
    if not isinstance(rig, dict):
        raise side.fail(f"rig = {shorten(rig)}: must be a table ([rig])", key="rig")
    _check_keys(side, table, "[rig]", rig, _RIG_KEYS, [])
    stretch = rig.get("stretch", 0.0)
    values = stretch if isinstance(stretch, list) else [stretch]
    if len(values) not in (1, 6):
        raise side.fail(
            f"[rig] stretch = {shorten(stretch)}: needs 1 or 6 values (m, one per rod)",
            table,
            "stretch",
        )
    vals = [number(side, table, "[rig]", "stretch", v) for v in values]
    if platform:
        raise side.fail(
            f"[rig]: a rig record measures the rods only (r-channels), but {source} has "
            f"platform channel(s) {list(platform)}",
            table,
        )
    return RigSetup(np.broadcast_to(np.asarray(vals), (6,)).copy())


def _combine(signals: list[AbstractSignal]) -> AbstractSignal:
    if not signals:
        return Zero()
    return signals[0] if len(signals) == 1 else Sum(*signals)


def _sampled(ts, data, header, names) -> Sampled:
    values = np.zeros((ts.shape[0], 6))
    for k, name in enumerate(names):
        if name in header:
            values[:, k] = data[:, header.index(name)]
    return Sampled(ts, values)


def read_excitation(side: Sidecar | None, source, header, data, warnings) -> Excitation:
    ts = data[:, 0]
    present = {
        "drive": [n for n in header if n in DRIVE_CHANNELS],
        "base": [n for n in header if n in BASE_CHANNELS],
    }
    columns = {"drive": DRIVE_CHANNELS, "base": BASE_CHANNELS}
    tables = [] if side is None else array_of_tables(side, "excitation")
    signals: dict[str, list[AbstractSignal | None]] = {"drive": [], "base": []}
    used: set[str] = set()
    if not tables:
        for target in ("drive", "base"):
            if present[target]:
                signals[target].append(_sampled(ts, data, header, columns[target]))
                used.add(target)
    for i, spec in enumerate(tables):
        table = ("excitation", i)
        label = f"[[excitation]] #{i + 1}"
        if spec.get("kind") == "sampled":
            unknown = sorted(set(spec) - {"kind", "target"})
            if unknown:
                raise side.fail(
                    f"{label}: excitation 'sampled': unknown key(s) {unknown}; allowed: "
                    "['kind', 'target']",
                    table,
                    unknown[0],
                )
            target = spec.get("target")
            if target not in (None, "drive", "base"):
                raise side.fail(
                    f"{label}: excitation 'sampled': target must be 'drive' or 'base', "
                    f"got {target!r}",
                    table,
                    "target",
                )
            targets = [target] if target else [t for t in ("drive", "base") if present[t]]
            if not targets or not all(present[t] for t in targets):
                want = {"drive": "d1…d6", "base": "u01…u06"}
                need = " or ".join(want[t] for t in ([target] if target else want))
                raise side.fail(
                    f"{label}: excitation 'sampled' needs {need} columns in {source}", table
                )
            for t in targets:
                if t in used:
                    raise side.fail(f"{label}: a second sampled excitation for the {t}", table)
                used.add(t)
                signals[t].append(None)  # built below, once every table is checked
            continue
        try:
            target, signal = signal_from_dict(spec)
        except (ValueError, TypeError) as e:
            raise side.fail(f"{label}: {e}", table) from None
        signals[target].append(signal)
    for target in ("drive", "base"):
        signals[target] = [
            _sampled(ts, data, header, columns[target]) if s is None else s for s in signals[target]
        ]
        if present[target] and target not in used:
            warnings.append(
                f"columns {', '.join(present[target])} are not used: no [[excitation]] table "
                f"with kind = 'sampled' takes the {target} from them"
            )
    if not signals["drive"] and not signals["base"]:
        warnings.append(
            "no excitation: no [[excitation]] tables and no d/u0 columns; the excitation is zero"
        )
    return Excitation(_combine(signals["drive"]), _combine(signals["base"]))


def config_reference(side: Sidecar | None, warnings) -> tuple[Path | dict | None, str]:
    """Where the record's robot is described: the sidecar's `config` path (resolved
    from the sidecar's directory; it must exist; `jaxhex:NAME` names a shipped one, see
    `jaxhex.example_config`) or inline `[config]` table, or None;
    and the place to name in an error about it."""
    if side is None or "config" not in side.data:
        warnings.append(NO_CONFIG)
        return None, ""
    config = side.data["config"]
    if isinstance(config, str) and config.startswith(PREFIX):  # a shipped robot
        try:
            path = example_config(config)
        except ValueError as e:
            raise side.fail(f"config = {config!r}: {e}", key="config") from None
        return path, side.where("config = " + repr(config), key="config")
    if isinstance(config, str):
        path = Path(config)
        if not path.is_absolute():
            path = side.path.parent / path
        if path.is_dir():
            raise side.fail(
                f"config = {shorten(config)}: {path} is a directory; name the robot "
                "configuration's TOML file",
                key="config",
            )
        if not path.is_file():
            raise side.fail(
                f"config = {shorten(config)}: robot configuration not found ({path})", key="config"
            )
        return path, side.where("config = " + repr(config), key="config")
    if isinstance(config, dict):
        return config, side.where("[config]", ("config", None))
    raise side.fail(
        f"config = {shorten(config)}: must be a path (string) or a [config] table", key="config"
    )
