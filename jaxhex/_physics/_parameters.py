"""Named model parameters: the one table of what each name means and where it lives.

Shared by the fuzzy sweeps (`FuzzyParameter`), the identification (`FreeParameter`),
the reports (units, the robot-schema name under which a record's `[truth]` states it)
and the command line.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._base._validation import real
from ._model import Hexapod
from ._rods._rod import modulus_from_stiffness, stiffness_from_modulus


@dataclasses.dataclass(frozen=True)
class ParameterInfo:
    """One named parameter.

    - `get`: the model leaf (an accessor usable with `eqx.tree_at`), or for a derived
      parameter (`E`) its value computed from the model.
    - `unit`, `description`: for messages and reports.
    - `schema`: its key in a robot configuration's `[rods]`/`[platform]` table and in a
      record's `[truth]` table.
    - `stiffness_like`: scaled by the squared frequency ratio of a spectrum start.
    - `domain`: `"positive"`, `"nonnegative"`, `"unit"` (0 ≤ x < 1) or `"any"`.
    - `identifiable`: may be a free parameter of `identify`.
    - `mode`: for the damping of one mode (`xi_<i>`), its mode number `i`; else None.
    """

    get: Callable[[Hexapod], Array]
    unit: str
    description: str
    schema: str
    stiffness_like: bool = False
    domain: str = "positive"
    identifiable: bool = True
    mode: int | None = None


def _modulus(model: Hexapod) -> Array:
    return modulus_from_stiffness(model.rods.stiffness.C, model.rod_lengths, model.rods.area)


PARAMETERS: dict[str, ParameterInfo] = {
    "C": ParameterInfo(
        lambda m: m.rods.stiffness.C, "N/m", "linear rod stiffness", "C", stiffness_like=True
    ),
    "E": ParameterInfo(_modulus, "Pa", "equivalent modulus E = C l/s_e", "E", stiffness_like=True),
    "C_m": ParameterInfo(
        lambda m: m.rods.stiffness.C_m,
        "N/m",
        "small-amplitude stiffness peak",
        "C_m",
        stiffness_like=True,
    ),
    "C_a": ParameterInfo(
        lambda m: m.rods.stiffness.C_a,
        "N/m",
        "large-amplitude stiffness peak",
        "C_a",
        stiffness_like=True,
    ),
    "dC_m": ParameterInfo(
        lambda m: m.rods.stiffness.dC_m, "N/m", "half-width of μ_m", "dC_m", domain="nonnegative"
    ),
    "dC_a": ParameterInfo(
        lambda m: m.rods.stiffness.dC_a, "N/m", "half-width of μ_a", "dC_a", domain="nonnegative"
    ),
    "A_1": ParameterInfo(
        lambda m: m.rods.stiffness.A_1,
        "m",
        "lower amplitude breakpoint",
        "A_1",
        domain="nonnegative",
    ),
    "A_2": ParameterInfo(lambda m: m.rods.stiffness.A_2, "m", "upper amplitude breakpoint", "A_2"),
    "spread": ParameterInfo(
        lambda m: m.rods.stiffness.shift,
        "1",
        "position in the fuzzy stiffness' own α-cut, units of ΔC(A): tri(−1, 0, 1)",
        "shift",
        domain="any",
        identifiable=False,
    ),
    "xi": ParameterInfo(
        lambda m: m.rods.modal_damping,
        "1",
        "modal damping ξ, all modes",
        "modal_damping",
        domain="unit",
    ),
    "c_h": ParameterInfo(
        lambda m: m.rods.hinge_stiffness,
        "N/m",
        "hinge stiffness",
        "hinge_stiffness",
        stiffness_like=True,
    ),
    "h_h": ParameterInfo(
        lambda m: m.rods.hinge_damping,
        "N·s/m",
        "hinge damping",
        "hinge_damping",
        domain="nonnegative",
    ),
    "b_r": ParameterInfo(
        lambda m: m.rods.drive_damping,
        "N·s/m",
        "drive damping",
        "drive_damping",
        domain="nonnegative",
    ),
    "m_j": ParameterInfo(lambda m: m.rods.joint_mass, "kg", "hinge mass", "joint_mass"),
    "mass": ParameterInfo(lambda m: m.platform.mass, "kg", "platform mass", "mass"),
}
# The names a model parameter may have (sweeps: all; identification: the identifiable).
PARAMETER_NAMES = tuple(PARAMETERS)
# The damping of one mode, `xi_1 … xi_<MAX_MODES>` (all rods, or `@rods`).
MAX_MODES = 32


def _mode_damping(i: int) -> Callable[[Hexapod], Array]:
    return lambda m: m.rods.modal_damping[:, i - 1]


for _i in range(1, MAX_MODES + 1):
    PARAMETERS[f"xi_{_i}"] = ParameterInfo(
        _mode_damping(_i),
        "1",
        f"modal damping ξ_{_i} of mode {_i}",
        "modal_damping",
        domain="unit",
        mode=_i,
    )
# Parameters of the record, not of the robot: a channel offset and an input delay.
NUISANCE = {"offset": ("m or rad", 1e-6), "delay": ("s", 1e-4)}  # name → (unit, scale)


def parameter_unit(label: str) -> str:
    """The unit of a parameter label (`NAME[@rods]`, `offset:CH`, `delay`)."""
    name = label.partition("@")[0].partition(":")[0].partition("#")[0]
    if name in PARAMETERS:
        return PARAMETERS[name].unit
    return NUISANCE[name][0] if name in NUISANCE else ""


def parameter_info(name: str) -> ParameterInfo:
    """The table entry of `name`; `ValueError` listing the names for an unknown one."""
    if name not in PARAMETERS:
        raise ValueError(
            f"unknown parameter {name!r}; choose from {list(PARAMETER_NAMES)} or "
            f"xi_1…xi_{MAX_MODES}"
        )
    return PARAMETERS[name]


def _leaf(model: Hexapod, name: str) -> Array:
    mode = PARAMETERS[name].mode
    if mode is not None and mode > model.rods.n_modes:
        raise ValueError(f"{name}: the model keeps only {model.rods.n_modes} modes per rod")
    try:
        return PARAMETERS[name].get(model)
    except AttributeError:
        law = type(model.rods.stiffness).__name__
        raise ValueError(
            f"{name}: the model has no such parameter: it does not exist for its rods' "
            f"stiffness law {law} (C_m, C_a, dC_m, dC_a, A_1, A_2, spread need a fuzzy law, "
            "C and E a linear one)"
        ) from None


def parameter_value(model: Hexapod, name: str, rods: Sequence[int] | None = None) -> float:
    """The value of parameter `name` in `model`: the mean over `rods` (1…6; default all)
    and, for `xi`, over the modes."""
    value = np.atleast_1d(np.asarray(_leaf(model, name)))
    if value.ndim == 2:  # ξ: (6, N) → per rod
        value = value.mean(axis=1)
    if value.shape == (6,) and rods is not None:
        value = value[np.array(rods) - 1]
    return float(np.mean(value))


def set_parameter(model: Hexapod, name: str, rods: Sequence[int] | None, value) -> Hexapod:
    """`model` with parameter `name` set to `value` on `rods` (1…6), or on all rods (and
    modes) if `rods` is None. `value` may be traced."""
    if name == "E":
        c = stiffness_from_modulus(value, model.rod_lengths, model.rods.area)  # per rod
        leaf = _leaf(model, "C")
        new = c if rods is None else leaf.at[np.array(rods) - 1].set(c[np.array(rods) - 1])
        return eqx.tree_at(lambda m: m.rods.stiffness.C, model, new)
    leaf = _leaf(model, name)
    mode = PARAMETERS[name].mode
    if mode is not None:  # one column of the modal damping (6, N)
        rows = np.arange(6) if rods is None else np.array(rods) - 1
        new = model.rods.modal_damping.at[rows, mode - 1].set(value)
        return eqx.tree_at(lambda m: m.rods.modal_damping, model, new)
    if rods is None:
        new = jnp.full_like(leaf, 1.0) * value
    else:
        new = leaf.at[np.array(rods) - 1].set(value)
    return eqx.tree_at(PARAMETERS[name].get, model, new)


def apply_parameters(model: Hexapod, params: Sequence, values: Float[Array, " m"]) -> Hexapod:
    """The model with parameter `j` set to `values[j]` (on its rods, or on all rods).

    `params` are objects with `name` (one of `PARAMETER_NAMES`) and `rods` (a tuple of
    rods 1…6, or `None` for all) — `FuzzyParameter` or `FreeParameter`.
    """
    for j, p in enumerate(params):
        model = set_parameter(model, p.name, p.rods, values[j])
    return model


def truth_value(truth: dict, label: str) -> float | None:
    """The true value of a parameter label (`NAME[@rods]`) from a record's `[truth]`
    table, under its own name or its robot-schema name (`c_h` ↔ `hinge_stiffness`), the
    mean over its rods or modes; None if the table does not state it."""
    name, _, rods = label.partition("@")
    keys = [name] + ([PARAMETERS[name].schema] if name in PARAMETERS else [])
    key = next((k for k in keys if k in truth), None)
    if key is None:
        return None
    try:
        value = np.atleast_1d(np.asarray(truth[key], dtype=float))
    except (TypeError, ValueError):
        return None
    mode = PARAMETERS[name].mode if name in PARAMETERS else None
    if mode is not None:  # ξ_i of a list of N (or six rows of N)
        if value.shape[-1] < mode:
            return None
        value = value[..., mode - 1]
    if rods and value.shape == (6,):
        value = value[np.array([int(r) for r in rods.split("/")]) - 1]
    return float(np.mean(value))


def checked_value(name: str, value, what: str | None = None) -> float:
    """A value of the model parameter `name`, checked against its table domain (an
    `InputError` naming `what`, default `name`, if it is not a finite number in it)."""
    info = PARAMETERS.get(name)
    domain = "any" if info is None else info.domain
    unit = f" ({info.unit})" if info is not None else ""
    fix = {
        "positive": f"{name}{unit} is positive",
        "nonnegative": f"{name}{unit} is zero or positive",
        "unit": f"{name} is a damping ratio in [0, 1)",
    }.get(domain)
    return real(value, what or name, domain, fix)
