"""Rods that also bend: transverse vibration of the pinned–pinned rods.

Paper 000's first conclusion asks for the rods' longitudinal *and* transverse
vibrations. `BendingRodModel` keeps the consistent axial model of each rod and adds, in
the two planes normal to the rod, a pinned–pinned Euler–Bernoulli beam whose ends
follow the platform joint and the base joint *laterally* (ball hinges carry no moment;
the hinge spring `c_h` acts only along the rod). In each plane, with unit normal `e`,

    w(x, t) = w_0 (1 − x/l) + w_R x/l + Σ_j r_j φ_j(x),   φ_j = √(2/m_r) sin(jπx/l),

the same mass-normalised shapes as the axial modes, so the same `g^R_j`, `g^0_j`;
`w_R = e · (Δp + θ × b)` (small angles), `w_0 = 0` (the base joints do not move
sideways: the excitation carries axial base motion only). The bending frequencies are
`ω_j = (jπ/l)² √(E_b I_b/(ρ s_e))` with `E_b I_b` the rod's bending stiffness — a
parameter of its own: the axial `E = C l/s_e` lumps the drive and its backlash into the
axial path, which bending does not see. Per plane

    r̈_j + 2 ξ_j ω_j ṙ_j + ω_j² r_j = −g^R_j ẅ_R,

and the rod pushes back on the platform joint, along `e`, with
`R = −[(m_r/3) ẅ_R + Σ_j g^R_j r̈_j] = −m_b ẅ_R + Σ_j g^R_j (2ξ_j ω_j ṙ_j + ω_j² r_j)`,
`m_b = m_r (1/3 − (2/π²) Σ_{j≤N_b} 1/j²) > 0`, the lateral mass of the truncated modes.
(The hinge mass `m_j` is taken to move with the rod's top end along the rod only, as in
the axial model.) Because `ẅ_R = a · Ẍ` with `a = [e, b × e]`, the platform gains the
added mass `Σ m_b a aᵀ` and the generalised force `Σ a Σ_j g^R_j (2ξωṙ + ω²r)`; the
platform accelerations are solved with that 6×6 mass, then the bending modes follow —
the accelerations eliminated together, as the axial rod's top end and modes are.

As `E_b I_b → ∞` and `m_r → 0` the reaction vanishes and the model is the axial one.
Small-angle kinematics only (`ValueError` otherwise).
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._platform import PlatformState
from ._rod import RodInputs, Rods, RodState, coupling_constants, rod_mass
from ._rod_models import AbstractRodModel, ConsistentRodModel


class BendingState(eqx.Module):
    """State of rods that bend: `axial` (the consistent model's `RodState`) and the
    bending modal coordinates `bend` and their rates `bend_rate` (√kg·m), shape
    `(6, 2, N_b)`: rod, plane, mode."""

    axial: RodState
    bend: Float[Array, "6 2 nb"]
    bend_rate: Float[Array, "6 2 nb"]


def lateral_normals(axes: Float[Array, "6 3"]) -> Float[Array, "6 2 3"]:
    """Two unit normals `e_1, e_2` to each rod axis `n` (right-handed `e_1 × e_2 = n`):
    `e_1` horizontal (`ẑ × n` normalised; `x̂` for a vertical rod)."""
    z = jnp.array([0.0, 0.0, 1.0])
    e1 = jnp.cross(z, axes)
    norm = jnp.linalg.norm(e1, axis=-1, keepdims=True)
    e1 = jnp.where(
        norm > 1e-12, e1 / jnp.where(norm > 1e-12, norm, 1.0), jnp.array([1.0, 0.0, 0.0])
    )
    e2 = jnp.cross(axes, e1)
    return jnp.stack([e1, e2], axis=1)


def bending_frequencies(
    bending_stiffness: Float[Array, "6"],
    density: Float[Array, "6"],
    area: Float[Array, "6"],
    lengths: Float[Array, "6"],
    n_bending: int,
) -> Float[Array, "6 nb"]:
    """Pinned–pinned bending frequencies `ω_j = (jπ/l)² √(E_b I_b/(ρ s_e))` (rad/s)."""
    j = np.arange(1, n_bending + 1, dtype=float)
    wave = jnp.sqrt(bending_stiffness / (density * area))
    return (j * np.pi / lengths[:, None]) ** 2 * wave[:, None]


def lateral_mass(m_r: Float[Array, "6"], n_bending: int) -> Float[Array, "6"]:
    """`m_b = m_r/3 − Σ_j (g^R_j)² = m_r (1/3 − (2/π²) Σ_{j≤N_b} 1/j²)` (kg)."""
    g_top, _, _ = coupling_constants(m_r, n_bending)
    return m_r / 3.0 - jnp.sum(g_top**2, axis=-1)


def lateral_reaction(
    m_r: Float[Array, "..."],
    g_top: Float[Array, "... nb"],
    omega: Float[Array, "... nb"],
    xi: Float[Array, "... nb"],
    bend: Float[Array, "... nb"],
    bend_rate: Float[Array, "... nb"],
    end_accel: Float[Array, "..."],
) -> tuple[Float[Array, "..."], Float[Array, "... nb"]]:
    """The bending modes' accelerations and the lateral force on the top joint (N)
    with the top end's lateral acceleration `ẅ_R` (m/s²) prescribed.

    Returns `(R, r̈)`: `r̈ = −g^R ẅ_R − 2ξω ṙ − ω² r` and
    `R = −[(m_r/3) ẅ_R + Σ g^R r̈]`, the force the rod exerts on the joint along `e`.
    """
    modal_accel = -g_top * end_accel[..., None] - 2.0 * xi * omega * bend_rate - omega**2 * bend
    reaction = -((m_r / 3.0) * end_accel + jnp.sum(g_top * modal_accel, axis=-1))
    return reaction, modal_accel


class BendingRodModel(AbstractRodModel):
    """Axial modal rods (the consistent model) that also bend in the two planes normal
    to their axes (module notes).

    **Arguments:**

    - `bending_stiffness`: `E_b I_b` (N·m²), scalar or one per rod. A Ø30×3.5 mm steel
      tube has `2.1·10¹¹ · π(30⁴ − 23⁴)/64 mm⁴ ≈ 5.5·10³ N·m²`.
    - `n_bending` (static): bending modes per plane, `N_b ≥ 1`.
    - `bending_damping`: modal damping ratios `ξ_j` of the bending modes, scalar or
      `(N_b,)` or `(6, N_b)`.
    """

    name: ClassVar[str] = "bending"
    bending_stiffness: Float[Array, "6"]
    bending_damping: Float[Array, "6 nb"]
    n_bending: int = eqx.field(static=True)
    axial: ConsistentRodModel

    def __init__(
        self, bending_stiffness: ArrayLike, n_bending: int = 2, bending_damping: ArrayLike = 0.005
    ):
        if int(n_bending) < 1:
            raise ValueError(f"BendingRodModel: n_bending must be >= 1, got {n_bending}")
        self.n_bending = int(n_bending)
        self.bending_stiffness = jnp.broadcast_to(jnp.asarray(bending_stiffness, dtype=float), (6,))
        xi = jnp.atleast_1d(jnp.asarray(bending_damping, dtype=float))
        self.bending_damping = jnp.broadcast_to(xi, (6, self.n_bending))
        self.axial = ConsistentRodModel()

    def n_coordinates(self, n_modes: int) -> int:
        return self.axial.n_coordinates(n_modes)

    def rest_state(self, rods: Rods) -> BendingState:
        zero = jnp.zeros((6, 2, self.n_bending))
        return BendingState(self.axial.rest_state(rods), zero, zero)

    def top_motion(self, rods, lengths, state: BendingState, inputs: RodInputs):
        return self.axial.top_motion(rods, lengths, state.axial, inputs)

    def rates(self, rods, lengths, state: BendingState, inputs, force):
        raise ValueError(
            "BendingRodModel: the bending modes move with the platform joints; its rates "
            "come from coupled_rates (a Hexapod calls it), not from rates alone"
        )

    def midsection(self, rods, lengths, state: BendingState, inputs) -> Float[Array, "6"]:
        return self.axial.midsection(rods, lengths, state.axial, inputs)

    def field(self, rods, lengths, state: BendingState, inputs, rates: BendingState, rod, position):
        """The axial field along the rod (`AbstractModalRodModel.field` of the axial
        model): a rod channel reads the axial motion, not the bending."""
        return self.axial.field(rods, lengths, state.axial, inputs, rates.axial, rod, position)

    def modal_blocks(self, rods, lengths):
        raise ValueError(
            "variant='bending': its linear (M, D, K) form is not assembled; use jaxhex.simulate"
        )

    def constants(self, rods: Rods, lengths: Float[Array, "6"]):
        """`(m_r, g^R, ω, ξ)` of the bending modes, each broadcast to `(6, 2, N_b)`
        (`m_r` to `(6, 2)`)."""
        m_r = rod_mass(rods, lengths)
        g_top, _, _ = coupling_constants(m_r, self.n_bending)
        omega = bending_frequencies(
            self.bending_stiffness, rods.density, rods.area, lengths, self.n_bending
        )
        shape = (6, 2, self.n_bending)
        return (
            jnp.broadcast_to(m_r[:, None], (6, 2)),
            jnp.broadcast_to(g_top[:, None, :], shape),
            jnp.broadcast_to(omega[:, None, :], shape),
            jnp.broadcast_to(self.bending_damping[:, None, :], shape),
        )

    def coupled_rates(self, hexapod, state, inputs, force, wrench):
        if hexapod.kinematics != "linear":
            raise ValueError(
                "BendingRodModel: small-angle kinematics only (kinematics='linear'), got "
                f"{hexapod.kinematics!r}"
            )
        rods, lengths, geometry = hexapod.rods, hexapod.rod_lengths, hexapod.geometry
        m_r, g_top, omega, xi = self.constants(rods, lengths)
        normals = lateral_normals(geometry.axes)  # (6, 2, 3)
        arm = jnp.broadcast_to(geometry.platform_joints[:, None, :], normals.shape)
        a = jnp.concatenate([normals, jnp.cross(arm, normals)], axis=-1)  # (6, 2, 6)
        m_b = m_r / 3.0 - jnp.sum(g_top**2, axis=-1)  # (6, 2)
        # Elastic and damping part of the reaction (ẅ_R = 0), and the added mass.
        static, _ = lateral_reaction(
            m_r, g_top, omega, xi, state.rods.bend, state.rods.bend_rate, jnp.zeros((6, 2))
        )
        generalised = jnp.concatenate([wrench[0], wrench[1]]) + jnp.einsum("kp,kpi->i", static, a)
        platform = hexapod.platform
        mass = (
            jnp.zeros((6, 6))
            .at[:3, :3]
            .set(platform.mass * jnp.eye(3))
            .at[3:, 3:]
            .set(platform.inertia)
        )
        mass = mass + jnp.einsum("kp,kpi,kpj->ij", m_b, a, a)
        accel = jnp.linalg.solve(mass, generalised)
        end_accel = jnp.einsum("kpi,i->kp", a, accel)
        _, modal_accel = lateral_reaction(
            m_r, g_top, omega, xi, state.rods.bend, state.rods.bend_rate, end_accel
        )
        p = state.platform
        d_platform = PlatformState(p.velocity, accel[:3], p.angular_velocity, accel[3:])
        d_axial = self.axial.rates(rods, lengths, state.rods.axial, inputs, force)
        return d_platform, BendingState(d_axial, state.rods.bend_rate, modal_accel)
