"""The tolerance check of an adaptive fit: does the solver's error move the estimate?

The adaptive path predicts the record with an error-controlled solve (`rtol`, `atol`).
Its error is systematic, so it biases the estimate; the fit's default tolerances are
chosen for speed, well below any sensor's noise. After the fit the residuals are
evaluated once more at the estimate with both tolerances divided by `TIGHTER`. Their
change `Δr` shifts the Gauss–Newton estimate by `δz = −J⁺ Δr`; in the fit's standard
errors (its `Uncertainty`, as reported) that is the bias the tolerances cause, to first
order. Above `SHIFT_LIMIT` the last stage is fitted again at
the tighter tolerances (on the same compiled program: the tolerances are data).
"""

from __future__ import annotations

import equinox as eqx
import numpy as np

from ._least_squares import Uncertainty, residuals_at
from ._problem import Problem

TIGHTER = 100.0  # the check's tolerances are the fit's divided by this
SHIFT_LIMIT = 0.05  # standard errors: a bias below this is negligible beside the noise


def tightened(problem: Problem, factor: float = TIGHTER) -> Problem:
    """`problem` with its solver tolerances divided by `factor`."""
    return eqx.tree_at(
        lambda p: (p.rtol, p.atol), problem, (problem.rtol / factor, problem.atol / factor)
    )


def tolerance_shift(problem: Problem, z, r, jac, unc: Uncertainty, max_steps: int) -> dict:
    """The largest shift (standard errors of the fit's uncertainty `unc`) of the
    estimate at `z` (residuals `r`, Jacobian `jac`) when the residuals come from a solve
    at tolerances divided by `TIGHTER`: `{"rtol", "atol", "rtol_check", "atol_check",
    "shift_se"}` (`shift_se` infinite when that solve fails). A parameter with an
    infinite error (a direction the record does not determine) has no shift."""
    tight = tightened(problem)
    out = {
        "rtol": float(problem.rtol),
        "atol": float(problem.atol),
        "rtol_check": float(tight.rtol),
        "atol_check": float(tight.atol),
    }
    r_tight = residuals_at(np.asarray(z), tight, max_steps)
    r, jac = np.asarray(r), np.asarray(jac)
    if not (np.all(np.isfinite(r_tight)) and np.all(np.isfinite(jac))):
        return out | {"shift_se": float("inf")}
    dz = np.linalg.lstsq(jac, r - r_tight, rcond=None)[0]  # δz = −J⁺Δr
    dtheta = np.abs(np.asarray(problem.physical_slopes(np.asarray(z))) * dz)
    se = unc.standard_error if problem.noise_known else unc.standard_error_scaled
    counted = np.isfinite(se) & (se > 0)
    shift = dtheta[counted] / se[counted]
    return out | {"shift_se": float(np.max(shift)) if shift.size else 0.0}


def tolerance_check(problem: Problem, result: dict, max_steps: int, stream=None) -> dict:
    """`tolerance_shift` at the end of a fit (`result`: its `z`, `residuals`,
    `jacobian`, `uncertainty`) with `refit`: whether the shift calls for fitting the
    last stage again at the tighter tolerances (above `SHIFT_LIMIT`; not when the
    check's own solve failed — the fit's solve succeeded). Prints a line to `stream`
    if given."""
    out = tolerance_shift(
        problem,
        result["z"],
        result["residuals"],
        result["jacobian"],
        result["uncertainty"],
        max_steps,
    )
    out["refit"] = bool(SHIFT_LIMIT < out["shift_se"] < np.inf)
    if stream is not None:
        print(
            f"  tolerance check: rtol {out['rtol']:g}, atol {out['atol']:g} shift the estimate "
            f"by ≤ {out['shift_se']:.3g} SE against 1/{TIGHTER:g} of them"
            + ("; fitting again there" if out["refit"] else ""),
            file=stream,
            flush=True,
        )
    return out


def tolerance_warnings(check: dict | None, refits: bool) -> list[str]:
    """What a tolerance check leaves for the user to act on: its own solve failed (the
    bias is unchecked), or — where the fit is not done again (`refits` false: ensemble
    members) — a shift above `SHIFT_LIMIT`."""
    if check is None:
        return []
    if not np.isfinite(check["shift_se"]):
        return [
            f"the tolerance check's solve (rtol {check['rtol_check']:g}, atol "
            f"{check['atol_check']:g}) failed: the solver's bias on the estimate is unchecked"
        ]
    if not refits and check["shift_se"] > SHIFT_LIMIT:
        return [
            f"the solver tolerances (rtol {check['rtol']:g}, atol {check['atol']:g}) shift the "
            f"estimate by {check['shift_se']:.3g} SE (more than {SHIFT_LIMIT:g}); fit it "
            "again with tighter FitOptions.rtol/atol"
        ]
    return []
