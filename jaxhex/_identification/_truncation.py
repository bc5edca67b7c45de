"""The truncation check of a fit: does cutting the rods' modal series at N modes move
the estimate?

Each rod's axial motion is a series of N modes (`Hexapod.n_modes`); the modes above N
are left out, a systematic model error that biases the estimate like the solver's
error does. After the fit the residuals are evaluated once more at the estimate with
`CHECK_FACTOR`·N modes per rod (the modal damping extended with each rod's last `ξ_i`,
as `Hexapod.with_options` does). Their change `Δr = r_2N − r_N` shifts the Gauss–Newton
estimate by `δz = −J⁺ Δr` (J of the N-mode fit); in the fit's reported standard errors
that is the bias of the truncation, to first order — the rule of the tolerance check
(`_tolerance.predicted_shift`). It measures the step from N to 2N modes only; the
modes above 2N add their own, smaller shares, so the whole truncation usually shifts
the estimate further (no bound: the shares need not share a sign).

Above `SHIFT_LIMIT` the fit is **warned about, not fitted again**. The tolerance check
can refit cheaply because the tolerances are data of the compiled program; the number
of modes is a shape: a refit with 2N modes compiles the Levenberg–Marquardt program
anew, simulates twice the rod coordinates at every iteration (on the adaptive path
with the higher modes' smaller steps too), and would need its own check at 4N. The
number of modes is the user's model choice (`[model] n_modes`), as with the band
reduction (`_reduction_check.py`), so the warning names the number to fit with. The
check itself costs one residual evaluation of the 2N-mode model, in a residual-only
program compiled for the 2N shapes (`seconds` in the result).
"""

from __future__ import annotations

import time

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._base._compile import jit
from .._base._validation import MAX_MODES
from ._least_squares import Uncertainty
from ._outcome import Outcome
from ._problem import Problem
from ._tolerance import largest_shift, predicted_shift

CHECK_FACTOR = 2  # the check's model keeps this many times the fit's modes per rod
SHIFT_LIMIT = 0.1  # standard errors, as the band reduction's: a bias worth a refit


@jit
def _residuals(z, problem):
    # Residuals alone: the 2N-mode shapes have no compiled program yet, and one without
    # the Jacobian and the solver's loop (`residuals_at` on the exact path) compiles in
    # about a third of the time (2.7 s against 7.6 s measured on the prototype).
    return problem.residuals(z)


def _with_modes(model, n: int):
    """`model` with `n` modes per rod, or None when it has no modal series to extend
    (a robot with dampers carries its `Hexapod` as `model`)."""
    if hasattr(model, "with_options"):
        return model.with_options(n_modes=n)
    inner = getattr(model, "model", None)
    if inner is not None and hasattr(inner, "with_options"):
        return eqx.tree_at(lambda m: m.model, model, inner.with_options(n_modes=n))
    return None


def truncation_shift(problem: Problem, z, r, jac, unc: Uncertainty, stream=None) -> dict:
    """The predicted shift of the estimate at `z` (residuals `r`, Jacobian `jac` of
    `problem`, the fit's last stage) from N to `CHECK_FACTOR`·N modes per rod, in the
    standard errors of `unc` (nominal, or scaled when the noise is not stated).

    **Returns** `{"n_modes": N, "n_modes_check", "shift_se" (largest |δθ|/SE; inf when
    the check's simulation fails), "per_parameter" (label → |δθ|/SE), "warned"
    (shift_se > SHIFT_LIMIT, or the check failed), "skipped" (None, or why the check
    did not run: no modal series, N already the most modes supported), "seconds" (wall
    time of the check, s)}`. Prints a line to `stream` if given."""
    t0 = time.perf_counter()
    n = getattr(problem.model, "n_modes", None)
    n_check = None if n is None else min(CHECK_FACTOR * int(n), MAX_MODES)
    out = {"n_modes": n, "n_modes_check": n_check, "shift_se": None, "per_parameter": {}}
    model = None if n is None or n_check <= n else _with_modes(problem.model, n_check)
    if model is None:
        why = (
            "the model has no modal series of the rods"
            if n is None or n_check > n
            else f"N = {n} is already the most modes per rod supported ({MAX_MODES})"
        )
        return out | {"warned": False, "skipped": why, "seconds": time.perf_counter() - t0}
    more = eqx.tree_at(lambda p: p.model, problem, model)
    r_more = np.asarray(_residuals(jnp.asarray(z), more))
    se = unc.standard_error if problem.noise_known else unc.standard_error_scaled
    shifts = predicted_shift(jac, r, r_more, problem.physical_slopes(np.asarray(z)), se)
    shift = largest_shift(shifts)
    if shifts is not None:
        out["per_parameter"] = {
            p.label: float(s) for p, s in zip(problem.free, shifts) if not np.isnan(s)
        }
    out |= {"shift_se": shift, "warned": not shift <= SHIFT_LIMIT, "skipped": None}
    out["seconds"] = time.perf_counter() - t0
    if stream is not None:
        print(
            f"  truncation check: {n} modes per rod shift the estimate by ≤ {shift:.3g} SE "
            f"against {n_check} ({out['seconds']:.1f} s)",
            file=stream,
            flush=True,
        )
    return out


def truncation_check(problem: Problem, result: dict, unc: Uncertainty, options, stream=None):
    """`truncation_shift` at the end of a fit (`result`: its `z`, `residuals`,
    `jacobian`; `unc`: the uncertainty reported, after the reach tests), or None when
    `options.truncation_check` is off or the fit failed (nothing to check)."""
    if not options.truncation_check or result["outcome"] is Outcome.FAILED:
        return None
    z, r, jac = result["z"], result["residuals"], result["jacobian"]
    return truncation_shift(problem, z, r, jac, unc, stream)


def truncation_warnings(check: dict | None) -> list[str]:
    """The warning a truncation check leaves: the N-mode model's intervals are too
    narrow for its truncation (a shift above `SHIFT_LIMIT`), or the check's simulation
    failed (the truncation is unchecked)."""
    if check is None or check["skipped"] is not None or not check["warned"]:
        return []
    n, n_check = check["n_modes"], check["n_modes_check"]
    if not np.isfinite(check["shift_se"]):
        return [
            f"the truncation check's simulation with {n_check} modes per rod failed: the "
            f"bias of the {n}-mode truncation on the estimate is unchecked"
        ]
    return [
        f"the rods' modal series cut at {n} mode{'s' if n > 1 else ''} per rod shifts the "
        f"estimate by "
        f"{check['shift_se']:.3g} SE against {n_check} modes (more than {SHIFT_LIMIT:g}): "
        f"the {n}-mode model's intervals are too narrow for its truncation; fit again "
        f"with more modes (model.with_options(n_modes={n_check}), [model] n_modes)"
    ]
