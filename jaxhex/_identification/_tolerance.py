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


def predicted_shift(jac, r, r_other, slopes, se) -> np.ndarray | None:
    """The shift of an estimate, per parameter in its standard errors, when its residuals
    `r` (m,) become `r_other`: the Gauss–Newton step `δz = −J⁺ (r_other − r)` of the
    fit's Jacobian `jac` (m, p), mapped to physical units by `slopes` (`dθ_j/dz_j`) and
    divided by the standard errors `se` (p,). The shared rule of the checks that compare
    two evaluations of the residuals at an estimate (tolerances, mode truncation, band
    reduction). **Returns** `|δθ|/SE` (p,), NaN where the error is infinite or zero (a
    direction the record does not determine has no shift), or None when `r_other` or the
    Jacobian is not finite (that evaluation failed)."""
    jac, r, r_other = np.asarray(jac), np.asarray(r), np.asarray(r_other)
    if not (np.all(np.isfinite(r_other)) and np.all(np.isfinite(jac))):
        return None
    dz = np.linalg.lstsq(jac, r - r_other, rcond=None)[0]  # δz = −J⁺Δr
    dtheta = np.abs(np.asarray(slopes) * dz)
    se = np.asarray(se, dtype=float)
    counted = np.isfinite(se) & (se > 0)
    return np.where(counted, dtheta / np.where(counted, se, 1.0), np.nan)


def largest_shift(shift: np.ndarray | None) -> float:
    """The largest counted entry of a `predicted_shift` (0 if none is counted; `inf`
    when the evaluation failed)."""
    if shift is None:
        return float("inf")
    counted = shift[~np.isnan(shift)]
    return float(np.max(counted)) if counted.size else 0.0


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
    se = unc.standard_error if problem.noise_known else unc.standard_error_scaled
    slopes = problem.physical_slopes(np.asarray(z))
    return out | {"shift_se": largest_shift(predicted_shift(jac, r, r_tight, slopes, se))}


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
