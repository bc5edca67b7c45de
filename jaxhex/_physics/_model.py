"""The hexapod: platform + six rods + hinges, assembled into one vector field.

`AbstractHexapod` is what `simulate` integrates: a rest state, a vector field, the
derived outputs and the pose. `Hexapod` is the plain robot; other models (the platform
with inertial dampers, `DampedHexapod`) wrap it and act on its platform through the
external-wrench hook of `Hexapod.rates`.

References: paper 000 Fig. 4–5 and 9 (the platform's partial subsystems coupled to the
rods through the hinges), paper 001 eq. 6–8 (Euler's equations with the full inertia
tensor).
"""

from __future__ import annotations

import abc
import dataclasses

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._base._validation import n_modes as check_n_modes
from ._excitation import Excitation
from ._geometry import Geometry, inverse_jacobian
from ._platform import (
    KINEMATICS,
    PlatformState,
    RigidPlatform,
    pose,
    rest_state,
    rotation_matrix,
    twist,
)
from ._rods._rod import Rods, hinge_force, modal_frequencies, rod_mass
from ._rods._rod_models import AbstractRodModel, ConsistentRodModel, rod_model


class State(eqx.Module):
    """Full model state: `platform` (a `PlatformState`) and `rods` (the rod model's
    state: a `RodState` for the modal rods — with `N + 2` modal coordinates for the
    static correction — a `PrintedRodState` for the printed variant, a `BendingState`
    for rods that bend)."""

    platform: PlatformState
    rods: eqx.Module  # the rod model's state (its `rest_state`)


class AbstractHexapod(eqx.Module):
    """What `simulate` needs of a model: `rest_state()`, `vector_field(t, y,
    excitation)`, `outputs(t, y, excitation)` (a dict with at least `"pose"`) and
    `pose(y)`; `n_modes` (and the attribute `kinematics`, `"linear"` or `"finite"`)
    describe it."""

    @property
    @abc.abstractmethod
    def n_modes(self) -> int:
        """Retained modes per rod (static)."""

    @abc.abstractmethod
    def rest_state(self):
        """The model at rest in its nominal pose."""

    @abc.abstractmethod
    def vector_field(self, t, state, excitation: Excitation):
        """`dy/dt` at time `t` (s) under `excitation`."""

    @abc.abstractmethod
    def outputs(self, t, state, excitation: Excitation) -> dict[str, Array]:
        """Derived outputs at one instant (see `Hexapod.outputs`)."""

    @abc.abstractmethod
    def pose(self, state) -> Float[Array, "6"]:
        """Platform coordinates `X = (x, y, z, ψ, θ, φ)` (m, rad)."""


class Hexapod(AbstractHexapod):
    """A hexapod model: geometry, platform, rods, and the static choice of model.

    **Arguments:**

    - `geometry`: a `Geometry` (joints and nominal pose).
    - `platform`: a `RigidPlatform` (mass, full inertia tensor).
    - `rods`: `Rods` (per-rod parameters, stiffness law, modal damping; N modes).
    - `kinematics` (static): `"linear"` — small angles, `η = α X`, the default and the
      fast path; `"finite"` — quaternion attitude, exact rod lengths and current rod
      axes, full Euler equations.
    - `variant` (static): the rod model, an `AbstractRodModel` or its name —
      `ConsistentRodModel()` / `"consistent"`: the modal rod (default);
      `PrintedRodModel()` / `"printed"`: paper 000 eq. 8–12 as printed, kept for
      comparison; `StaticCorrectionRodModel()` / `"static_correction"`: the consistent
      model plus two residual modes per rod that carry the quasi-static response of the
      truncated modes `i > N` (`N + 2` modal coordinates per rod).
    """

    geometry: Geometry
    platform: RigidPlatform
    rods: Rods
    kinematics: str = eqx.field(static=True, default="linear")
    variant: AbstractRodModel = eqx.field(default_factory=ConsistentRodModel, converter=rod_model)

    def __check_init__(self):
        if self.kinematics not in KINEMATICS:
            raise ValueError(f"kinematics must be one of {KINEMATICS}, got {self.kinematics!r}")

    @property
    def n_modes(self) -> int:
        """Number of modes per rod (static)."""
        return self.rods.n_modes

    @property
    def rod_lengths(self) -> Float[Array, "6"]:
        """Nominal rod lengths `l_k` (m) from the geometry."""
        return self.geometry.lengths

    def with_options(
        self,
        *,
        n_modes: int | None = None,
        kinematics: str | None = None,
        variant: str | AbstractRodModel | None = None,
    ) -> Hexapod:
        """A copy with other static options. A new `n_modes` truncates the modal
        damping or extends it with each rod's last `ξ_i`."""
        model = self
        if n_modes is not None:
            n_modes = check_n_modes(n_modes, "n_modes")
            xi = self.rods.modal_damping
            extra = max(int(n_modes) - xi.shape[-1], 0)
            xi = jnp.concatenate([xi, jnp.repeat(xi[:, -1:], extra, axis=1)], axis=1)
            model = eqx.tree_at(lambda m: m.rods.modal_damping, model, xi[:, : int(n_modes)])
        return dataclasses.replace(
            model,
            kinematics=self.kinematics if kinematics is None else kinematics,
            variant=self.variant if variant is None else variant,
        )

    @property
    def rod_masses(self) -> Float[Array, "6"]:
        """Rod masses `m_r = ρ s_e l` (kg)."""
        return rod_mass(self.rods, self.rod_lengths)

    def rod_frequencies(self, amplitude: Float[Array, "6"] | None = None) -> Float[Array, "6 n"]:
        """Fixed–fixed natural frequencies of each rod `p_i = iπ √(C(A)/m_r)` (rad/s),
        shape `(6, N)`, with the stiffness at `amplitude` (m; default zero)."""
        amplitude = jnp.zeros(6) if amplitude is None else amplitude
        c = self.rods.stiffness.secant(amplitude)
        return modal_frequencies(c, self.rod_masses, self.n_modes)

    def series_stiffness(self) -> Float[Array, "6"]:
        """Axial stiffness of each rod's load path at zero amplitude (N/m): the rod `C`
        in series with the hinge `c_h`, `C c_h / (C + c_h)`."""
        c = self.rods.stiffness.nominal()
        return c * self.rods.hinge_stiffness / (c + self.rods.hinge_stiffness)

    def rest_state(self) -> State:
        """The model at rest in its nominal pose."""
        return State(rest_state(self.kinematics), self.variant.rest_state(self.rods))

    # --- kinematics of the platform joints along the rod axes ----------------------

    def joint_motion(self, platform: PlatformState):
        """Rod-axis motion of the platform joints and the current rod axes.

        Returns `(η, η̇, n)`: `η` (m), `η̇` (m/s), `n` (6, 3) unit axes in base axes.
        """
        g = self.geometry
        if self.kinematics == "linear":
            alpha = inverse_jacobian(g)
            x = pose(platform, "linear")
            return alpha @ x, alpha @ twist(platform, "linear"), g.axes
        rot = rotation_matrix(platform, "finite")
        arm = g.platform_joints @ rot.T  # R b_k
        r = g.pole + platform.position + arm - g.base_joints
        length = jnp.linalg.norm(r, axis=-1)
        n = r / length[:, None]
        omega = rot @ platform.angular_velocity
        joint_vel = platform.velocity + jnp.cross(omega, arm)
        eta_rate = jnp.sum(n * joint_vel, axis=-1)
        return length - g.lengths, eta_rate, n

    def _wrench(self, platform: PlatformState, n, force):
        """Force (base axes) and moment about the pole of the hinge forces: in base
        axes for small angles, in platform axes for finite rotations."""
        f = jnp.sum(force[:, None] * n, axis=0)
        if self.kinematics == "linear":
            moment = jnp.sum(jnp.cross(self.geometry.platform_joints, n) * force[:, None], 0)
        else:
            n_body = n @ rotation_matrix(platform, "finite")  # Rᵀ n_k
            moment = jnp.sum(jnp.cross(self.geometry.platform_joints, n_body) * force[:, None], 0)
        return f, moment

    def _hinges(self, state: State, inputs):
        eta, eta_rate, n = self.joint_motion(state.platform)
        top, top_rate = self.variant.top_motion(self.rods, self.rod_lengths, state.rods, inputs)
        return hinge_force(self.rods, top, top_rate, eta, eta_rate), top, n

    def rates(
        self,
        t,
        state: State,
        excitation: Excitation,
        external: tuple[Float[Array, "3"], Float[Array, "3"]] | None = None,
    ) -> State:
        """`dy/dt` at time `t` (s) with an extra wrench on the platform.

        `external = (force, moment)`: force (N) in base axes and moment about the pole
        (N·m) in base axes (small angles) or platform axes (finite rotations), added to
        the hinge forces' wrench — the hook through which attached bodies (dampers) act.
        """
        inputs = excitation.inputs(t)
        force, _, n = self._hinges(state, inputs)
        f, moment = self._wrench(state.platform, n, force)
        if external is not None:
            f, moment = f + external[0], moment + external[1]
        d_platform, d_rods = self.variant.coupled_rates(self, state, inputs, force, (f, moment))
        return State(d_platform, d_rods)

    def vector_field(self, t, state: State, excitation: Excitation) -> State:
        """`dy/dt` of the coupled model at time `t` (s) under `excitation`."""
        return self.rates(t, state, excitation)

    def rod_motion(self, t, state: State, excitation: Excitation):
        """`(rod state, its time derivative, rod inputs)` at time `t` (s): what the rod
        channels of a record measure (`AbstractModalRodModel.field`)."""
        return state.rods, self.rates(t, state, excitation).rods, excitation.inputs(t)

    # --- outputs -------------------------------------------------------------------

    def pose(self, state: State) -> Float[Array, "6"]:
        """Platform coordinates `X = (x, y, z, ψ, θ, φ)` (m, rad)."""
        return pose(state.platform, self.kinematics)

    def outputs(self, t, state: State, excitation: Excitation) -> dict[str, Array]:
        """Derived outputs at one instant: `pose` `X` (6,), `hinge_force` `T` (N, (6,)),
        `midsection` `u_mid` (m, (6,)) and `elongation` `δ = u_R − u_0 − d` (m, (6,))."""
        inputs = excitation.inputs(t)
        force, top, _ = self._hinges(state, inputs)
        return {
            "pose": self.pose(state),
            "hinge_force": force,
            "midsection": self.variant.midsection(self.rods, self.rod_lengths, state.rods, inputs),
            "elongation": top - inputs.base - inputs.drive,
        }
