"""Named model parameters: where each lives in the `Hexapod` PyTree, and how to set it.

Shared by the fuzzy sweeps (`FuzzyParameter`) and the identification (`FreeParameter`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._model import Hexapod

# name → (accessor of the model leaf, description with units)
_LEAVES: dict[str, tuple[Callable, str]] = {
    "C": (lambda m: m.rods.stiffness.C, "linear rod stiffness (N/m)"),
    "C_m": (lambda m: m.rods.stiffness.C_m, "small-amplitude stiffness peak (N/m)"),
    "C_a": (lambda m: m.rods.stiffness.C_a, "large-amplitude stiffness peak (N/m)"),
    "dC_m": (lambda m: m.rods.stiffness.dC_m, "half-width of μ_m (N/m)"),
    "dC_a": (lambda m: m.rods.stiffness.dC_a, "half-width of μ_a (N/m)"),
    "A_1": (lambda m: m.rods.stiffness.A_1, "lower amplitude breakpoint (m)"),
    "A_2": (lambda m: m.rods.stiffness.A_2, "upper amplitude breakpoint (m)"),
    "spread": (
        lambda m: m.rods.stiffness.shift,
        "position in the fuzzy stiffness' own α-cut, units of ΔC(A): tri(−1, 0, 1)",
    ),
    "xi": (lambda m: m.rods.modal_damping, "modal damping ξ, all modes (1)"),
    "c_h": (lambda m: m.rods.hinge_stiffness, "hinge stiffness (N/m)"),
    "h_h": (lambda m: m.rods.hinge_damping, "hinge damping (N·s/m)"),
    "b_r": (lambda m: m.rods.drive_damping, "drive damping (N·s/m)"),
    "m_j": (lambda m: m.rods.joint_mass, "hinge mass (kg)"),
    "mass": (lambda m: m.platform.mass, "platform mass (kg)"),
}
PARAMETER_NAMES = tuple(_LEAVES)


def _set(model: Hexapod, name: str, rods, value) -> Hexapod:
    get = _LEAVES[name][0]
    try:
        leaf = get(model)
    except AttributeError:
        raise ValueError(
            f"parameter {name!r} does not exist for this model's stiffness law "
            f"({type(model.rods.stiffness).__name__})"
        ) from None
    if rods is None:
        new = jnp.full_like(leaf, 1.0) * value
    else:
        new = leaf.at[np.array(rods) - 1].set(value)
    return eqx.tree_at(get, model, new)


def apply_parameters(model: Hexapod, params: Sequence, values: Float[Array, " m"]) -> Hexapod:
    """The model with parameter `j` set to `values[j]` (on its rods, or on all rods).

    `params` are objects with `name` (one of `PARAMETER_NAMES`) and `rods` (a tuple of
    rods 1…6, or `None` for all) — `FuzzyParameter` or `FreeParameter`.
    """
    for j, p in enumerate(params):
        model = _set(model, p.name, p.rods, values[j])
    return model
