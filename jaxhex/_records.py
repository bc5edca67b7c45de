"""Measurement records: a CSV of sampled channels plus an optional TOML sidecar.

The format is `docs/records.md`; this module reads it (`load_record`), writes it
(`write_record`) and predicts a record's channels from a pose trajectory
(`predict_channels`, `sensor_readings`, `pose_channels`).

Every rejection raises `RecordError` (a `ValueError`) whose message starts with the file
it concerns and the 1-based line (the CSV header is line 1), then names the column or
the sidecar key: `rec.csv: line 7, column 's2': …`. Nothing is dropped silently: a
record either loads completely or not at all, and what the loader had to assume is
listed in `Record.warnings`.

Measurement model (paper 000: laser triangulation sensors, 2 mm range, 0.2 µm noise,
0.5 ms sampling): a sensor reads the displacement of its platform point `b` (platform
axes, origin at the pole) along its unit beam direction `e` (base axes),
`s = e · (Δp + (R − I) b)`, with `R` the exact rotation of the pose's rotation vector.
"""

from __future__ import annotations

import csv
import datetime
import io
import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._config import ConfigError, config_from_dict, load_config
from ._excitation import AbstractSignal, Excitation, Sampled, Sum, Zero, signal_from_dict
from ._io import atomic_path
from ._model import Hexapod
from ._rotation import rotation_matrix_from_vector

POSE_CHANNELS = ("x", "y", "z", "psi", "theta", "phi")
DRIVE_CHANNELS = tuple(f"d{k}" for k in range(1, 7))
BASE_CHANNELS = tuple(f"u0{k}" for k in range(1, 7))
# Uniform sampling: every step within this fraction of the median step (docs/records.md).
TIME_TOLERANCE = 1e-6
# The papers' laser triangulation sensor: the defaults of an `[[sensor]]` table.
SENSOR_DEFAULTS = {"range": 2.0e-3, "noise": 0.2e-6, "resolution": 0.0}

_SENSOR_NAME = re.compile(r"s[1-9][0-9]*")
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NON_FINITE = {"nan", "inf", "infinity"}
_SIDECAR_KEYS = ("config", "description", "meta", "sensor", "excitation", "truth")
_SENSOR_KEYS = ("name", "point", "direction", "range", "noise", "resolution")
_ALLOWED = "t, x, y, z, psi, theta, phi, s1…sK, d1…d6, u01…u06"


class RecordError(ValueError):
    """A record (CSV or sidecar) is malformed; the message names file, line and column."""


# --------------------------------------------------------------------------------------
# Sensors and the measurement model
# --------------------------------------------------------------------------------------


class Sensor(eqx.Module):
    """A laser displacement sensor (paper 000: laser triangulation).

    **Arguments:**

    - `name` (static): the CSV column, `"s1"`, `"s2"`, ….
    - `point`: `b`, the platform point the beam hits, platform axes, origin at the
      pole (m), shape `(3,)`.
    - `direction`: `e`, the beam direction in base axes, shape `(3,)`; normalised here.
    - `range`: full measuring range (m); readings lie in `[−range/2, +range/2]`.
    - `noise`: standard deviation of the reading noise (m).
    - `resolution`: quantisation step of the reading (m), 0 for none.
    """

    name: str = eqx.field(static=True)
    point: Float[Array, "3"]
    direction: Float[Array, "3"]
    range: Float[Array, ""]
    noise: Float[Array, ""]
    resolution: Float[Array, ""]

    def __init__(
        self,
        name: str,
        point: ArrayLike,
        direction: ArrayLike,
        range: ArrayLike = SENSOR_DEFAULTS["range"],
        noise: ArrayLike = SENSOR_DEFAULTS["noise"],
        resolution: ArrayLike = SENSOR_DEFAULTS["resolution"],
    ):
        point = jnp.asarray(point, dtype=float)
        direction = jnp.asarray(direction, dtype=float)
        if point.shape != (3,) or direction.shape != (3,):
            raise ValueError(
                f"Sensor {name!r}: point and direction must have shape (3,), got "
                f"{point.shape} and {direction.shape}"
            )
        norm = jnp.linalg.norm(direction)
        if not isinstance(norm, jax.core.Tracer) and not (
            math.isfinite(float(norm)) and float(norm) > 0
        ):
            raise ValueError(f"Sensor {name!r}: direction must be a finite non-zero vector")
        self.name = name
        self.point = point
        self.direction = direction / norm
        self.range = jnp.asarray(range, dtype=float)
        self.noise = jnp.asarray(noise, dtype=float)
        self.resolution = jnp.asarray(resolution, dtype=float)


def _readings_one(x, points, directions):
    # (R − I) first, Δp last: a pure translation reads exactly e·Δp.
    rot_minus_eye = rotation_matrix_from_vector(x[3:6]) - jnp.eye(3)
    moved = points @ rot_minus_eye.T + x[:3]  # Δp + (R − I) b, one row per sensor
    return jnp.sum(directions * moved, axis=-1)


@jax.jit
def _readings_flat(flat, points, directions):
    # Compiled once per shape; eagerly, the vmapped rotation costs a dispatch per op.
    return jax.vmap(_readings_one, in_axes=(0, None, None))(flat, points, directions)


def sensor_readings(
    X: Float[ArrayLike, "*n 6"],
    sensors_point: Float[ArrayLike, "K 3"],
    sensors_direction: Float[ArrayLike, "K 3"],
) -> Float[Array, "*n K"]:
    """Readings `s_j = e_j · (Δp + (R − I) b_j)` (m) of K sensors along a pose trajectory.

    `X`: poses `(x, y, z, ψ, θ, φ)` (m, rad), shape `(n, 6)` (or `(6,)`); the rotation
    part is a rotation vector and `R` its exact rotation matrix. `sensors_point`: the
    points `b_j` in platform axes (m), `(K, 3)`; `sensors_direction`: unit beam
    directions `e_j` in base axes, `(K, 3)` (not renormalised here). Pure JAX: jit,
    vmap and grad apply.
    """
    X = jnp.asarray(X, dtype=float)
    points = jnp.asarray(sensors_point, dtype=float)
    directions = jnp.asarray(sensors_direction, dtype=float)
    if X.shape[-1:] != (6,):
        raise ValueError(f"sensor_readings: X must have shape (n, 6), got {X.shape}")
    if points.ndim != 2 or points.shape[1] != 3 or directions.shape != points.shape:
        raise ValueError(
            "sensor_readings: sensors_point and sensors_direction must both have shape "
            f"(K, 3), got {points.shape} and {directions.shape}"
        )
    out = _readings_flat(X.reshape(-1, 6), points, directions)
    return out.reshape(X.shape[:-1] + (points.shape[0],))


def pose_channels(X: Float[ArrayLike, "*n 6"], names: Sequence[str]) -> Float[Array, "*n k"]:
    """The columns `names` (any of `x, y, z, psi, theta, phi`, in that given order) of
    a pose trajectory `X` (n, 6)."""
    X = jnp.asarray(X, dtype=float)
    unknown = [n for n in names if n not in POSE_CHANNELS]
    if unknown:
        raise ValueError(
            f"pose_channels: unknown channel(s) {unknown}; choose from {POSE_CHANNELS}"
        )
    return X[..., np.array([POSE_CHANNELS.index(n) for n in names], dtype=int)]


def predict_channels(X: Float[ArrayLike, "*n 6"], record_like: Any) -> Float[Array, "*n k"]:
    """The measured channels of a record, in its CSV order, from a pose trajectory `X`.

    `record_like`: a `Record`, or anything with `channels` (names: pose channels and
    `s`-channels) and `sensors` (a sequence of `Sensor`, one per `s`-channel). Pose
    channels are copied from `X`, `s`-channels are `sensor_readings`. The result is
    comparable with `record.values` when `X` is sampled at `record.ts`. Pure JAX in
    `X` (jit/vmap/grad); close over the record or pass it through `eqx.filter_jit`.
    """
    X = jnp.asarray(X, dtype=float)
    channels = tuple(record_like.channels)
    by_name = {s.name: s for s in record_like.sensors}
    sensor_names = [c for c in channels if c not in POSE_CHANNELS]
    missing = [c for c in sensor_names if c not in by_name]
    if missing:
        raise ValueError(
            f"predict_channels: channel(s) {missing} are neither pose channels "
            f"{POSE_CHANNELS} nor named by a sensor"
        )
    full = X
    if sensor_names:
        points = jnp.stack([by_name[c].point for c in sensor_names])
        directions = jnp.stack([by_name[c].direction for c in sensor_names])
        full = jnp.concatenate([X, sensor_readings(X, points, directions)], axis=-1)
    index = [
        POSE_CHANNELS.index(c) if c in POSE_CHANNELS else 6 + sensor_names.index(c)
        for c in channels
    ]
    return full[..., np.array(index, dtype=int)]


# --------------------------------------------------------------------------------------
# The record
# --------------------------------------------------------------------------------------


class Record(eqx.Module):
    """A loaded measurement record (see `docs/records.md`).

    - `path`: the CSV file; `sidecar`: the TOML sidecar, or None if there is none.
    - `ts`: sample times (s), `(n,)`; `dt`: the sampling step `(t_n − t_1)/(n − 1)` (s).
    - `channels`: the measured channels in CSV order (pose channels and `s`-channels);
      `values`: their samples, `(n, k)` (m, rad).
    - `inputs`: the sampled-input columns (`d1…d6`, `u01…u06`) in CSV order;
      `input_values`: their samples, `(n, m)` (m).
    - `sensors`: one `Sensor` per `s`-channel, in CSV order.
    - `excitation`: the `Excitation` of the `[[excitation]]` tables (or of the d/u0
      columns; zero if there is neither — see `warnings`).
    - `model`: the `Hexapod` of the sidecar's `config`, or None.
    - `truth`, `meta`: the sidecar's `[truth]` and `[meta]` tables, verbatim.
    - `description`: the sidecar's description ("" if none).
    - `warnings`: what the loader assumed (zero excitation, no model, unused columns).
    """

    path: Path = eqx.field(static=True)
    sidecar: Path | None = eqx.field(static=True)
    ts: Float[Array, " n"]
    dt: float = eqx.field(static=True)
    channels: tuple[str, ...] = eqx.field(static=True)
    values: Float[Array, "n k"]
    inputs: tuple[str, ...] = eqx.field(static=True)
    input_values: Float[Array, "n m"]
    sensors: tuple[Sensor, ...]
    excitation: Excitation
    model: Hexapod | None
    truth: dict
    meta: dict
    description: str = eqx.field(static=True)
    warnings: tuple[str, ...] = eqx.field(static=True)

    def column(self, name: str) -> Float[Array, " n"]:
        """The samples of one column (`t`, a measured channel or a sampled input)."""
        if name == "t":
            return self.ts
        if name in self.channels:
            return self.values[:, self.channels.index(name)]
        if name in self.inputs:
            return self.input_values[:, self.inputs.index(name)]
        raise KeyError(
            f"{self.path}: no column {name!r}; columns: t, {self.channels + self.inputs}"
        )


# --------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------


def _fail(source, line, column, problem) -> RecordError:
    where = f"line {line}" if line is not None else ""
    if column is not None:
        where += f", column {column!r}" if where else f"column {column!r}"
    return RecordError(f"{source}: {where}: {problem}" if where else f"{source}: {problem}")


def _decode(raw: bytes, source) -> str:
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise _fail(source, line, None, f"not valid UTF-8 ({e.reason})") from None


def _kind(name: str) -> str | None:
    if name in POSE_CHANNELS:
        return "pose"
    if _SENSOR_NAME.fullmatch(name):
        return "sensor"
    if name in DRIVE_CHANNELS or name in BASE_CHANNELS:
        return "input"
    return None


def _parse_header(source, rows) -> list[str]:
    if not rows:
        raise _fail(source, 1, "t", f"the file is empty; expected a header row {_ALLOWED}")
    line, cells = rows[0]
    header = [c.strip() for c in cells]
    for j, name in enumerate(header):
        if not name:
            raise _fail(
                source, line, f"#{j + 1}", f"empty column name in the header {','.join(header)}"
            )
    seen = set()
    for name in header:
        if name in seen:
            raise _fail(source, line, name, "duplicate column name")
        seen.add(name)
    if "t" not in header:
        raise _fail(source, line, "t", f"missing time column 't' (header: {','.join(header)})")
    if header[0] != "t":
        raise _fail(
            source,
            line,
            "t",
            f"must be the first column, found at position {header.index('t') + 1}",
        )
    for name in header[1:]:
        if _kind(name) is None:
            raise _fail(source, line, name, f"unknown column; allowed: {_ALLOWED}")
    if not any(_kind(n) in ("pose", "sensor") for n in header[1:]):
        raise _fail(
            source,
            line,
            header[-1],
            "no measured channel: need one of x, y, z, psi, theta, phi or s1…sK "
            f"(header: {','.join(header)})",
        )
    return header


def _parse_cell(source, line, column, cell) -> float:
    s = cell.strip()
    if not s:
        raise _fail(source, line, column, "empty cell")
    if _NUMBER.fullmatch(s):
        value = float(s)
        if not math.isfinite(value):
            raise _fail(source, line, column, f"{s!r} overflows to inf")
        return value
    if s.lower().lstrip("+-") in _NON_FINITE:
        raise _fail(source, line, column, f"{s!r}: NaN and inf are not allowed")
    raise _fail(source, line, column, f"{s!r} is not a number")


def _read_rows(source, text: str) -> list[tuple[int, list[str]]]:
    reader = csv.reader(io.StringIO(text, newline=""), delimiter=",", quoting=csv.QUOTE_NONE)
    rows = []
    try:
        for cells in reader:
            rows.append((reader.line_num, cells))
    except csv.Error as e:
        raise _fail(source, reader.line_num + 1, None, f"unreadable CSV: {e}") from None
    while rows and all(not c.strip() for c in rows[-1][1]):
        rows.pop()  # trailing blank lines
    return rows


def _parse_csv(source, text: str):
    rows = _read_rows(source, text)
    header = _parse_header(source, rows)
    width = len(header)
    data = np.empty((len(rows) - 1, width))
    lines = np.empty(len(rows) - 1, dtype=int)
    for i, (line, cells) in enumerate(rows[1:]):
        if all(not c.strip() for c in cells):
            raise _fail(source, line, None, "empty row")
        if len(cells) < width:
            raise _fail(
                source,
                line,
                header[len(cells)],
                f"missing cell: the row has {len(cells)} cells, the header {width}",
            )
        if len(cells) > width:
            raise _fail(
                source,
                line,
                f"#{width + 1}",
                f"extra cell after column {header[-1]!r}: the row has {len(cells)} cells, "
                f"the header {width}",
            )
        lines[i] = line
        for j, cell in enumerate(cells):
            data[i, j] = _parse_cell(source, line, header[j], cell)
    if data.shape[0] < 2:
        line = int(rows[1][0]) + 1 if data.shape[0] == 1 else 2
        raise _fail(source, line, "t", f"need at least 2 samples, got {data.shape[0]}")
    return header, data, lines


def _check_time(source, t: np.ndarray, lines: np.ndarray) -> None:
    dts = np.diff(t)
    bad = np.flatnonzero(~(dts > 0))
    if bad.size:
        i = int(bad[0])
        raise _fail(
            source,
            int(lines[i + 1]),
            "t",
            f"time must increase strictly: t = {t[i + 1]!r} after t = {t[i]!r} "
            f"(line {int(lines[i])})",
        )
    median = float(np.median(dts))
    tol = TIME_TOLERANCE * median
    bad = np.flatnonzero(np.abs(dts - median) > tol)
    if bad.size:
        i = int(bad[0])
        raise _fail(
            source,
            int(lines[i + 1]),
            "t",
            f"non-uniform sampling: step Δt = {dts[i]!r} s from line {int(lines[i])} differs "
            f"from the median step {median!r} s by {abs(dts[i] - median):.3g} s "
            f"> {TIME_TOLERANCE:g}·median",
        )


class _TomlLines:
    """Best-effort line numbers of a TOML document's table headers and keys, for the
    messages of errors found after parsing (tomllib keeps no positions)."""

    _HEADER = re.compile(r"\s*(\[\[?)\s*([^\[\]#=,]+?)\s*(\]\]?)\s*(?:#.*)?$")
    _KEY = re.compile(r"\s*([A-Za-z0-9_-]+|\"[^\"]*\"|'[^']*')\s*[.=]")

    def __init__(self, text: str):
        self.headers: dict[tuple, int] = {}
        self.keys: dict[tuple, int] = {}
        counts: dict[str, int] = {}
        table: tuple = ("", None)
        depth, multiline = 0, None
        for lineno, line in enumerate(text.split("\n"), start=1):
            pos = 0
            if multiline is not None:
                end = line.find(multiline)
                if end < 0:
                    continue
                pos, multiline = end + 3, None
            elif depth == 0:
                m = self._HEADER.match(line)
                if m and (m.group(1) == "[[") == (m.group(3) == "]]"):
                    name = re.sub(r"\s*\.\s*", ".", m.group(2))
                    if m.group(1) == "[[":
                        table = (name, counts.get(name, 0))
                        counts[name] = table[1] + 1
                    else:
                        table = (name, None)
                    self.headers.setdefault(table, lineno)
                    continue
                m = self._KEY.match(line)
                if m:
                    self.keys.setdefault((table, m.group(1).strip("\"'")), lineno)
                    pos = m.end()
            depth, multiline = self._scan(line, pos, depth)

    @staticmethod
    def _scan(line: str, pos: int, depth: int):
        i = pos
        while i < len(line):
            ch = line[i]
            if line.startswith(('"""', "'''"), i):
                end = line.find(line[i : i + 3], i + 3)
                if end < 0:
                    return depth, line[i : i + 3]
                i = end + 3
                continue
            if ch in "\"'":
                j = i + 1
                while j < len(line) and line[j] != ch:
                    j += 2 if (ch == '"' and line[j] == "\\") else 1
                i = j + 1
                continue
            if ch == "#":
                break
            if ch in "[{":
                depth += 1
            elif ch in "]}":
                depth = max(depth - 1, 0)
            i += 1
        return depth, None

    def find(self, table: tuple = ("", None), key: str | None = None) -> int | None:
        if key is not None and (table, key) in self.keys:
            return self.keys[(table, key)]
        if table in self.headers:
            return self.headers[table]
        name = table[0]
        if table[1] is not None and (("", None), name) in self.keys:
            return self.keys[(("", None), name)]  # an inline array of tables
        return None


class _Sidecar:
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
        self.lines = _TomlLines(text)

    def fail(self, problem: str, table: tuple = ("", None), key: str | None = None):
        line = self.lines.find(table, key)
        if line is None and table == ("", None) and key is not None:
            line = self.lines.find((key, None)) or self.lines.find((key, 0))
        where = f"line {line}: " if line is not None else ""
        return RecordError(f"{self.path}: {where}{problem}")


def _number(side: _Sidecar, table, label, key, value, *, positive=False, nonneg=False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise side.fail(f"{label} {key} = {value!r}: must be a number", table, key)
    x = float(value)
    if not math.isfinite(x):
        raise side.fail(f"{label} {key} = {value!r}: must be finite", table, key)
    if positive and not x > 0:
        raise side.fail(f"{label} {key} = {value!r}: must be > 0", table, key)
    if nonneg and not x >= 0:
        raise side.fail(f"{label} {key} = {value!r}: must be >= 0", table, key)
    return x


def _array_of_tables(side: _Sidecar, name: str) -> list:
    tables = side.data.get(name, [])
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise side.fail(f"{name} must be an array of tables ([[{name}]])", key=name)
    return tables


def _sensors(side: _Sidecar) -> dict[str, tuple[Sensor, int]]:
    sensors: dict[str, tuple[Sensor, int]] = {}
    for i, spec in enumerate(_array_of_tables(side, "sensor")):
        table = ("sensor", i)
        label = f"[[sensor]] #{i + 1}"
        if isinstance(spec.get("name"), str):
            label += f" ({spec['name']})"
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
        if not isinstance(name, str) or not _SENSOR_NAME.fullmatch(name):
            raise side.fail(f"{label}: name = {name!r}: must be 's1', 's2', …", table, "name")
        if name in sensors:
            raise side.fail(f"{label}: a second table for sensor {name!r}", table, "name")
        vectors = {}
        for key in ("point", "direction"):
            value = spec[key]
            if not isinstance(value, list) or len(value) != 3:
                raise side.fail(
                    f"{label} {key} = {value!r}: must be a list of 3 numbers", table, key
                )
            vectors[key] = [_number(side, table, label, key, v) for v in value]
        if not np.linalg.norm(vectors["direction"]) > 0:
            raise side.fail(f"{label} direction = {spec['direction']!r}: must be non-zero", table)
        scalars = {k: spec.get(k, SENSOR_DEFAULTS[k]) for k in SENSOR_DEFAULTS}
        rng = _number(side, table, label, "range", scalars["range"], positive=True)
        noise = _number(side, table, label, "noise", scalars["noise"], nonneg=True)
        res = _number(side, table, label, "resolution", scalars["resolution"], nonneg=True)
        sensor = Sensor(name, vectors["point"], vectors["direction"], rng, noise, res)
        sensors[name] = (sensor, i)
    return sensors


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


def _excitation(side: _Sidecar | None, source, header, data, warnings) -> Excitation:
    ts = data[:, 0]
    present = {
        "drive": [n for n in header if n in DRIVE_CHANNELS],
        "base": [n for n in header if n in BASE_CHANNELS],
    }
    columns = {"drive": DRIVE_CHANNELS, "base": BASE_CHANNELS}
    tables = [] if side is None else _array_of_tables(side, "excitation")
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


def _model(side: _Sidecar | None, warnings) -> Hexapod | None:
    if side is None or "config" not in side.data:
        warnings.append("no robot configuration ('config' in the sidecar): model is None")
        return None
    config = side.data["config"]
    if isinstance(config, str):
        path = Path(config)
        if not path.is_absolute():
            path = side.path.parent / path
        if not path.is_file():
            raise side.fail(
                f"config = {config!r}: robot configuration not found ({path})", key="config"
            )
        try:
            return load_config(path)
        except ConfigError as e:
            raise side.fail(f"config = {config!r}: {e}", key="config") from e
    if isinstance(config, dict):
        try:
            return config_from_dict(config, source=f"{side.path} [config]")
        except ConfigError as e:
            raise side.fail(f"[config]: {e}", ("config", None)) from e
    raise side.fail(
        f"config = {config!r}: must be a path (string) or a [config] table", key="config"
    )


def _read_record(csv_path: Path, text: str, sidecar_path: Path, sidecar_text: str | None):
    source = str(csv_path)
    header, data, lines = _parse_csv(source, text)
    side = None if sidecar_text is None else _Sidecar(sidecar_path, sidecar_text)
    if side is not None:
        unknown = sorted(set(side.data) - set(_SIDECAR_KEYS))
        if unknown:
            raise side.fail(
                f"unknown key(s) {unknown}; allowed: {list(_SIDECAR_KEYS)}", key=unknown[0]
            )
        for key, kind in (("description", str), ("meta", dict), ("truth", dict)):
            if key in side.data and not isinstance(side.data[key], kind):
                what = "a string" if kind is str else f"a table ([{key}])"
                raise side.fail(f"{key} = {side.data[key]!r}: must be {what}", key=key)
    _check_time(source, data[:, 0], lines)

    sensors = {} if side is None else _sensors(side)
    sensor_cols = [n for n in header if _kind(n) == "sensor"]
    for name in sensor_cols:
        if name not in sensors:
            where = f"no [[sensor]] table named {name!r} in {sidecar_path}"
            if side is None:
                where = f"a sensor channel needs a [[sensor]] table, and there is no {sidecar_path}"
            raise _fail(source, 1, name, where)
    for name, (_, i) in sensors.items():
        if name not in header:
            raise side.fail(
                f"[[sensor]] #{i + 1} ({name}): {source} has no column {name!r}",
                ("sensor", i),
                "name",
            )
    if sensor_cols:
        idx = [header.index(n) for n in sensor_cols]
        half = np.array([float(sensors[n][0].range) / 2 for n in sensor_cols])
        outside = np.abs(data[:, idx]) > half
        if outside.any():
            row, col = (int(k) for k in np.argwhere(outside)[0])
            name = sensor_cols[col]
            raise _fail(
                source,
                int(lines[row]),
                name,
                f"reading {data[row, idx[col]]!r} m is outside the sensor's range "
                f"±{half[col]!r} m (range = {2 * half[col]!r} m in {sidecar_path})",
            )

    warnings: list[str] = []
    excitation = _excitation(side, source, header, data, warnings)
    model = _model(side, warnings)
    measured = [n for n in header[1:] if _kind(n) in ("pose", "sensor")]
    inputs = [n for n in header[1:] if _kind(n) == "input"]
    ts = data[:, 0]
    return Record(
        path=csv_path,
        sidecar=None if side is None else sidecar_path,
        ts=jnp.asarray(ts),
        dt=float((ts[-1] - ts[0]) / (ts.shape[0] - 1)),
        channels=tuple(measured),
        values=jnp.asarray(data[:, [header.index(n) for n in measured]]),
        inputs=tuple(inputs),
        input_values=jnp.asarray(data[:, [header.index(n) for n in inputs]]).reshape(
            ts.shape[0], len(inputs)
        ),
        sensors=tuple(sensors[n][0] for n in sensor_cols),
        excitation=excitation,
        model=model,
        truth={} if side is None else side.data.get("truth", {}),
        meta={} if side is None else side.data.get("meta", {}),
        description="" if side is None else side.data.get("description", ""),
        warnings=tuple(warnings),
    )


def _sidecar_path(csv_path: Path) -> Path:
    if csv_path.suffix.lower() == ".toml":
        raise RecordError(f"{csv_path}: pass the record's CSV file, not its TOML sidecar")
    return csv_path.with_suffix(".toml")


def load_record(csv_path: str | Path) -> Record:
    """Load and validate a record: `csv_path` and its sidecar (same stem, `.toml`) if
    there is one.

    Raises `RecordError` (a `ValueError`) naming the file, the line (the CSV header is
    line 1) and the column or key on any malformed input (see `docs/records.md`), and
    `FileNotFoundError` if the CSV does not exist.
    """
    csv_path = Path(csv_path)
    sidecar_path = _sidecar_path(csv_path)
    try:
        raw = csv_path.read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"record not found: {csv_path}") from None
    text = _decode(raw, csv_path)
    sidecar_text = None
    if sidecar_path.is_file():
        sidecar_text = _decode(sidecar_path.read_bytes(), sidecar_path)
    return _read_record(csv_path, text, sidecar_path, sidecar_text)


# --------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_ESCAPES = {
    '"': '\\"',
    "\\": "\\\\",
    "\b": "\\b",
    "\t": "\\t",
    "\n": "\\n",
    "\f": "\\f",
    "\r": "\\r",
}


def _plain(value):
    if isinstance(value, np.ndarray | jax.Array):
        return np.asarray(value).tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    return value


def _toml_string(s: str) -> str:
    out = []
    for ch in s:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_key(key) -> str:
    if not isinstance(key, str):
        raise TypeError(f"TOML keys must be strings, got {key!r}")
    return key if _BARE_KEY.fullmatch(key) else _toml_string(key)


def _toml_value(value) -> str:
    value = _plain(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        if not -(2**63) <= value < 2**63:
            raise ValueError(f"TOML integers are 64-bit, got {value}")
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)  # shortest round-trip form, always with '.' or 'e'
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, datetime.date | datetime.time):  # datetime is a date
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        items = ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items())
        return "{" + items + "}" if items else "{}"
    raise TypeError(f"cannot write {type(value).__name__} {value!r} to TOML")


def _emit_table(out: list[str], table: Mapping, prefix: tuple[str, ...]) -> None:
    tables, arrays = [], []
    for key, value in table.items():
        value = _plain(value)
        if isinstance(value, Mapping):
            tables.append((key, value))
        elif isinstance(value, list) and value and all(isinstance(v, Mapping) for v in value):
            arrays.append((key, value))
        else:
            out.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for key, value in tables:
        path = prefix + (key,)
        out += ["", "[" + ".".join(_toml_key(k) for k in path) + "]"]
        _emit_table(out, value, path)
    for key, items in arrays:
        path = prefix + (key,)
        for item in items:
            out += ["", "[[" + ".".join(_toml_key(k) for k in path) + "]]"]
            _emit_table(out, item, path)


def toml_dumps(data: Mapping) -> str:
    """TOML text of `data`: str, int, float (exact, shortest form; nan/inf), bool,
    dates/times, lists (NumPy/JAX arrays become lists), nested tables and arrays of
    tables. `tomllib.loads(toml_dumps(d)) == d` for such data."""
    if not isinstance(data, Mapping):
        raise TypeError(f"toml_dumps: need a mapping, got {type(data).__name__}")
    out: list[str] = []
    _emit_table(out, data, ())
    return "\n".join(out).lstrip("\n") + "\n"


def write_record(
    csv_path: str | Path,
    ts: Float[ArrayLike, " n"],
    channels: Mapping[str, Float[ArrayLike, " n"]],
    sidecar: Mapping | None = None,
    *,
    fmt: str = "%.10e",
) -> Path:
    """Write a record: `csv_path` (header `t,<channels in the given order>`, values in
    `fmt`) and, if `sidecar` is given, its TOML sidecar (same stem, `.toml`).

    The record is first validated exactly as `load_record` would read it (a relative
    `config` path is resolved from `csv_path`'s directory); on any problem a
    `RecordError` is raised and nothing is written. Both files are written atomically.
    With `sidecar=None` an existing sidecar of the same stem is removed, so that the
    files on disk are exactly the record given. Returns `csv_path`.

    `load_record(write_record(...))` reproduces `ts`, the channels and the sidecar's
    tables exactly for values representable in `fmt`. Note: with the default `%.10e`
    (11 significant digits) times at 0.5 ms steps beyond t ≈ 10 s are rounded by more
    than the uniform-sampling tolerance allows; pass `fmt="%.16e"` for long records.
    """
    csv_path = Path(csv_path)
    sidecar_path = _sidecar_path(csv_path)
    ts = np.asarray(ts, dtype=float)
    if ts.ndim != 1:
        raise ValueError(f"write_record: ts must be 1-D, got shape {ts.shape}")
    names = [str(n) for n in channels]
    if "t" in names:
        raise ValueError("write_record: pass the times as `ts`, not as a channel 't'")
    columns = [ts]
    for name in names:
        col = np.asarray(channels[name], dtype=float)
        if col.shape != ts.shape:
            raise ValueError(
                f"write_record: channel {name!r} must have shape {ts.shape}, got {col.shape}"
            )
        columns.append(col)
    buffer = io.StringIO()
    np.savetxt(
        buffer,
        np.column_stack(columns).reshape(ts.shape[0], len(columns)),
        fmt=fmt,
        delimiter=",",
        header=",".join(["t", *names]),
        comments="",
    )
    text = buffer.getvalue()
    sidecar_text = None if sidecar is None else toml_dumps(sidecar)
    _read_record(csv_path, text, sidecar_path, sidecar_text)
    if sidecar_text is not None:
        with atomic_path(sidecar_path) as tmp_sidecar, atomic_path(csv_path) as tmp_csv:
            tmp_sidecar.write_text(sidecar_text, encoding="utf-8")
            tmp_csv.write_text(text, encoding="utf-8")
    else:
        with atomic_path(csv_path) as tmp_csv:
            tmp_csv.write_text(text, encoding="utf-8")
        sidecar_path.unlink(missing_ok=True)
    return csv_path
