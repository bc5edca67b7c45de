"""Inertial vibration dampers on the platform (paper 001, recommendations).

Paper 001 recommends inertial dampers — a magnetic ball in a fluid-filled cavity held
by permanent magnets — on the platform: `D_xyz` at the centre of mass, `D_ψθφ` on an
arm, three around the perimeter, or six near the hinges. Each is modelled here as a
point mass `m_d` on a three-axis spring-damper (stiffness `k`, damping `c` along the
platform axes) attached at a platform point `r` (platform axes, from the pole).

With `e = Rᵀ (x_d − x_a)` the mass's offset from its attachment point `x_a = p + R r`
in platform axes and `ė = Rᵀ (ẋ_d − ẋ_a − ω × (x_d − x_a))` its rate seen in the
platform, the spring-damper pushes the platform with `f = R (k e + c ė)` (base axes)
and the mass with `−f`. The force acts along lines through the mass: its moment about
the pole is `(R r + x_d − x_a) × f` (the potential `½ eᵀ diag(k) e` rotates with the
platform; this arm makes the system conserve angular momentum). Small-angle kinematics
drops the second-order `(x_d − x_a) × f` and the rotation of the axes.

`DampedHexapod(model, dampers)` is an `AbstractHexapod`: it adds the dampers' states to
a `Hexapod` and simulates (and differentiates) like one; the dampers' wrench reaches the
platform through `Hexapod.rates`'s external-wrench hook.

`den_hartog` and `tmd_receptance` give the classical tuned-mass-damper optimum of an
undamped single-mode primary for comparison (the papers give no damper model; these
are textbook results, J. P. Den Hartog, *Mechanical Vibrations*, 1956, §3.3).

Reference: paper 001 (S. V. Strutynsky, "Defining the dynamic accuracy of positioning
of spatial drive systems through consistent analysis of processes of different range of
performance", 2018), its recommendations on inertial dampers.
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax.numpy as jnp
from jax.scipy.linalg import block_diag
from jaxtyping import Array, ArrayLike, Float

from ._excitation import Excitation
from ._linear import LinearSystem, assemble_linear
from ._model import AbstractHexapod, Hexapod, State
from ._platform import rotation_matrix, twist


class InertialDamper(eqx.Module):
    """One inertial damper.

    **Arguments:**

    - `mass`: `m_d` (kg), > 0.
    - `position`: attachment point `r` in platform axes, from the pole (m), shape `(3,)`.
    - `stiffness`: `k` along the platform axes (N/m), shape `(3,)` (a scalar broadcasts).
    - `damping`: `c` along the platform axes (N·s/m), shape `(3,)` (a scalar broadcasts).
    """

    mass: Float[Array, ""]
    position: Float[Array, "3"]
    stiffness: Float[Array, "3"]
    damping: Float[Array, "3"]

    def __init__(self, mass: ArrayLike, position: ArrayLike, stiffness, damping):
        self.mass = jnp.asarray(mass, dtype=float)
        self.position = jnp.asarray(position, dtype=float)
        self.stiffness = jnp.broadcast_to(jnp.asarray(stiffness, dtype=float), (3,))
        self.damping = jnp.broadcast_to(jnp.asarray(damping, dtype=float), (3,))

    def __check_init__(self):
        if self.mass.shape != ():
            raise ValueError(f"InertialDamper: mass must be a scalar, got shape {self.mass.shape}")
        if self.position.shape != (3,):
            raise ValueError(
                f"InertialDamper: position must have shape (3,), got {self.position.shape}"
            )


class DamperState(eqx.Module):
    """Displacement `u_d` of each damper mass from its rest position (m) and its
    velocity (m/s), base axes, shape `(n_dampers, 3)`."""

    displacement: Float[Array, "k 3"]
    velocity: Float[Array, "k 3"]


class DampedState(eqx.Module):
    """State of a `DampedHexapod`: the hexapod's `State` and the dampers'."""

    hexapod: State
    dampers: DamperState


class DampedHexapod(AbstractHexapod):
    """A `Hexapod` with inertial dampers on its platform.

    **Arguments:**

    - `model`: the `Hexapod` (any kinematics; rod variant `"consistent"` or
      `"static_correction"` for `assemble_linear_damped`).
    - `dampers`: a sequence of `InertialDamper` (at least one). Stored stacked: `mass`
      `(k,)`, `position`, `stiffness`, `damping` `(k, 3)` — array leaves to tune.
    """

    model: Hexapod
    mass: Float[Array, " k"]
    position: Float[Array, "k 3"]
    stiffness: Float[Array, "k 3"]
    damping: Float[Array, "k 3"]

    def __init__(self, model: Hexapod, dampers: Sequence[InertialDamper]):
        dampers = list(dampers)
        if not dampers:
            raise ValueError("DampedHexapod: give at least one InertialDamper")
        for d in dampers:
            if not isinstance(d, InertialDamper):
                raise ValueError(f"DampedHexapod: expected InertialDamper, got {type(d).__name__}")
        self.model = model
        self.mass = jnp.stack([d.mass for d in dampers])
        self.position = jnp.stack([d.position for d in dampers])
        self.stiffness = jnp.stack([d.stiffness for d in dampers])
        self.damping = jnp.stack([d.damping for d in dampers])

    @property
    def kinematics(self) -> str:
        return self.model.kinematics

    @property
    def variant(self):
        """The rod model of the hexapod (an `AbstractRodModel`)."""
        return self.model.variant

    @property
    def n_modes(self) -> int:
        return self.model.n_modes

    @property
    def n_dampers(self) -> int:
        return self.mass.shape[0]

    def rest_state(self) -> DampedState:
        zero = jnp.zeros((self.n_dampers, 3))
        return DampedState(self.model.rest_state(), DamperState(zero, zero))

    def damper_forces(self, state: DampedState):
        """`(f, moment)` on the platform from all dampers, and `f_k` per damper.

        `f` (N) in base axes; `moment` (N·m) about the pole, in base axes (small angles)
        or platform axes (finite rotations), as `platform_rates` takes them.
        """
        kin = self.model.kinematics
        plat, dmp = state.hexapod.platform, state.dampers
        rot = rotation_matrix(plat, kin)
        vel = twist(plat, kin)
        arm = self.position @ rot.T  # R r_k, base axes
        if kin == "linear":
            att = plat.position + jnp.cross(plat.attitude, self.position)
        else:
            att = plat.position + arm - self.position
        att_rate = vel[:3] + jnp.cross(vel[3:], arm)
        offset = dmp.displacement - att
        offset_rate = dmp.velocity - att_rate
        if kin != "linear":
            offset_rate = offset_rate - jnp.cross(vel[3:], offset)
        e, e_rate = offset @ rot, offset_rate @ rot  # Rᵀ(·), per damper
        f_body = self.stiffness * e + self.damping * e_rate
        f = f_body @ rot.T
        if kin == "linear":
            moment = jnp.sum(jnp.cross(self.position, f), axis=0)
        else:
            moment = jnp.sum(jnp.cross(self.position + e, f_body), axis=0)
        return jnp.sum(f, axis=0), moment, f

    def vector_field(self, t, state: DampedState, excitation: Excitation) -> DampedState:
        """`dy/dt` of the hexapod with dampers at time `t` (s)."""
        force, moment, f = self.damper_forces(state)
        d_hex = self.model.rates(t, state.hexapod, excitation, external=(force, moment))
        d_dampers = DamperState(state.dampers.velocity, -f / self.mass[:, None])
        return DampedState(d_hex, d_dampers)

    def pose(self, state: DampedState) -> Float[Array, "6"]:
        return self.model.pose(state.hexapod)

    def outputs(self, t, state: DampedState, excitation: Excitation) -> dict[str, Array]:
        """The hexapod's outputs (`Hexapod.outputs`)."""
        return self.model.outputs(t, state.hexapod, excitation)


def attachment_matrix(position: Float[Array, "3"]) -> Float[Array, "3 6"]:
    """`S` with `u_a = S X` to first order: `[I, −[r]×]` (θ × r = −r × θ)."""
    x, y, z = position
    skew = jnp.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return jnp.concatenate([jnp.eye(3), -skew], axis=1)


def assemble_linear_damped(damped: DampedHexapod) -> LinearSystem:
    """`M`, `D`, `K` of the hexapod with dampers, linearised about rest.

    Coordinates: those of `assemble_linear(damped.model)`, then the damper mass
    displacements `u_d` (3 per damper, base axes). Each damper adds the energy
    `½ Σ_j k_j (u_d − S X)_j²` (and the same form in `c` for the dissipation).
    """
    base = assemble_linear(damped.model)
    n = base.M.shape[0]
    k = damped.n_dampers
    s = jnp.stack([attachment_matrix(r) for r in damped.position])  # (k, 3, 6)
    # Selection of X among the hexapod's coordinates (X comes first).
    pick = jnp.zeros((6, n)).at[:, :6].set(jnp.eye(6))

    def coupling(diag):
        """Block matrix of `½ Σ (u_d − S X)ᵀ diag (u_d − S X)` over all dampers."""
        a = jnp.einsum("kij,ki->kij", s, diag)  # diag(k) S per damper, (k, 3, 6)
        xx = pick.T @ jnp.einsum("kia,kib->ab", s, a) @ pick
        xu = -jnp.concatenate([pick.T @ a[i].T for i in range(k)], axis=1)
        uu = jnp.diag(diag.reshape(-1))
        top = jnp.concatenate([xx, xu], axis=1)
        return jnp.concatenate([top, jnp.concatenate([xu.T, uu], axis=1)], axis=0)

    mass = block_diag(base.M, jnp.diag(jnp.repeat(damped.mass, 3)))
    stiff = block_diag(base.K, jnp.zeros((3 * k, 3 * k))) + coupling(damped.stiffness)
    damp = block_diag(base.D, jnp.zeros((3 * k, 3 * k))) + coupling(damped.damping)
    return LinearSystem(mass, damp, stiff)


# --- the classical tuned mass damper -------------------------------------------------


def den_hartog(mass_ratio: ArrayLike) -> tuple[Array, Array]:
    """Den Hartog's tuning for an undamped primary under a harmonic force.

    Returns `(f_opt, ξ_opt)`: `f = ω_d/ω_1 = 1/(1 + μ)` (equal fixed-point heights) and
    `ξ = c/(2 m_d ω_1) = √(3μ/(8(1 + μ)³))` (flat response at the fixed points, averaged),
    with `ω_1` the primary's natural frequency and `μ = m_d/m_1`.
    """
    mu = jnp.asarray(mass_ratio, dtype=float)
    return 1.0 / (1.0 + mu), jnp.sqrt(3.0 * mu / (8.0 * (1.0 + mu) ** 3))


def tmd_receptance(mass_ratio, tuning, damping_ratio, frequency_ratio) -> Array:
    """`|x_1| k_1/F` of an undamped primary (m_1, k_1) with a damper (μ m_1, f, ξ).

    `tuning` `f = ω_d/ω_1`, `damping_ratio` `ξ = c/(2 m_d ω_1)` (Den Hartog's
    normalisation), `frequency_ratio` `g = ω/ω_1` (any shape).
    """
    mu, f, xi = (jnp.asarray(v, dtype=float) for v in (mass_ratio, tuning, damping_ratio))
    g = jnp.asarray(frequency_ratio, dtype=float)
    num = (f**2 - g**2) + 2j * xi * g
    den = (1 - g**2) * (f**2 - g**2) - mu * f**2 * g**2 + 2j * xi * g * (1 - g**2 - mu * g**2)
    return jnp.abs(num / den)
