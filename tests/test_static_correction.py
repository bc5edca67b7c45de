"""The static-correction variant against the continuum rod and against its own linearisation.

Exact answers for one undamped rod (base fixed, top end loaded by the hinge force T):
the top end's dynamic stiffness `K(ω) = −T/u_R = C x cot x − ω² m_j`, `x = ω √(m_r/C)`,
and the transfer `u_R → u_mid`, `W1 = 1/(2 cos(x/2))`. Both are computed from the
implemented rate functions (their Jacobians), not from the formulas of the module.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

import jaxhex
from jaxhex._physics._rods._static_correction import N_RESIDUAL, mode_table, w1_static_correction

NS = (1, 2, 4, 8, 16)
RATIO = 0.3  # ω / p_1 of the low-frequency checks


def _rods(prototype, n):
    rods = prototype.rods
    return eqx.tree_at(
        lambda r: (r.modal_damping, r.drive_damping), rods, (jnp.zeros((6, n)), jnp.zeros(6))
    )


def _rod_transfers(prototype, n, static_correction, omegas):
    """`K(ω)` and `W1(ω)` of rod 1 from the Jacobian of the rate function."""
    rods = _rods(prototype, n)
    lengths = prototype.rod_lengths
    variant = (
        jaxhex.StaticCorrectionRodModel() if static_correction else jaxhex.ConsistentRodModel()
    )
    zero6 = jnp.zeros(6)
    y0 = variant.rest_state(rods)
    assert y0.modal.shape == (6, n + N_RESIDUAL if static_correction else n)
    flat, unravel = ravel_pytree(y0)
    inputs = jaxhex.RodInputs(zero6, zero6, zero6, zero6, zero6)

    @jax.jit
    def matrices(flat):
        def f(y, force):
            return ravel_pytree(variant.rates(rods, lengths, unravel(y), inputs, force))[0]

        def out(y):
            state = unravel(y)
            return jnp.stack([state.top[0], variant.midsection(rods, lengths, state, inputs)[0]])

        return (
            jax.jacfwd(f, 0)(flat, zero6),
            jax.jacfwd(f, 1)(flat, zero6)[:, 0],
            jax.jacfwd(out)(flat),
        )

    a, b, c = (np.asarray(x) for x in matrices(flat))
    c_top, c_mid = c
    k, w1 = [], []
    for w in omegas:
        h = np.linalg.solve(1j * w * np.eye(a.shape[0]) - a, b)
        k.append(-1.0 / (c_top @ h))
        w1.append((c_mid @ h) / (c_top @ h))
    return np.array(k), np.array(w1)


def _continuum(prototype, omegas):
    m_r = float(prototype.rod_masses[0])
    c = float(prototype.rods.stiffness.nominal()[0])
    m_j = float(prototype.rods.joint_mass[0])
    x = omegas * np.sqrt(m_r / c)
    return (
        c * x / np.tan(x) - omegas**2 * m_j,
        1.0 / (2.0 * np.cos(x / 2)),
        c,
        np.pi * np.sqrt(c / m_r),
    )


def _order(ns, err):
    """Local order of convergence from the last two N (the tails are asymptotic)."""
    return -np.log(err[-1] / err[-2]) / np.log(ns[-1] / ns[-2])


@pytest.fixture(scope="module")
def errors(prototype):
    _, _, c, p1 = _continuum(prototype, np.array([1.0]))
    w = np.array([1e-3 * p1, RATIO * p1])
    k_ex, w1_ex, _, _ = _continuum(prototype, w)
    out = {}
    for sc in (False, True):
        rows = [_rod_transfers(prototype, n, sc, w) for n in NS]
        out[sc] = {
            "k_static": np.array([abs(k[0] - k_ex[0]) / c for k, _ in rows]),
            "k": np.array([abs(k[1] - k_ex[1]) / c for k, _ in rows]),
            "w1": np.array([abs(w1[1] - w1_ex[1]) / w1_ex[1] for _, w1 in rows]),
            "w1_rows": [w1 for _, w1 in rows],
        }
    return out, w


def test_static_limit_is_exact_for_both(errors):
    """Craig–Bampton: the end compliance at ω → 0 is the rod's C for every N (here at
    ω = 10⁻³ p_1, where the continuum's `C − ω² (m_r/3 + m_j)` is off C by 6·10⁻⁶)."""
    out, _ = errors
    for sc in (False, True):
        assert np.all(out[sc]["k_static"] < 1e-9), out[sc]["k_static"]


def test_dynamic_stiffness_converges_faster(errors):
    """Plain truncation misses the residual flexibility `ω⁴ Σ_{i>N} g_i²/p_i²` (error
    ∝ N⁻³); the residual modes carry it and the next term (the error starts at ω⁸ with a
    tail ∝ N⁻⁷)."""
    out, _ = errors
    plain, sc = out[False]["k"], out[True]["k"]
    q_plain, q_sc = _order(NS, plain), _order(NS, sc)
    print(f"\n|ΔK|/C at ω = {RATIO} p_1: plain {plain}, order {q_plain:.2f}")
    print(f"                       static correction {sc}, order {q_sc:.2f}")
    assert 2.6 < q_plain < 3.3
    assert q_sc > 6.0
    assert np.all(sc < plain / 1000)


def test_w1_slope_converges_faster(errors):
    """`W1` near ω = 0: plain error = the slope tail `ω² Σ_{i>N} K_1i` (∝ N⁻³); with the
    static correction the slope is exact and the error starts at ω⁴ (tail ∝ N⁻⁵)."""
    out, w = errors
    plain, sc = out[False]["w1"], out[True]["w1"]
    q_plain, q_sc = _order(NS, plain), _order(NS, sc)
    print(f"\n|ΔW1|/W1 at ω = {RATIO} p_1: plain {plain}, order {q_plain:.2f}")
    print(f"                        static correction {sc}, order {q_sc:.2f}")
    assert 2.6 < q_plain < 3.3
    assert q_sc > 4.4
    assert np.all(sc < plain / 100)
    # Slope at ω → 0: (W1 − 1/2)/ω² → l²/(16a²) = m_r/(16 C), exactly with the correction.
    slope_exact = (out[True]["w1_rows"][0][0].real - 0.5) / w[0] ** 2
    for n, row in zip(NS, out[True]["w1_rows"]):
        np.testing.assert_allclose((row[0].real - 0.5) / w[0] ** 2, slope_exact, rtol=1e-5)
    k_tail = np.array([(r[0].real - 0.5) / w[0] ** 2 for r in out[False]["w1_rows"]])
    assert np.all(np.abs(k_tail / slope_exact - 1) > 1e-4)  # plain: slope visibly off


def test_w1_formula_matches_rates(prototype, errors):
    """`w1_static_correction` (the transfer written from the mode table) is the
    transfer of the implemented rates."""
    out, w = errors
    m_r = float(prototype.rod_masses[0])
    c = float(prototype.rods.stiffness.nominal()[0])
    length = float(prototype.rod_lengths[0])
    a = length * np.sqrt(c / m_r)
    for n, row in zip(NS, out[True]["w1_rows"]):
        formula = np.asarray(w1_static_correction(1j * w, length, a, 0.0, n))
        np.testing.assert_allclose(row, formula, rtol=1e-10)
    plain = np.asarray(jaxhex.w1_transfer(1j * w, length, a, 0.0, 4))
    np.testing.assert_allclose(out[False]["w1_rows"][2], plain, rtol=1e-10)


def test_residual_modes_reproduce_tail_sums():
    """The two residual modes carry `Σ g²/p²`, `Σ g²/p⁴` of their group and the slope
    tail `Σ φ g^R/p²` (units m_r = C = 1, i.e. the sums of the mode table)."""
    n = 3
    t = mode_table(n, True)
    i = np.arange(n + 1, 400_001, dtype=float)
    for j, parity in ((n, 1), (n + 1, 0)):
        group = i[i % 2 == parity]
        k, g = t["kappa"][j], t["gamma"][j]
        np.testing.assert_allclose(g**2 / k**2, np.sum(group**-4.0), rtol=1e-9)
        np.testing.assert_allclose(g**2 / k**4, np.sum(group**-6.0), rtol=1e-9)
    slope = np.sum(np.round(np.sin(i * np.pi / 2)) / i**3)
    np.testing.assert_allclose(t["gamma"][n] * t["shape"][n] / t["kappa"][n] ** 2, slope, rtol=1e-9)
    # Effective top mass stays positive: Σ γ² over retained + residual ≤ π²/6.
    assert np.sum(t["gamma"] ** 2) <= np.pi**2 / 6
    with pytest.raises(ValueError, match="n_modes"):
        mode_table(0, True)


@pytest.mark.parametrize("damped", [False, True])
def test_assemble_linear_matches_vector_field(prototype, damped):
    model = prototype.with_options(n_modes=2, variant="static_correction")
    if not damped:
        model = eqx.tree_at(
            lambda m: (m.rods.drive_damping, m.rods.hinge_damping, m.rods.modal_damping),
            model,
            (jnp.zeros(6), jnp.zeros(6), jnp.zeros_like(model.rods.modal_damping)),
        )
    assert model.rest_state().rods.modal.shape == (6, 2 + N_RESIDUAL)
    flat, unravel = ravel_pytree(model.rest_state())
    exc = jaxhex.Excitation()
    jac = jax.jit(jax.jacfwd(lambda y: ravel_pytree(model.vector_field(0.0, unravel(y), exc))[0]))(
        flat
    )
    system = eqx.filter_jit(jaxhex.assemble_linear)(model)
    assert system.M.shape == (12 + 6 * (2 + N_RESIDUAL),) * 2
    eig_mk = np.linalg.eigvals(np.asarray(system.state_matrix()))
    eig_vf = np.linalg.eigvals(np.asarray(jac))
    if damped:
        eig_vf, eig_mk = np.sort_complex(eig_vf), np.sort_complex(eig_mk)
    else:  # purely imaginary pairs: compare the frequencies
        assert np.max(np.abs(eig_vf.real)) < 1e-6 * np.max(np.abs(eig_vf))
        eig_vf, eig_mk = np.sort(np.abs(eig_vf.imag)), np.sort(np.abs(eig_mk.imag))
    rel = np.max(np.abs(eig_vf - eig_mk) / np.abs(eig_mk))
    print(f"{'damped' if damped else 'undamped'}: max rel. eigenvalue difference {rel:.2e}")
    assert rel <= 1e-10
    assert np.all(np.linalg.eigvalsh(np.asarray(system.M)) > 0)


def test_platform_modes_converge_faster(prototype):
    """System level: the eigenvalues of the whole hexapod below the first rod mode. With
    N = 2 the correction lands closer to the N = 16 answer than plain N = 2 does."""

    def low_modes(model):
        system = eqx.filter_jit(jaxhex.assemble_linear)(model)
        lam = np.linalg.eigvals(np.asarray(system.state_matrix()))
        lam = lam[lam.imag > 0]
        return lam[np.argsort(lam.imag)][:6]

    ref = low_modes(prototype.with_options(n_modes=16))
    plain = low_modes(prototype.with_options(n_modes=2))
    sc = low_modes(prototype.with_options(n_modes=2, variant="static_correction"))
    e_plain = np.max(np.abs(plain - ref) / np.abs(ref))
    e_sc = np.max(np.abs(sc - ref) / np.abs(ref))
    print(f"\nplatform eigenvalues, N = 2 vs N = 16: plain {e_plain:.2e}, corrected {e_sc:.2e}")
    assert e_sc < e_plain / 10


@pytest.mark.slow
def test_variant_runs_through_simulate(prototype):
    """The variant simulates; its pose is within the truncation error of N = 16."""
    exc = jaxhex.Excitation(jaxhex.impulse(1, 10e-6, 0.5e-3))
    ts = jnp.linspace(0.0, 0.01, 21)
    sc = jaxhex.simulate(
        prototype.with_options(variant="static_correction"), exc, ts, outputs=("midsection",)
    )
    ref = jaxhex.simulate(prototype.with_options(n_modes=16), exc, ts, outputs=("midsection",))
    rel = np.max(np.abs(np.asarray(sc.X - ref.X))) / np.max(np.abs(np.asarray(ref.X)))
    print(f"\nN = 4 static correction vs N = 16 plain, 10 ms impulse: max rel. {rel:.2e}")
    assert rel < 0.02
    assert np.all(np.isfinite(np.asarray(sc.midsection)))
    with pytest.raises(ValueError, match="variant"):
        prototype.with_options(variant="static-correction")
