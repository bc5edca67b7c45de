"""Excitation signals: values and exact time derivatives against closed forms, the
natural cubic spline of sampled signals against its error bounds and SciPy, PyTree
behaviour under vmap and grad, and building signals from TOML-like tables."""

import re

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from scipy.interpolate import CubicSpline  # noqa: E402

import jaxhex  # noqa: E402

RTOL = 1e-12


# Signals are PyTrees, so one jitted function serves every signal of a type and shape
# (compiled once, instead of dispatching each operation eagerly).
_derivs_jit = jax.jit(lambda signal, times: jax.vmap(signal.derivatives)(times))
_at_jit = jax.jit(lambda signal, t: signal.derivatives(t))


def derivs(signal, times):
    """`(value, rate, accel)` of `signal` at each time, as NumPy arrays `(n, 6)`."""
    v, r, a = _derivs_jit(signal, jnp.asarray(times, dtype=float))
    return np.asarray(v), np.asarray(r), np.asarray(a)


def at(signal, t):
    """`(value, rate, accel)` of `signal` at one time, as NumPy arrays `(6,)`."""
    return tuple(np.asarray(x) for x in _at_jit(signal, jnp.asarray(t, dtype=float)))


# --------------------------------------------------------------------------------------
# HalfSine / impulse
# --------------------------------------------------------------------------------------

A, TAU, T0 = 10e-6, 0.5e-3, 2e-3  # m, s, s


@pytest.mark.parametrize("rod", [1, 3, 6])
def test_impulse_value(rod):
    sig = jaxhex.impulse(rod, A, TAU, start=T0)
    assert isinstance(sig, jaxhex.HalfSine)
    expected = np.zeros(6)
    expected[rod - 1] = A
    np.testing.assert_allclose(np.asarray(sig(T0 + TAU / 2)), expected, rtol=1e-15, atol=0)
    # Only the named rod moves, at any time inside the pulse.
    inside, _, _ = derivs(sig, np.linspace(T0, T0 + TAU, 17))
    others = np.delete(inside, rod - 1, axis=1)
    np.testing.assert_array_equal(others, 0.0)
    assert np.all(inside[1:-1, rod - 1] > 0)
    # Zero outside the pulse.
    outside = np.array([0.0, T0 - 1e-9, T0 - TAU, T0 + TAU + 1e-9, T0 + 2 * TAU, 1.0])
    np.testing.assert_array_equal(derivs(sig, outside)[0], 0.0)


def test_impulse_is_continuous_at_its_ends():
    sig = jaxhex.impulse(2, A, TAU, start=T0)
    for t in (T0, T0 + TAU):
        assert abs(float(sig(t)[1])) <= 1e-15 * A


def test_half_sine_derivatives_are_analytic():
    amp = np.array([1.0, -2.0, 3e-6, 0.5, 4.0, 1e-5])
    start = np.array([0.0, 1e-3, 2e-3, 3e-3, 0.5e-3, 1.5e-3])
    dur = np.array([1e-3, 2e-3, 0.5e-3, 4e-3, 1e-3, 3e-3])
    sig = jaxhex.HalfSine(amp, start, dur)
    # The pulses do not overlap in time, so sample each rod strictly inside its own.
    frac = np.linspace(0.01, 0.99, 23)
    for k in range(6):
        t = start[k] + frac * dur[k]
        v, r, a = derivs(sig, t)
        w = np.pi / dur[k]
        phase = w * (t - start[k])
        np.testing.assert_allclose(v[:, k], amp[k] * np.sin(phase), rtol=RTOL, atol=0)
        # cos vanishes at the centre: compare relative to the peak rate A π/τ.
        np.testing.assert_allclose(
            r[:, k], amp[k] * w * np.cos(phase), rtol=RTOL, atol=RTOL * abs(amp[k]) * w
        )
        np.testing.assert_allclose(a[:, k], -amp[k] * w**2 * np.sin(phase), rtol=RTOL, atol=0)


def test_half_sine_derivatives_vanish_outside():
    sig = jaxhex.impulse(4, A, TAU, start=T0)
    for t in (0.0, T0 - 1e-6, T0 + TAU + 1e-6):
        for d in at(sig, t):
            np.testing.assert_array_equal(d, 0.0)


def test_half_sine_breakpoints():
    sig = jaxhex.impulse(5, A, TAU, start=T0)
    bp = np.asarray(sig.breakpoints())
    assert np.any(np.isclose(bp, T0, rtol=0, atol=1e-18))
    assert np.any(np.isclose(bp, T0 + TAU, rtol=0, atol=1e-18))
    starts = np.array([0.0, 1e-3, 2e-3, 3e-3, 4e-3, 5e-3])
    bp = set(np.asarray(jaxhex.HalfSine(1.0, starts, 1e-4).breakpoints()).tolist())
    assert set(starts.tolist()) <= bp
    assert set((starts + 1e-4).tolist()) <= bp


@pytest.mark.parametrize("rod", [0, 7, -1, 2.0, "1"])
def test_impulse_rejects_bad_rod(rod):
    with pytest.raises(ValueError, match="rod"):
        jaxhex.impulse(rod, A, TAU)


# --------------------------------------------------------------------------------------
# packet
# --------------------------------------------------------------------------------------


def test_packet_starts_are_staggered():
    start, spacing = 5e-3, 20e-3
    sig = jaxhex.packet(A, TAU, spacing, start=start)
    for j in range(1, 7):  # rod j starts at start + (j − 1)·spacing (paper 000 Fig. 11)
        t_j = start + (j - 1) * spacing
        assert float(sig.start[j - 1]) == pytest.approx(t_j, rel=1e-15)
        expected = np.zeros(6)
        expected[j - 1] = A
        np.testing.assert_allclose(np.asarray(sig(t_j + TAU / 2)), expected, rtol=1e-15, atol=0)
        np.testing.assert_array_equal(np.asarray(sig(t_j - 1e-6)), 0.0)
    np.testing.assert_array_equal(np.asarray(sig.amplitude), np.full(6, A))
    np.testing.assert_array_equal(np.asarray(sig.duration), np.full(6, TAU))
    bp = np.asarray(sig.breakpoints())
    for j in range(6):
        assert np.any(np.isclose(bp, start + j * spacing, rtol=1e-15, atol=0))


def test_packet_over_some_rods():
    sig = jaxhex.packet(A, TAU, 10e-3, start=1e-3, rods=(4, 2))
    np.testing.assert_array_equal(np.asarray(sig.amplitude), [0, A, 0, A, 0, 0])
    assert float(sig.start[3]) == pytest.approx(1e-3)  # first listed rod first
    assert float(sig.start[1]) == pytest.approx(11e-3)
    values, _, _ = derivs(sig, np.linspace(0.0, 30e-3, 301))
    np.testing.assert_array_equal(values[:, [0, 2, 4, 5]], 0.0)


def test_packet_rejects_repeated_rod():
    # A rod listed twice cannot carry two pulses (one start per rod): building
    # silently doubles its amplitude and keeps only the later start.
    with pytest.raises(ValueError, match="rod"):
        jaxhex.packet(A, TAU, 10e-3, rods=(1, 2, 1))


# --------------------------------------------------------------------------------------
# Harmonic
# --------------------------------------------------------------------------------------


def test_harmonic_value_and_derivatives():
    amp = np.array([1e-6, 2e-6, -1e-6, 0.5e-6, 3e-6, 1.5e-6])
    omega = 2 * np.pi * np.array([50.0, 120.0, 7.0, 1000.0, 333.0, 2e3])
    psi = np.array([0.0, 0.3, -1.2, np.pi / 2, 2.5, 6.0])
    sig = jaxhex.Harmonic(amp, omega, psi)
    t = np.linspace(0.0, 0.05, 101)
    v, r, a = derivs(sig, t)
    arg = omega * t[:, None] + psi
    # Relative to each rod's amplitude of value (A), rate (A ω) and acceleration (A ω²).
    np.testing.assert_allclose(v / amp, np.sin(arg), rtol=0, atol=RTOL)
    np.testing.assert_allclose(r / (amp * omega), np.cos(arg), rtol=0, atol=RTOL)
    np.testing.assert_allclose(a / (amp * omega**2), -np.sin(arg), rtol=0, atol=RTOL)


def test_harmonic_broadcasts_and_defaults_phase():
    sig = jaxhex.Harmonic(2e-6, 100.0)
    np.testing.assert_array_equal(np.asarray(sig.phase), np.zeros(6))
    np.testing.assert_allclose(np.asarray(sig(0.01)), np.full(6, 2e-6 * np.sin(1.0)), rtol=1e-15)


# --------------------------------------------------------------------------------------
# Step
# --------------------------------------------------------------------------------------


def test_ideal_step():
    sig = jaxhex.Step(A, start=T0)
    for t in (0.0, T0 - 1e-12, T0 - 1e-3):
        np.testing.assert_array_equal(np.asarray(sig(t)), 0.0)
    for t in (T0, T0 + 1e-12, T0 + 1.0):
        np.testing.assert_array_equal(np.asarray(sig(t)), np.full(6, A))
    for t in (T0 - 1e-6, T0 + 1e-6):
        _, r, a = at(sig, t)
        np.testing.assert_array_equal(r, 0.0)
        np.testing.assert_array_equal(a, 0.0)
    assert np.any(np.asarray(sig.breakpoints()) == T0)


def test_ramped_step():
    rise = 1e-3
    amp = np.array([A, 0.0, -A, 2 * A, A, A])
    sig = jaxhex.Step(amp, start=T0, rise_time=rise)
    np.testing.assert_array_equal(np.asarray(sig(T0 - 1e-6)), 0.0)
    np.testing.assert_allclose(np.asarray(sig(T0 + rise + 1e-6)), amp, rtol=1e-15)
    np.testing.assert_allclose(np.asarray(sig(T0 + rise / 2)), amp / 2, rtol=1e-14)
    # Continuous at both ends.
    scale = np.max(np.abs(amp))
    for t_end, level in ((T0, 0.0), (T0 + rise, 1.0)):
        for dt in (-1e-12, 0.0, 1e-12):
            np.testing.assert_allclose(
                np.asarray(sig(t_end + dt)), level * amp, rtol=0, atol=1e-8 * scale
            )
    # Derivative zero at both ends (a raised-cosine ramp), from either side.
    peak_rate = np.pi / (2 * rise) * scale
    for t in (T0, T0 + rise, T0 - 1e-9, T0 + rise + 1e-9):
        _, r, _ = at(sig, t)
        np.testing.assert_allclose(r, 0.0, rtol=0, atol=1e-12 * peak_rate)
    # Inside: the analytic ramp A (1 − cos(π s))/2.
    t = T0 + rise * np.linspace(0.02, 0.98, 25)
    v, r, a = derivs(sig, t)
    s = (t[:, None] - T0) / rise
    w = np.pi / rise
    np.testing.assert_allclose(v, amp * 0.5 * (1 - np.cos(np.pi * s)), rtol=0, atol=1e-14 * scale)
    np.testing.assert_allclose(r, amp * 0.5 * w * np.sin(np.pi * s), rtol=0, atol=RTOL * peak_rate)
    np.testing.assert_allclose(
        a, amp * 0.5 * w**2 * np.cos(np.pi * s), rtol=0, atol=RTOL * scale * w**2
    )
    bp = np.asarray(sig.breakpoints())
    assert np.any(np.isclose(bp, T0)) and np.any(np.isclose(bp, T0 + rise))


# --------------------------------------------------------------------------------------
# Sampled: a natural cubic spline
# --------------------------------------------------------------------------------------

H = 0.5e-3  # s: the sensor's sampling interval (experiments/README.md)
OMEGA = 2 * np.pi * 20.0  # rad/s
GAINS = np.linspace(1.0, 2.0, 6)  # a different amplitude per rod
FIRST = 1.3e-3  # first sample off a zero of f'' so the natural ends are really wrong


def smooth(t):
    """`f = g sin(ω t)` per rod, and its first two derivatives; `‖f⁗‖ = g_max ω⁴`."""
    arg = OMEGA * np.asarray(t)[:, None]
    return (
        GAINS * np.sin(arg),
        GAINS * OMEGA * np.cos(arg),
        -GAINS * OMEGA**2 * np.sin(arg),
    )


def sampled(h=H, n=121):
    times = FIRST + h * np.arange(n)
    values, _, _ = smooth(times)
    return times, values, jaxhex.Sampled(times, values)


def interior(times, skip=20, per_interval=16):
    """Query points between the knots, `skip` intervals away from either end."""
    left = times[skip : -skip - 1]
    frac = (np.arange(per_interval) + 0.5) / per_interval
    return (left[:, None] + frac * np.diff(times)[skip:-skip][:, None]).ravel()


def spline_errors(h):
    times, _, sig = sampled(h, n=int(round(0.06 / h)) + 1)
    t = interior(times)
    got, want = derivs(sig, t), smooth(t)
    return [np.max(np.abs(g - w)) for g, w in zip(got, want)]


def test_sampled_matches_smooth_function_between_samples():
    # Error bounds of the complete cubic spline (Hall & Meyer 1976), with ‖f⁗‖∞ = g ω⁴:
    # value 5/384 h⁴‖f⁗‖, first derivative 1/24 h³‖f⁗‖, second 3/8 h²‖f⁗‖. The natural
    # spline's wrong end curvature (M = 0 where f'' ≠ 0) decays by 2 − √3 ≈ 0.27 per
    # knot; 20 knots in that is a factor 4e-12, far below these bounds. Measured here:
    # 8.1e-8, 5.0e-4 m/s, 10.4 m/s² — each about a fifth of its bound.
    f4 = GAINS.max() * OMEGA**4
    bounds = [5 / 384 * H**4 * f4, H**3 / 24 * f4, 3 / 8 * H**2 * f4]
    errors = spline_errors(H)
    for name, err, bound in zip(("value", "first", "second"), errors, bounds):
        assert err <= bound, f"{name}: error {err:.3g} > bound {bound:.3g}"
        assert err >= 0.05 * bound, f"{name}: error {err:.3g} suspiciously small"  # sanity


def test_sampled_convergence_orders():
    # Halving h: value error / 16 (O(h⁴)), first derivative / 8, second / 4.
    coarse, fine = spline_errors(H), spline_errors(H / 2)
    for err_c, err_f, order in zip(coarse, fine, (4, 3, 2)):
        rate = np.log2(err_c / err_f)
        assert abs(rate - order) < 0.15, (order, rate)


def test_sampled_interpolates_samples():
    times, values, sig = sampled()
    got, _, _ = derivs(sig, times)
    np.testing.assert_allclose(got, values, rtol=0, atol=1e-12 * np.abs(values).max())


def test_sampled_second_derivative_is_continuous_at_knots():
    times, _, sig = sampled()
    curvature = np.asarray(sig.curvature)
    eps = 1e-9
    # S'' is linear on each interval with slope S''' ≈ f''' = g ω³: within ±ε of a knot
    # it moves by at most ε·|S'''|. A C¹-only interpolant jumps by O(h² f⁗) ≈ 10 m/s²,
    # about 3000× more than this tolerance.
    s3 = np.max(np.abs(np.diff(curvature, axis=0))) / H
    tol = 1.05 * eps * s3 + 1e-12 * np.abs(curvature).max()
    for k in (1, 30, 60, 61, 100, len(times) - 2):
        _, r_left, a_left = at(sig, times[k] - eps)
        _, r_right, a_right = at(sig, times[k] + eps)
        np.testing.assert_allclose(a_left, curvature[k], rtol=0, atol=tol)
        np.testing.assert_allclose(a_right, curvature[k], rtol=0, atol=tol)
        assert np.max(np.abs(a_left - a_right)) <= 2 * tol
        # and S' is continuous too (moves by ε·|S''| on each side).
        tol_rate = 2.1 * eps * np.abs(curvature).max()
        assert np.max(np.abs(r_left - r_right)) <= tol_rate


def test_sampled_against_scipy_natural_spline():
    rng = np.random.default_rng(0)
    times = np.cumsum(rng.uniform(0.2e-3, 1.0e-3, 121))  # non-uniform spacing
    values = rng.normal(size=(121, 6)) * 1e-6
    sig = jaxhex.Sampled(times, values)
    oracle = CubicSpline(times, values, bc_type="natural")
    t = np.linspace(times[0], times[-1], 2001)[1:-1]
    t = np.concatenate([t, times[1:-1]])
    v, r, a = derivs(sig, t)
    # 1e-10 relative to each quantity's scale (values are µm).
    for got, nu in ((v, 0), (r, 1), (a, 2)):
        want = oracle(t, nu)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-10 * np.abs(want).max())
    np.testing.assert_allclose(
        np.asarray(sig.curvature), oracle(times, 2), rtol=0, atol=1e-10 * np.abs(a).max()
    )


def test_sampled_derivatives_at_end_samples():
    # The spline is defined on the closed interval [times[0], times[-1]]: at the first
    # and last sample its derivatives are the spline's (a simulation starting at
    # t = times[0] reads u̇_0 there).
    times, values, sig = sampled()
    oracle = CubicSpline(times, values, bc_type="natural")
    for t in (times[0], times[-1]):
        _, r, _ = at(sig, t)
        want = oracle(t, 1)
        np.testing.assert_allclose(r, want, rtol=0, atol=1e-10 * np.abs(want).max())


def test_sampled_holds_end_values_outside():
    times, values, sig = sampled()
    for t, end in ((times[0] - 1e-3, values[0]), (times[-1] + 1.0, values[-1])):
        v, r, a = at(sig, t)
        np.testing.assert_array_equal(v, end)
        np.testing.assert_array_equal(r, 0.0)
        np.testing.assert_array_equal(a, 0.0)


@pytest.mark.parametrize("n", [2, 3])
def test_sampled_few_samples(n):
    times = np.linspace(0.0, 1e-3, n)
    values = np.arange(n * 6, dtype=float).reshape(n, 6) ** 2 * 1e-7
    sig = jaxhex.Sampled(times, values)
    oracle = CubicSpline(times, values, bc_type="natural")
    t = np.linspace(0.0, 1e-3, 41)[1:-1]
    v, r, _ = derivs(sig, t)
    np.testing.assert_allclose(v, oracle(t), rtol=0, atol=1e-12 * np.abs(values).max())
    np.testing.assert_allclose(r, oracle(t, 1), rtol=0, atol=1e-10 * np.abs(oracle(t, 1)).max())


@pytest.mark.parametrize(
    "times",
    [
        [0.0, 1.0, 1.0, 2.0],  # repeated
        [0.0, 2.0, 1.0, 3.0],  # decreasing step
        [3.0, 2.0, 1.0, 0.0],  # decreasing
        [0.0, 1.0, np.nan, 3.0],
        [0.0],  # too few
        [[0.0, 1.0], [2.0, 3.0]],  # not 1-D
    ],
    ids=["repeated", "decreasing-step", "decreasing", "nan", "one", "2d"],
)
def test_sampled_rejects_bad_times(times):
    n = np.asarray(times).shape[0]
    with pytest.raises(ValueError, match="Sampled"):
        jaxhex.Sampled(times, np.zeros((n, 6)))


@pytest.mark.parametrize("shape", [(4,), (4, 5), (5, 6), (3, 6), (4, 6, 1), (6, 4)])
def test_sampled_rejects_bad_value_shape(shape):
    with pytest.raises(ValueError, match=re.escape(f"got {shape}")):
        jaxhex.Sampled([0.0, 1.0, 2.0, 3.0], np.zeros(shape))


# --------------------------------------------------------------------------------------
# Signals are PyTrees
# --------------------------------------------------------------------------------------


def test_vmap_over_half_sine_amplitudes():
    amps = jnp.linspace(1e-6, 8e-6, 8)[:, None] * jnp.asarray(GAINS)
    t = T0 + 0.3 * TAU

    def value(amplitude):
        return jaxhex.HalfSine(amplitude, T0, TAU)(t)

    batched = np.asarray(jax.vmap(value)(amps))
    assert batched.shape == (8, 6)
    np.testing.assert_allclose(batched, np.asarray(amps) * np.sin(0.3 * np.pi), rtol=1e-14)

    # vmap over a batch of signal modules, and their derivatives.
    signals = jax.vmap(lambda amp: jaxhex.HalfSine(amp, T0, TAU))(amps)
    assert signals.amplitude.shape == (8, 6)
    _, rates, _ = jax.vmap(lambda s: s.derivatives(t))(signals)
    np.testing.assert_allclose(
        np.asarray(rates), np.asarray(amps) * np.pi / TAU * np.cos(0.3 * np.pi), rtol=1e-13
    )


def test_jit_of_signal_modules():
    sig = jaxhex.packet(A, TAU, 1e-3)
    f = jax.jit(lambda s, t: s(t))
    np.testing.assert_array_equal(np.asarray(f(sig, 2.2e-3)), np.asarray(sig(2.2e-3)))


def test_grad_wrt_amplitude_and_start():
    t, rod = 2.3e-3, 2

    def value(amplitude, start):
        return jaxhex.impulse(rod, amplitude, TAU, start=start)(t)[rod - 1]

    phase = np.pi * (t - T0) / TAU
    d_amp, d_start = jax.grad(value, argnums=(0, 1))(A, T0)
    assert float(d_amp) == pytest.approx(np.sin(phase), rel=RTOL)
    assert float(d_start) == pytest.approx(-A * np.pi / TAU * np.cos(phase), rel=RTOL)

    # Through the module as a PyTree: the gradient has the module's structure.
    sig = jaxhex.HalfSine(A * GAINS, T0, TAU)
    grads = jax.grad(lambda s: jnp.sum(s(t)))(sig)
    np.testing.assert_allclose(np.asarray(grads.amplitude), np.full(6, np.sin(phase)), rtol=RTOL)
    np.testing.assert_allclose(
        np.asarray(grads.start), -A * GAINS * np.pi / TAU * np.cos(phase), rtol=RTOL
    )
    dur = -A * GAINS * np.pi * (t - T0) / TAU**2 * np.cos(phase)
    np.testing.assert_allclose(np.asarray(grads.duration), dur, rtol=RTOL)


def test_grad_of_harmonic_and_step():
    t = 3.7e-3
    g = jax.grad(lambda w: jaxhex.Harmonic(A, w, 0.4)(t)[0])(300.0)
    assert float(g) == pytest.approx(A * t * np.cos(300.0 * t + 0.4), rel=RTOL)
    rise = 2e-3
    g = jax.grad(lambda t0: jaxhex.Step(A, t0, rise)(t)[0])(T0)
    s = (t - T0) / rise
    assert float(g) == pytest.approx(-A * np.pi / (2 * rise) * np.sin(np.pi * s), rel=RTOL)


def test_grad_wrt_samples():
    times, values, _ = sampled()
    t = 0.5 * (times[57] + times[58])

    @jax.jit
    def grad_rod1(vals):
        return jax.grad(lambda v: jaxhex.Sampled(times, v)(t)[0])(vals)

    g = np.asarray(grad_rod1(jnp.asarray(values)))
    # The spline is linear in its samples: the gradient with respect to sample i is
    # the cardinal spline (unit sample i, zero elsewhere) evaluated at t.
    cardinal = CubicSpline(times, np.eye(len(times)), bc_type="natural")(t)
    np.testing.assert_allclose(g[:, 0], cardinal, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(g[:, 1:], 0.0)
    assert abs(np.sum(g[:, 0]) - 1.0) < 1e-12  # constants are reproduced


# --------------------------------------------------------------------------------------
# signal_from_dict / excitation_from_dicts
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "spec, cls",
    [
        ({"kind": "impulse", "rod": 3, "amplitude": 5e-6, "duration": 1e-3}, jaxhex.HalfSine),
        ({"kind": "impulse"}, jaxhex.HalfSine),
        ({"kind": "packet", "spacing": 10e-3, "rods": [1, 3, 5]}, jaxhex.HalfSine),
        ({"kind": "harmonic", "rod": 0, "frequency": 80.0, "phase": 0.5}, jaxhex.Harmonic),
        ({"kind": "step", "rod": 6, "rise_time": 1e-3}, jaxhex.Step),
    ],
    ids=["impulse", "impulse-defaults", "packet", "harmonic", "step"],
)
def test_signal_from_dict_kinds(spec, cls):
    target, sig = jaxhex.signal_from_dict(spec)
    assert target == "drive"
    assert isinstance(sig, cls)
    assert np.asarray(sig(1e-3)).shape == (6,)


def test_signal_from_dict_parameters():
    _, sig = jaxhex.signal_from_dict(
        {"kind": "impulse", "rod": 3, "amplitude": 5e-6, "duration": 1e-3, "start": 2e-3}
    )
    np.testing.assert_allclose(np.asarray(sig(2.5e-3)), [0, 0, 5e-6, 0, 0, 0], rtol=1e-15)
    _, sig = jaxhex.signal_from_dict({"kind": "harmonic", "rod": 0, "frequency": 80.0})
    t = 1.1e-3
    np.testing.assert_allclose(np.asarray(sig(t)), 1e-6 * np.sin(2 * np.pi * 80.0 * t), rtol=1e-14)
    _, sig = jaxhex.signal_from_dict({"kind": "harmonic", "rod": 4, "amplitude": 2e-6})
    np.testing.assert_array_equal(np.asarray(sig.amplitude), [0, 0, 0, 2e-6, 0, 0])
    _, sig = jaxhex.signal_from_dict({"kind": "packet", "spacing": 5e-3, "start": 1e-3})
    np.testing.assert_allclose(np.asarray(sig.start), 1e-3 + 5e-3 * np.arange(6), rtol=1e-15)
    _, sig = jaxhex.signal_from_dict({"kind": "step", "rod": 2, "amplitude": 3e-6, "start": 1e-3})
    np.testing.assert_array_equal(np.asarray(sig(2e-3)), [0, 3e-6, 0, 0, 0, 0])


def test_signal_from_dict_target_base():
    target, _ = jaxhex.signal_from_dict({"kind": "harmonic", "target": "base"})
    assert target == "base"


BAD_SPECS = [
    ({"kind": "sawtooth"}, "kind"),
    ({}, "kind"),
    ({"rod": 1}, "kind"),
    ({"kind": "impulse", "colour": "red"}, "colour"),
    ({"kind": "impulse", "frequency": 50.0}, "frequency"),
    ({"kind": "step", "duration": 1e-3}, "duration"),
    ({"kind": "impulse", "duration": 0.0}, "duration"),
    ({"kind": "impulse", "duration": -1e-3}, "duration"),
    ({"kind": "packet", "duration": 0}, "duration"),
    ({"kind": "packet", "spacing": 0.0}, "spacing"),
    ({"kind": "harmonic", "frequency": -50.0}, "frequency"),
    ({"kind": "step", "rise_time": -1e-3}, "rise_time"),
    ({"kind": "impulse", "target": "platform"}, "target"),
    ({"kind": "step", "target": None}, "target"),
    ({"kind": "impulse", "rod": 7}, "rod"),
    ({"kind": "impulse", "rod": 0}, "rod"),
    ({"kind": "step", "rod": 7}, "rod"),
    ({"kind": "harmonic", "rod": 7}, "rod"),
    ({"kind": "harmonic", "rod": -1}, "rod"),
    ({"kind": "packet", "rods": [1, 7]}, "rod"),
]


@pytest.mark.parametrize(
    "spec, key", BAD_SPECS, ids=[f"{s.get('kind')}-{k}-{i}" for i, (s, k) in enumerate(BAD_SPECS)]
)
def test_signal_from_dict_rejects(spec, key):
    with pytest.raises(ValueError, match=re.escape(key)):
        jaxhex.signal_from_dict(spec)


@pytest.mark.parametrize("rod", [2.5, True])
def test_signal_from_dict_rejects_non_integer_rod(rod):
    # `impulse`/`_rod_mask` reject a non-integer rod, but signal_from_dict casts with
    # int() first: rod = 2.5 silently becomes rod 2, rod = true becomes rod 1.
    with pytest.raises(ValueError, match="rod"):
        jaxhex.signal_from_dict({"kind": "impulse", "rod": rod})


@pytest.mark.parametrize("key", ["duration", "amplitude", "start"])
def test_signal_from_dict_non_numeric_value_names_the_key(key):
    # The docstring promises a ValueError naming the bad key or value.
    with pytest.raises(ValueError, match=re.escape(key)):
        jaxhex.signal_from_dict({"kind": "impulse", key: "abc"})


def test_excitation_from_dicts_sums_drive_tables():
    specs = [
        {"kind": "impulse", "rod": 1, "amplitude": 4e-6, "duration": 1e-3, "start": 0.0},
        {"kind": "harmonic", "rod": 1, "amplitude": 1e-6, "frequency": 100.0},
    ]
    exc = jaxhex.excitation_from_dicts(specs)
    assert isinstance(exc, jaxhex.Excitation)
    assert isinstance(exc.drive, jaxhex.Sum)
    assert isinstance(exc.base, jaxhex.Zero)
    parts = [jaxhex.signal_from_dict(s)[1] for s in specs]
    for t in (0.2e-3, 0.5e-3, 0.9e-3, 3e-3):
        want = [at(p, t)[i] for p in parts for i in range(3)]
        got = at(exc.drive, t)
        for i in range(3):
            np.testing.assert_allclose(got[i], want[i] + want[3 + i], rtol=1e-14)
    bp = np.asarray(exc.breakpoints())
    assert np.any(bp == 0.0) and np.any(np.isclose(bp, 1e-3))


def test_excitation_from_dicts_targets():
    exc = jaxhex.excitation_from_dicts(
        [
            {"kind": "step", "rod": 2, "amplitude": 1e-6, "rise_time": 1e-3},
            {"kind": "harmonic", "rod": 0, "amplitude": 2e-6, "frequency": 50.0, "target": "base"},
        ]
    )
    assert isinstance(exc.drive, jaxhex.Step)
    assert isinstance(exc.base, jaxhex.Harmonic)
    t = 0.4e-3
    inputs = exc.inputs(t)
    d, d_rate, _ = at(exc.drive, t)
    u, u_rate, u_accel = at(exc.base, t)
    fields = ("drive", "drive_rate", "base", "base_rate", "base_accel")
    for name, want in zip(fields, (d, d_rate, u, u_rate, u_accel)):
        np.testing.assert_array_equal(np.asarray(getattr(inputs, name)), np.asarray(want))
    w = 2 * np.pi * 50.0
    np.testing.assert_allclose(
        np.asarray(inputs.base_accel), -2e-6 * w**2 * np.sin(w * t), rtol=1e-13
    )


def test_excitation_defaults_and_empty():
    exc = jaxhex.excitation_from_dicts([])
    assert isinstance(exc.drive, jaxhex.Zero) and isinstance(exc.base, jaxhex.Zero)
    for x in jax.tree_util.tree_leaves(exc.inputs(1e-3)):
        np.testing.assert_array_equal(np.asarray(x), 0.0)
    assert exc.breakpoints().shape == (0,)


def test_excitation_from_dicts_propagates_errors():
    with pytest.raises(ValueError, match="rod"):
        jaxhex.excitation_from_dicts([{"kind": "impulse"}, {"kind": "impulse", "rod": 7}])
