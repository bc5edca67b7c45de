"""The example data shipped with jaxhex: robot configurations and measurement records.

In a source tree they are files of `data/`; an installed wheel holds these files (and
no others of `data/`) in the same tree under `jaxhex/data/`, so a record's sidecar that
names its robot by a relative path (`config = "../prototype.toml"`) finds it in both.
A name with the prefix `jaxhex:` (`jaxhex:impulse_linear`, `jaxhex:octahedron`) stands
for a shipped file wherever a path to a record or a configuration is expected.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

PREFIX = "jaxhex:"

_CONFIGS = {
    "prototype": "prototype.toml",
    "octahedron": "octahedron.toml",
    "prototype_fuzzy": "records/prototype_fuzzy.toml",
    "paper001_stop": "paper001_stop.toml",
    "rods/robot": "records/rods/robot.toml",
    "rods/robot_fuzzy": "records/rods/robot_fuzzy.toml",
}
_RECORDS = (
    ("impulse_linear", "packet_linear", "decay_fuzzy")
    + tuple(f"ensemble/e{i:02d}" for i in range(1, 13))
    + ("rods/tap_linear", "rods/tap_small", "rods/tap_large", "rods/joint_impulse")
)


def data_dir() -> Path:
    """Directory of the shipped example data (`jaxhex/data` when installed)."""
    packaged = resources.files("jaxhex") / "data"
    if (packaged / "prototype.toml").is_file():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[2] / "data"


def example_names() -> dict[str, tuple[str, ...]]:
    """The names `example_config` and `example_record` accept."""
    return {"configs": tuple(_CONFIGS), "records": _RECORDS}


def _strip(name: str) -> str:
    name = str(name)
    return name[len(PREFIX) :] if name.startswith(PREFIX) else name


def example_config(name: str = "prototype") -> Path:
    """Path of a shipped configuration.

    **Arguments:** `name` — `"prototype"` (the laboratory prototype), `"octahedron"`
    (paper 001's octahedral mechanism), `"prototype_fuzzy"` (the prototype with fuzzy
    rod stiffness), `"paper001_stop"` (paper 001's drive on the stop: a
    `[stop]` table for `jaxhex.StopDrive`, not a robot), or `"rods/robot"`,
    `"rods/robot_fuzzy"` (the truth robots of the rod-test records: the prototype with
    one ξ_i per mode); a leading `jaxhex:` is allowed.

    **Returns:** the path, e.g. for `jaxhex.load_config`. Raises `ValueError` for an
    unknown name, listing the known ones.
    """
    key = _strip(name).removesuffix(".toml")
    if key not in _CONFIGS:
        raise ValueError(f"no shipped configuration {name!r}; known: {', '.join(_CONFIGS)}")
    return data_dir() / _CONFIGS[key]


def example_record(name: str = "impulse_linear") -> Path:
    """Path of a shipped measurement record's CSV (its TOML sidecar lies beside it).

    **Arguments:** `name` — `"impulse_linear"`, `"packet_linear"`, `"decay_fuzzy"` or
    `"ensemble/e01"` … `"ensemble/e12"` (synthetic records of six laser sensors from an
    independent finite-element model, their truth in the sidecar), `"rods/tap_linear"`,
    `"rods/tap_small"`, `"rods/tap_large"` (rod tests: rod 1 on the rig) or
    `"rods/joint_impulse"` (platform lasers and rod channels); a leading
    `jaxhex:` is allowed, and so is `records/` before the name or `.csv` after it.

    **Returns:** the CSV path, e.g. for `jaxhex.load_record`. Raises `ValueError` for an
    unknown name, listing the known ones.
    """
    key = _strip(name).removeprefix("records/").removesuffix(".csv")
    if key not in _RECORDS:
        raise ValueError(
            f"no shipped record {name!r}; known: {', '.join(_RECORDS[:3])}, "
            f"ensemble/e01 … ensemble/e12, {', '.join(_RECORDS[15:])}"
        )
    return data_dir() / "records" / f"{key}.csv"
