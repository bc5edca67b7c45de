"""The rigid platform: translation of the pole and spherical motion about it.

References: docs/model.md (Platform); paper 000 Fig. 4–5 (four partial subsystems); paper 001
eq. 6–8 (Euler's equations with the full inertia tensor, `L = I ω`).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._base._validation import check_platform
from ._rotation import quaternion_rate, quaternion_to_matrix, quaternion_to_vector

KINEMATICS = ("linear", "finite")


class RigidPlatform(eqx.Module):
    """Mass and inertia of the platform (with everything rigidly attached to it).

    **Arguments:**

    - `mass`: `M` (kg).
    - `inertia`: the full inertia tensor about the pole (centre of mass) in platform
      axes, shape `(3, 3)` (kg·m²): diagonal `I_xx, I_yy, I_zz`, off-diagonal the
      negated products of inertia, `I_xy = −∫ x y dm` (paper 001 eq. 7).
    """

    mass: Float[Array, ""]
    inertia: Float[Array, "3 3"]

    def __init__(self, mass: ArrayLike, inertia: ArrayLike):
        self.mass = jnp.asarray(mass, dtype=float)
        self.inertia = jnp.asarray(inertia, dtype=float)

    def __check_init__(self):
        if self.inertia.shape != (3, 3):
            raise ValueError(f"RigidPlatform: inertia must be (3, 3), got {self.inertia.shape}")
        check_platform(self.mass, self.inertia)


class PlatformState(eqx.Module):
    """Platform state.

    - `position`: pole displacement `Δp` from the nominal pose (m), base frame.
    - `velocity`: `ṗ` (m/s), base frame.
    - `attitude`: small-angle mode: the angles `(ψ, θ, φ)` (rad) with `θ̇ = ω`;
      finite-rotation mode: a quaternion `(w, x, y, z)` of the rotation from the
      platform frame to the base frame.
    - `angular_velocity`: `ω` (rad/s); in finite-rotation mode in platform (body) axes.
    """

    position: Float[Array, "3"]
    velocity: Float[Array, "3"]
    attitude: Float[Array, "3"] | Float[Array, "4"]
    angular_velocity: Float[Array, "3"]


def rest_state(kinematics: str) -> PlatformState:
    """The platform at rest in its nominal pose."""
    attitude = jnp.zeros(3) if kinematics == "linear" else jnp.array([1.0, 0.0, 0.0, 0.0])
    return PlatformState(jnp.zeros(3), jnp.zeros(3), attitude, jnp.zeros(3))


def rotation_matrix(state: PlatformState, kinematics: str) -> Float[Array, "3 3"]:
    """Platform rotation `R` (platform → base); the identity in small-angle mode."""
    if kinematics == "linear":
        return jnp.eye(3)
    return quaternion_to_matrix(state.attitude)


def pose(state: PlatformState, kinematics: str) -> Float[Array, "6"]:
    """Platform coordinates `X = (x, y, z, ψ, θ, φ)` (m, rad).

    Small-angle mode: the integrated angles. Finite-rotation mode: the rotation vector
    of the attitude (equal to the angles to first order).
    """
    if kinematics == "linear":
        angles = state.attitude
    else:
        angles = quaternion_to_vector(state.attitude)
    return jnp.concatenate([state.position, angles])


def twist(state: PlatformState, kinematics: str) -> Float[Array, "6"]:
    """`(ṗ, ω)` with `ω` in base axes (m/s, rad/s)."""
    omega = rotation_matrix(state, kinematics) @ state.angular_velocity
    return jnp.concatenate([state.velocity, omega])


def solve3(a: Float[Array, "3 3"], b: Float[Array, "3"]) -> Float[Array, "3"]:
    """`a⁻¹ b` for a 3 × 3 matrix by cofactors: `a⁻¹` has the columns `r₁ × r₂`,
    `r₂ × r₀`, `r₀ × r₁` over `det a` (rows `r_i`). Elementwise arithmetic that XLA fuses
    with the vector field; `jnp.linalg.solve` is a LAPACK call, a pivoting loop and two
    triangular solves on every evaluation (the prototype's vector field: 3.7 µs with it,
    2.3 µs with this, one run on 2 CPU cores)."""
    c0 = jnp.cross(a[1], a[2])
    c1 = jnp.cross(a[2], a[0])
    c2 = jnp.cross(a[0], a[1])
    return (c0 * b[0] + c1 * b[1] + c2 * b[2]) / jnp.dot(a[0], c0)


def platform_rates(
    platform: RigidPlatform,
    state: PlatformState,
    force: Float[Array, "3"],
    moment: Float[Array, "3"],
    kinematics: str,
) -> PlatformState:
    """Time derivative of the platform state.

    `M p̈ = F` and Euler's equations `I ω̇ + ω × (I ω) = M`. In small-angle mode the
    equations are linearised about rest (no gyroscopic term, `θ̇ = ω`) so that the whole
    model is linear for a linear rod law; in finite-rotation mode `ω` and `M` are in
    platform axes and the attitude is a quaternion.

    **Arguments:** `force` (N) in base axes; `moment` (N·m) about the pole, in base axes
    (small-angle mode) or platform axes (finite-rotation mode).
    """
    accel = force / platform.mass
    omega = state.angular_velocity
    if kinematics == "linear":
        return PlatformState(state.velocity, accel, omega, solve3(platform.inertia, moment))
    gyro = jnp.cross(omega, platform.inertia @ omega)
    omega_rate = solve3(platform.inertia, moment - gyro)
    return PlatformState(state.velocity, accel, quaternion_rate(state.attitude, omega), omega_rate)


def kinetic_energy(platform: RigidPlatform, state: PlatformState) -> Float[Array, ""]:
    """`½ M |ṗ|² + ½ ωᵀ I ω` (J), with `ω` in platform axes."""
    w = state.angular_velocity
    return 0.5 * platform.mass * jnp.sum(state.velocity**2) + 0.5 * w @ platform.inertia @ w


def angular_momentum_world(
    platform: RigidPlatform, state: PlatformState, kinematics: str
) -> Float[Array, "3"]:
    """Angular momentum about the pole in base axes, `R I ω` (kg·m²/s)."""
    return rotation_matrix(state, kinematics) @ (platform.inertia @ state.angular_velocity)
