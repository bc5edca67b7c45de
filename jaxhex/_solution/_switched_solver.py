"""A solver for fuzzy rods that takes exponential steps wherever the rod law is linear.

A crisp or smooth fuzzy law is exactly linear below its first breakpoint: for
`|δ| ≤ A_1` the secant stiffness is the zero-amplitude one. After a disturbance the
amplitudes decay below `A_1` and stay there, and from then on the model is the
linearised hexapod plus the mild nonlinearity of finite kinematics, which the
exponential integrator `SplitExponential` propagates at a step set by the outputs,
not by the rod modes. Above `A_1` the law's kinks and the amplitude dependence of the
rod frequencies make an exponential step inaccurate, and an explicit adaptive step is
the cheap one. `SwitchedExponential` takes both: on a fixed grid of steps (as
`SplitExponential`, `substeps` per output interval) it computes the ETDRK4 step and keeps
it when every rod's elongation stays at or below `margin · linear_below()` at the step's
start, its three inner stages and its end, and no kink of the excitation falls inside
the step; otherwise it solves that step again with diffrax's Tsit5 under its own
`PIDController` (`rtol`, `atol`) stepping to the excitation's kinks.

Where it gains (experiments/bench/RESULTS.md, "Fuzzy rods: exponential steps where the
law is linear"): on the stiff-rod robot's 1 s benchmark the amplitudes are below `A_1`
from 0.10 s on, and Tsit5 spends 70 % (rtol 1e-8) to 88 % (rtol 1e-5) of its steps
there, at the rod modes' stability limit whatever the tolerance.

The regime test samples the elongation at five points per step; an excursion above
`margin · A_1` between them is not seen. `margin` < 1 guards against that.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array

from ._simulate import default_controller
from ._split_solver import AbstractFixedExponential, SplitState, _layout, etdrk4_step


class SwitchedExponential(AbstractFixedExponential):
    """Exponential steps (ETDRK4) where the rod law is linear, adaptive Tsit5 steps
    elsewhere (module notes). For `jaxhex.simulate(model, excitation, ts,
    solver=SwitchedExponential(substeps=S))`: `simulate` steps with
    `diffrax.ConstantStepSize` at `(ts[1] − ts[0])/S`, so `ts` must be uniform.

    **Arguments:**

    - `substeps`: fixed steps per output interval (static).
    - `rtol`, `atol`: tolerances of the adaptive Tsit5 solve of a step outside the
      linear regime (the state mixes m, m/s and √kg·m, as in `simulate`).
    - `margin`: a step is exponential only if every rod's `|δ|` stays at or below
      `margin · A_1` at the sampled points (static, in (0, 1]).
    - `inner_max_steps`: step budget of one adaptive solve (static); running out makes
      the solve fail with `RESULTS.max_steps_reached`.

    Requires `args = (model, excitation)` as `simulate` passes them, a `Hexapod` whose
    rods have a `RodState` (consistent or static-correction variant). Made for forward
    solves: differentiating through it is not tested, and the regime test is not
    differentiable. Under `vmap` both kinds of step run for every member.
    """

    substeps: int = eqx.field(static=True, default=2)
    rtol: float = 1e-8
    atol: float = 1e-12
    margin: float = eqx.field(static=True, default=0.9)
    inner_max_steps: int = eqx.field(static=True, default=100_000)

    def __check_init__(self):
        if not 0.0 < float(self.margin) <= 1.0:
            raise ValueError(f"SwitchedExponential: margin must be in (0, 1], got {self.margin}")
        if int(self.inner_max_steps) < 1:
            raise ValueError("SwitchedExponential: inner_max_steps must be >= 1")

    def init(self, terms, t0, t1, y0, args) -> SplitState:
        model, _ = args
        if getattr(model, "rods", None) is None:
            raise ValueError("SwitchedExponential: needs a Hexapod (a model with `rods`)")
        return self._matrices(model, t1 - t0, None)

    def _linear(self, model, excitation, points) -> Array:
        _, unravel = _layout(model)
        limit = self.margin * model.rods.stiffness.linear_below()
        ok = jnp.asarray(True)
        for t, y in points:
            delta = model.outputs(t, unravel(y), excitation)["elongation"]
            ok = ok & jnp.all(jnp.abs(delta) <= limit)
        return ok

    def _adaptive(self, terms, t0, t1, y0, args):
        sol = diffrax.diffeqsolve(
            terms,
            diffrax.Tsit5(),
            t0,
            t1,
            None,
            y0,
            args=args,
            saveat=diffrax.SaveAt(t1=True),
            stepsize_controller=default_controller(args[1], self.rtol, self.atol),
            max_steps=self.inner_max_steps,
            throw=False,
        )
        return sol.ys[0], sol.result

    def step(self, terms, t0, t1, y0, args, solver_state: SplitState, made_jump):
        del made_jump
        model, excitation = args
        s = solver_state
        y_exp, stages = etdrk4_step(terms, t0, t1, y0, args, s)
        jumps = excitation.breakpoints()
        kink = jnp.any((jumps > t0) & (jumps < t1)) if jumps.shape[0] > 0 else False
        linear = self._linear(model, excitation, ((t0, y0), *stages, (t1, y_exp)))
        linear = linear & jnp.logical_not(kink)
        y1, result = jax.lax.cond(
            linear,
            lambda: (y_exp, diffrax.RESULTS.successful),
            lambda: self._adaptive(terms, t0, t1, y0, args),
        )
        wrong = jnp.abs((t1 - t0) - s.dt) > 1e-9 * s.dt
        result = diffrax.RESULTS.where(wrong, diffrax.RESULTS.internal_error, result)
        return y1, None, dict(y0=y0, y1=y1), s, result
