"""The hexapod: platform + six rods + hinges, assembled into one vector field.

References: DESIGN.md §1–5; paper 000 Fig. 9 (the coupled block model).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._excitation import Excitation
from ._geometry import Geometry, inverse_jacobian
from ._platform import (
    KINEMATICS,
    PlatformState,
    RigidPlatform,
    platform_rates,
    pose,
    rest_state,
    rotation_matrix,
    twist,
)
from ._rod import (
    PrintedRodState,
    RodInputs,
    Rods,
    RodState,
    consistent_rod_rates,
    hinge_force,
    midsection_displacement,
    printed_rod_outputs,
    rod_mass,
)
from ._static_correction import (
    N_RESIDUAL,
    static_correction_midsection,
    static_correction_rod_rates,
)

VARIANTS = ("consistent", "printed", "static_correction")


class State(eqx.Module):
    """Full model state: `platform` (a `PlatformState`) and `rods` (a `RodState` for the
    consistent model — with `N + 2` modal coordinates for the static correction — a
    `PrintedRodState` for the printed variant)."""

    platform: PlatformState
    rods: RodState | PrintedRodState


class Hexapod(eqx.Module):
    """A hexapod model: geometry, platform, rods, and the static choice of model.

    **Arguments:**

    - `geometry`: a `Geometry` (joints and nominal pose).
    - `platform`: a `RigidPlatform` (mass, full inertia tensor).
    - `rods`: `Rods` (per-rod parameters, stiffness law, modal damping; N modes).
    - `kinematics` (static): `"linear"` — small angles, `η = α X`, the default and the
      fast path; `"finite"` — quaternion attitude, exact rod lengths and current rod
      axes, full Euler equations.
    - `variant` (static): `"consistent"` — the modal rod model of DESIGN.md §3 (default);
      `"printed"` — paper 000 eq. 8–12 as printed (§5), kept for comparison;
      `"static_correction"` — the consistent model plus two residual modes per rod that
      carry the quasi-static response of the truncated modes `i > N` (jaxhex/
      _static_correction.py): `N + 2` modal coordinates per rod.
    """

    geometry: Geometry
    platform: RigidPlatform
    rods: Rods
    kinematics: str = eqx.field(static=True, default="linear")
    variant: str = eqx.field(static=True, default="consistent")

    def __check_init__(self):
        if self.kinematics not in KINEMATICS:
            raise ValueError(f"kinematics must be one of {KINEMATICS}, got {self.kinematics!r}")
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {self.variant!r}")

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
        variant: str | None = None,
    ) -> Hexapod:
        """A copy with other static options. A new `n_modes` truncates the modal
        damping or extends it with each rod's last `ξ_i`."""
        model = self
        if n_modes is not None:
            if int(n_modes) < 1:
                raise ValueError(f"n_modes must be >= 1, got {n_modes}")
            xi = self.rods.modal_damping
            extra = max(int(n_modes) - xi.shape[-1], 0)
            xi = jnp.concatenate([xi, jnp.repeat(xi[:, -1:], extra, axis=1)], axis=1)
            model = eqx.tree_at(lambda m: m.rods.modal_damping, model, xi[:, : int(n_modes)])
        return dataclasses.replace(
            model,
            kinematics=self.kinematics if kinematics is None else kinematics,
            variant=self.variant if variant is None else variant,
        )

    def series_stiffness(self) -> Float[Array, "6"]:
        """Axial stiffness of each rod's load path at zero amplitude (N/m): the rod `C`
        in series with the hinge `c_h`, `C c_h / (C + c_h)`."""
        c = self.rods.stiffness.nominal()
        return c * self.rods.hinge_stiffness / (c + self.rods.hinge_stiffness)

    def rest_state(self) -> State:
        """The model at rest in its nominal pose."""
        n = self.n_modes
        zero = jnp.zeros((6, n))
        if self.variant == "static_correction":
            zero = jnp.zeros((6, n + N_RESIDUAL))
        if self.variant != "printed":
            rods = RodState(jnp.zeros(6), jnp.zeros(6), zero, zero)
        else:
            rods = PrintedRodState(zero, zero)
        return State(rest_state(self.kinematics), rods)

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

    def _rods_top(self, state: State, inputs: RodInputs):
        """Top-end motion `(u_R, u̇_R)` and, for the printed variant, the filter rates."""
        if self.variant != "printed":
            return state.rods.top, state.rods.top_rate, None
        return printed_rod_outputs(self.rods, self.rod_lengths, state.rods, inputs)

    def vector_field(self, t, state: State, excitation: Excitation) -> State:
        """`dy/dt` of the coupled model at time `t` (s) under `excitation`."""
        inputs = excitation.inputs(t)
        eta, eta_rate, n = self.joint_motion(state.platform)
        top, top_rate, printed_accel = self._rods_top(state, inputs)
        force = hinge_force(self.rods, top, top_rate, eta, eta_rate)
        f, moment = self._wrench(state.platform, n, force)
        d_platform = platform_rates(self.platform, state.platform, f, moment, self.kinematics)
        if self.variant == "consistent":
            d_rods = consistent_rod_rates(self.rods, self.rod_lengths, state.rods, inputs, force)
        elif self.variant == "static_correction":
            d_rods = static_correction_rod_rates(
                self.rods, self.rod_lengths, state.rods, inputs, force
            )
        else:
            d_rods = PrintedRodState(state.rods.modal_rate, printed_accel)
        return State(d_platform, d_rods)

    # --- outputs -------------------------------------------------------------------

    def pose(self, state: State) -> Float[Array, "6"]:
        """Platform coordinates `X = (x, y, z, ψ, θ, φ)` (m, rad)."""
        return pose(state.platform, self.kinematics)

    def outputs(self, t, state: State, excitation: Excitation) -> dict[str, Array]:
        """Derived outputs at one instant: `pose` `X` (6,), `hinge_force` `T` (N, (6,)),
        `midsection` `u_mid` (m, (6,)) and `elongation` `δ = u_R − u_0 − d` (m, (6,))."""
        inputs = excitation.inputs(t)
        eta, eta_rate, _ = self.joint_motion(state.platform)
        top, top_rate, _ = self._rods_top(state, inputs)
        if self.variant == "consistent":
            mid = midsection_displacement(
                rod_mass(self.rods, self.rod_lengths),
                inputs.base,
                top,
                state.rods.modal,
            )
        elif self.variant == "static_correction":
            mid = static_correction_midsection(
                rod_mass(self.rods, self.rod_lengths), inputs.base, top, state.rods.modal
            )
        else:
            mid = inputs.drive  # the printed variant imposes u at the midsection
        return {
            "pose": self.pose(state),
            "hinge_force": hinge_force(self.rods, top, top_rate, eta, eta_rate),
            "midsection": mid,
            "elongation": top - inputs.base - inputs.drive,
        }
