"""The modal rod's identity (modal rod ↔ corrected W1 ↔ continuum) and the printed
variant's instability (docs/model.md)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex
from jaxhex._physics._rods._printed import printed_filter_matrix
from jaxhex._physics._rods._rod import Rods, RodState

LENGTH = 0.44  # m
RHO, AREA, C = 7850.0, 3e-4, 1.0e6  # kg/m³, m², N/m


def _rods(n_modes, xi):
    return Rods(RHO, AREA, 0.25, 3e6, 0.0, 0.0, np.full(n_modes, xi), C)


def _wave_speed():
    # a = √(E/ρ) with E = C l / s_e (paper 000 eq. 2, 4).
    return np.sqrt(C * LENGTH / AREA / RHO)


def state_space_transfer(n_modes, xi, omega):
    """u_R → u_mid of the library's modal rod with u_R prescribed, from its matrices."""
    rods = _rods(n_modes, xi)
    lengths = jnp.full(6, LENGTH)
    z = jnp.zeros((6, n_modes))
    zero6 = jnp.zeros(6)
    variant = jaxhex.ConsistentRodModel()
    still = jaxhex.RodInputs(zero6, zero6, zero6, zero6, zero6)

    def accel(q, qd, top_acc):
        state = RodState(zero6, zero6, q, qd)
        return variant.modal_accelerations(rods, lengths, state, top_acc, zero6)[0]

    def mid(top, q):
        return variant.midsection(rods, lengths, RodState(top, zero6, q, z), still)[0]

    a_qq = jax.jacfwd(accel, 0)(z, z, zero6)[:, 0, :]  # rod 0 block
    a_qd = jax.jacfwd(accel, 1)(z, z, zero6)[:, 0, :]
    b = jax.jacfwd(accel, 2)(z, z, zero6)[:, 0]
    c = jax.jacfwd(lambda q: mid(zero6, q))(z)[0]
    d = jax.grad(lambda top: mid(top, z))(zero6)[0]
    n = n_modes
    a = np.block([[np.zeros((n, n)), np.eye(n)], [np.asarray(a_qq), np.asarray(a_qd)]])
    bb = np.concatenate([np.zeros(n), np.asarray(b)])
    cc = np.concatenate([np.asarray(c), np.zeros(n)])
    out = []
    for w in omega:
        s = 1j * w
        # q̈ = A q + b ü_R with ü_R = s² u_R.
        x = np.linalg.solve(s * np.eye(2 * n) - a, bb * s**2)
        out.append(float(d) + cc @ x)
    return np.array(out)


@pytest.mark.parametrize("n_modes", [1, 3, 9, 41])
def test_modal_transfer_equals_corrected_w1(n_modes):
    a = _wave_speed()
    p1 = np.pi * a / LENGTH
    omega = np.linspace(0.01, 5.3, 157) * p1  # below, between and above resonances
    xi = 0.02
    h = state_space_transfer(n_modes, xi, omega)
    w1 = np.asarray(jaxhex.w1_transfer(1j * omega, LENGTH, a, xi, n_modes, sign=-1.0))
    rel = np.max(np.abs(h - w1) / np.abs(w1))
    print(f"N={n_modes}: max |H_state-space − W1_corrected|/|W1| = {rel:.2e}")
    assert rel <= 1e-10
    printed = np.asarray(jaxhex.w1_transfer(1j * omega, LENGTH, a, xi, n_modes, sign=+1.0))
    assert np.max(np.abs(h - printed) / np.abs(w1)) > 1e-2  # the printed sign is different


def test_w1_converges_to_continuum():
    a = _wave_speed()
    p1 = np.pi * a / LENGTH
    omega = np.linspace(0.01, 0.9, 90) * p1  # below the first resonance
    exact = np.asarray(jaxhex.w1_continuum(omega, LENGTH, a))
    errors = {}
    for n in (1, 3, 9, 41):
        h = state_space_transfer(n, 0.0, omega)
        errors[n] = float(np.max(np.abs(h.real - exact) / np.abs(exact)))
    print(
        "max rel. error vs 1/(2cos(ωl/2a)), ω ≤ 0.9 p1:", {k: f"{v:.2e}" for k, v in errors.items()}
    )
    assert errors[1] > errors[3] > errors[9] > errors[41]
    # Σ 1/i³ tail: the truncation error falls like N⁻²; at N = 41 it is below 1e-3.
    assert errors[41] < 1e-3
    assert errors[41] < errors[9] / 10


def test_printed_inverse_w1_stable_corrected_unstable():
    """§5: 1/W1 realised (eq. 10) is stable with the printed '+', not with the correct '−'."""
    a = _wave_speed()
    rows = []
    for n in range(1, 12):
        for xi in (0.001, 0.01):
            printed = np.linalg.eigvals(printed_filter_matrix(LENGTH, a, xi, n, sign=+1.0))
            corrected = np.linalg.eigvals(printed_filter_matrix(LENGTH, a, xi, n, sign=-1.0))
            rows.append((n, xi, printed.real.max(), corrected.real.max()))
            assert printed.real.max() < 0, (n, xi)
            assert corrected.real.max() > 0, (n, xi)
    for n, xi, pr, co in rows[::2]:
        print(f"N={n:2d} ξ={xi}: max Re(pole) printed {pr:+.3e}, corrected {co:+.3e} 1/s")


def test_filter_poles_are_zeros_of_w1():
    # The realisation's eigenvalues are the zeros of W1, except for the even modes:
    # sin(iπ/2) = 0 gives K_1i = 0, so their filters are decoupled and keep the modal
    # poles T_i²s² + 2ξT_i s + 1 = 0 (uncontrollable, not seen by W1).
    a = _wave_speed()
    n, xi = 5, 0.01
    tau = LENGTH / (np.arange(1, n + 1) * np.pi * a)
    even_poles = np.concatenate(
        [np.roots([tau[i] ** 2, 2 * xi * tau[i], 1.0]) for i in range(1, n, 2)]
    )
    for sign in (+1.0, -1.0):
        poles = np.linalg.eigvals(printed_filter_matrix(LENGTH, a, xi, n, sign=sign))
        w = np.abs(np.asarray(jaxhex.w1_transfer(poles, LENGTH, a, xi, n, sign=sign)))
        is_even = np.min(np.abs(poles[:, None] - even_poles[None]), axis=1) < 1e-9 * np.abs(poles)
        assert is_even.sum() == even_poles.size
        assert np.max(w[~is_even]) < 1e-9
