"""The least-squares core of identification: Levenberg–Marquardt runs and the
Gauss–Newton uncertainty at their optimum.

The problem is `½ Σ r(z)²` with the weighted residuals `r` of a `Problem`, solved by
optimistix's Levenberg–Marquardt with forward-mode Jacobians (the residuals' Jacobian
is materialised, so `Jᵀr` costs no transpose through diffrax). Uncertainty: the
covariance `s² (JᵀJ)⁻¹` at the optimum, `s² = Σr²/(n − p)`, in the unconstrained space;
standard errors by the delta method, 95 % intervals mapped back from the unconstrained
space (positive parameters keep positive intervals), and the correlation matrix.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Float

from . import _distributed


def _lm_fn(z, problem):
    return problem.residuals(z)


# Module-level jitted pieces, so that later stages and calls reuse the compilation
# (window stages change only array data).
_FN = optx._misc.OutAsArray(optx._misc.NoneAux(_lm_fn))


@eqx.filter_jit
def residuals(z, problem):
    return problem.residuals(z)


@eqx.filter_jit
def jacobian(z, problem):
    return jax.jacfwd(problem.residuals)(z)


@eqx.filter_jit
def lm_init(solver, y, problem):
    f_struct, aux_struct = jax.eval_shape(_FN, y, problem)
    return solver.init(_FN, y, problem, {}, f_struct, aux_struct, frozenset())


@eqx.filter_jit
def lm_step(solver, y, state, problem):
    y, state, _ = solver.step(_FN, y, problem, {}, state, frozenset())
    done, result = solver.terminate(_FN, y, problem, {}, state, frozenset())
    # Jᵀr from the materialised (forward-mode) Jacobian: no transpose through diffrax.
    grad = state.f_info.jac.as_matrix().T @ state.f_info.residual
    cost = 0.5 * jnp.sum(state.f_info.residual**2)
    return y, state, done, result, cost, grad, state.num_accepted_steps


class Convergence(eqx.Module):
    """Bookkeeping of the statistical stopping rule of one Levenberg–Marquardt run.

    `accepted`: the cost ½χ² after the last four accepted steps (newest last);
    `recent`: the cost after each of the last six iterations; counts of both."""

    accepted: Float[Array, "4"]
    n_accepted: Array
    recent: Float[Array, "6"]
    n_recent: Array

    @classmethod
    def empty(cls) -> Convergence:
        zero = jnp.zeros((), dtype=int)
        return cls(jnp.full(4, jnp.inf), zero, jnp.full(6, jnp.inf), zero)


def track(conv: Convergence, cost, num_accepted, k) -> tuple[Convergence, Array]:
    """Record iteration `k` (1-based; the first only evaluates the start) and decide.

    Converged in the statistical sense: three accepted steps lowered ½χ² by less than
    1e-3 together. One standard error moves ½χ² by ½, so the parameters are then fixed
    to ≪ 0.1 σ and further steps only cost Jacobians. Or: past the first steps, six
    iterations in a row (rejected trials while the trust region shrinks) left the cost
    where it was."""
    new_acc = num_accepted > conv.n_accepted
    accepted = jnp.where(new_acc, jnp.append(conv.accepted[1:], cost), conv.accepted)
    n_acc = jnp.where(new_acc, num_accepted, conv.n_accepted)
    counted = jnp.asarray(k) > 1
    recent = jnp.where(counted, jnp.append(conv.recent[1:], cost), conv.recent)
    n_recent = conv.n_recent + counted.astype(int)
    drop = accepted[0] - accepted[3]
    converged = (n_acc >= 4) & (drop <= jnp.maximum(1e-3, 1e-12 * accepted[3]))
    flat = (n_acc >= 2) & (n_recent >= 6) & (jnp.max(recent) - jnp.min(recent) <= 1e-3)
    return Convergence(accepted, n_acc, recent, n_recent), converged | flat


def lm_run(solver, z0, problem, max_steps):
    """One Levenberg–Marquardt run as a `lax.while_loop` with the statistical stopping
    rule of `track` (under `vmap` each member stops on its own test). Returns
    `(z, ok, iterations, cost)`."""
    f_struct, aux_struct = jax.eval_shape(_FN, z0, problem)
    state = solver.init(_FN, z0, problem, {}, f_struct, aux_struct, frozenset())
    # The solver state holds non-array parts (closed-over jaxprs of its operators):
    # only the arrays go through the loop, as in optimistix's own iterative solve.
    dyn_state, static_state = eqx.partition(state, eqx.is_array)

    def cond(carry):
        *_, k, stop = carry
        return (k < max_steps) & jnp.logical_not(stop)

    def body(carry):
        y, dyn, conv, k, _ = carry
        state = eqx.combine(dyn, static_state)
        y, state, _ = solver.step(_FN, y, problem, {}, state, frozenset())
        done, result = solver.terminate(_FN, y, problem, {}, state, frozenset())
        cost = 0.5 * jnp.sum(state.f_info.residual**2)
        conv, converged = track(conv, cost, state.num_accepted_steps, k + 1)
        # optimistix's own test compares with the previous iterate; in the first two
        # steps (start evaluation, first descent) it can fire spuriously.
        stop = converged | (done & (k + 1 > 2) & (result == optx.RESULTS.successful))
        return y, eqx.filter(state, eqx.is_array), conv, k + 1, stop

    zero = jnp.zeros((), dtype=int)
    carry = (z0, dyn_state, Convergence.empty(), zero, jnp.zeros((), dtype=bool))
    y, _, _, k, stop = jax.lax.while_loop(cond, body, carry)
    cost = 0.5 * jnp.sum(problem.residuals(y) ** 2)
    return y, stop, k, cost


track_jit = jax.jit(track)


def _solve_batch(zs, solver, problem, max_steps):
    return jax.vmap(lambda z0: lm_run(solver, z0, problem, max_steps))(zs)


# The starts split over all devices (and processes); on one device a plain jitted vmap.
_solve_batched = _distributed.batch_map(_solve_batch, partition="jit")


def solve_all(solver, zs, problem, max_steps):
    """`lm_run` from every start `zs` (p-vectors, rows), batched over all devices."""
    return _solve_batched(zs, solver, problem, max_steps)


def uncertainty(jac, r, z, physical):
    """Gauss–Newton uncertainty at the optimum `z` (see the module docstring).

    `jac` (n, p) and `r` (n,) are the weighted residuals' Jacobian and values,
    `physical` maps unconstrained coordinates to physical values. Returns
    `(theta, se, interval, corr, sv)`.
    """
    jac, r, z = np.asarray(jac), np.asarray(r), jnp.asarray(z)
    theta = np.asarray(physical(z))
    dof = max(r.size - z.shape[0], 1)
    s2 = float(r @ r) / dof
    sv = np.linalg.svd(jac, compute_uv=False)
    cov_z = s2 * np.linalg.pinv(jac.T @ jac, rcond=1e-14)
    dtheta = np.asarray(jax.jacfwd(physical)(z)).diagonal()
    cov = dtheta[:, None] * cov_z * dtheta[None, :]
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    se_z = np.sqrt(np.maximum(np.diag(cov_z), 0.0))
    lo = np.asarray(physical(z - 1.959964 * se_z))
    hi = np.asarray(physical(z + 1.959964 * se_z))
    interval = np.stack([np.minimum(lo, hi), np.maximum(lo, hi)], axis=1)
    d = np.sqrt(np.maximum(np.diag(cov_z), 1e-300))
    corr = cov_z / d[:, None] / d[None, :]
    return theta, se, interval, corr, sv
