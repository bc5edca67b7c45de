"""Rods that bend (`_rods/_bending.py`): the bending frequencies against the closed form
and a finite-element beam, the lateral end reaction against a finite-element beam under
prescribed end motion, the coupled platform's eigenvalues, the reduction to the axial
model, and the gradient with respect to the bending stiffness against finite
differences. The finite-element beam is written here, independent of the model."""

import diffrax
import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import jaxhex

EI, RHO, AREA, LENGTH = 5.5e3, 7850.0, 3.0e-4, 0.44  # N·m², kg/m³, m², m


def fe_beam(n_el: int, length=LENGTH, ei=EI, rho_a=RHO * AREA):
    """Euler–Bernoulli beam, `n_el` Hermite-cubic elements, consistent mass: global `M`,
    `K` over the DOFs (w_0, θ_0, w_1, θ_1, …)."""
    h = length / n_el
    k_e = ei / h**3 * np.array(
        [[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
         [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]]
    )  # fmt: skip
    m_e = rho_a * h / 420 * np.array(
        [[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
         [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]]
    )  # fmt: skip
    n = 2 * (n_el + 1)
    M, K = np.zeros((n, n)), np.zeros((n, n))
    for e in range(n_el):
        i = slice(2 * e, 2 * e + 4)
        M[i, i] += m_e
        K[i, i] += k_e
    return M, K


def test_bending_frequencies_closed_form_and_fe():
    """`ω_j = (jπ/l)² √(EI/ρA)` (the implemented constants) against the closed form and
    a 40-element pinned–pinned beam."""
    n_b = 4
    model = jaxhex.load_prototype().with_options(variant=jaxhex.BendingRodModel(EI, n_b))
    rods = model.rods
    lengths = jnp.full(6, LENGTH)
    _, _, omega, _ = model.variant.constants(rods, lengths)
    closed = (np.arange(1, n_b + 1) * np.pi / LENGTH) ** 2 * np.sqrt(EI / (RHO * AREA))
    np.testing.assert_allclose(np.asarray(omega)[0, 0], closed, rtol=1e-14)
    M, K = fe_beam(40)
    free = [i for i in range(M.shape[0]) if i not in (0, M.shape[0] - 2)]  # w = 0 at both ends
    w2 = scipy.linalg.eigh(K[np.ix_(free, free)], M[np.ix_(free, free)], eigvals_only=True)
    fe = np.sqrt(w2[:n_b])
    err = np.max(np.abs(fe - closed) / closed)
    print(f"\nbending frequencies {closed / 2 / np.pi} Hz; 40-element FE max rel. diff {err:.1e}")
    assert err < 1e-5


def _pulse(t, amplitude=1e-6, tau=4e-3):
    """`w_R(t) = A sin⁴(πt/τ)` for `t ≤ τ`, 0 after: C³, its content below ≈ 1 kHz."""
    s = jnp.where(t < tau, jnp.sin(jnp.pi * t / tau), 0.0)
    return amplitude * s**4


def _fe_reaction(ts, n_el=48, substeps=40):
    """Force the beam exerts on its top joint (N) under the prescribed top motion, base
    pinned, both ends free to rotate: `−(M_p· ẍ + K_p· x)` on the prescribed DOF.
    Newmark's average-acceleration rule (unconditionally stable, second order) with
    `substeps` steps per output interval."""
    M, K = fe_beam(n_el)
    n = M.shape[0]
    top = n - 2
    free = np.array([i for i in range(n) if i not in (0, top)])
    Mff, Kff = M[np.ix_(free, free)], K[np.ix_(free, free)]
    Mfp, Kfp = M[free, top], K[free, top]
    t_all = np.linspace(0.0, float(ts[-1]), (len(ts) - 1) * substeps + 1)
    h = t_all[1] - t_all[0]
    w = np.asarray(jax.vmap(_pulse)(jnp.asarray(t_all)))
    wdd = np.asarray(jax.vmap(jax.grad(jax.grad(_pulse)))(jnp.asarray(t_all)))
    force = -np.outer(w, Kfp) - np.outer(wdd, Mfp)
    lu = scipy.linalg.lu_factor(Mff + 0.25 * h * h * Kff)
    x, v = np.zeros(free.size), np.zeros(free.size)
    a = np.linalg.solve(Mff, force[0])
    reaction = np.zeros(len(t_all))
    for i in range(len(t_all)):
        if i > 0:
            pred = x + h * v + 0.25 * h * h * a
            a_new = scipy.linalg.lu_solve(lu, force[i] - Kff @ pred)
            x = pred + 0.25 * h * h * a_new
            v = v + 0.5 * h * (a + a_new)
            a = a_new
        reaction[i] = -(
            M[top, free] @ a + M[top, top] * wdd[i] + K[top, free] @ x + K[top, top] * w[i]
        )
    return reaction[::substeps]


def _modal_reaction(ts, n_b):
    """The same from the implementation: `lateral_reaction` on the modal coordinates."""
    m_r = RHO * AREA * LENGTH
    model = jaxhex.load_prototype().with_options(variant=jaxhex.BendingRodModel(EI, n_b, 0.0))
    _, g_top, omega, xi = (
        np.asarray(a)[0, 0] for a in model.variant.constants(model.rods, jnp.full(6, LENGTH))
    )
    w_dd = jax.grad(jax.grad(_pulse))

    def rhs(t, y, args):
        r, rd = y[:n_b], y[n_b:]
        _, acc = jaxhex.lateral_reaction(m_r, g_top, omega, xi, r, rd, w_dd(t))
        return jnp.concatenate([rd, acc])

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rhs), diffrax.Tsit5(), 0.0, float(ts[-1]), 1e-6, jnp.zeros(2 * n_b),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=1e-10, atol=1e-20), max_steps=200_000,
    )  # fmt: skip
    react, _ = jax.vmap(
        lambda y, t: jaxhex.lateral_reaction(m_r, g_top, omega, xi, y[:n_b], y[n_b:], w_dd(t))
    )(sol.ys, ts)
    return np.asarray(react)


@pytest.fixture(scope="module")
def fe_reference():
    ts = jnp.linspace(0.0, 0.012, 1201)
    return ts, _fe_reaction(ts)


def test_lateral_reaction_matches_fe_beam(fe_reference):
    """Prescribed sideways motion of the top end (a 4 ms pulse that rings the first
    bending mode): the modal reaction converges to the FE beam's as modes are added."""
    ts, fe = fe_reference
    scale = np.max(np.abs(fe))
    errors = {}
    for n_b in (1, 2, 4, 8):
        errors[n_b] = float(np.max(np.abs(_modal_reaction(ts, n_b) - fe)) / scale)
    print(f"\npeak reaction {scale:.3e} N; max error / peak by N_b: {errors}")
    assert errors[8] < 1e-5 and errors[4] < 1e-4
    assert errors[8] < errors[4] < errors[2] < errors[1]


def test_coupled_eigenvalues_contain_the_bending_modes():
    """With the platform pinned (huge mass and inertia) the linearised coupled model's
    spectrum holds each rod's two-plane bending pair at the closed-form frequencies."""
    proto = jaxhex.load_prototype()
    model = proto.with_options(variant=jaxhex.BendingRodModel(EI, 2, 0.0))

    model = eqx.tree_at(
        lambda m: (m.platform.mass, m.platform.inertia),
        model,
        (jnp.asarray(1e12), jnp.eye(3) * 1e12),
    )
    y0 = model.rest_state()
    flat, unravel = jax.flatten_util.ravel_pytree(y0)
    exc = jaxhex.Excitation()
    jac = jax.jacfwd(
        lambda y: jax.flatten_util.ravel_pytree(model.vector_field(0.0, unravel(y), exc))[0]
    )(flat)
    freqs = np.abs(np.linalg.eigvals(np.asarray(jac)).imag)
    rods = model.rods
    omega = np.asarray(
        jaxhex.bending_frequencies(jnp.full(6, EI), rods.density, rods.area, model.rod_lengths, 2)
    )
    for w in omega.ravel():
        assert np.min(np.abs(freqs - w)) / w < 1e-8


@pytest.mark.slow
def test_reduces_to_the_axial_model():
    """E_b I_b → ∞ and m_r → 0: the bending variant's platform response approaches the
    axial model's, in proportion to the rod mass."""

    proto = jaxhex.load_prototype()
    exc = jaxhex.Excitation(drive=jaxhex.impulse(rod=1, amplitude=10e-6, duration=0.5e-3))
    ts = jnp.linspace(0.0, 0.02, 81)
    diffs = []
    for scale in (1e-2, 1e-3):
        light = eqx.tree_at(lambda m: m.rods.density, proto, proto.rods.density * scale)
        axial = np.asarray(jaxhex.simulate(light, exc, ts, max_steps=2_000_000).X)
        bend = light.with_options(variant=jaxhex.BendingRodModel(EI * 1e2, 2))
        bent = np.asarray(jaxhex.simulate(bend, exc, ts, max_steps=2_000_000).X)
        diffs.append(np.max(np.abs(bent - axial)) / np.max(np.abs(axial)))
    print(f"\nmax |X_bending − X_axial| / max |X|: {diffs} (rod mass × 1e-2, 1e-3)")
    assert diffs[1] < 1e-3
    assert diffs[1] < 0.2 * diffs[0]


@pytest.mark.slow
def test_gradient_by_bending_stiffness_matches_finite_differences():
    proto = jaxhex.load_prototype()
    exc = jaxhex.Excitation(drive=jaxhex.impulse(rod=1, amplitude=10e-6, duration=0.5e-3))
    ts = jnp.linspace(0.0, 0.01, 41)

    def loss(ei):
        model = proto.with_options(variant=jaxhex.BendingRodModel(ei, 1))
        X = jaxhex.simulate(model, exc, ts, rtol=1e-10, atol=1e-16).X
        return jnp.sum(X[:, :2] ** 2) * 1e12

    g = float(jax.jit(jax.grad(loss))(EI))
    h = 1e-4 * EI
    fd = (float(loss(EI + h)) - float(loss(EI - h))) / (2 * h)
    print(f"\nd loss/d EI: autodiff {g:.6e}, central FD {fd:.6e}")
    assert abs(g - fd) <= 1e-5 * abs(fd)


def test_finite_kinematics_and_rates_alone_are_refused():
    proto = jaxhex.load_prototype()
    model = proto.with_options(kinematics="finite", variant=jaxhex.BendingRodModel(EI))
    exc = jaxhex.Excitation()
    with pytest.raises(ValueError, match="small-angle"):
        model.vector_field(0.0, model.rest_state(), exc)
    with pytest.raises(ValueError, match="linear"):
        jaxhex.assemble_linear(proto.with_options(variant=jaxhex.BendingRodModel(EI)))


@pytest.mark.slow
def test_bending_study_quick(tmp_path):
    from experiments import paper000_bending

    result = paper000_bending.main(quick=True, out_dir=tmp_path)
    assert (tmp_path / "paper000_bending.png").stat().st_size > 10_000
    proto = result["robots"]["prototype"]
    axial, bending = proto["fig10"]["axial"], proto["fig10"]["bending"]
    # the rods' lateral inertia lowers the lateral modes; the axial fit then softens C
    assert bending["lowest_modes_hz"][0] < axial["lowest_modes_hz"][0]
    assert proto["identification"]["bending"]["C_bias"] < 0
