"""Writing a model as a robot configuration (the TOML schema `load_config` reads).

The geometry is written as explicit joints (`kind = "joints"`): a model holds its joint
coordinates, not the layout parameters they were generated from. Numbers are written
in their shortest exact form, so `load_config(save_config(model, path))` rebuilds every
array of the model bit for bit.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from .._physics._model import Hexapod
from .._physics._rods._rod_models import ROD_MODELS
from .._physics._stiffness import FuzzyStiffness, LinearStiffness
from ._io import atomic_path
from ._toml import toml_dumps


def _per_rod(value) -> float | list[float]:
    """One number if all six rods share it (as a configuration would write it), else six."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (6,):
        raise ValueError(f"save_config: expected one value per rod, got shape {arr.shape}")
    return float(arr[0]) if np.all(arr == arr[0]) else arr.tolist()


def _stiffness(law) -> dict[str, Any]:
    if isinstance(law, LinearStiffness):
        return {"kind": "linear", "C": _per_rod(law.C)}
    if isinstance(law, FuzzyStiffness):
        if np.any(np.asarray(law.shift) != 0.0):
            raise ValueError(
                "save_config: the fuzzy stiffness is shifted inside its α-cut "
                f"(shift = {np.asarray(law.shift).tolist()}); a configuration holds the "
                "crisp law only"
            )
        table = {
            "kind": "fuzzy",
            "C_m": _per_rod(law.C_m),
            "C_a": _per_rod(law.C_a),
            "dC_m": _per_rod(law.dC_m),
            "dC_a": _per_rod(law.dC_a),
            "A_1": _per_rod(law.A_1),
            "A_2": _per_rod(law.A_2),
        }
        if law.smooth:
            table["smooth"] = True
        return table
    raise TypeError(f"save_config: no configuration schema for {type(law).__name__}")


def config_to_dict(model: Hexapod) -> dict[str, Any]:
    """The robot-configuration tables of `model` (the schema of `jaxhex.load_config`).

    `jaxhex.config_from_dict(config_to_dict(model))` equals `model` exactly. Raises
    `TypeError` for a model that is not a `Hexapod` (e.g. a `DampedHexapod`: its
    dampers have no configuration schema) and `ValueError` for values the schema
    cannot hold: a fuzzy stiffness shifted inside its α-cut, a rod model that no
    configuration names (`BandReducedRodModel`).
    """
    if not isinstance(model, Hexapod):
        raise TypeError(
            f"save_config: need a Hexapod, got {type(model).__name__} (the configuration "
            "schema describes the hexapod alone)"
        )
    if ROD_MODELS.get(model.variant.name) is not type(model.variant):
        # A variant chosen by a simulation (the band reduction) is no configuration.
        raise ValueError(
            f"save_config: the rod model {type(model.variant).__name__} has no configuration "
            "name; save the model it was made from"
        )
    rods, g = model.rods, model.geometry
    xi = np.asarray(rods.modal_damping, dtype=float)
    if not np.all(xi == xi[:1]):
        modal_damping = xi.tolist()  # one row per rod
    elif np.all(xi[0] == xi[0, 0]):
        modal_damping = float(xi[0, 0])
    else:
        modal_damping = xi[0].tolist()
    return {
        "model": {
            "n_modes": int(model.n_modes),
            "kinematics": model.kinematics,
            "variant": model.variant.name,
        },
        "geometry": {
            "kind": "joints",
            "base_joints": np.asarray(g.base_joints, dtype=float).tolist(),
            "platform_joints": np.asarray(g.platform_joints, dtype=float).tolist(),
            "pole": np.asarray(g.pole, dtype=float).tolist(),
        },
        "platform": {
            "mass": float(model.platform.mass),
            "inertia": np.asarray(model.platform.inertia, dtype=float).tolist(),
        },
        "rods": {
            "density": _per_rod(rods.density),
            "area": _per_rod(rods.area),
            "joint_mass": _per_rod(rods.joint_mass),
            "hinge_stiffness": _per_rod(rods.hinge_stiffness),
            "hinge_damping": _per_rod(rods.hinge_damping),
            "drive_damping": _per_rod(rods.drive_damping),
            "modal_damping": modal_damping,
            "stiffness": _stiffness(rods.stiffness),
        },
    }


_HEADER = """\
# jaxhex robot configuration, written by jaxhex.save_config (jaxhex {version}).
# SI units: m, kg, kg·m², N/m, N·s/m; the geometry as explicit joints (a_k in the base
# frame, b_k in the platform frame about the pole, the pole in the base frame).
"""


def save_config(
    model: Hexapod,
    path: str | os.PathLike,
    *,
    comment: str | None = None,
) -> Path:
    """Write `model` as a robot configuration TOML that `jaxhex.load_config` reads.

    **Arguments:**

    - `model`: a `Hexapod`.
    - `path`: the TOML file to write (atomically: an interrupted write leaves any
      previous file untouched). Parent directories are created.
    - `comment`: optional text written as `#` lines under the header (e.g. where the
      values came from).

    **Returns:** `path`.

    The round trip is exact: `load_config(save_config(model, p))` has the same arrays,
    bit for bit, and the same static options. Raises as `config_to_dict`, and
    `jaxhex.ConfigError` if the written file would not load (e.g. a degenerate
    geometry), in which case nothing is written.
    """
    from .._base._version import __version__
    from ._config import config_from_dict

    data = config_to_dict(model)
    path = Path(path)
    config_from_dict(data, source=str(path))  # refuse to write what could not be read
    text = _HEADER.format(version=__version__)
    if comment:
        text += "".join(f"# {line}".rstrip() + "\n" for line in comment.splitlines())
    text += "\n" + toml_dumps(data)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path
