"""Hexapod geometry: joints, rod axes, the inverse Jacobian and rod-length kinematics.

References: docs/model.md (Geometry); paper 000 eq. 12 (linear rod-axis motion); paper 001
Fig. 5 and eq. 5 (octahedral mechanism, Jacobian column of the master drive).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._rotation import rotation_matrix_from_vector


class Geometry(eqx.Module):
    """Joint layout of a 6-rod parallel mechanism in its nominal pose.

    **Arguments:**

    - `base_joints`: `a_k`, shape `(6, 3)`, m, in the base frame.
    - `platform_joints`: `b_k`, shape `(6, 3)`, m, in the platform frame whose origin
      is the platform's centre of mass (the pole).
    - `pole`: nominal pole position `p0`, shape `(3,)`, m, in the base frame. The
      nominal orientation is `R0 = I`.
    """

    base_joints: Float[Array, "6 3"]
    platform_joints: Float[Array, "6 3"]
    pole: Float[Array, "3"]

    def __init__(self, base_joints, platform_joints, pole):
        self.base_joints = jnp.asarray(base_joints, dtype=float)
        self.platform_joints = jnp.asarray(platform_joints, dtype=float)
        self.pole = jnp.asarray(pole, dtype=float)

    def __check_init__(self):
        if self.base_joints.shape != (6, 3) or self.platform_joints.shape != (6, 3):
            raise ValueError(
                "Geometry: base_joints and platform_joints must have shape (6, 3), got "
                f"{self.base_joints.shape} and {self.platform_joints.shape}"
            )
        if self.pole.shape != (3,):
            raise ValueError(f"Geometry: pole must have shape (3,), got {self.pole.shape}")

    @property
    def rod_vectors(self) -> Float[Array, "6 3"]:
        """Nominal rod vectors `L_k = p0 + b_k − a_k` (m)."""
        return self.pole + self.platform_joints - self.base_joints

    @property
    def lengths(self) -> Float[Array, "6"]:
        """Nominal rod lengths `l_k` (m)."""
        return jnp.linalg.norm(self.rod_vectors, axis=-1)

    @property
    def axes(self) -> Float[Array, "6 3"]:
        """Unit rod axes `n_k`, pointing from the base joint to the platform joint."""
        return self.rod_vectors / self.lengths[:, None]


def inverse_jacobian(geometry: Geometry) -> Float[Array, "6 6"]:
    """The linear map `α` with rows `α_k = [n_k, b_k × n_k]`: `η = α X`.

    `η_k` (m) is the motion of platform joint k along rod axis k for a small platform
    displacement `X = (x, y, z, ψ, θ, φ)` (m, rad). `α` is the inverse Jacobian of the
    mechanism: `L̇ = α Ẋ` (paper 000 eq. 12).
    """
    n = geometry.axes
    return jnp.concatenate([n, jnp.cross(geometry.platform_joints, n)], axis=-1)


def jacobian(geometry: Geometry) -> Float[Array, "6 6"]:
    """The forward Jacobian `J = α⁻¹`: `Ẋ = J L̇`; column k is `∂X/∂L_k` (paper 001)."""
    return jnp.linalg.inv(inverse_jacobian(geometry))


def rod_extension_exact(
    geometry: Geometry,
    displacement: Float[Array, "3"],
    rotation: Float[Array, "3 3"],
) -> Float[Array, "6"]:
    """Exact rod-axis motion `η_k = |p0 + Δp + R b_k − a_k| − l_k` (m).

    **Arguments:**

    - `displacement`: pole displacement `Δp` (m), base frame.
    - `rotation`: platform rotation matrix `R` (platform frame → base frame).
    """
    r = geometry.pole + displacement + geometry.platform_joints @ rotation.T
    return jnp.linalg.norm(r - geometry.base_joints, axis=-1) - geometry.lengths


def rod_extension_exact_from_pose(geometry: Geometry, pose: Float[Array, "6"]) -> Float[Array, "6"]:
    """`rod_extension_exact` for a pose `X = (Δp, rotation vector)` (m, rad)."""
    return rod_extension_exact(geometry, pose[:3], rotation_matrix_from_vector(pose[3:]))


def stiffness_matrix(geometry: Geometry, rod_stiffness: Float[Array, "6"]) -> Float[Array, "6 6"]:
    """Static platform stiffness `K = αᵀ diag(k) α` (N/m, N, N·m/rad blocks).

    `rod_stiffness` is the axial stiffness of each rod's whole load path (N/m): for
    a rod of stiffness `C` in series with a hinge of stiffness `c_h` it is
    `C c_h / (C + c_h)`.
    """
    a = inverse_jacobian(geometry)
    return a.T @ (rod_stiffness[:, None] * a)


def principal_stiffness_axes(
    geometry: Geometry, rod_stiffness: Float[Array, "6"]
) -> tuple[Float[Array, "3"], Float[Array, "3 3"]]:
    """Principal axes of the translational stiffness of the platform.

    Returns the eigenvalues (N/m, ascending) and unit eigenvectors (columns) of the
    condensed translational stiffness: the rotations are left free to take their
    static values, `K_tt − K_tr K_rr⁻¹ K_rt`, which is the stiffness a force at the
    pole meets.
    """
    k = stiffness_matrix(geometry, rod_stiffness)
    k_tt, k_tr, k_rr = k[:3, :3], k[:3, 3:], k[3:, 3:]
    condensed = k_tt - k_tr @ jnp.linalg.solve(k_rr, k_tr.T)
    return jnp.linalg.eigh(0.5 * (condensed + condensed.T))


def jacobian_condition(geometry: Geometry) -> float:
    """Condition number of `α` scaled to a dimensionless form (1 = isotropic).

    Rotation columns are scaled by the mean platform-joint radius so that a mechanism
    (singular Jacobian) shows as a very large number.
    """
    a = np.asarray(inverse_jacobian(geometry))
    radius = float(np.mean(np.linalg.norm(np.asarray(geometry.platform_joints), axis=1)))
    scale = np.concatenate([np.ones(3), np.full(3, 1.0 / max(radius, 1e-300))])
    return float(np.linalg.cond(a * scale))


def six_six_layout(
    base_radius: float,
    platform_radius: float,
    height: float,
    base_gap: float,
    platform_gap: float,
    *,
    base_stretch: tuple[float, float] = (1.0, 1.0),
) -> Geometry:
    """A 6-6 hexapod with crossing rods (docs/model.md, Geometry).

    Base joints lie in pairs at `120°·j ± γ_b/2`, platform joints in pairs at
    `60° + 120°·j ± γ_p/2`; each rod joins a base joint to the nearer joint of the
    neighbouring platform pair. Rod k = 0…5 in the order base joint j, pair j.

    **Arguments:**

    - `base_radius`, `platform_radius`: joint-circle radii (m).
    - `height`: height of the pole above the base plane (m); platform joints lie in
      the pole's horizontal plane.
    - `base_gap`, `platform_gap`: angular gaps `γ_b`, `γ_p` within a pair (rad).
    - `base_stretch`: factors on the base x and y coordinates (a base on an ellipse,
      e.g. a rectangular frame), default round.
    """
    a = np.zeros((6, 3))
    b = np.zeros((6, 3))
    for j in range(3):
        for s, sign in enumerate((-1.0, 1.0)):
            k = 2 * j + s
            ang_a = np.deg2rad(120.0 * j) + sign * base_gap / 2
            a[k] = [
                base_stretch[0] * base_radius * np.cos(ang_a),
                base_stretch[1] * base_radius * np.sin(ang_a),
                0.0,
            ]
            # Platform pair on the side of this base joint: pair j-1 for the lower
            # joint (sign −1), pair j for the upper; take the nearer joint of it.
            pair = j - 1 if sign < 0 else j
            ang_b = np.deg2rad(60.0 + 120.0 * pair) - sign * platform_gap / 2
            b[k] = [
                platform_radius * np.cos(ang_b),
                platform_radius * np.sin(ang_b),
                0.0,
            ]
    return Geometry(a, b, np.array([0.0, 0.0, height]))


def octahedron(edge: float) -> Geometry:
    """The regular octahedral hexapod of paper 001 (Fig. 5).

    Base triangle `U0 V0 W0` in the plane z = 0, platform triangle `U V W` in the
    plane z = h, rotated by 60°, `h = edge·√(2/3)`; all twelve edges have length
    `edge` (m). Drives in paper order: `U0U, U0V, V0V, V0W, W0W, W0U`. The platform
    frame has its origin at the centroid of `UVW` (the pole).
    """
    r = edge / np.sqrt(3.0)
    h = edge * np.sqrt(2.0 / 3.0)
    ang0 = np.deg2rad([-90.0, 30.0, 150.0])  # U0, V0, W0
    # Each base vertex carries the two nearest platform vertices: U0 → U, V (paper order).
    ang1 = ang0 - np.deg2rad(60.0)  # U, V, W
    base = np.stack([r * np.cos(ang0), r * np.sin(ang0), np.zeros(3)], axis=1)
    top = np.stack([r * np.cos(ang1), r * np.sin(ang1), np.zeros(3)], axis=1)
    u0, v0, w0 = base
    u, v, w = top
    a = np.stack([u0, u0, v0, v0, w0, w0])
    b = np.stack([u, v, v, w, w, u])
    return Geometry(a, b, np.array([0.0, 0.0, h]))


def twist_from_rod_rates(geometry: Geometry, rod_rates: Float[Array, "6"]) -> Float[Array, "6"]:
    """Platform twist `Ẋ = J L̇` (m/s, rad/s) produced by rod length rates (m/s)."""
    return jnp.linalg.solve(inverse_jacobian(geometry), rod_rates)


def joint_velocities(geometry: Geometry, twist: Float[Array, "6"]) -> Float[Array, "6 3"]:
    """Velocities of the platform joints `v + ω × b_k` (m/s) for a twist `(v, ω)`."""
    return twist[:3] + jnp.cross(twist[3:], geometry.platform_joints)
