"""The truncation-bias check of a fit on a reduced rod model: does condensing the rod
modes above the band (`jaxhex.BandReduction`) move the estimate?

As the tolerance check does for the solver's error, and by its rule
(`_tolerance.predicted_shift`): at the estimate the residuals are evaluated once more
with the `full` model. Their change `Δr = r_full − r_reduced`
shifts the Gauss–Newton estimate by `δz = −J⁺ Δr` (J of the reduced model, at the
estimate); in the fit's standard errors that is the bias the reduction causes, to first
order. Above `SHIFT_LIMIT` the fit should be repeated with more modes kept (or the full
model).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ._least_squares import probe, residuals_at
from ._problem import make_problem
from ._tolerance import largest_shift, predicted_shift

SHIFT_LIMIT = 0.1  # standard errors: a larger bias of the reduction calls for a refit


def reduction_shift(fit, records, free, *, reduced, full, max_steps: int = 100_000) -> dict:
    """The predicted shift of `fit`'s estimate, in its standard errors, from the
    `reduced` model it was fitted with to the `full` model.

    **Arguments:** `fit`, an `Identification` of `free` (`FreeParameter`s) from
    `records` with the model `reduced`; `full`, the model with every rod mode (e.g.
    the configuration `reduced` came from); `max_steps`, the solves' step limit.

    **Returns:** `{"shift_se": largest |δθ|/SE, "per_parameter": {label: |δθ|/SE},
    "refit": shift_se > SHIFT_LIMIT}`; `shift_se` is infinite when a solve fails. A
    parameter with an infinite error has no shift. The errors are the nominal ones, or
    the scaled ones when the noise is not stated (`fit.error_basis`)."""
    free = tuple(free)
    est = np.asarray(fit.estimate, dtype=float)
    # References at the estimate: z = 0 there for log and nuisance parameters.
    z = np.array([p.to_unconstrained(v, v) for p, v in zip(free, est)])
    problem = make_problem(reduced, free, est, records, path=fit.path, max_steps=max_steps)
    state = probe(jnp.asarray(z), problem, max_steps)
    r, jac = np.asarray(state.residuals), np.asarray(state.jacobian)
    full_problem = make_problem(full, free, est, records, path=fit.path, max_steps=max_steps)
    scaled = fit.error_basis == "scaled"
    se = fit.standard_error_scaled if scaled else fit.standard_error
    return shift_to(problem, full_problem, z, r, jac, se, max_steps)


def shift_to(problem, full_problem, z, r, jac, se, max_steps: int = 100_000) -> dict:
    """The predicted shift of the estimate at `z` (residuals `r`, Jacobian `jac` of the
    reduced `problem`) when the residuals come from `full_problem` (the same free
    parameters, references and records, every rod mode), in the standard errors `se`:
    `{"shift_se", "per_parameter", "refit"}` as `reduction_shift`'s."""
    r_full = residuals_at(np.asarray(z), full_problem, max_steps)
    shifts = predicted_shift(jac, r, r_full, problem.physical_slopes(np.asarray(z)), se)
    if shifts is None:
        return {"shift_se": float("inf"), "per_parameter": {}, "refit": True}
    per = {p.label: float(s) for p, s in zip(problem.free, shifts) if not np.isnan(s)}
    shift = largest_shift(shifts)
    return {"shift_se": shift, "per_parameter": per, "refit": not shift <= SHIFT_LIMIT}
