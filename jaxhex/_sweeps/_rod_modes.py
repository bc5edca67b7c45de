"""The rod modes a fuzzy sweep simulates: on the adaptive path, the modes far above the
band of the output times condensed (`jaxhex.BandReduction`), one choice valid for every
member.

A member's rod frequencies fall with its stiffness and rise with its rods' mass, so the
reduction is chosen at every corner of the α = 0 box (each fuzzy parameter at an end of
its support) and the corner that keeps the most modes decides: no member inside the box
condenses a mode closer to the band than that corner's first condensed one.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

from .._physics._model import Hexapod
from .._physics._parameters import apply_parameters
from .._solution._discrete import choose_path
from .._solution._reduction import AbstractModalReduction, ReductionChoice
from ._members import FuzzyParameter, uniform_times


def sweep_rod_modes(
    model: Hexapod,
    params: Sequence[FuzzyParameter],
    corners: np.ndarray,
    ts,
    reduction: AbstractModalReduction,
    path: str = "auto",
) -> tuple[Hexapod, ReductionChoice | None]:
    """`(model to sweep, choice)`: `model` with the rod variant `reduction` chooses at the
    corner of `corners` (the α = 0 box's, (2^m, m)) that keeps the most modes, for the
    output times `ts` (s). The choice is None, and `model` returned as it is, on the
    exact path (the sample-rate discretisation is exact whatever the rods' frequencies)
    or for a model that is not a plain `Hexapod`."""
    if type(model) is not Hexapod:
        return model, None
    if choose_path(path, model) == "exact" and uniform_times(ts):
        return model, None
    ts = np.asarray(ts, dtype=float)
    picks = [
        reduction.choose(apply_parameters(model, params, jnp.asarray(row)), ts)
        for row in np.asarray(corners, dtype=float)
    ]
    reduced, choice = max(picks, key=lambda pick: pick[1].n_dynamic)
    if not choice.reduced:
        return model, choice
    return model.with_options(variant=reduced.variant), choice
