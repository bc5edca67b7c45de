"""Rotation parameterisations: unit quaternions and rotation vectors.

All functions are smooth at the identity (series expansions below a small angle), so
`jax.grad` through a platform at rest is finite.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

_SMALL = 1e-6  # rad; below it the series of sin(θ)/θ etc. are exact to float64


def _skew(v: Float[Array, "3"]) -> Float[Array, "3 3"]:
    return jnp.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def quaternion_to_matrix(q: Float[Array, "4"]) -> Float[Array, "3 3"]:
    """Rotation matrix of a quaternion `q = (w, x, y, z)`; `q` need not be unit."""
    q = q / jnp.linalg.norm(q)
    w, x, y, z = q
    return jnp.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_rate(q: Float[Array, "4"], omega_body: Float[Array, "3"]) -> Float[Array, "4"]:
    """`q̇ = ½ q ⊗ (0, ω)` for a body-frame angular velocity `ω` (rad/s)."""
    w, x, y, z = q
    ox, oy, oz = omega_body
    return 0.5 * jnp.array(
        [
            -x * ox - y * oy - z * oz,
            w * ox + y * oz - z * oy,
            w * oy + z * ox - x * oz,
            w * oz + x * oy - y * ox,
        ]
    )


def quaternion_to_vector(q: Float[Array, "4"]) -> Float[Array, "3"]:
    """Rotation vector (axis × angle, rad) of a quaternion, angle in [0, π]."""
    q = q / jnp.linalg.norm(q)
    q = jnp.where(q[0] < 0, -q, q)
    s = jnp.linalg.norm(q[1:])
    small = s < _SMALL
    s_safe = jnp.where(small, 1.0, s)
    angle = 2.0 * jnp.arctan2(s_safe, q[0])
    factor = jnp.where(small, 2.0 / q[0], angle / s_safe)
    return factor * q[1:]


def vector_to_quaternion(v: Float[Array, "3"]) -> Float[Array, "4"]:
    """Unit quaternion of a rotation vector `v` (rad)."""
    angle2 = jnp.sum(v * v)
    small = angle2 < _SMALL**2
    angle = jnp.sqrt(jnp.where(small, 1.0, angle2))
    half_sinc = jnp.where(small, 0.5 - angle2 / 48.0, jnp.sin(angle / 2) / angle)
    w = jnp.where(small, 1.0 - angle2 / 8.0, jnp.cos(angle / 2))
    return jnp.concatenate([w[None], half_sinc * v])


def rotation_matrix_from_vector(v: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """Rotation matrix `exp([v]×)` of a rotation vector `v` (rad)."""
    return quaternion_to_matrix(vector_to_quaternion(v))
