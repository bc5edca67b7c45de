"""Rod modes above the band condensed (`BandReducedRodModel`, `BandReduction`) against
exact answers and against the full modal model.

- One rod, frequency domain: the top end's dynamic stiffness from the Jacobian of the
  implemented rates differs from the full N-mode model's by exactly the condensed
  modes' `ω⁴ Σ g_i²/(p_i² − ω²)`, the error `BandReduction` reports.
- One fuzzy rod on the rig, time domain: driven at the base far below its first mode,
  the full model's field follows the closed-form quasi-static response
  `u(½) = (u_0 + s)/2 − 2 m_r ü_0 Σ_i sin(iπ/2)/i³ / (π³ C(|δ|))`, which is what the
  reduced model (no mode kept) recovers.
- The prototype with eight modes per rod, reduced to the modes below 2 kHz, against
  the full model at the samples of a 0.5 ms record.
- Forward-mode derivatives through the reduced stiff-rod robot against central
  differences.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

import jaxhex
from jaxhex._solution._reduction import lowest_frequencies, stiffness_error

DATA = jaxhex.data_dir()


@pytest.fixture(scope="module")
def stiff():
    return jaxhex.load_config(DATA / "stiff_rods.toml")


def _top_stiffness(model, variant, omegas):
    """`K(ω) = −T/u_R` of rod 1 (base fixed, undamped) from the rates' Jacobian."""
    rods = eqx.tree_at(
        lambda r: (r.modal_damping, r.drive_damping),
        model.rods,
        (jnp.zeros_like(model.rods.modal_damping), jnp.zeros(6)),
    )
    lengths, zero6 = model.rod_lengths, jnp.zeros(6)
    flat, unravel = ravel_pytree(variant.rest_state(rods))
    inputs = jaxhex.RodInputs(zero6, zero6, zero6, zero6, zero6)

    @jax.jit
    def matrices(flat):
        def f(y, force):
            return ravel_pytree(variant.rates(rods, lengths, unravel(y), inputs, force))[0]

        top = jax.jacfwd(lambda y: unravel(y).top[0])(flat)
        return jax.jacfwd(f, 0)(flat, zero6), jax.jacfwd(f, 1)(flat, zero6)[:, 0], top

    a, b, c = (np.asarray(x) for x in matrices(flat))
    return np.array(
        [-1.0 / (c @ np.linalg.solve(1j * w * np.eye(a.shape[0]) - a, b)) for w in omegas]
    )


@pytest.mark.parametrize("n_dynamic", [0, 1, 3])
def test_condensed_modes_miss_exactly_their_dynamic_stiffness(stiff, n_dynamic):
    """`K_reduced − K_full = ω⁴ Σ_{i > n} g_i²/(p_i² − ω²)`, relative to C
    `Σ 2 r⁴/(1 − r²)` with `r = ω/p_i`: `stiffness_error` at the band's edge; the
    static limit is C (Craig–Bampton; at ω = 10⁻³ p_1 the mass term is ≈ 10⁻⁵ C)."""
    model = stiff.with_options(n_modes=6)
    m_r = float(model.rod_masses[0])
    c = float(model.rods.stiffness.nominal()[0])
    p = np.arange(1, 7) * np.pi * np.sqrt(c / m_r)
    omegas = np.array([1e-3, 0.1, 0.3, 0.6]) * p[0]
    full = _top_stiffness(model, jaxhex.ConsistentRodModel(), omegas)
    reduced = _top_stiffness(model, jaxhex.BandReducedRodModel(n_dynamic), omegas)
    r = omegas[:, None] / p[None, n_dynamic:]
    predicted = np.sum(2 * r**4 / (1 - r**2), axis=-1)
    np.testing.assert_allclose((reduced - full).real / c, predicted, rtol=1e-7, atol=1e-13)
    assert abs(reduced[0] - c) / c < 1e-5  # the static limit: the rod's C
    freq = np.arange(1, 7)[None, :] * 0.5 * np.sqrt(c / m_r) * np.ones((6, 1))
    edge = omegas[2] / (2 * np.pi)
    np.testing.assert_allclose(stiffness_error(freq, n_dynamic, edge), predicted[2], rtol=1e-12)


def test_all_modes_kept_is_the_consistent_model(stiff):
    """With `n_dynamic ≥ N` the rates equal the consistent model's at any state."""
    model = stiff.with_options(n_modes=4)
    inputs = jaxhex.RodInputs(*(jnp.linspace(-1, 1, 6) * 1e-5 * k for k in range(1, 6)))
    state = jax.tree.map(
        lambda x: 1e-6 * jnp.cos(jnp.arange(x.size).reshape(x.shape) + 0.3),
        jaxhex.ConsistentRodModel().rest_state(model.rods),
    )
    force = jnp.linspace(-30.0, 40.0, 6)
    args = (model.rods, model.rod_lengths, state, inputs, force)
    a = jaxhex.ConsistentRodModel().rates(*args)
    b = jaxhex.BandReducedRodModel(7).rates(*args)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_choice_and_reason(stiff, prototype, capsys):
    """The stiff rods (modes from 2.9, 5.8, 8.7 kHz at C_m; 0.5 ms samples): one mode
    kept errs by 2.4e-3 of C at 1 kHz, two by 5.5e-4, so the default tolerance 1e-3 keeps
    two and 3e-3 one; the prototype's rods (≈ 0.5 kHz) keep all; `FullModel` keeps the
    model as given. The lowest frequency is `½ i √(C_m/m_r)` (C_a > C_m)."""
    ts = np.arange(0.0, 0.01, 5e-4)
    reduced, choice = jaxhex.BandReduction().apply(stiff, ts)
    out = capsys.readouterr().out
    assert choice.n_dynamic == 2 and choice.n_modes == 12 and choice.reduced
    assert isinstance(reduced.variant, jaxhex.BandReducedRodModel)
    assert reduced.variant.n_dynamic == 2
    assert abs(choice.band_hz - 1000.0) < 1e-6
    assert "3–12 condensed" in out and "1000 Hz" in out and choice.reason in out
    f1 = 0.5 * np.sqrt(np.asarray(stiff.rods.stiffness.C_m) / np.asarray(stiff.rod_masses))
    freq = lowest_frequencies(stiff)
    np.testing.assert_allclose(freq[:, :3], f1[:, None] * [1, 2, 3], rtol=1e-12)
    assert abs(choice.cutoff_hz - freq[:, 2].min()) < 1e-6
    assert 4e-4 < choice.stiffness_error < 1e-3 < stiffness_error(freq, 1, 1000.0) < 3e-3
    _, one = jaxhex.BandReduction(tolerance=3e-3).apply(stiff, ts, verbose=False)
    assert one.n_dynamic == 1 and "2–12 condensed" in one.reason
    same, kept = jaxhex.BandReduction().apply(prototype, ts, verbose=False)
    assert same is prototype and not kept.reduced and "all 4 kept" in kept.reason
    same, kept = jaxhex.FullModel().apply(stiff, ts, verbose=False)
    assert same is stiff and kept.n_dynamic == 12 and "FullModel" in kept.reason
    _, stated = jaxhex.BandReduction(band_hz=2000.0).apply(stiff, ts, verbose=False)
    n = stated.n_dynamic
    assert "stated band" in stated.reason and 2 < n < 12
    assert stiffness_error(freq, n, 2000.0) <= 1e-3 < stiffness_error(freq, n - 1, 2000.0)
    with pytest.raises(jaxhex.InputError):
        jaxhex.BandReduction(tolerance=0.0)
    with pytest.raises(ValueError):
        jaxhex.BandReducedRodModel(-1)


def test_a_reduced_model_is_no_configuration(stiff):
    """The reduction is the simulation's choice: saving a reduced model as a robot
    configuration is refused (it would not load back as itself); the full one saves."""
    reduced = stiff.with_options(variant=jaxhex.BandReducedRodModel(2))
    with pytest.raises(ValueError, match="no configuration name"):
        jaxhex.config_to_dict(reduced)
    assert jaxhex.config_to_dict(stiff)["model"]["variant"] == "consistent"


def _rig_midsection(rig, excitation, ts):
    traj = jaxhex.simulate(rig, excitation, ts, outputs=("state",), rtol=1e-10, atol=1e-16)

    def mid(t, state):
        rods, rates, inputs = rig.rod_motion(t, state, excitation)
        u = rig.variant.field(
            rig.rods, rig.rod_lengths, rods, inputs, rates, jnp.arange(6), jnp.full(6, 0.5)
        )
        return u[0]

    return np.asarray(jax.vmap(mid)(traj.ts, traj.state))


def test_fuzzy_rod_far_below_its_first_mode_is_quasi_static(stiff):
    """A fuzzy rod on the rig (stretch 20 µm, between A_1 and A_2), its base tapped by
    6 µm over 40 ms (≤ 50 Hz; first mode ≥ 2.9 kHz): the full model's midsection follows
    the closed-form quasi-static response to 0.2 % of its modal part (the dynamic
    correction is ≈ (50/2900)² ≈ 3e-4 of it; measured 1.7e-4), and the reduced model
    without a retained mode gives that closed form to rounding. The stiffness in it
    varies by ≈ 20 % with the amplitude, so a stiffness at the wrong amplitude fails."""
    model = stiff.with_options(n_modes=4)
    excitation = jaxhex.Excitation(base=jaxhex.Tap(6e-6, 0.0, 0.04))
    ts = np.linspace(0.0, 0.05, 201)
    full = jaxhex.RodRig.from_model(model, 20e-6)
    reduced = eqx.tree_at(lambda r: r.variant, full, jaxhex.BandReducedRodModel(0))
    u_full = _rig_midsection(full, excitation, ts)
    u_red = _rig_midsection(reduced, excitation, ts)
    base, _, base_accel = jax.vmap(excitation.base.derivatives)(jnp.asarray(ts))
    base, base_accel = np.asarray(base), np.asarray(base_accel)
    c = np.asarray(jax.vmap(model.rods.stiffness.secant)(jnp.abs(20e-6 - jnp.asarray(base))))
    m_r = np.asarray(model.rod_masses)
    series = np.sum(np.round(np.sin(np.arange(1, 5) * np.pi / 2)) / np.arange(1, 5) ** 3)
    modal = -2 * m_r * base_accel * series / (np.pi**3 * c)
    closed = 0.5 * (base + 20e-6) + modal
    assert np.ptp(c) / np.mean(c) > 0.1  # the law is fuzzy over this motion
    scale = np.max(np.abs(modal))
    np.testing.assert_allclose(u_red, closed, rtol=0, atol=1e-12 * scale)
    deviation = np.max(np.abs(u_full - closed)) / scale
    print(f"\nfull model's deviation from the quasi-static closed form: {deviation:.1e}")
    assert deviation < 2e-3, deviation


def test_prototype_reduced_within_the_band(prototype):
    """The prototype with 8 modes per rod (0.5–3.9 kHz), modes 5–8 (≥ 2.4 kHz)
    condensed (against the 1 kHz Nyquist of 0.5 ms samples, a tolerance of 0.3): the
    pose at the samples of a 20 µm, 0.5 ms impulse record (0.1 s) agrees with the full
    model to 0.2 % of its largest value per channel (the impulse's spectrum reaches the
    condensed modes; measured 0.04 %)."""
    model = prototype.with_options(n_modes=8)
    ts = np.arange(0.0, 0.1 + 1e-12, 5e-4)
    reduced, choice = jaxhex.BandReduction(tolerance=0.3).apply(model, ts, verbose=False)
    assert choice.n_dynamic == 4, choice.reason
    excitation = jaxhex.Excitation(drive=jaxhex.impulse(1, 20e-6, 5e-4, 1e-3))
    x_full = np.asarray(jaxhex.simulate(model, excitation, ts).X)
    x_red = np.asarray(jaxhex.simulate(reduced, excitation, ts).X)
    err = np.max(np.abs(x_red - x_full), 0) / np.max(np.abs(x_full), 0)
    print("\nrelative pose error per channel", err)
    assert np.all(err < 2e-3), err


@pytest.mark.slow  # the forward-mode compile of a 12-mode robot: ≈ 2 min at load 12
def test_forward_derivatives_against_central_differences(stiff):
    """`jax.jacfwd` of the reduced stiff-rod robot's pose (fuzzy rods, C² ramp) with
    respect to a scale of `C_m` and of `A_1`, against central differences of the same
    solve (relative step 1e-4; rtol 1e-11)."""
    law = stiff.rods.stiffness
    smooth = jaxhex.FuzzyStiffness(
        law.C_m, law.C_a, law.dC_m, law.dC_a, law.A_1, law.A_2, smooth=True
    )
    model = eqx.tree_at(lambda m: m.rods.stiffness, stiff, smooth)
    model = model.with_options(variant=jaxhex.BandReducedRodModel(1))
    excitation = jaxhex.Excitation(drive=jaxhex.impulse(1, 60e-6, 2e-3, 1e-3))
    ts = jnp.linspace(0.0, 0.01, 21)

    @jax.jit
    def pose(theta):
        s = eqx.tree_at(
            lambda s: (s.C_m, s.A_1), smooth, (smooth.C_m * theta[0], smooth.A_1 * theta[1])
        )
        m = eqx.tree_at(lambda m: m.rods.stiffness, model, s)
        traj = jaxhex.simulate(
            m, excitation, ts, rtol=1e-11, atol=1e-17, adjoint=diffrax.ForwardMode()
        )
        return traj.X

    theta = jnp.ones(2)
    jac = np.asarray(jax.jacfwd(pose)(theta))
    h = 1e-4
    for k in range(2):
        e = jnp.zeros(2).at[k].set(h)
        fd = (np.asarray(pose(theta + e)) - np.asarray(pose(theta - e))) / (2 * h)
        scale = np.max(np.abs(fd))
        assert scale > 0
        np.testing.assert_allclose(jac[..., k], fd, rtol=0, atol=2e-4 * scale)
