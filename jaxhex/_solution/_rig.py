"""The rod test rig, and the setups a record's experiment can have.

**The rig.** Each rod is clamped at both ends in a stiff frame: the top end `x = l` is
held at a static stretch `s` (the rig sets `u_R = s` and keeps it), the base end
`x = 0` follows the rig's base motion `u_0(t)` (a tap on the base fixture, a shaker)
and the drive may hold a length change `d(t)`. With both ends prescribed only the
modal coordinates move,

    q̈_i + 2 ξ_i p_i q̇_i + p_i² q_i = −g^0_i ü_0,

the rod model's modal equations with `ü_R = 0` (`AbstractModalRodModel.
modal_accelerations`), and the field is `u(x) = u_0 (1 − x/l) + s x/l + Σ q_i φ_i(x)`.
The frequencies `p_i = iπ a/l`, `a = √(E/ρ)` (paper 000 eq. 2) are those of the
stiffness at the elongation `δ = s − u_0 − d`, so a rig at a stretch `s` in the
large-amplitude regime of a fuzzy rod rings at `p_i(C_a)`: rod tests at several
stretches give `C(A)`. `RodRig` is a model `simulate` integrates; for linear rods
`simulate_rig` also has the exact sample-rate path of `simulate_linear` (the modal
oscillators discretised exactly, `M = I`).

**Setups.** A record measures either the robot (`RobotSetup`: the platform and rods as
assembled) or its rods on the rig (`RigSetup`); `setup.simulate(model, …)` builds what
is simulated from the robot's model, so records of both kinds fitted together share
the robot's parameters.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._base._compile import jit
from .._physics._excitation import Excitation
from .._physics._linear import LinearSystem
from .._physics._model import AbstractHexapod, Hexapod
from .._physics._rods._rod import Rods, RodState, rod_mass
from .._physics._rods._rod_models import (
    AbstractModalRodModel,
    AbstractRodModel,
    ConsistentRodModel,
    rod_model,
)
from .._physics._stiffness import LinearStiffness
from ._discrete import (
    balanced_system,
    discretise_balanced,
    propagate,
    simulate_linear,
    split_decision,
)
from ._simulate import OUTPUTS, Trajectory, simulate


def _modal(variant) -> AbstractRodModel:
    variant = rod_model(variant)
    if not isinstance(variant, AbstractModalRodModel):
        raise ValueError(
            f"RodRig: variant={variant.name!r} has no modal coordinates to hold the rod's "
            "ends with; use a modal variant (consistent, static_correction)"
        )
    return variant


class RodRig(AbstractHexapod):
    """The six rods, each clamped in a test rig (module docstring).

    **Arguments:**

    - `rods`: the rods' `Rods` (a robot's `model.rods`).
    - `rod_lengths`: their lengths `l` (m), shape `(6,)`.
    - `stretch`: the static top-end displacement `s` the rig holds (m), shape `(6,)`.
    - `variant` (static): a modal rod model (default `ConsistentRodModel()`).

    The rig's frame does not move: `pose` is zero. `outputs` gives `midsection`,
    `elongation` `δ = s − u_0 − d` and, as `hinge_force`, the force the top clamp
    carries (N, positive pulls the rod's top end towards the base).
    """

    rods: Rods
    rod_lengths: Float[Array, "6"]
    stretch: Float[Array, "6"]
    variant: AbstractRodModel = eqx.field(default_factory=ConsistentRodModel, converter=_modal)

    @classmethod
    def from_model(cls, model: Hexapod, stretch: ArrayLike = 0.0) -> RodRig:
        """The rig holding the rods of a robot `model` at `stretch` (m, scalar or (6,))."""
        stretch = jnp.broadcast_to(jnp.asarray(stretch, dtype=float), (6,))
        return cls(model.rods, model.rod_lengths, stretch, model.variant)

    @property
    def n_modes(self) -> int:
        return self.rods.n_modes

    @property
    def kinematics(self) -> str:
        return "linear"

    def rest_state(self) -> RodState:
        rest = self.variant.rest_state(self.rods)
        return eqx.tree_at(lambda s: s.top, rest, self.stretch)

    def _rates(self, t, state: RodState, excitation: Excitation):
        inputs = excitation.inputs(t)
        elong = state.top - inputs.base - inputs.drive
        accel = self.variant.modal_accelerations(
            self.rods, self.rod_lengths, state, jnp.zeros(6), inputs.base_accel, jnp.abs(elong)
        )
        zero = jnp.zeros(6)
        return RodState(zero, zero, state.modal_rate, accel), inputs, elong

    def vector_field(self, t, state: RodState, excitation: Excitation) -> RodState:
        return self._rates(t, state, excitation)[0]

    def rod_motion(self, t, state: RodState, excitation: Excitation):
        """`(rod state, its rates, rod inputs)` at `t`, as `Hexapod.rod_motion`."""
        rates, inputs, _ = self._rates(t, state, excitation)
        return state, rates, inputs

    def pose(self, state) -> Float[Array, "6"]:
        return jnp.zeros(6)

    def outputs(self, t, state: RodState, excitation: Excitation) -> dict[str, Array]:
        rates, inputs, elong = self._rates(t, state, excitation)
        rods, lengths = self.rods, self.rod_lengths
        m_r = rod_mass(rods, lengths)
        c = rods.stiffness.secant(jnp.abs(elong))
        g_top = self.variant.constants(m_r, c, rods.n_modes)[0]
        elong_rate = -inputs.base_rate - inputs.drive_rate
        clamp = (
            -(m_r / 6.0) * inputs.base_accel
            - c * elong
            - rods.drive_damping * elong_rate
            - jnp.sum(g_top * rates.modal_rate, -1)
        )
        return {
            "pose": jnp.zeros(6),
            "hinge_force": clamp,
            "midsection": self.variant.midsection(rods, lengths, state, inputs),
            "elongation": elong,
        }

    def linear_system(self) -> tuple[LinearSystem, tuple[Array, Array, Array]]:
        """`M q̈ + D q̇ + K q = B_a ü_0` of the modal coordinates (rod-major, `6m`) at
        zero amplitude, and the input matrices `(B_e, B_ė, B_a)` (`B_e = B_ė = 0`)."""
        blocks = self.variant.modal_blocks(self.rods, self.rod_lengths)
        m = blocks.frequency.shape[-1]
        p = blocks.frequency.reshape(-1)
        xi = blocks.damping.reshape(-1)
        n = 6 * m
        system = LinearSystem(jnp.eye(n), jnp.diag(2 * xi * p), jnp.diag(p * p))
        rows = jnp.arange(n)
        b_acc = jnp.zeros((n, 6)).at[rows, rows // m].set(-blocks.g_base.reshape(-1))
        zero = jnp.zeros((n, 6))
        return system, (zero, zero, b_acc)


def rig_is_linear(rig: RodRig) -> bool:
    """The rig's equations are linear: a linear stiffness law (static)."""
    return isinstance(rig.rods.stiffness, LinearStiffness)


@jit
def _rig_exact(rig: RodRig, excitation, ts, config, split_knots):
    dt = (ts[-1] - ts[0]) / (ts.shape[0] - 1)
    system, inputs = rig.linear_system()
    disc = discretise_balanced(*balanced_system(system, inputs, dt), dt, *config, throw=False)
    n = system.M.shape[0]
    xs = propagate(disc, excitation, ts, jnp.zeros(2 * n), split_knots)
    m = n // 6
    lead = ts.shape[0]
    state = RodState(
        jnp.broadcast_to(rig.stretch, (lead, 6)),
        jnp.zeros((lead, 6)),
        xs[:, :n].reshape(lead, 6, m),
        xs[:, n:].reshape(lead, 6, m),
    )
    return state, jnp.all(jnp.isfinite(xs))


def simulate_rig(
    rig: RodRig,
    excitation: Excitation,
    ts: Float[ArrayLike, " n"],
    *,
    path: str = "auto",
    outputs: Sequence[str] = (),
    rtol: float = 1e-10,
    atol: float = 1e-14,
    max_steps: int = 200_000,
    adjoint: diffrax.AbstractAdjoint | None = None,
    throw: bool = True,
    degree: int = 5,
    substeps: int = 1,
    levels: int = 12,
    split_knots: bool | None = None,
) -> Trajectory:
    """Simulate the rods on the rig from rest (`q = 0`, top ends at the stretch).

    `path`: `"exact"` — the exact discretisation at the spacing of `ts` (uniform; linear
    rods only), `"adaptive"` — `simulate` (diffrax; any stiffness law), `"auto"` —
    exact when the rods are linear. `outputs` as in `simulate`; the exact path gives
    `"state"` (the others through the adaptive path); `split_knots` as in
    `simulate_linear` (exact path). Returns a `Trajectory` with `X = 0`.
    """
    unknown = set(outputs) - set(OUTPUTS)
    if unknown:
        raise ValueError(f"simulate_rig: unknown outputs {sorted(unknown)}; choose from {OUTPUTS}")
    if path == "auto":
        path = "exact" if rig_is_linear(rig) else "adaptive"
    if path == "adaptive":
        return simulate(
            rig,
            excitation,
            ts,
            outputs=outputs,
            rtol=rtol,
            atol=atol,
            max_steps=max_steps,
            adjoint=adjoint,
            throw=throw,
        )
    if path != "exact":
        raise ValueError(f"simulate_rig: path must be 'auto', 'exact' or 'adaptive', got {path!r}")
    if not rig_is_linear(rig):
        raise ValueError(
            f"simulate_rig: the rod stiffness {type(rig.rods.stiffness).__name__} depends on "
            "the amplitude; use path='adaptive'"
        )
    if set(outputs) - {"state"}:
        raise ValueError("simulate_rig: the exact path gives only the 'state' output")
    ts = jnp.asarray(ts, dtype=float)
    config = (int(degree), int(substeps), int(levels))
    state, ok = _rig_exact(rig, excitation, ts, config, split_decision(excitation, ts, split_knots))
    if throw and not isinstance(ok, jax.core.Tracer) and not bool(ok):
        raise ValueError("simulate_rig: the exact path gave non-finite states")
    n = ts.shape[0]
    return Trajectory(
        ts=ts,
        X=jnp.zeros((n, 6)),
        hinge_force=None,
        midsection=None,
        elongation=None,
        state=state if "state" in outputs else None,
        result=diffrax.RESULTS.successful,
        ok=ok,
        num_steps=jnp.asarray(n - 1),
        num_rejected=jnp.asarray(0),
    )


# --------------------------------------------------------------------------------------
# Setups: what a record's experiment simulates
# --------------------------------------------------------------------------------------


class AbstractSetup(eqx.Module):
    """What was measured: the robot, or its rods on the rig."""

    name: ClassVar[str]

    @abc.abstractmethod
    def build(self, model: Hexapod) -> AbstractHexapod:
        """The simulated system, built from the robot's `model`."""

    @abc.abstractmethod
    def simulate(
        self,
        model: Hexapod,
        excitation,
        ts,
        *,
        path,
        outputs,
        rtol,
        atol,
        max_steps,
        split_knots: bool | None = None,
    ) -> tuple[AbstractHexapod, Trajectory]:
        """`(system, trajectory)` for the robot `model` under `excitation` at `ts`
        (`path` `"exact"` or `"adaptive"`; forward mode, no exception on failure;
        `split_knots` as in `simulate_linear`, for the exact path)."""


class RobotSetup(AbstractSetup):
    """The robot as assembled: platform records."""

    name: ClassVar[str] = "robot"

    def build(self, model: Hexapod) -> Hexapod:
        return model

    def simulate(
        self, model, excitation, ts, *, path, outputs, rtol, atol, max_steps, split_knots=None
    ):
        if path == "exact":
            traj = simulate_linear(
                model, excitation, ts, outputs=outputs, throw=False, split_knots=split_knots
            )
            return model, traj
        traj = simulate(
            model,
            excitation,
            ts,
            outputs=outputs,
            rtol=rtol,
            atol=atol,
            adjoint=diffrax.ForwardMode(),
            max_steps=max_steps,
            throw=False,
        )
        return model, traj


class RigSetup(AbstractSetup):
    """The robot's rods on the test rig, top ends held at `stretch` (m, `(6,)`)."""

    stretch: Float[Array, "6"]
    name: ClassVar[str] = "rig"

    def __init__(self, stretch: ArrayLike = 0.0):
        self.stretch = jnp.broadcast_to(jnp.asarray(stretch, dtype=float), (6,))

    def build(self, model: Hexapod) -> RodRig:
        return RodRig.from_model(model, self.stretch)

    def simulate(
        self, model, excitation, ts, *, path, outputs, rtol, atol, max_steps, split_knots=None
    ):
        rig = self.build(model)
        if path == "exact" and not rig_is_linear(rig):
            path = "adaptive"
        traj = simulate_rig(
            rig,
            excitation,
            ts,
            path=path,
            outputs=outputs,
            rtol=rtol,
            atol=atol,
            max_steps=max_steps,
            adjoint=diffrax.ForwardMode() if path == "adaptive" else None,
            throw=False,
            split_knots=split_knots,
        )
        return rig, traj
