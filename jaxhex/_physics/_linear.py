"""The linearised hexapod as second-order matrices `M q̈ + D q̇ + K q = f`.

Coordinates, in order: platform `X` (6), rod top ends `u_R` (6), modal coordinates
`q` (6·m, rod-major; m = N, or N + 2 with the static correction's residual modes).
Assembled from the kinetic and strain energies of the modal rods (the rod model's
`modal_blocks`), the hinges and the platform about the nominal pose at rest, with the
stiffness law linearised at zero amplitude.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jax.scipy.linalg import block_diag
from jaxtyping import Array, Float

from ._geometry import inverse_jacobian
from ._model import Hexapod
from ._rods._rod import rod_mass


class LinearSystem(eqx.Module):
    """Mass `M`, damping `D` and stiffness `K` matrices, size `12 + 6N` (`12 + 6(N + 2)`
    for the static-correction variant)."""

    M: Float[Array, "n n"]
    D: Float[Array, "n n"]
    K: Float[Array, "n n"]

    def state_matrix(self) -> Float[Array, "2n 2n"]:
        """First-order matrix `A` of `d/dt (q, q̇) = A (q, q̇)`."""
        n = self.M.shape[0]
        minv_k = jnp.linalg.solve(self.M, self.K)
        minv_d = jnp.linalg.solve(self.M, self.D)
        top = jnp.concatenate([jnp.zeros((n, n)), jnp.eye(n)], axis=1)
        return jnp.concatenate([top, jnp.concatenate([-minv_k, -minv_d], axis=1)], axis=0)


def assemble_linear(model: Hexapod) -> LinearSystem:
    """Assemble `M`, `D`, `K` of the consistent model linearised about rest.

    Valid for both kinematics (they coincide to first order at rest), any stiffness
    law (taken at zero amplitude) and every rod model with a second-order form (its
    `modal_blocks`; the static correction's residual modes follow the retained ones).
    Raises `ValueError` for the printed variant, which has no mass matrix.
    """
    rods, lengths = model.rods, model.rod_lengths
    blocks = model.variant.modal_blocks(rods, lengths)
    g_r, p, xi = blocks.g_top, blocks.frequency, blocks.damping
    n = g_r.shape[-1]
    m_r = rod_mass(rods, lengths)
    c = rods.stiffness.nominal()
    alpha = inverse_jacobian(model.geometry)

    m_platform = block_diag(model.platform.mass * jnp.eye(3), model.platform.inertia)
    m_rod_blocks = []
    for k in range(6):
        top = jnp.concatenate([(m_r[k] / 3 + rods.joint_mass[k])[None], g_r[k]])
        lower = jnp.concatenate([g_r[k][:, None], jnp.eye(n)], axis=1)
        m_rod_blocks.append(jnp.concatenate([top[None, :], lower], axis=0))
    # Reorder each rod's (u_R, q_1..q_N) block into the global (u_R for all, q for all).
    blocks = block_diag(*m_rod_blocks)
    perm = [k * (n + 1) for k in range(6)] + [
        k * (n + 1) + 1 + i for k in range(6) for i in range(n)
    ]
    m_rods = blocks[jnp.array(perm)][:, jnp.array(perm)]
    mass = block_diag(m_platform, m_rods)

    def spring(hinge, rod, modal):
        # Energy ½ hinge (u_R − αX)² + ½ rod u_R² + ½ modal q².
        xx = alpha.T @ (hinge[:, None] * alpha)
        xu = -alpha.T * hinge[None, :]
        uu = jnp.diag(hinge + rod)
        top = jnp.concatenate([xx, xu], axis=1)
        mid = jnp.concatenate([xu.T, uu], axis=1)
        return block_diag(jnp.concatenate([top, mid], axis=0), jnp.diag(modal.reshape(-1)))

    stiffness = spring(rods.hinge_stiffness, c, p * p)
    damping = spring(rods.hinge_damping, rods.drive_damping, 2 * xi * p)
    return LinearSystem(mass, damping, stiffness)
