"""The least-squares core of identification: one Levenberg–Marquardt solver, its runs
(one start, a batch of starts, an ensemble of problems) and the uncertainty at the
optimum.

The problem is `½ Σ r(z)²` with the weighted residuals `r` of a `Problem` (data in
units of their noise σ, then prior residuals), solved by `optimistix.least_squares` with
`LevenbergMarquardt`: optimistix's damped Newton descent in a trust region of radius at
most `max_step` in the unconstrained coordinates, with its own stopping rule. The
forward-mode Jacobian is materialised once per point (`weighted_residuals`).

**Stopping rule (scale-free, first order).** At the current point the Gauss–Newton
model predicts that a full step lowers `½χ²` by `gain = ½‖P_J r‖²` (`P_J` the projection
onto the range of the Jacobian). One standard error of the parameters moves `½χ²` by
`½ s²` (`s² = max(1, χ²/dof)` when the noise σ is stated, `χ²/dof` otherwise), so
`gain ≤ gain_tol · s²` means every parameter is within `≈ √(2 gain_tol)` standard errors
of the optimum of the local model: converged. A run also stops after `patience`
rejected trials in a row (a stall) and at its step limit, told apart by the gain at the
end (`FitState`). A failed simulation has infinite cost: every trial there is rejected.

**Uncertainty.** `(JᵀJ)⁻¹` at the optimum in the unconstrained space (from the SVD of
`J`), nominal and scaled by `s² = χ²/dof`; delta-method standard errors, 95 % intervals
mapped back (positive parameters keep positive intervals), correlations. A direction
with `σ ≤ 1e-8 σ_max` is not determined: its parameters get infinite errors and their
domain as interval.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx
from jaxtyping import Array, Float, Int

from .._base import _distributed
from .._base._compile import jit

Z95 = 1.959964  # two-sided 95 % quantile of the standard normal
CHI2_95_1DOF = 3.841459  # 95 % quantile of χ² with one degree of freedom
NULL_RATIO = 1e-8  # σ/σ_max of a Jacobian direction the record does not determine
NULL_SHARE = 1e-6  # a parameter's component in such a direction that makes it undetermined
# A direction two parameters share this much each, determined worse than VALLEY_SE (in
# z), is a valley: curved, the partners' Gauss–Newton intervals fail there (ρ → ±1).
VALLEY_SHARE, VALLEY_SE = 0.1, 0.2
# The quadratic check widens a direction's errors when the cost rises by less than this
# fraction of the predicted 4 at ±2 SE (milder shortfalls are ordinary nonlinearity).
QUADRATIC_SHORTFALL = 0.75


@eqx.filter_custom_jvp
def weighted_residuals(z, problem):
    """`problem.residuals(z)`, differentiable in `z` with a materialised Jacobian."""
    return problem.residuals(z)


@weighted_residuals.def_jvp
def _weighted_residuals_jvp(primals, tangents):
    z, problem = primals
    dz, _ = tangents  # the problem is data: never differentiated here
    r, jac = residuals_and_jacobian(z, problem)
    return r, jac @ dz


def residuals_and_jacobian(z, problem) -> tuple[Float[Array, " m"], Float[Array, "m p"]]:
    """The residuals at `z` and their Jacobian (forward mode, one pass)."""
    jac, r = jax.jacfwd(lambda zz: (problem.residuals(zz),) * 2, has_aux=True)(z)
    return r, jac


def gain_and_scale(
    r: Float[Array, " m"],
    jac: Float[Array, "m p"],
    n_data,
    noise_known: bool,
    xp=jnp,
    resolve=None,
) -> tuple[Array, Array, Array]:
    """`(gain, s², χ²)`: the Gauss–Newton model's predicted reduction of `½χ²`, the
    variance scale of one standard error (module docstring) and `χ² = Σ r²`. `xp`:
    `jax.numpy` (in the solver) or `numpy` (on the host, after a run).

    `resolve` (optional): the gain counts only the singular directions the record
    resolves, those whose standard error `1/σ_k` (`√(χ²/dof)/σ_k` without a stated
    noise) is at most `resolve` — along the others the data say nothing the fit could
    converge to, and a fit that waits for them crawls along a valley to its step limit;
    nor, with a finite `resolve`, a valley (`VALLEY_SHARE`, `VALLEY_SE`), where only
    the combination is reported (`_combinations.py`)."""
    u, sv, vt = xp.linalg.svd(jac, full_matrices=False)
    chi2 = xp.sum(r**2)
    dof = xp.maximum(n_data - jac.shape[1], 1)
    s2 = chi2 / dof
    keep = sv > 1e-12 * xp.max(sv)
    if resolve is not None:
        noise = 1.0 if noise_known else xp.sqrt(s2)
        shared = xp.sum(xp.abs(vt) >= VALLEY_SHARE, axis=1) >= 2
        valley = shared & (sv * VALLEY_SE < noise) & xp.isfinite(resolve)  # off with inf
        keep = keep & (sv * resolve >= noise) & ~valley
    proj = (u.T @ r) * keep
    gain = 0.5 * xp.sum(proj**2)
    if noise_known:
        s2 = xp.maximum(s2, 1.0)
    return gain, s2, chi2


def _quiet(**kwargs) -> None:
    del kwargs


def _print_iteration_if(started, *values):
    # Under vmap the flag arrives batched; batched runs pass progress=False.
    if np.ndim(started) == 0 and bool(started):
        _print_iteration(*values)


def _print_iteration(step, accepted, since, cost, gain_ratio, rms):
    mark = "" if int(since) == 0 else f"  (trial rejected, {int(since)} in a row)"
    print(
        f"    iter {int(step):3d}: ½χ² {float(cost):.6e}  RMS/σ {float(rms):7.3f}  "
        f"predicted gain {float(gain_ratio):.2e} SE²  accepted {int(accepted):3d}{mark}",
        file=sys.stderr,  # looked up per call: it may be redirected
        flush=True,
    )


class CappedDescent(optx.AbstractDescent):
    """optimistix's damped Newton descent inside a trust region of the unconstrained
    coordinates: the step is shortened, direction kept, to at most
    `max_step · step_size` in its largest coordinate (`step_size` ≤ 1 from
    `CappedTrustRegion`).

    optimistix's Levenberg–Marquardt damps with `λ = 1/step_size` on `JᵀJ`. With
    residuals in units of their noise `JᵀJ` is of order 1e4–1e9, so a λ of order 1
    barely damps: a Gauss–Newton step from far off can jump by orders of magnitude into a
    basin where the model barely responds (a hinge stiffness of a few N/m: no motion
    beats a wrong resonance), and a run of rejected trials hardly shortens the step, so
    it stalls. Here the radius itself shrinks by the trust region's factor at each
    rejected trial. In log coordinates a unit step is a factor e; steps shorter than the
    radius are the damped Newton steps unchanged.
    """

    descent: optx.DampedNewtonDescent
    max_step: Array

    def init(self, y, f_info_struct):
        return self.descent.init(y, f_info_struct)

    def query(self, y, f_info, state):
        return self.descent.query(y, f_info, state)

    def step(self, step_size, state):
        diff, result = self.descent.step(step_size, state)
        radius = self.max_step * jnp.minimum(step_size, 1.0)
        largest = optx.max_norm(diff)
        scale = jnp.where(largest > radius, radius / largest, 1.0)
        return jax.tree.map(lambda d: d * scale, diff), result


class CappedTrustRegion(optx.ClassicalTrustRegion):
    """optimistix's classical trust-region update with the step size kept ≤ 1, so that
    after good steps the radius of `CappedDescent` is at most its `max_step` and the
    first rejected trial shortens the step at once."""

    def step(self, first_step, y, y_eval, f_info, f_eval_info, state):
        size, accept, result, state = super().step(
            first_step, y, y_eval, f_info, f_eval_info, state
        )
        size = jnp.minimum(size, 1.0)
        return size, accept, result, dataclasses.replace(state, step_size=size)


class LevenbergMarquardt(optx.AbstractGaussNewton):
    """optimistix's Levenberg–Marquardt (damped Newton descent, classical trust region)
    with the scale-free stopping rule of the module docstring.

    **Arguments:**

    - `gain_tol`: converged when the predicted reduction of `½χ²` is at most
      `gain_tol · s²` (default 1e-3: within ≈ 0.045 standard errors); `inf` stops after
      the first evaluation (a probe of the start: its residuals and Jacobian).
    - `patience`: stop after this many rejected trials in a row (a stall).
    - `progress`: print one line per iteration to standard error (a host callback).
      The callback is compiled in only for a solver asked for progress: JAX never
      stores a program with a host callback in its persistent compilation cache, so
      the quiet solvers (the library's default) stay cacheable.
    - `max_step`: the trust region's largest radius in the unconstrained coordinates
      (default 1: a factor e in a log-transformed parameter; `CappedDescent`).
    - `resolve`: the first-order test counts only the directions the record determines
      to this standard error in `z` or better (`gain_and_scale`; default `inf`: all).

    `gain_tol`, `patience`, `max_step` and `resolve` are array leaves, so solvers that
    differ in them share one compilation; `progress` decides whether the callback is
    compiled in.

    Options (the `options` of `optimistix.least_squares`): `n_data` — the number of
    data residuals (default: all residuals); `noise_known` — whether the residuals are
    in units of a stated noise (default False).
    """

    rtol: float
    atol: float
    norm: Any
    descent: CappedDescent
    search: CappedTrustRegion
    verbose: Any
    gain_tol: Array
    patience: Array
    progress: Array
    resolve: Array
    report: bool = eqx.field(static=True)

    def __init__(
        self,
        gain_tol: float = 1e-3,
        patience: int = 12,
        progress: bool = False,
        max_step: float = 1.0,
        resolve: float = math.inf,
    ):
        # optimistix's Cauchy test on accepted steps never fires with zero tolerances.
        self.rtol, self.atol = 0.0, 0.0
        self.norm = optx.max_norm
        damped = optx.DampedNewtonDescent(linear_solver=lx.QR())
        self.descent = CappedDescent(damped, jnp.asarray(max_step, dtype=float))
        # Expand on a reduction ratio above 0.75 (Moré's), not optimistix's 0.99: with
        # a radius that binds, a stricter rule would keep it small along a curved valley.
        self.search = CappedTrustRegion(high_cutoff=0.75)
        self.verbose = _quiet
        self.gain_tol = jnp.asarray(gain_tol, dtype=float)
        self.patience = jnp.asarray(patience, dtype=int)
        self.progress = jnp.asarray(progress, dtype=bool)
        self.resolve = jnp.asarray(resolve, dtype=float)
        self.report = bool(progress)

    def terminate(self, fn, y, args, options, state, tags):
        r = state.f_info.residual
        jac = state.f_info.jac.as_matrix()
        n_data = options.get("n_data", r.shape[0])
        noise_known = bool(options.get("noise_known", False))
        gain, s2, chi2 = gain_and_scale(r, jac, n_data, noise_known, resolve=self.resolve)
        started = jnp.invert(state.first_step) & (state.num_accepted_steps > 0)
        finite = jnp.isfinite(chi2)
        # gain_tol = inf is a probe: done once the start is evaluated, finite or not.
        converged = started & (jnp.isinf(self.gain_tol) | (finite & (gain <= self.gain_tol * s2)))
        stalled = started & (state.num_steps_since_acceptance >= self.patience)
        failed = started & jnp.invert(finite)
        if self.report:  # compiled in when asked: `progress` is data, not structure
            jax.debug.callback(
                _print_iteration_if,
                started & self.progress,
                state.num_steps,
                state.num_accepted_steps,
                state.num_steps_since_acceptance,
                0.5 * chi2,
                gain / s2,
                jnp.sqrt(chi2 / n_data),
            )
        return converged | stalled | failed, optx.RESULTS.successful


class FitState(eqx.Module):
    """Where one Levenberg–Marquardt run ended (arrays; a leading axis under `vmap`).

    - `z`: the last accepted point (unconstrained coordinates).
    - `cost`: `½ Σ r²` there (data and prior residuals); `gain`, `scale`: the predicted
      reduction of `½χ²` and the variance scale `s²` of the stopping rule.
    - `steps`, `accepted`, `rejected_in_a_row`: iterations, accepted steps, and rejected
      trials at the end.
    - `max_steps_reached`: the step limit ended the run.
    - `residuals` (m,), `jacobian` (m, p): at `z` — what the uncertainty needs, so the
      end point is not evaluated again.
    """

    z: Float[Array, "*b p"]
    cost: Float[Array, "*b"]
    gain: Float[Array, "*b"]
    scale: Float[Array, "*b"]
    steps: Int[Array, "*b"]
    accepted: Int[Array, "*b"]
    rejected_in_a_row: Int[Array, "*b"]
    max_steps_reached: Array
    residuals: Float[Array, "*b m"]
    jacobian: Float[Array, "*b m p"]

    def converged(self, gain_tol: float) -> np.ndarray:
        """The first-order test held at the end (finite cost, gain ≤ tolerance·s²)."""
        return np.asarray(
            np.isfinite(np.asarray(self.cost))
            & (np.asarray(self.gain) <= gain_tol * np.asarray(self.scale))
        )


def _run(solver, z0, problem, max_steps):
    options = {"n_data": problem.n_data(), "noise_known": problem.noise_known}
    sol = optx.least_squares(
        weighted_residuals,
        solver,
        z0,
        problem,
        options=options,
        max_steps=max_steps,
        throw=False,
    )
    state = sol.state
    r = state.f_info.residual
    jac = state.f_info.jac.as_matrix()
    gain, s2, chi2 = gain_and_scale(
        r, jac, options["n_data"], problem.noise_known, resolve=solver.resolve
    )
    return FitState(
        z=sol.value,
        cost=0.5 * chi2,
        gain=gain,
        scale=s2,
        steps=sol.stats["num_steps"],
        accepted=state.num_accepted_steps,
        rejected_in_a_row=state.num_steps_since_acceptance,
        max_steps_reached=sol.result == optx.RESULTS.nonlinear_max_steps_reached,
        residuals=r,
        jacobian=jac,
    )


@jit
def solve(solver: LevenbergMarquardt, z0, problem, max_steps: int) -> FitState:
    """One Levenberg–Marquardt run from `z0`."""
    return _run(solver, z0, problem, max_steps)


def probe(z0, problem, max_steps: int) -> FitState:
    """The residuals and Jacobian at `z0`, from the compiled run of `solve` (a solver
    whose test passes at the first evaluation): no compilation of its own."""
    return solve(LevenbergMarquardt(gain_tol=np.inf), z0, problem, max_steps)


@jit
def _residuals_only(z, problem):
    # The elongations ride along: the breakpoints' grid and reach test need them, and a
    # program of their own would be a third compilation of the solve.
    return problem.residuals_and_elongations(z)


def residuals_at(z, problem, max_steps: int) -> np.ndarray:
    """The weighted residuals at `z` (NumPy; `inf` where the simulation fails), for
    evaluations without a Jacobian (start grids, the quadratic check, predictions).

    On the exact path they come from the fit's compiled run (`probe`): the exact
    residuals and Jacobian take milliseconds, and a program of their own would cost more
    to compile than it saves. On the adaptive path from a residual-only program: one
    evaluation there costs about a quarter of one with the forward-mode Jacobian, so its
    compilation pays for itself after a few evaluations."""
    if problem.path == "exact":
        return np.asarray(probe(jnp.asarray(z), problem, max_steps).residuals)
    return np.asarray(_residuals_only(jnp.asarray(z), problem)[0])


def elongations_at(z, problem) -> list[np.ndarray]:
    """Each record's rod elongations `δ` (m, (n, 6), NaN where its simulation fails) at
    `z`, simulated by its setup (the robot, or its rods on the rig): from the
    residual-only program the fit's grids use anyway (free breakpoints make a fuzzy
    model, so the path is adaptive)."""
    return [np.asarray(e) for e in _residuals_only(jnp.asarray(z), problem)[1]]


def _solve_batch(zs, solver, problem, max_steps):
    return jax.vmap(lambda z0: _run(solver, z0, problem, max_steps))(zs)


# The starts split over all devices (and processes); on one device a plain jitted vmap.
_solve_batched = _distributed.batch_map(_solve_batch, partition="jit")


def solve_all(solver: LevenbergMarquardt, zs, problem, max_steps: int) -> FitState:
    """A run from every row of `zs`, batched (vmapped) over all devices; each member
    stops on its own test and a failed member is a member, not an exception."""
    return _solve_batched(zs, solver, problem, max_steps)


def _solve_indexed(index, solver, zs, dyn, static, max_steps):
    def one(i):
        d = jax.tree.map(lambda x: x[i], dyn)
        return _run(solver, zs[i], eqx.combine(d, static), max_steps)

    return jax.vmap(one)(index)


# Ensemble members split over all devices: the batch is the member index, the stacked
# problems are replicated.
_solve_members_batched = _distributed.batch_map(_solve_indexed, partition="jit")


def solve_members(solver: LevenbergMarquardt, zs, dyn, static, max_steps: int) -> FitState:
    """Run `i` solves problem `combine(dyn[i], static)` from `zs[i]` (an ensemble of
    problems of one structure, stacked), all at once."""
    index = jnp.arange(zs.shape[0])
    return _solve_members_batched(index, solver, zs, dyn, static, max_steps)


@jit
def evaluate(z, problem):
    """Residuals and Jacobian at `z` (jitted; cached by the problem's shapes)."""
    return residuals_and_jacobian(z, problem)


@jit
def evaluate_members(zs, dyn, static):
    """`evaluate` for each member of a stacked ensemble of problems."""

    def one(z, d):
        return residuals_and_jacobian(z, eqx.combine(d, static))

    return jax.vmap(one)(zs, dyn)


def profile_threshold(chi2: float, dof: int, noise_known: bool) -> float:
    """The rise of `χ²` that bounds a one-parameter 95 % profile interval:
    `3.84 s²`, `s² = max(1, χ²/dof)` with a stated noise, `χ²/dof` without."""
    s2 = chi2 / dof
    return CHI2_95_1DOF * (max(1.0, s2) if noise_known else s2)


class Uncertainty(eqx.Module):
    """The uncertainty at an optimum (NumPy arrays).

    - `estimate` (p,): physical values; `standard_error`, `interval` (p,), (p, 2): from
      the stated noise (nominal); `standard_error_scaled`, `interval_scaled`: scaled by
      `√(χ²/dof)`; `correlation` (p, p); `singular_values` of the Jacobian.
    - `chi2`, `dof`: of the data residuals.
    """

    estimate: np.ndarray
    standard_error: np.ndarray
    interval: np.ndarray
    standard_error_scaled: np.ndarray
    interval_scaled: np.ndarray
    correlation: np.ndarray
    singular_values: np.ndarray
    chi2: float
    dof: int


def uncertainty(jac, r, z, physical, n_data: int, chi2_at=None, slopes=None) -> Uncertainty:
    """Gauss–Newton uncertainty at the optimum `z` (module docstring). `jac` (m, p), `r`
    (m,): the residuals' Jacobian and values (data rows first: `n_data` of them, then
    priors), `physical` maps unconstrained coordinates to physical values elementwise
    (`slopes`, optional: its derivatives `dθ_j/dz_j`; by default from `jax.jacfwd`).

    `chi2_at` (optional, `z → ‖r(z)‖²`) checks the quadratic model along every
    direction of the SVD: at ±2 standard errors the cost should rise by 4; where it rises
    by less than 3 (a kink of the stiffness law, the edge of the amplitudes a record
    reaches), that direction's curvature is taken from the smaller rise."""
    jac, r, z = np.asarray(jac), np.asarray(r), np.asarray(z)
    theta = np.asarray(physical(z))
    p = z.shape[0]
    chi2 = float(r[:n_data] @ r[:n_data])
    dof = max(int(n_data) - p, 1)
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    sv_jac = sv
    # A direction with σ ≤ NULL_RATIO·σ_max is one the record does not determine: every
    # parameter with a share in it has an infinite standard error. (Truncating it away,
    # as a pseudo-inverse does, would report the smallest errors exactly where the data
    # say nothing, e.g. a stiffness and a breakpoint that only enter as a ratio.)
    null = sv <= NULL_RATIO * sv[0] if sv.size and sv[0] > 0 else np.ones(sv.shape, bool)
    v = vt.T
    if chi2_at is not None:
        sv = sv.copy()
        at = float(r @ r)
        for i in np.flatnonzero(~null):
            step = 2.0 / sv[i] * v[:, i]  # predicted rise of ‖r‖²: exactly 4
            rises = [float(chi2_at(z + sign * step)) - at for sign in (1.0, -1.0)]
            rise = min(x if np.isfinite(x) else np.inf for x in rises)
            if rise < QUADRATIC_SHORTFALL * 4.0:
                sv[i] *= math.sqrt(max(rise, 0.0) / 4.0)
        null = null | (sv <= NULL_RATIO * np.max(sv))
    cov_z = (v[:, ~null] / sv[~null] ** 2) @ v[:, ~null].T
    undetermined = np.any(np.abs(v[:, null]) > NULL_SHARE, axis=1)
    if slopes is None:
        dtheta = np.asarray(jax.jacfwd(physical)(jnp.asarray(z))).diagonal()
    else:
        dtheta = np.asarray(slopes(z))
    d = np.sqrt(np.maximum(np.diag(cov_z), 1e-300))
    corr = cov_z / d[:, None] / d[None, :]

    def errors(scale):
        se_z = np.sqrt(np.maximum(scale * np.diag(cov_z), 0.0))
        se_z = np.where(undetermined, np.inf, se_z)
        se = np.where(undetermined, np.inf, np.abs(dtheta) * se_z)
        lo = np.asarray(physical(z - Z95 * se_z))
        hi = np.asarray(physical(z + Z95 * se_z))
        return se, np.stack([np.minimum(lo, hi), np.maximum(lo, hi)], axis=1)

    se, interval = errors(1.0)
    se_s, interval_s = errors(chi2 / dof)
    return Uncertainty(theta, se, interval, se_s, interval_s, corr, sv_jac, chi2, dof)
