"""Amplitude-dependent rod stiffness in the ODE (docs/model.md, Rod stiffness, paper 000)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex

C_M, C_A, DC_M, DC_A, A_1, A_2 = 0.6e6, 1.5e6, 0.1e6, 0.2e6, 2e-6, 8e-6
HEAVE = 3  # index of the heave-dominated mode among the six platform modes


def _fuzzy(model, smooth=False):
    stiff = jaxhex.FuzzyStiffness(C_M, C_A, DC_M, DC_A, A_1, A_2, smooth=smooth)
    model = eqx.tree_at(lambda m: m.rods.stiffness, model, stiff)
    # Lighter drive damping so the decay lasts many cycles.
    return eqx.tree_at(lambda m: m.rods.drive_damping, model, jnp.full(6, 100.0))


def _platform_mode_frequencies(model, c):
    linear = eqx.tree_at(lambda m: m.rods.stiffness, model, jaxhex.LinearStiffness(c))
    eig = np.linalg.eigvals(np.asarray(jaxhex.assemble_linear(linear).state_matrix()))
    eig = eig[eig.imag > 0]
    return np.sort(np.abs(eig))[:6] / (2 * np.pi)


def test_stiffness_rule():
    s = jaxhex.FuzzyStiffness(C_M, C_A, DC_M, DC_A, A_1, A_2)
    amp = jnp.array([0.0, A_1, 0.5 * (A_1 + A_2), A_2, 1e-3, 1.0])
    c = np.asarray(s.secant(jnp.broadcast_to(amp[:, None], (6, 6))[:, 0]))
    np.testing.assert_allclose(c, [C_M, C_M, 0.5 * (C_M + C_A), C_A, C_A, C_A], rtol=1e-14)
    lo, hi = s.interval(jnp.full(6, 0.0), 0.5)
    np.testing.assert_allclose([lo[0], hi[0]], [C_M - 0.5 * DC_M, C_M + 0.5 * DC_M], rtol=1e-14)
    smooth = jaxhex.FuzzyStiffness(C_M, C_A, DC_M, DC_A, A_1, A_2, smooth=True)
    # Same limits and midpoint; a continuous derivative at the breakpoints.
    np.testing.assert_allclose(np.asarray(smooth.secant(amp[:6])), c, rtol=1e-14)
    dc = jax.vmap(jax.grad(lambda a: smooth.secant(jnp.full(6, a))[0]))
    eps = 1e-12
    left, right = dc(jnp.array([A_1 - eps, A_2 + eps])), dc(jnp.array([A_1 + eps, A_2 - eps]))
    assert np.max(np.abs(np.asarray(left - right))) < 1e-3 * (C_A - C_M) / (A_2 - A_1)


def test_free_decay_frequency_falls_into_the_soft_regime(prototype):
    model = _fuzzy(prototype)
    f_m = _platform_mode_frequencies(model, C_M)[HEAVE]
    f_a = _platform_mode_frequencies(model, C_A)[HEAVE]
    # Heave release from 40 µm: rod elongations start ≈ 25 µm ≫ A_2 and decay below A_1.
    y0 = eqx.tree_at(lambda s: s.platform.position, model.rest_state(), jnp.array([0, 0, 40e-6]))
    ts = jnp.linspace(0.0, 0.6, 12001)
    traj = jaxhex.simulate(model, jaxhex.Excitation(), ts, y0=y0, outputs=("elongation",))
    z, t = np.asarray(traj.X[:, 2]), np.asarray(ts)
    up = np.where((z[:-1] < 0) & (z[1:] >= 0))[0]
    crossings = t[up] - z[up] * (t[up + 1] - t[up]) / (z[up + 1] - z[up])
    freq = 1.0 / np.diff(crossings)
    amplitude = np.abs(np.asarray(traj.elongation)).max(axis=1)
    early, late = freq[:2].mean(), freq[-10:].mean()
    print(
        f"heave mode: linear C_a {f_a:.2f} Hz, C_m {f_m:.2f} Hz; decay: first cycles "
        f"{early:.2f} Hz, last cycles {late:.2f} Hz; |δ| {amplitude[:40].max() * 1e6:.1f} → "
        f"{amplitude[-200:].max() * 1e6:.2f} µm"
    )
    assert amplitude[:40].max() > 2 * A_2 and amplitude[-200:].max() < A_1
    assert abs(early - f_a) / f_a < 0.02  # stiff regime at large amplitude
    assert abs(late - f_m) / f_m < 0.005  # soft regime once |δ| < A_1
    # The frequency falls as the amplitude decays (allowing 0.5 % measurement jitter).
    assert np.all(np.diff(freq) < 0.005 * f_a)
    assert early > 1.3 * late


@pytest.mark.slow
@pytest.mark.parametrize("name", ["C_m", "A_1"])
def test_gradient_through_smooth_fuzzy_stiffness(prototype, name):
    model = _fuzzy(prototype, smooth=True)
    exc = jaxhex.Excitation(jaxhex.impulse(1, 30e-6, 0.5e-3))
    ts = jnp.linspace(0.0, 0.02, 41)

    def loss(log_scale):
        m = eqx.tree_at(
            lambda m: getattr(m.rods.stiffness, name),
            model,
            getattr(model.rods.stiffness, name) * jnp.exp(log_scale),
        )
        x = jaxhex.simulate(m, exc, ts, rtol=1e-12, atol=1e-18).X
        return jnp.sum((x[:, :3] * 1e6) ** 2)

    grad = jax.grad(loss)(0.0)
    h = 1e-3
    f = [float(loss(k * h)) for k in (2, 1, -1, -2)]
    fd = (-f[0] + 8 * f[1] - 8 * f[2] + f[3]) / (12 * h)
    print(f"d loss / d log {name}: AD {float(grad):.8e}, FD {fd:.8e}")
    assert abs(float(grad) - fd) <= 1e-5 * abs(fd)
