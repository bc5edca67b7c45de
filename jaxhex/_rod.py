"""Elastic rods with distributed mass: the consistent modal model and paper 000's variant.

All functions act on the six rods at once: per-rod arrays have shape `(6,)`, modal
arrays `(6, N)`.

References: DESIGN.md §3 (consistent modal model, the W1 identity) and §5 (paper 000
eq. 8–12 as printed); paper 000 eq. 2 (`p_i = iπa/l`, `a = √(E/ρ)`) and eq. 4
(`E = C l / s_e`).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._stiffness import AbstractStiffness, LinearStiffness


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

    With `a = √(E/ρ)` and `E = C l/s_e`, `a/l = √(C/(ρ s_e l)) = √(C/m_r)`.
    """
    return mode_numbers(n_modes) * np.pi * jnp.sqrt(stiffness / m_r)[:, None]


def effective_top_mass(
    m_r: Float[Array, "6"], m_j: Float[Array, "6"], n_modes: int
) -> Float[Array, "6"]:
    """Top-end effective mass `m_j + m_r (1/3 − (2/π²) Σ_{i≤N} 1/i²)` (kg), > 0."""
    i = mode_numbers(n_modes)
    return m_j + m_r * (1.0 / 3.0 - 2.0 / np.pi**2 * np.sum(1.0 / i**2))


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


def consistent_rod_rates(
    rods: Rods,
    lengths: Float[Array, "6"],
    state: RodState,
    inputs: RodInputs,
    force: Float[Array, "6"],
) -> RodState:
    """Time derivative of the consistent modal rod model (DESIGN.md §3).

        (m_r/3 + m_j) ü_R + Σ g^R_i q̈_i = −(m_r/6) ü_0 − F(δ) − b_r δ̇ − T
        q̈_i + g^R_i ü_R               = −g^0_i ü_0 − 2 ξ_i p_i q̇_i − p_i² q_i

    with `δ = u_R − u_0 − d`, `F(δ) = C(|δ|) δ` and `p_i` from `E(|δ|)`. The 1+N mass
    matrix is eliminated in closed form (Schur complement on `ü_R`).

    **Arguments:** `force` is the hinge force `T` (N) of each rod.
    """
    n = rods.n_modes
    m_r = rod_mass(rods, lengths)
    elong = state.top - inputs.base - inputs.drive
    elong_rate = state.top_rate - inputs.base_rate - inputs.drive_rate
    c = rods.stiffness.secant(jnp.abs(elong))
    p = modal_frequencies(c, m_r, n)
    g_r, g_0, _ = coupling_constants(m_r, n)

    rhs_top = -(m_r / 6.0) * inputs.base_accel - c * elong - rods.drive_damping * elong_rate - force
    rhs_modal = _modal_forcing(
        rods.modal_damping, p, g_0, state.modal, state.modal_rate, inputs.base_accel
    )
    top_accel = (rhs_top - jnp.sum(g_r * rhs_modal, axis=-1)) / effective_top_mass(
        m_r, rods.joint_mass, n
    )
    modal_accel = rhs_modal - g_r * top_accel[:, None]
    return RodState(state.top_rate, top_accel, state.modal_rate, modal_accel)


def _modal_forcing(xi, p, g_0, modal, modal_rate, base_accel):
    return -g_0 * base_accel[:, None] - 2.0 * xi * p * modal_rate - p * p * modal


def modal_accelerations(
    rods: Rods,
    lengths: Float[Array, "6"],
    modal: Float[Array, "6 n"],
    modal_rate: Float[Array, "6 n"],
    top_accel: Float[Array, "6"],
    base_accel: Float[Array, "6"],
    amplitude: Float[Array, "6"] | None = None,
) -> Float[Array, "6 n"]:
    """`q̈_i = −g^R_i ü_R − g^0_i ü_0 − 2 ξ_i p_i q̇_i − p_i² q_i` with the end
    accelerations prescribed (the second line of the §3 equations; stiffness taken at
    `amplitude`, default zero)."""
    m_r = rod_mass(rods, lengths)
    amplitude = jnp.zeros(6) if amplitude is None else amplitude
    p = modal_frequencies(rods.stiffness.secant(amplitude), m_r, rods.n_modes)
    g_r, g_0, _ = coupling_constants(m_r, rods.n_modes)
    forcing = _modal_forcing(rods.modal_damping, p, g_0, modal, modal_rate, base_accel)
    return forcing - g_r * top_accel[:, None]


def midsection_displacement(
    m_r: Float[Array, "6"],
    base: Float[Array, "6"],
    top: Float[Array, "6"],
    modal: Float[Array, "6 n"],
) -> Float[Array, "6"]:
    """`u_mid = (u_0 + u_R)/2 + Σ_i q_i φ_i(l/2)` (m)."""
    _, _, phi_mid = coupling_constants(m_r, modal.shape[-1])
    return 0.5 * (base + top) + jnp.sum(modal * phi_mid, axis=-1)


# --- The W1 transfer function (paper 000 eq. 6–9) -----------------------------------


def _w1_terms(length, a, xi, n_modes):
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

    `sign = −1` is the corrected form of DESIGN.md §3 (`ω² = −s²`); `sign = +1` is
    paper 000 eq. 9 as printed. `K_1i = 2l²/(π³a²)·sin(iπ/2)/i³`, `T_i = l/(iπa)`.
    """
    k1, tau, xi = _w1_terms(length, wave_speed, modal_damping, n_modes)
    s = jnp.asarray(s)[..., None]
    return 0.5 + sign * jnp.sum(k1 * s**2 / (tau**2 * s**2 + 2 * xi * tau * s + 1), -1)


def w1_continuum(omega: ArrayLike, length: float, wave_speed: float) -> Array:
    """Exact undamped continuum transfer `u_R → u_mid`: `1/(2 cos(ωl/2a))`."""
    return 1.0 / (2.0 * jnp.cos(jnp.asarray(omega) * length / (2.0 * wave_speed)))


# --- Paper 000's structural variant (DESIGN.md §5) ----------------------------------


class PrintedRodState(eqx.Module):
    """State of the realised `1/W1` filters of the printed variant: `z_i`, `ż_i`.

    Each `z_i` obeys `T_i² z̈_i + 2ξ_i T_i ż_i + z_i = K_1i w`, where `w = u/W1(s)` is
    the filter output for the drive disturbance `u`."""

    modal: Float[Array, "6 n"]
    modal_rate: Float[Array, "6 n"]


def _printed_constants(rods: Rods, lengths, amplitude):
    m_r = rod_mass(rods, lengths)
    c = rods.stiffness.secant(amplitude)
    wave_speed = lengths * jnp.sqrt(c / m_r)  # a = l √(C/m_r)
    i = mode_numbers(rods.n_modes)
    k1 = (
        2.0
        * lengths[:, None] ** 2
        / (np.pi**3 * wave_speed[:, None] ** 2)
        * (np.round(np.sin(i * np.pi / 2)) / i**3)
    )
    tau = lengths[:, None] / (i * np.pi * wave_speed[:, None])
    return k1, tau


def printed_rod_outputs(
    rods: Rods,
    lengths: Float[Array, "6"],
    state: PrintedRodState,
    inputs: RodInputs,
    sign: float = 1.0,
):
    """Top-end motion of the printed variant: `u_R = (u − W2 u_0)/W1` (eq. 10).

    With W2 = W1 (symmetry of the fixed–fixed rod) this is `u_R = u/W1 − u_0`.
    The algebraic loop of the realisation is solved in closed form:
    `w (1/2 + σ Σ K/T²) = u + σ Σ (z + 2ξTż)/T²`. The stiffness is taken at the
    amplitude `|u|` of the drive disturbance.

    Returns `(u_R, u̇_R, z̈)`.
    """
    u, u_rate = inputs.drive, inputs.drive_rate
    k1, tau = _printed_constants(rods, lengths, jnp.abs(u))
    xi = rods.modal_damping
    z, zr = state.modal, state.modal_rate
    gain = 0.5 + sign * jnp.sum(k1 / tau**2, axis=-1)
    w = (u + sign * jnp.sum((z + 2 * xi * tau * zr) / tau**2, axis=-1)) / gain
    z_acc = (k1 * w[:, None] - z - 2 * xi * tau * zr) / tau**2
    w_rate = (u_rate + sign * jnp.sum((zr + 2 * xi * tau * z_acc) / tau**2, axis=-1)) / gain
    return w - inputs.base, w_rate - inputs.base_rate, z_acc


def printed_filter_matrix(
    length: float,
    wave_speed: float,
    modal_damping: ArrayLike,
    n_modes: int,
    sign: float = 1.0,
) -> np.ndarray:
    """State matrix of the realised `1/W1` filter (`(z, ż)`, size 2N) for one rod.

    Its eigenvalues are the poles of `1/W1`, i.e. the zeros of `W1`: the filter is
    stable iff they all lie in the left half-plane (DESIGN.md §5).
    """
    k1, tau, xi = (np.asarray(v) for v in _w1_terms(length, wave_speed, modal_damping, n_modes))
    gain = 0.5 + sign * np.sum(k1 / tau**2)
    # w = (σ Σ (z + 2ξTż)/T²)/gain for zero input; z̈ = (K w − z − 2ξTż)/T².
    dw_dz = sign / tau**2 / gain
    dw_dzr = sign * 2 * xi * tau / tau**2 / gain
    n = n_modes
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = (np.outer(k1, dw_dz) - np.eye(n)) / tau[:, None] ** 2
    a[n:, n:] = (np.outer(k1, dw_dzr) - np.diag(2 * xi * tau)) / tau[:, None] ** 2
    return a
