"""Data frames and labelled arrays: the optional `frames` extra (pandas, xarray).

Both are imported only when a conversion is asked for, so jaxhex imports and runs
without them; a missing one raises `ImportError` naming the extra. Units travel as
attributes: a data frame's `attrs["units"]` maps each column (and the index) to its
unit; an xarray variable has `attrs["units"]`, and a `channel` dimension carries a
`unit` coordinate (one unit per channel).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ._errors import InputError

_ROTATIONS = ("psi", "theta", "phi")


def pandas():
    """The `pandas` module, or `ImportError` naming the extra that installs it."""
    return _optional("pandas")


def xarray():
    """The `xarray` module, or `ImportError` naming the extra that installs it."""
    return _optional("xarray")


def _optional(name: str):
    import importlib

    try:
        return importlib.import_module(name)
    except ImportError as e:
        raise ImportError(
            f"{name} is needed for this conversion: pip install 'jaxhex[frames]'"
        ) from e


def to_dataframe(obj, **kwargs):
    """`obj.to_dataframe(**kwargs)`: a `Record`, `Trajectory`, `Identification` or
    `Modes` as a `pandas.DataFrame` (units in `attrs["units"]`)."""
    method = getattr(obj, "to_dataframe", None)
    if method is None:
        raise InputError(f"to_dataframe: no data-frame form of a {type(obj).__name__}")
    return method(**kwargs)


def to_xarray(obj, **kwargs):
    """`obj.to_xarray(**kwargs)`: a `Trajectory` or `SweepResult` as an
    `xarray.Dataset` (units as attributes)."""
    method = getattr(obj, "to_xarray", None)
    if method is None:
        raise InputError(f"to_xarray: no labelled-array form of a {type(obj).__name__}")
    return method(**kwargs)


def pose_unit(name: str) -> str:
    """SI unit of a pose coordinate or laser-sensor channel."""
    return "rad" if name in _ROTATIONS else "m"


def time_frame(ts, columns: Mapping[str, np.ndarray], units: Mapping[str, str], **attrs):
    """A data frame indexed by time `t` (s) with `columns`, units in `attrs`."""
    pd = pandas()
    frame = pd.DataFrame(
        {k: np.asarray(v, dtype=float) for k, v in columns.items()},
        index=pd.Index(np.asarray(ts, dtype=float), name="t"),
    )
    frame.attrs["units"] = {"t": "s", **dict(units)}
    frame.attrs.update(attrs)
    return frame


def frame_times(frame, who: str) -> np.ndarray:
    """The times of a data frame: its index (named `t`) or its `t` column, in s."""
    units = frame.attrs.get("units", {})
    if units.get("t", "s") != "s":
        raise InputError(f"{who}: t is in {units['t']!r}; jaxhex wants seconds (s)")
    if "t" in frame.columns:
        return np.asarray(frame["t"], dtype=float)
    if frame.index.name != "t":
        raise InputError(f"{who}: needs the times as an index or a column named 't' (s)")
    return np.asarray(frame.index, dtype=float)


def check_units(frame, expected: Mapping[str, str], who: str) -> None:
    """`InputError` if `frame.attrs["units"]` states a unit other than `expected` (SI)
    for a column; columns without a stated unit are taken as SI."""
    stated = frame.attrs.get("units", {})
    wrong = {c: stated[c] for c in expected if c in stated and stated[c] != expected[c]}
    if wrong:
        want = {c: expected[c] for c in wrong}
        raise InputError(f"{who}: columns in {wrong}; jaxhex wants SI units {want}")


def channel_dataset(coords: Mapping, variables: Mapping, units, **attrs):
    """An `xarray.Dataset` whose `channel` dimension carries a `unit` coordinate."""
    xr = xarray()
    ds = xr.Dataset(
        {name: (var_dims, np.asarray(value)) for name, (var_dims, value) in variables.items()},
        coords={k: np.asarray(v) for k, v in coords.items()},
    )
    ds = ds.assign_coords(unit=("channel", list(units)))
    for name, unit in attrs.pop("variable_units", {}).items():
        ds[name].attrs["units"] = unit
    ds.attrs.update(attrs)
    return ds
