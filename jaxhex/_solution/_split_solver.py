"""An exponential integrator for `simulate`: the linearised hexapod exactly, the rest
explicitly.

`SplitExponential` writes the vector field as `f(t, y) = J y + N(t, y)`: `J` is the
Jacobian at rest of the model with its rod stiffness law replaced by a linear one at
a reference stiffness (default: the law at zero amplitude, as `assemble_linear`),
so `J` carries the platform, the hinges and every rod mode, and `N = f − J y` the
inputs, the geometric nonlinearity of finite kinematics and the amplitude dependence
of the rod stiffness. Each step is the fourth-order exponential Runge–Kutta scheme of
Cox and Matthews (ETDRK4): `J` is propagated exactly through `φ_k(hJ)`, `N` through
four evaluations. The `φ_k` are computed once per solve (Taylor series of the
balanced matrix at `h/2^s`, then `s` doublings `φ_k(2Z) = 2^−k (φ_0 φ_k + Σ_j
φ_j/(k−j)!)`), so a step costs four vector fields and a few matrix–vector products,
whatever the stiffness of the rod modes. Steps are of one fixed size (`substeps` per
output interval), landing on the output times.

Where it is accurate (measured, README "Performance"): when `N` is mild — linear rod
stiffness with small-angle or finite kinematics, any rod model with a `RodState`. It
converges with order 4 there. With an amplitude-dependent (fuzzy) stiffness the
remainder holds `(p_i(A)² − p_i,ref²) q_i` in the modal rows, a stiff term: the scheme
is then unstable at some step sizes and otherwise converges slowly (order reduction),
see the measurements in experiments/bench/RESULTS.md. Below the law's first breakpoint
that term vanishes; `SwitchedExponential` (`_switched_solver.py`) takes this step there
and an adaptive one elsewhere.

References: S. M. Cox, P. C. Matthews, "Exponential time differencing for stiff
systems", J. Comput. Phys. 176 (2002) (ETDRK4); M. Hochbruck, A. Ostermann,
"Exponential integrators", Acta Numerica 19 (2010) (the `φ_k` and their doubling).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._physics._excitation import Excitation
from .._physics._rods._rod import RodState
from .._physics._stiffness import AbstractStiffness, LinearStiffness

_TAYLOR_TERMS = 14  # φ_3 series at ‖Z‖₁ ≤ 1/2: remainder < 1e-17
_EDGE = 1e-9  # first and last stage at t0 + ε h, t1 − ε h: one-sided inputs at kinks


class SplitState(eqx.Module):
    """Per-solve matrices of `SplitExponential` (flat state coordinates).

    `jac`: `J`; `half0`, `half1`: `φ_0`, `φ_1` of `hJ/2`; `full0`: `φ_0(hJ)`;
    `w1`, `w2`, `w3`: the ETDRK4 weights `φ_1 − 3φ_2 + 4φ_3`, `φ_2 − 2φ_3`,
    `−φ_2 + 4φ_3` of `hJ`; `dt`: the step `h` (s) they belong to.
    """

    jac: Float[Array, "n n"]
    half0: Float[Array, "n n"]
    half1: Float[Array, "n n"]
    full0: Float[Array, "n n"]
    w1: Float[Array, "n n"]
    w2: Float[Array, "n n"]
    w3: Float[Array, "n n"]
    dt: Float[Array, ""]


def _flat(tree) -> Array:
    return jnp.concatenate([jnp.ravel(leaf) for leaf in jax.tree_util.tree_leaves(tree)])


def _layout(model):
    rest = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), model.rest_state())
    flat, unravel = jax.flatten_util.ravel_pytree(rest)
    return flat, unravel


def _velocity_rows(model) -> np.ndarray:
    """Flat indices (static) of the rates: platform velocities, top-end and modal rates."""
    shapes = jax.eval_shape(model.rest_state)
    leaves, treedef = jax.tree_util.tree_flatten(shapes)
    sizes = [int(np.prod(leaf.shape)) for leaf in leaves]
    starts = np.cumsum([0, *sizes[:-1]])
    index = [np.arange(a, a + n).reshape(leaf.shape) for a, n, leaf in zip(starts, sizes, leaves)]
    tags = jax.tree_util.tree_unflatten(treedef, index)
    p, r = tags.platform, tags.rods
    return np.concatenate(
        [x.ravel() for x in (p.velocity, p.angular_velocity, r.top_rate, r.modal_rate)]
    )


def _phi_taylor(z):
    """`φ_0 … φ_3` of a matrix of small norm by one Horner series for `φ_3`."""
    n = z.shape[0]
    eye = jnp.eye(n)
    coef = [1.0 / float(np.prod(np.arange(1, k + 4, dtype=float))) for k in range(_TAYLOR_TERMS)]

    def horner(acc, c):
        return z @ acc + c * eye, None

    phi3, _ = jax.lax.scan(horner, jnp.zeros_like(z), jnp.asarray(coef[::-1]))
    phi2 = z @ phi3 + 0.5 * eye
    phi1 = z @ phi2 + eye
    phi0 = z @ phi1 + eye
    return phi0, phi1, phi2, phi3


def _double(phis):
    p0, p1, p2, p3 = phis
    return (
        p0 @ p0,
        0.5 * (p0 @ p1 + p1),
        0.25 * (p0 @ p2 + p1 + p2),
        0.125 * (p0 @ p3 + 0.5 * p1 + p2 + p3),
    )


def phi_functions(z: Float[Array, "n n"]):
    """`φ_0(Z) … φ_3(Z)`, `φ_k(Z) = Σ_m Z^m/(m + k)!` (`φ_0 = e^Z`), by scaling and
    doubling; `Z` should be balanced (similar rows and columns). Forward-mode
    differentiable; the number of doublings follows `‖Z‖₁` at run time."""
    norm = jax.lax.stop_gradient(jnp.max(jnp.sum(jnp.abs(z), axis=0)))
    s = jnp.maximum(jnp.ceil(jnp.log2(jnp.maximum(norm, 1e-300) / 0.5)), 0).astype(jnp.int32)
    phis = _phi_taylor(z / 2.0**s)
    return jax.lax.fori_loop(0, s, lambda _, x: _double(x), phis)


def reference_jacobian(model, reference: AbstractStiffness | None = None) -> Float[Array, "n n"]:
    """`J`: Jacobian at rest (flat state coordinates, as `simulate` steps them) of
    `model` with its rod stiffness law replaced by `LinearStiffness(reference)`
    (default: the law at zero amplitude)."""
    c = model.rods.stiffness.nominal() if reference is None else reference.nominal()
    linear = eqx.tree_at(lambda m: m.rods.stiffness, model, LinearStiffness(c))
    flat, unravel = _layout(model)
    none = Excitation()

    def field(y):
        return _flat(linear.vector_field(0.0, unravel(y), none))

    return jax.jacfwd(field)(flat)


def _prepare(model, dt, reference) -> SplitState:
    jac = reference_jacobian(model, reference)
    n = jac.shape[0]
    vel = _velocity_rows(model)
    # Balance: rates divided by a frequency scale (an exact similarity), so positions
    # and rates enter the norm alike; its derivative is irrelevant.
    scale = jax.lax.stop_gradient(
        jnp.sqrt(jnp.max(jnp.abs(jac[np.ix_(vel, np.setdiff1d(np.arange(n), vel))])))
    )
    t = jnp.ones(n).at[vel].set(1.0 / scale)
    z = jac * t[:, None] / t[None, :]
    half = phi_functions(0.5 * dt * z)
    full = _double(half)

    def back(m):
        return m / t[:, None] * t[None, :]

    p0, p1, p2, p3 = (back(m) for m in full)
    return SplitState(
        jac=jac,
        half0=back(half[0]),
        half1=back(half[1]),
        full0=p0,
        w1=p1 - 3.0 * p2 + 4.0 * p3,
        w2=p2 - 2.0 * p3,
        w3=-p2 + 4.0 * p3,
        dt=jnp.asarray(dt, dtype=float),
    )


def etdrk4_step(terms, t0, t1, y0, args, s: SplitState):
    """One ETDRK4 step of size `s.dt` from `(t0, y0)`: `(y1, stages)`, the stages being
    `((t, y), …)` of the three inner stage values, for callers that test the state
    along the step."""
    h = s.dt

    def rest(t, y):
        return terms.vf(t, y, args) - s.jac @ y

    n_u = rest(t0 + _EDGE * h, y0)
    a = s.half0 @ y0 + 0.5 * h * (s.half1 @ n_u)
    n_a = rest(t0 + 0.5 * h, a)
    b = s.half0 @ y0 + 0.5 * h * (s.half1 @ n_a)
    n_b = rest(t0 + 0.5 * h, b)
    c = s.half0 @ a + 0.5 * h * (s.half1 @ (2.0 * n_b - n_u))
    n_c = rest(t1 - _EDGE * h, c)
    y1 = s.full0 @ y0 + h * (s.w1 @ n_u + 2.0 * (s.w2 @ (n_a + n_b)) + s.w3 @ n_c)
    return y1, ((t0 + 0.5 * h, a), (t0 + 0.5 * h, b), (t1, c))


class AbstractFixedExponential(diffrax.AbstractSolver):
    """What the fixed-step exponential solvers share: `substeps` steps per output
    interval, order 4, and the ETDRK4 matrices of a model whose rods have a
    `RodState`."""

    substeps: eqx.AbstractVar[int]

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar[Callable[..., diffrax.LocalLinearInterpolation]] = (
        diffrax.LocalLinearInterpolation
    )

    def __check_init__(self):
        if int(self.substeps) < 1:
            raise ValueError(f"{type(self).__name__}: substeps must be >= 1, got {self.substeps}")

    def order(self, terms):
        return 4

    def step_size(self, ts) -> Float[Array, ""]:
        """The fixed step (s) for uniform output times `ts`."""
        return (ts[1] - ts[0]) / self.substeps

    def _matrices(self, model, dt, reference) -> SplitState:
        if not isinstance(model.rest_state().rods, RodState):
            raise ValueError(
                f"{type(self).__name__}: the rods need a RodState (consistent or "
                f"static-correction variant), got variant {model.variant.name!r}"
            )
        return _prepare(model, dt, reference)

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)


class SplitExponential(AbstractFixedExponential):
    """Fourth-order exponential Runge–Kutta (ETDRK4) with the linearised hexapod as
    its exact part (module notes). For `jaxhex.simulate(model, excitation, ts,
    solver=SplitExponential(substeps=S))`: `simulate` then steps with
    `diffrax.ConstantStepSize` at `(ts[1] − ts[0])/S`, so `ts` must be uniform.

    **Arguments:**

    - `substeps`: fixed steps per output interval (static).
    - `reference`: stiffness law whose zero-amplitude value sets the exact part's rod
      stiffness; default the model's own law at zero amplitude.

    Requires `args = (model, excitation)` as `simulate` passes them, a model whose rods
    have a `RodState` (consistent or static-correction variant). Forward-mode
    differentiable (`jax.jacfwd`, `diffrax.ForwardMode()`) and `vmap`-able; the
    matrices are built once per solve, inside it. A step of another size than the
    first (other than rounding) makes the solve fail with `RESULTS.internal_error`.
    """

    substeps: int = eqx.field(static=True, default=4)
    reference: AbstractStiffness | None = None

    def init(self, terms, t0, t1, y0, args) -> SplitState:
        return self._matrices(args[0], t1 - t0, self.reference)

    def step(self, terms, t0, t1, y0, args, solver_state: SplitState, made_jump):
        del made_jump
        s = solver_state
        h = s.dt

        y1, _ = etdrk4_step(terms, t0, t1, y0, args, s)
        wrong = jnp.abs((t1 - t0) - h) > 1e-9 * h
        result = diffrax.RESULTS.where(
            wrong, diffrax.RESULTS.internal_error, diffrax.RESULTS.successful
        )
        return y1, None, dict(y0=y0, y1=y1), s, result
