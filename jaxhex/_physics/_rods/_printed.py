"""Paper 000's structural variant of the rod, as printed (eq. 8–12).

The drive disturbance `u` is applied at the rod's midsection and the top end follows
from eq. 10, `u_R = (u − W2 u_0)/W1`, with `W1` the rod's transfer `u_R → u_mid`
(eq. 9) realised as a filter; the hinge reaction is eq. 11. Kept so the paper's own
model can be run beside the consistent one. With eq. 9's printed `+` sign the filter
`1/W1` is stable for every N; with the corrected sign the truncated `W1` has zeros in
the right half-plane (tested for N = 1…11), so eq. 10 cannot be realised stably —
the reason `ConsistentRodModel` is the default.
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._rod import RodInputs, Rods, mode_numbers, rod_mass, w1_terms
from ._rod_models import AbstractRodModel, register_rod_model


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
    stable iff they all lie in the left half-plane (module docstring).
    """
    k1, tau, xi = (np.asarray(v) for v in w1_terms(length, wave_speed, modal_damping, n_modes))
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


@register_rod_model
class PrintedRodModel(AbstractRodModel):
    """Paper 000's variant as printed (this module's docstring): state
    `PrintedRodState`, the `1/W1` filter of each rod driven by the drive disturbance
    `u = d`; the stiffness is taken at the amplitude `|u|`. It has no second-order form
    (`modal_blocks` raises `ValueError`); its midsection displacement is `u` itself."""

    name: ClassVar[str] = "printed"

    def n_coordinates(self, n_modes: int) -> int:
        return int(n_modes)

    def rest_state(self, rods: Rods) -> PrintedRodState:
        zero = jnp.zeros((6, rods.n_modes))
        return PrintedRodState(zero, zero)

    def top_motion(self, rods, lengths, state: PrintedRodState, inputs: RodInputs):
        top, top_rate, _ = printed_rod_outputs(rods, lengths, state, inputs)
        return top, top_rate

    def rates(self, rods, lengths, state: PrintedRodState, inputs, force) -> PrintedRodState:
        # The hinge force does not act back on the filter: eq. 10 imposes u_R.
        _, _, accel = printed_rod_outputs(rods, lengths, state, inputs)
        return PrintedRodState(state.modal_rate, accel)

    def midsection(self, rods, lengths, state, inputs) -> Float[Array, "6"]:
        return inputs.drive
