"""Measurement records on disk: a CSV of sampled channels plus an optional TOML sidecar.

The format is `docs/records.md`; this module reads it (`load_record`) and writes it
(`write_record`). What the channels measure is the observation model
(`_observation.py`); the sidecar's tables are read by `_sidecar.py`.

Every rejection raises `RecordError` (a `ValueError`) whose message starts with the file
it concerns and the 1-based line (the CSV header is line 1), then names the column or
the sidecar key: `rec.csv: line 7, column 's2': …`. Nothing is dropped silently: a
record either loads completely or not at all, and what the loader had to assume is
listed in `Record.warnings`.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._base import _validation as check
from .._base._errors import InputError, RecordError
from .._base._frames import check_units, frame_times, pose_unit, time_frame
from .._base._validation import shorten
from .._physics._excitation import Excitation
from .._physics._observation import (
    POSE_CHANNELS,
    ROD_KINDS,
    Observation,
    RodSensor,
    Sensor,
    observation,
)
from .._solution._rig import AbstractSetup, RobotSetup
from ._csv import (
    MEASURED,
    TIME_TOLERANCE,
    channel_kind,
    check_ranges,
    check_time,
    decode,
    match_tables,
    parse_csv,
)
from ._io import atomic_path, read_input_bytes
from ._sidecar import (
    SIDECAR_KEYS,
    Sidecar,
    config_reference,
    read_excitation,
    read_pose_noise,
    read_rod_sensors,
    read_sensors,
    read_setup,
)
from ._toml import toml_dumps


def _numbers(values, what: str) -> np.ndarray:
    """`values` as a float array; strings, booleans and ragged lists are refused with
    `_validation.array`'s message (naming `what` and the bad element) as a
    `RecordError`."""
    try:
        arr = np.asarray(values)
    except ValueError:  # ragged
        arr = None
    if arr is not None and arr.dtype.kind in "iuf":
        return arr.astype(float)  # finiteness: the caller's check, with its message
    try:
        check.array(values, what)
    except InputError as e:
        raise RecordError(str(e)) from None
    return np.asarray(values, dtype=float)


class Record(eqx.Module):
    """A loaded measurement record (see `docs/records.md`).

    - `path`: the CSV file; `sidecar`: the TOML sidecar, or None if there is none.
    - `ts`: sample times (s), `(n,)`; `dt`: the sampling step `(t_n − t_1)/(n − 1)` (s).
    - `channels`: the measured channels in CSV order (pose channels, `s`-channels and
      `r`-channels); `values`: their samples, `(n, k)` (in each channel's unit).
    - `inputs`: the sampled-input columns (`d1…d6`, `u01…u06`) in CSV order;
      `input_values`: their samples, `(n, m)` (m).
    - `sensors`: one `Sensor` per `s`-channel, in CSV order; `rod_sensors`: one
      `RodSensor` per `r`-channel, in CSV order.
    - `pose_noise`: the noise σ (m or rad) of each pose channel with a `[[pose]]`
      table, by name.
    - `setup`: what was measured — `RobotSetup()` (the robot) or `RigSetup` (its rods
      on the test rig, the sidecar's `[rig]` table).
    - `excitation`: the `Excitation` of the `[[excitation]]` tables (or of the d/u0
      columns; zero if there is neither — see `warnings`).
    - `config`: where the robot is described — the sidecar's `config` path (resolved,
      absolute or relative to the working directory) or its inline `[config]` table —
      or None; `jaxhex.record_model(record)` builds the `Hexapod` from it.
    - `config_origin`: the sidecar and line of that `config`, for messages.
    - `truth`, `meta`: the sidecar's `[truth]` and `[meta]` tables, verbatim.
    - `description`: the sidecar's description ("" if none).
    - `warnings`: what the loader assumed (zero excitation, no robot, unused columns).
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
    rod_sensors: tuple[RodSensor, ...]
    pose_noise: dict
    setup: AbstractSetup
    excitation: Excitation
    config: Path | dict | None
    config_origin: str = eqx.field(static=True)
    truth: dict
    meta: dict
    description: str = eqx.field(static=True)
    warnings: tuple[str, ...] = eqx.field(static=True)

    @classmethod
    def from_arrays(
        cls,
        ts: Float[ArrayLike, " n"],
        channels: Mapping[str, Float[ArrayLike, " n"]],
        *,
        excitation: Excitation | None = None,
        sensors: Mapping[str, Sensor] | None = None,
        rod_sensors: Mapping[str, RodSensor] | None = None,
        pose_noise: Mapping[str, float] | None = None,
        setup: AbstractSetup | None = None,
        config=None,
        truth: Mapping | None = None,
        description: str = "",
        name: str = "<arrays>",
    ) -> Record:
        """A record from data already in memory, checked as `load_record` checks files.

        **Arguments:**

        - `ts`: sample times (s), strictly increasing and uniformly sampled.
        - `channels`: measured channel name → samples `(n,)`: `x, y, z` (m),
          `psi, theta, phi` (rad), sensor readings `s1 …` (m) or rod-sensor readings
          `r1 …` (their kind's unit); in the order given.
        - `excitation`: the `Excitation` that drove the robot (default: none).
        - `sensors`: sensor channel name → `Sensor` (its `name` must match), one per
          `s`-channel; pose channels need none. `rod_sensors`: likewise a `RodSensor`
          per `r`-channel. `pose_noise`: pose channel → its noise σ (m or rad).
        - `setup`: `RobotSetup()` (default) or a `RigSetup` (the rods on the test rig).
        - `config`: the robot — a `Hexapod` (kept as its configuration tables), a path to
          a robot TOML, a configuration table, or None; `jaxhex.record_model` builds it.
        - `truth`: optional true values, as a sidecar's `[truth]` table.
        - `description`, `name`: text for reports and messages (`path` is `Path(name)`).

        Raises `RecordError` naming the channel or sample that is wrong.
        """
        from .._physics._model import Hexapod

        ts = _numbers(ts, f"{name}: ts")
        if ts.ndim != 1 or ts.shape[0] < 2:
            raise RecordError(f"{name}: ts must be 1-D with at least 2 samples, got {ts.shape}")
        if not np.all(np.isfinite(ts)):
            raise RecordError(f"{name}: ts has non-finite values")
        dts = np.diff(ts)
        median = float(np.median(dts))
        bad = np.flatnonzero(~(dts > 0) | (np.abs(dts - median) > TIME_TOLERANCE * median))
        if bad.size:
            i = int(bad[0])
            raise RecordError(
                f"{name}: ts must increase uniformly: step {dts[i]!r} s at sample {i + 1} "
                f"(median step {median!r} s)"
            )
        if not isinstance(channels, Mapping):
            raise RecordError(
                f"{name}: channels = {shorten(channels)}: must map each channel name to its "
                "samples, e.g. {'x': x}"
            )
        names = [str(c) for c in channels]
        if not names:
            raise RecordError(f"{name}: needs at least one measured channel")
        sensors = dict(sensors or {})
        rod_sensors = dict(rod_sensors or {})
        pose_noise = {str(k): float(v) for k, v in (pose_noise or {}).items()}
        columns = []
        for c in names:
            if channel_kind(c) not in MEASURED:
                raise RecordError(
                    f"{name}: channel {c!r} is not a measured channel (x, y, z, psi, theta, "
                    "phi, s1…sK, r1…rK)"
                )
            col = _numbers(channels[c], f"{name}: channel {c!r}")
            if col.shape != ts.shape:
                raise RecordError(f"{name}: channel {c!r} has shape {col.shape}, ts {ts.shape}")
            if not np.all(np.isfinite(col)):
                raise RecordError(f"{name}: channel {c!r} has non-finite values")
            table = {"sensor": (sensors, "Sensor"), "rod": (rod_sensors, "RodSensor")}
            given, what = table.get(channel_kind(c), (None, ""))
            if given is not None and (c not in given or given[c].name != c):
                raise RecordError(f"{name}: channel {c!r} needs a {what} named {c!r}")
            columns.append(col)
        extra = sorted((set(sensors) | set(rod_sensors)) - set(names))
        if extra:
            raise RecordError(f"{name}: sensors {extra} have no channel")
        bad = sorted(set(pose_noise) - (set(names) & set(POSE_CHANNELS)))
        if bad or not all(v > 0 for v in pose_noise.values()):
            raise RecordError(f"{name}: pose_noise = {pose_noise}: needs σ > 0 of pose channels")
        if isinstance(config, Hexapod):
            from ._save_config import config_to_dict

            config = config_to_dict(config)
        elif config is not None and not isinstance(config, dict):
            config = Path(config)
        warnings = [] if excitation is not None else ["no excitation given: zero inputs"]
        return cls(
            path=Path(name),
            sidecar=None,
            ts=jnp.asarray(ts),
            dt=float((ts[-1] - ts[0]) / (ts.shape[0] - 1)),
            channels=tuple(names),
            values=jnp.asarray(np.column_stack(columns)),
            inputs=(),
            input_values=jnp.zeros((ts.shape[0], 0)),
            sensors=tuple(sensors[c] for c in names if c in sensors),
            rod_sensors=tuple(rod_sensors[c] for c in names if c in rod_sensors),
            pose_noise=pose_noise,
            setup=RobotSetup() if setup is None else setup,
            excitation=Excitation() if excitation is None else excitation,
            config=config,
            config_origin=f"{name}: config",
            truth=dict(truth or {}),
            meta={},
            description=description,
            warnings=tuple(warnings),
        )

    def observation(self) -> Observation:
        """The record's `Observation`: its channels, sensors and their noise σ."""
        return observation(self.channels, self.sensors, self.rod_sensors, self.pose_noise)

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

    def channel_units(self) -> dict[str, str]:
        """Each measured channel's SI unit (m, rad; a rod channel's kind's unit)."""
        rod = {s.name: ROD_KINDS[s.kind] for s in self.rod_sensors}
        return {c: rod.get(c, pose_unit(c)) for c in self.channels}

    def to_dataframe(self, *, inputs: bool = False):
        """The record as a `pandas.DataFrame` indexed by `t` (s), one column per measured
        channel (and, with `inputs=True`, per sampled input), SI units in
        `attrs["units"]`. Needs the `frames` extra (pandas); `Record.from_dataframe`
        reads it back."""
        columns = {c: np.asarray(self.values[:, k]) for k, c in enumerate(self.channels)}
        units = self.channel_units()
        if inputs:
            columns |= {c: np.asarray(self.input_values[:, k]) for k, c in enumerate(self.inputs)}
            units |= {c: "m" for c in self.inputs}
        return time_frame(self.ts, columns, units, name=str(self.path))

    @classmethod
    def from_dataframe(cls, frame, **kwargs) -> Record:
        """A record from a `pandas.DataFrame`: times in its index named `t` or a column
        `t` (s), every other column a measured channel (as `from_arrays`' `channels`).
        Units stated in `frame.attrs["units"]` must be the SI ones (`InputError`
        otherwise: convert µm to m first). Other keyword arguments go to `from_arrays`
        (`excitation`, `sensors`, `pose_noise`, `config`, …)."""
        name = kwargs.pop("name", frame.attrs.get("name", "<data frame>"))
        ts = frame_times(frame, name)
        names = [str(c) for c in frame.columns if c != "t"]
        rod = {s.name: ROD_KINDS[s.kind] for s in (kwargs.get("rod_sensors") or {}).values()}
        check_units(frame, {c: rod.get(c, pose_unit(c)) for c in names}, name)
        channels = {c: np.asarray(frame[c], dtype=float) for c in names}
        return cls.from_arrays(ts, channels, name=name, **kwargs)


# --------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------


def _read_record(csv_path: Path, text: str, sidecar_path: Path, sidecar_text: str | None):
    source = str(csv_path)
    header, data, lines = parse_csv(source, text)
    side = None if sidecar_text is None else Sidecar(sidecar_path, sidecar_text)
    if side is not None:
        unknown = sorted(set(side.data) - set(SIDECAR_KEYS))
        if unknown:
            raise side.fail(
                f"unknown key(s) {unknown}; allowed: {list(SIDECAR_KEYS)}", key=unknown[0]
            )
        for key, kind in (("description", str), ("meta", dict), ("truth", dict)):
            if key in side.data and not isinstance(side.data[key], kind):
                what = "a string" if kind is str else f"a table ([{key}])"
                raise side.fail(f"{key} = {shorten(side.data[key])}: must be {what}", key=key)
    check_time(source, data[:, 0], lines)

    sensors = {} if side is None else read_sensors(side)
    sensor_cols = [n for n in header if channel_kind(n) == "sensor"]
    match_tables(source, side, sidecar_path, header, "sensor", sensors, sensor_cols)
    rod_sensors = {} if side is None else read_rod_sensors(side)
    rod_cols = [n for n in header if channel_kind(n) == "rod"]
    match_tables(source, side, sidecar_path, header, "rod_sensor", rod_sensors, rod_cols, "a rod")
    pose = {} if side is None else read_pose_noise(side)
    match_tables(source, side, sidecar_path, header, "pose", pose, [])
    ranges = {n: (sensors[n][0].range, "sensor", "m") for n in sensor_cols}
    ranges |= {n: (rod_sensors[n][0].range, "rod sensor", rod_sensors[n][0].unit) for n in rod_cols}
    angles = POSE_CHANNELS[3:]
    ranges |= {
        n: (e["range"], "[[pose]] table", "rad" if n in angles else "m")
        for n, (e, _) in pose.items()
        if "range" in e
    }
    check_ranges(source, data, lines, header, ranges, sidecar_path)
    platform = [n for n in header if channel_kind(n) in ("pose", "sensor")]
    setup = read_setup(side, source, platform)

    warnings: list[str] = []
    excitation = read_excitation(side, source, header, data, warnings)
    config, config_origin = config_reference(side, warnings)
    measured = [n for n in header[1:] if channel_kind(n) in MEASURED]
    inputs = [n for n in header[1:] if channel_kind(n) == "input"]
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
        rod_sensors=tuple(rod_sensors[n][0] for n in rod_cols),
        pose_noise={n: e["noise"] for n, (e, _) in pose.items()},
        setup=setup,
        excitation=excitation,
        config=config,
        config_origin=config_origin,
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
    raw = read_input_bytes(csv_path, "record", "CSV", RecordError)
    text = decode(raw, csv_path)
    sidecar_text = None
    if sidecar_path.exists():
        try:
            sidecar_raw = sidecar_path.read_bytes()
        except OSError as e:
            raise RecordError(
                f"{sidecar_path}: cannot read the record's sidecar: {e.strerror}"
            ) from None
        sidecar_text = decode(sidecar_raw, sidecar_path)
    return _read_record(csv_path, text, sidecar_path, sidecar_text)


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
