"""Elastic rods with distributed mass: their parameters, state and modal constants.

The rod models that use these (how the rods move) are classes in `_rod_models.py`,
`_static_correction.py` and `_printed.py`. All functions act on the six rods at once:
per-rod arrays have shape `(6,)`, modal arrays `(6, N)`.

References: paper 000 (Strutynsky et al., "Dynamic characteristics of a mobile robot
manipulator built on the basis of a mechanism with parallel kinematic couplings")
eq. 2 (`p_i = iπa/l`, `a = √(E/ρ)`), eq. 4 (`E = C l / s_e`), eq. 6–9 (the transfer
`W1`, with the sign of eq. 9's sum corrected: `s = jω` gives `ω² = −s²`) and eq. 11
(the hinge force).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ..._base._validation import check_rods
from .._stiffness import AbstractStiffness, LinearStiffness


class Rods(eqx.Module):
    """Physical parameters of the six rods and their hinges and drives.

    **Arguments** (each broadcast to shape `(6,)`, one value per rod):

    - `density`: equivalent density `ρ` (kg/m³).
    - `area`: equivalent cross-section `s_e` (m²).
    - `joint_mass`: mass `m_j` of the top hinge (kg).
    - `hinge_stiffness`, `hinge_damping`: `c_h` (N/m), `h_h` (N·s/m) of the spring-damper
      joining the rod's top end to the platform joint (paper 000 eq. 11).
    - `drive_damping`: `b_r` (N·s/m), acting on the rod elongation rate.
    - `modal_damping`: `ξ_i`, shape `(N,)` or `(6, N)`; N (the number of modes) is
      taken from its last axis.
    - `stiffness`: an `AbstractStiffness` (`LinearStiffness` or `FuzzyStiffness`), or an
      array of linear stiffnesses `C` (N/m).
    """

    density: Float[Array, "6"]
    area: Float[Array, "6"]
    joint_mass: Float[Array, "6"]
    hinge_stiffness: Float[Array, "6"]
    hinge_damping: Float[Array, "6"]
    drive_damping: Float[Array, "6"]
    modal_damping: Float[Array, "6 n_modes"]
    stiffness: AbstractStiffness

    def __init__(
        self,
        density,
        area,
        joint_mass,
        hinge_stiffness,
        hinge_damping,
        drive_damping,
        modal_damping,
        stiffness,
    ):
        def vec(x):
            return jnp.broadcast_to(jnp.asarray(x, dtype=float), (6,))

        self.density = vec(density)
        self.area = vec(area)
        self.joint_mass = vec(joint_mass)
        self.hinge_stiffness = vec(hinge_stiffness)
        self.hinge_damping = vec(hinge_damping)
        self.drive_damping = vec(drive_damping)
        xi = jnp.asarray(modal_damping, dtype=float)
        xi = jnp.atleast_1d(xi)
        self.modal_damping = jnp.broadcast_to(xi, (6, xi.shape[-1]))
        if not isinstance(stiffness, AbstractStiffness):
            stiffness = LinearStiffness(stiffness)
        self.stiffness = stiffness

    def __check_init__(self):
        check_rods(self)

    @property
    def n_modes(self) -> int:
        """Number of retained modes N per rod (static: an array shape)."""
        return self.modal_damping.shape[-1]


def rod_mass(rods: Rods, lengths: Float[Array, "6"]) -> Float[Array, "6"]:
    """Rod mass `m_r = ρ s_e l` (kg)."""
    return rods.density * rods.area * lengths


def mode_numbers(n_modes: int) -> np.ndarray:
    """`i = 1…N` as a float array (static)."""
    return np.arange(1, n_modes + 1, dtype=float)


def coupling_constants(
    m_r: Float[Array, "6"], n_modes: int
) -> tuple[Float[Array, "6 n"], Float[Array, "6 n"], Float[Array, "6 n"]]:
    """Modal coupling constants of the fixed–fixed rod modes.

    Returns `(g_R, g_0, φ_mid)`: `g^R_i = √(2 m_r)(−1)^{i+1}/(iπ)`,
    `g^0_i = √(2 m_r)/(iπ)` (√kg·m/m) and the mode shapes at the midsection
    `φ_i(l/2) = √(2/m_r) sin(iπ/2)` (1/√kg).
    """
    i = mode_numbers(n_modes)
    root = jnp.sqrt(2.0 * m_r)[:, None]
    g_r = root * ((-1.0) ** (i + 1) / (i * np.pi))
    g_0 = root / (i * np.pi)
    phi_mid = jnp.sqrt(2.0 / m_r)[:, None] * np.round(np.sin(i * np.pi / 2))
    return g_r, g_0, phi_mid


def modal_frequencies(
    stiffness: Float[Array, "6"], m_r: Float[Array, "6"], n_modes: int
) -> Float[Array, "6 n"]:
    """Fixed–fixed natural frequencies `p_i = iπa/l = iπ √(C/m_r)` (rad/s).

    With `a = √(E/ρ)` and `E = C l/s_e`, `a/l = √(C/(ρ s_e l)) = √(C/m_r)`; the
    stiffness `C` may be the secant stiffness at the current amplitude.
    """
    return mode_numbers(n_modes) * np.pi * jnp.sqrt(stiffness / m_r)[:, None]


def stiffness_from_modulus(
    modulus: Float[ArrayLike, "..."],
    lengths: Float[ArrayLike, "..."],
    area: Float[ArrayLike, "..."],
) -> Float[Array, "..."]:
    """Rod stiffness `C = E s_e / l` (N/m) from the equivalent modulus `E` (Pa), the rod
    length `l` (m) and the equivalent cross-section `s_e` (m²) (paper 000 eq. 4)."""
    return jnp.asarray(modulus) * jnp.asarray(area) / jnp.asarray(lengths)


def modulus_from_stiffness(
    stiffness: Float[ArrayLike, "..."],
    lengths: Float[ArrayLike, "..."],
    area: Float[ArrayLike, "..."],
) -> Float[Array, "..."]:
    """Equivalent modulus `E = C l / s_e` (Pa) from the rod stiffness `C` (N/m)."""
    return jnp.asarray(stiffness) * jnp.asarray(lengths) / jnp.asarray(area)


class RodState(eqx.Module):
    """State of the six consistent-model rods.

    `top`: top-end axial displacement `u_R` (m); `top_rate`: `u̇_R` (m/s);
    `modal`: modal coordinates `q_i` (√kg·m); `modal_rate`: `q̇_i`.
    """

    top: Float[Array, "6"]
    top_rate: Float[Array, "6"]
    modal: Float[Array, "6 n"]
    modal_rate: Float[Array, "6 n"]


class RodInputs(eqx.Module):
    """Rod inputs at one instant: drive length change `d`, `ḋ` and base-end motion
    `u_0`, `u̇_0`, `ü_0` (m, m/s, m/s²), each shape `(6,)`."""

    drive: Float[Array, "6"]
    drive_rate: Float[Array, "6"]
    base: Float[Array, "6"]
    base_rate: Float[Array, "6"]
    base_accel: Float[Array, "6"]


def hinge_force(
    rods: Rods,
    top: Float[Array, "6"],
    top_rate: Float[Array, "6"],
    eta: Float[Array, "6"],
    eta_rate: Float[Array, "6"],
) -> Float[Array, "6"]:
    """Hinge force `T = c_h (u_R − η) + h_h (u̇_R − η̇)` (N), positive pushes the
    platform along the rod axis (paper 000 eq. 11)."""
    return rods.hinge_stiffness * (top - eta) + rods.hinge_damping * (top_rate - eta_rate)


# --- The W1 transfer function (paper 000 eq. 6–9) -----------------------------------


def w1_terms(length, a, xi, n_modes):
    """`(K_1i, T_i, ξ_i)` of the modal sum of `W1` (paper 000 eq. 9), shape `(N,)`:
    `K_1i = 2l²/(π³a²)·sin(iπ/2)/i³` (s²), `T_i = l/(iπa) = 1/p_i` (s)."""
    i = mode_numbers(n_modes)
    k1 = 2.0 * length**2 / (np.pi**3 * a**2) * np.round(np.sin(i * np.pi / 2)) / i**3
    tau = length / (i * np.pi * a)  # T_i = 1/p_i
    return k1, tau, jnp.broadcast_to(xi, (n_modes,))


def w1_transfer(
    s: ArrayLike,
    length: float,
    wave_speed: float,
    modal_damping: ArrayLike,
    n_modes: int,
    *,
    sign: float = -1.0,
) -> Array:
    """`W1(s) = 1/2 + sign · Σ_i K_1i s² / (T_i² s² + 2 ξ_i T_i s + 1)`.

    `sign = −1` is the corrected form (`ω² = −s²`, docs/model.md); `sign = +1` is
    paper 000 eq. 9 as printed. `K_1i = 2l²/(π³a²)·sin(iπ/2)/i³`, `T_i = l/(iπa)`.
    """
    k1, tau, xi = w1_terms(length, wave_speed, modal_damping, n_modes)
    s = jnp.asarray(s)[..., None]
    return 0.5 + sign * jnp.sum(k1 * s**2 / (tau**2 * s**2 + 2 * xi * tau * s + 1), -1)


def w1_continuum(omega: ArrayLike, length: float, wave_speed: float) -> Array:
    """Exact undamped continuum transfer `u_R → u_mid`: `1/(2 cos(ωl/2a))`."""
    return 1.0 / (2.0 * jnp.cos(jnp.asarray(omega) * length / (2.0 * wave_speed)))
