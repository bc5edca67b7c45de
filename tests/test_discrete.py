"""The linear fast path (`simulate_linear`) against the adaptive solve and the model.

Every excitation here has the same PyTree structure (a half-sine drive and a harmonic
base motion, some amplitudes zero) so that `simulate` and `simulate_linear` compile
once for the whole module. The initial-state, gradient and vmap tests compile their
own functions and are marked slow.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex
from jaxhex._solution import _discrete

DT = 0.5e-3
TS = jnp.linspace(0.0, 0.05, 101)
OUT = ("hinge_force", "midsection", "elongation")


def _excitation(drive_amp=0.0, rod=1, start=0.0, duration=0.5e-3, base_amp=0.0, freq=50.0):
    mask = np.eye(6)[rod - 1]
    drive = jaxhex.HalfSine(mask * drive_amp, start, duration)
    base = jaxhex.Harmonic(np.eye(6)[0] * base_amp, 2 * np.pi * freq, 0.3)
    return jaxhex.Excitation(drive, base)


CASES = {
    # Paper 000 Fig. 10: a 10 µm, 0.5 ms pulse in rod 1; its kinks fall on samples.
    "impulse rod 1": _excitation(drive_amp=10e-6),
    # Base-end harmonic of rod 1 (ü_0 enters the modal rows).
    "base harmonic": _excitation(base_amp=1e-6, freq=120.0),
    # A shorter pulse whose start and end lie inside samples, on top of base motion.
    "off-grid pulse + base": _excitation(
        drive_amp=5e-6, rod=2, start=1.13e-3, duration=0.37e-3, base_amp=0.5e-6
    ),
}


@pytest.fixture(scope="module")
def runs(prototype):
    out = {}
    for name, exc in CASES.items():
        ref = jaxhex.simulate(prototype, exc, TS, rtol=1e-11, atol=1e-18, outputs=OUT)
        fast = jaxhex.simulate_linear(prototype, exc, TS, outputs=OUT)
        out[name] = (ref, fast)
    return out


def _rel(fast, ref):
    fast, ref = np.asarray(fast), np.asarray(ref)
    return float(np.max(np.max(np.abs(fast - ref), axis=0) / np.max(np.abs(ref), axis=0)))


@pytest.mark.parametrize("name", list(CASES))
def test_agrees_with_adaptive_solve(runs, name):
    ref, fast = runs[name]
    # Per channel: max over time of |X_fast − X_ref| / max|X_ref| (target: ≤ 1e-6).
    assert _rel(fast.X, ref.X) < 1e-6
    assert np.max(np.abs(np.asarray(ref.X))) > 1e-9  # the response is not trivially zero
    for key in OUT:
        assert _rel(getattr(fast, key), getattr(ref, key)) < 1e-6, key


def test_static_correction_agrees_with_adaptive_solve(prototype):
    # The fast path takes any rod model with a second-order form: the static correction's
    # residual modes enter through their own modal blocks. Two sub-steps resolve the
    # residual modes' response to the pulse in the rod outputs (one gives ≈ 3e-6).
    model = prototype.with_options(variant="static_correction")
    exc = CASES["off-grid pulse + base"]
    ref = jaxhex.simulate(model, exc, TS, rtol=1e-11, atol=1e-18, outputs=OUT)
    fast = jaxhex.simulate_linear(model, exc, TS, outputs=OUT, substeps=2)
    assert _rel(fast.X, ref.X) < 1e-6
    for key in OUT:
        assert _rel(getattr(fast, key), getattr(ref, key)) < 1e-6, key
    assert fast.state is None and fast.midsection.shape == (TS.shape[0], 6)


@pytest.mark.slow
def test_initial_state(prototype):
    # A free vibration from a displaced, moving State (exercises the State ↔ (z, ż) map).
    y0 = prototype.rest_state()
    y0 = eqx.tree_at(
        lambda s: (s.platform.attitude, s.platform.velocity, s.rods.top, s.rods.modal_rate),
        y0,
        (
            jnp.array([1e-6, -2e-6, 0.5e-6]),
            jnp.array([0.0, 1e-4, -2e-4]),
            jnp.linspace(-1e-6, 1e-6, 6),
            jnp.full((6, prototype.n_modes), 1e-5),
        ),
    )
    exc = _excitation()
    ref = jaxhex.simulate(prototype, exc, TS, y0=y0, rtol=1e-10, atol=1e-18, outputs=OUT)
    fast = jaxhex.simulate_linear(prototype, exc, TS, y0=y0, outputs=OUT)
    assert _rel(fast.X, ref.X) < 1e-6
    np.testing.assert_allclose(np.asarray(fast.X[0]), np.asarray(prototype.pose(y0)), atol=0)


@pytest.mark.parametrize("variant", ["consistent", "static_correction"])
def test_state_matrix_and_inputs_match_vector_field(prototype, variant):
    # d(ẋ)/dx and d(ẋ)/d(inputs) of the model's own vector field at rest.
    prototype = prototype.with_options(variant=variant)

    class Fixed(eqx.Module):
        rod: jaxhex.RodInputs

        def inputs(self, t):
            return self.rod

    n_coordinates = prototype.variant.n_coordinates(prototype.n_modes)

    def field(x, rod):
        state = _discrete.vector_to_state(x, n_coordinates)
        return _discrete.state_to_vector(prototype.vector_field(0.0, state, Fixed(rod)))

    x0 = _discrete.state_to_vector(prototype.rest_state())
    zero = jaxhex.RodInputs(*[jnp.zeros(6)] * 5)
    system = jaxhex.assemble_linear(prototype)
    jac_x, jac_w = jax.jit(jax.jacfwd(field, argnums=(0, 1)))(x0, zero)
    assert float(jnp.max(jnp.abs(jac_x - system.state_matrix()))) < 1e-12 * float(
        jnp.max(jnp.abs(jac_x))
    )
    b_e, b_rate, b_acc = _discrete.input_matrices(prototype)
    n = system.M.shape[0]

    def accel(f):
        return jnp.linalg.solve(system.M, f)

    pairs = [
        (jac_w.drive, b_e),
        (jac_w.base, b_e),
        (jac_w.drive_rate, b_rate),
        (jac_w.base_rate, b_rate),
        (jac_w.base_accel, b_acc),
    ]
    for jac, mine in pairs:
        assert float(jnp.max(jnp.abs(jac[:n]))) == 0.0  # inputs never enter dz/dt
        scale = float(jnp.max(jnp.abs(jac[n:])))
        assert scale > 0
        assert float(jnp.max(jnp.abs(jac[n:] - accel(mine)))) < 1e-12 * scale


def test_discretisation_is_exact(prototype):
    # Φ = e^{Ã}, and the node weights integrate polynomial inputs exactly: for
    # w̃(σ) = w0 + w1 σ + w2 σ², Σ_q Γ_q w̃(ν_q) equals the input blocks of Van Loan's
    # augmented exponential (jax.scipy.linalg.expm on the balanced, well-scaled matrix).
    disc = jaxhex.discretise(prototype, DT)
    n, m = disc.b.shape
    aug = jnp.zeros((n + 3 * m, n + 3 * m))
    aug = aug.at[:n, :n].set(disc.a).at[:n, n : n + m].set(disc.b)
    aug = aug.at[n : n + m, n + m : n + 2 * m].set(jnp.eye(m))
    aug = aug.at[n + m : n + 2 * m, n + 2 * m :].set(jnp.eye(m))
    e = jax.scipy.linalg.expm(aug)
    assert float(jnp.max(jnp.abs(disc.phi - e[:n, :n]))) < 1e-10
    w = jax.random.normal(jax.random.PRNGKey(0), (3, m))
    exact = e[:n, n:] @ jnp.concatenate([w[0], w[1], 2 * w[2]])  # u_k = k-th derivative
    nu = disc.nodes[:, None]
    mine = jnp.einsum("qij,qj->i", disc.gamma, w[0] + w[1] * nu + w[2] * nu**2)
    assert float(jnp.max(jnp.abs(mine - exact))) < 1e-10 * float(jnp.max(jnp.abs(exact)))


GRAD_TS = jnp.linspace(0.0, 0.01, 21)


def _loss(model, c, h_h, exc):
    model = eqx.tree_at(lambda m: (m.rods.stiffness.C, m.rods.hinge_damping), model, (c, h_h))
    x = jaxhex.simulate_linear(model, exc, GRAD_TS).X
    return jnp.sum((x[:, 2] * 1e7) ** 2 + (x[:, 3] * 1e6) ** 2)


@pytest.mark.slow
def test_gradient_matches_finite_differences(prototype):
    exc = CASES["off-grid pulse + base"]
    c0, h0 = prototype.rods.stiffness.C, prototype.rods.hinge_damping
    grad = jax.jit(jax.grad(_loss, argnums=(1, 2)))
    g_c, g_h = grad(prototype, c0, h0, exc)
    loss = jax.jit(_loss)
    for k in (0, 4):
        dc = jnp.zeros(6).at[k].set(1e-5 * c0[k])
        fd = (loss(prototype, c0 + dc, h0, exc) - loss(prototype, c0 - dc, h0, exc)) / (2 * dc[k])
        assert abs(float(g_c[k] - fd)) < 1e-6 * abs(float(fd)), (k, g_c[k], fd)
        dh = jnp.zeros(6).at[k].set(1e-4 * h0[k])
        fd = (loss(prototype, c0, h0 + dh, exc) - loss(prototype, c0, h0 - dh, exc)) / (2 * dh[k])
        assert abs(float(g_h[k] - fd)) < 1e-5 * abs(float(fd)), (k, g_h[k], fd)
    assert float(jnp.min(jnp.abs(g_c))) > 0


@pytest.mark.slow
def test_vmap_over_parameters_equals_loop(prototype):
    exc = CASES["impulse rod 1"]
    scales = jnp.array([0.8, 1.0, 1.25])

    def run(scale):
        model = eqx.tree_at(
            lambda m: (m.rods.stiffness.C, m.rods.hinge_damping),
            prototype,
            (prototype.rods.stiffness.C * scale, prototype.rods.hinge_damping / scale),
        )
        return jaxhex.simulate_linear(model, exc, TS).X

    batched = jax.vmap(run)(scales)
    looped = jnp.stack([run(s) for s in scales])
    assert float(jnp.max(jnp.abs(batched - looped))) <= 1e-12 * float(jnp.max(jnp.abs(looped)))
    assert float(jnp.max(jnp.abs(batched[0] - batched[2]))) > 1e-3 * float(jnp.max(jnp.abs(looped)))


def test_errors(prototype):
    exc = CASES["impulse rod 1"]
    fuzzy = eqx.tree_at(
        lambda m: m.rods.stiffness,
        prototype,
        jaxhex.FuzzyStiffness(1e7, 2e7, 1e6, 1e6, 1e-6, 5e-6),
    )
    with pytest.raises(ValueError, match="FuzzyStiffness.*use jaxhex.simulate"):
        jaxhex.simulate_linear(fuzzy, exc, TS)
    with pytest.raises(ValueError, match="finite kinematics.*use jaxhex.simulate"):
        jaxhex.simulate_linear(prototype.with_options(kinematics="finite"), exc, TS)
    with pytest.raises(ValueError, match="variant='printed'.*use jaxhex.simulate"):
        jaxhex.simulate_linear(prototype.with_options(variant="printed"), exc, TS)
    with pytest.raises(ValueError, match="uniformly spaced"):
        jaxhex.simulate_linear(prototype, exc, jnp.array([0.0, 1e-3, 2.5e-3]))
    with pytest.raises(ValueError, match="strictly increasing"):
        jaxhex.simulate_linear(prototype, exc, jnp.array([0.0, 1e-3, 1e-3]))
    with pytest.raises(ValueError, match="unknown outputs"):
        jaxhex.simulate_linear(prototype, exc, TS, outputs=("velocity",))
    with pytest.raises(ValueError, match="substeps must be a power of two"):
        jaxhex.discretise(prototype, DT, substeps=3)
    with pytest.raises(ValueError, match="discretisation.dt"):
        jaxhex.simulate_linear(
            prototype, exc, TS, discretisation=jaxhex.discretise(prototype, 1e-3)
        )


class _Ramp(jaxhex.AbstractSignal):
    """`rate·(t − a)` between `a` and `b` (s), held outside: piecewise linear, so a
    natural spline through samples of it (knots including `a` and `b`) is this signal."""

    rate: jax.Array  # (6,) m/s
    a: float
    b: float

    def __call__(self, t):
        held = jnp.where(t < self.a, self.a, jnp.where(t > self.b, self.b, t))
        return self.rate * (held - self.a)

    def breakpoints(self):
        return jnp.array([self.a, self.b])


def _sampled_ramp(shift=0.0):
    times = TS[10:41] + shift  # 5 … 20 ms, knots on the sample times unless shifted
    rate = np.eye(6)[2] * 1e-3  # m/s in rod 3: 15 µm over the ramp
    values = (times - times[0])[:, None] * rate[None, :]
    ramp = _Ramp(jnp.asarray(rate), float(times[0]), float(times[-1]))
    return jaxhex.Excitation(jaxhex.Sampled(times, values)), jaxhex.Excitation(ramp)


def test_sampled_knots_on_the_sample_times_are_not_split(prototype):
    # A record's own input columns put a knot of the spline on every sample time; the
    # input inside each sample is then one cubic, integrated exactly by the sample's
    # own rule, so those samples are not split (two dyadic walks each otherwise).
    sampled, ramp = _sampled_ramp()
    off_grid, _ = _sampled_ramp(shift=0.3 * DT)
    assert _discrete.split_decision(sampled, TS) is False
    assert _discrete.split_decision(off_grid, TS) is True
    assert _discrete.split_decision(ramp, TS) is True  # no Sampled input: nothing to skip
    assert _discrete.split_decision(sampled, TS, split_knots=True) is True
    seen = []
    jax.jit(lambda e: seen.append(_discrete.split_decision(e, TS)) or 0.0)(sampled)
    assert seen == [None]  # traced knots: decided at run time
    # The plan keeps the end knots only (ḋ jumps there): 2 walks instead of 31.
    for smooth_knots, walks in ((True, 31), (False, 2)):
        plan = jax.eval_shape(
            lambda e: _discrete.input_plan(e, TS, smooth_knots=smooth_knots), sampled
        )
        assert plan.head.active.shape[0] == walks

    fast = jaxhex.simulate_linear(prototype, sampled, TS).X
    split = jaxhex.simulate_linear(prototype, sampled, TS, split_knots=True).X
    assert _rel(fast, split) < 1e-12  # the same as splitting every sample


def _sampled_sine(shift=0.0):
    # A 40 Hz sine in rod 1 sampled at 0.5 ms over two periods: zero curvature at both
    # ends, as the natural spline assumes.
    omega, amplitude = 2 * np.pi * 40.0, np.eye(6)[0] * 5e-6
    times = TS + shift
    values = np.sin(omega * np.asarray(times))[:, None] * amplitude[None, :]
    harmonic = jaxhex.Excitation(jaxhex.Harmonic(amplitude, omega))
    return jaxhex.Excitation(jaxhex.Sampled(times, values)), harmonic


@pytest.mark.slow
def test_sampled_input_on_the_sample_times_agrees_with_the_analytic_signal(prototype):
    # The sampled ramp is the ramp: equal to the analytic signal on the exact path, and
    # to its adaptive solve within the exact path's usual agreement (≤ 1e-6). The
    # sampled sine against the analytic harmonic: within the spline's interpolation
    # error, (5/384)(ω·dt)⁴ ≈ 3e-6 relative.
    sampled, ramp = _sampled_ramp()
    fast = jaxhex.simulate_linear(prototype, sampled, TS).X
    assert _rel(fast, jaxhex.simulate_linear(prototype, ramp, TS).X) < 1e-12
    ref = jaxhex.simulate(prototype, ramp, TS, rtol=1e-11, atol=1e-18)
    assert _rel(fast, ref.X) < 1e-6
    sine, harmonic = _sampled_sine()
    assert _discrete.split_decision(sine, TS) is False
    exact = jaxhex.simulate_linear(prototype, harmonic, TS).X
    on_grid = jaxhex.simulate_linear(prototype, sine, TS).X
    assert _rel(on_grid, exact) < 2e-5
    assert _rel(on_grid, jaxhex.simulate_linear(prototype, sine, TS, split_knots=True).X) < 1e-12
    # Under a trace the choice is made at run time, per excitation; off the grid the
    # samples must be split (not splitting there is measurably different).
    off_grid, _ = _sampled_sine(shift=0.3 * DT)
    traced = jax.jit(lambda e: jaxhex.simulate_linear(prototype, e, TS).X)
    assert _rel(traced(sine), on_grid) < 1e-14
    off_split = jaxhex.simulate_linear(prototype, off_grid, TS, split_knots=True).X
    assert _rel(traced(off_grid), off_split) < 1e-14
    off_unsplit = jaxhex.simulate_linear(prototype, off_grid, TS, split_knots=False).X
    assert _rel(off_unsplit, off_split) > 1e-9


@pytest.mark.slow
def test_sampled_signal_and_jacfwd(prototype):
    # A natural-spline drive held outside its samples: ḋ jumps at both ends and the
    # third derivative at each knot, none in `breakpoints()`; `simulate_linear` splits
    # those samples as well (knots off the sample grid).
    times = jnp.linspace(1.1e-3, 6.3e-3, 14)
    values = jnp.zeros((14, 6)).at[:, 2].set(3e-6 * jnp.sin(jnp.linspace(0.0, 4.0, 14)) + 1e-6)
    exc = jaxhex.Excitation(jaxhex.Sampled(times, values))
    ref = jaxhex.simulate(prototype, exc, TS, rtol=1e-11, atol=1e-18)
    fast = jaxhex.simulate_linear(prototype, exc, TS)
    assert _rel(fast.X, ref.X) < 1e-6
    # Forward mode agrees with reverse mode.
    c0, h0 = prototype.rods.stiffness.C, prototype.rods.hinge_damping
    exc = CASES["off-grid pulse + base"]
    fwd = jax.jacfwd(_loss, argnums=1)(prototype, c0, h0, exc)
    rev = jax.grad(_loss, argnums=1)(prototype, c0, h0, exc)
    assert float(jnp.max(jnp.abs(fwd - rev))) < 1e-10 * float(jnp.max(jnp.abs(rev)))


@pytest.mark.slow
def test_gradient_with_respect_to_kink_times(prototype):
    # The pulse ends exactly on a sample time (1.13 + 0.37 = 1.5 ms), where the split
    # of a sample at a kink has an empty remainder: the derivative must still see the
    # input just before the kink. Off the grid (0.4 ms) as a control.
    def loss(duration):
        exc = jaxhex.Excitation(jaxhex.HalfSine(np.eye(6)[0] * 5e-6, 1.13e-3, duration))
        return jnp.sum((jaxhex.simulate_linear(prototype, exc, GRAD_TS).X[:, 2] * 1e7) ** 2)

    value, grad = jax.jit(loss), jax.jit(jax.grad(loss))
    for duration in (0.37e-3, 0.4e-3):
        h = 1e-9
        fd = (value(duration + h) - value(duration - h)) / (2 * h)
        assert abs(float(grad(duration) - fd)) < 1e-5 * abs(float(fd)), (duration, grad, fd)
