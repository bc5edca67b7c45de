"""`SplitExponential` (jaxhex/_solution/_split_solver.py) against `simulate` at tight tolerance:
the same trajectory on linear-stiffness models (small-angle and finite kinematics,
consistent and static-correction rods), fourth-order convergence, forward-mode
derivatives against finite differences, vmap, and its measured limits on fuzzy rods."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex
from jaxhex._solution._split_solver import phi_functions


def _error(x, ref):
    x, ref = np.asarray(x), np.asarray(ref)
    return float(np.max(np.max(np.abs(x - ref), axis=0) / np.max(np.abs(ref), axis=0)))


# A 2 ms half-sine (as the fuzzy records): the input is sampled at the stage times
# only, so a pulse must span several steps (a 0.5 ms pulse at 2 substeps: 2.7e-3).
IMPULSE = jaxhex.Excitation(jaxhex.impulse(1, 100e-6, 2e-3, start=1e-3))


@pytest.fixture(scope="module")
def prototype():
    return jaxhex.load_prototype()


def test_phi_functions_match_closed_forms():
    rng = np.random.default_rng(0)
    z = rng.standard_normal((6, 6)) * 3.0
    phi = phi_functions(jnp.asarray(z))
    w, v = np.linalg.eig(z)
    vi = np.linalg.inv(v)

    def f(fn):
        return np.real(v @ np.diag(fn(w)) @ vi)

    closed = [
        f(np.exp),
        f(lambda x: (np.exp(x) - 1) / x),
        f(lambda x: (np.exp(x) - 1 - x) / x**2),
        f(lambda x: (np.exp(x) - 1 - x - x**2 / 2) / x**3),
    ]
    for got, want in zip(phi, closed):
        np.testing.assert_allclose(
            np.asarray(got), want, rtol=1e-11, atol=1e-11 * np.abs(want).max()
        )


def test_linear_prototype_one_second_equals_reference(prototype):
    ts = np.linspace(0.0, 1.0, 2001)
    ref = jaxhex.simulate(prototype, IMPULSE, ts, rtol=1e-12, atol=1e-16, max_steps=1_000_000)
    traj = jaxhex.simulate(prototype, IMPULSE, ts, solver=jaxhex.SplitExponential(substeps=4))
    err = _error(traj.X, ref.X)
    print(f"prototype, 1 s, 4 substeps: {err:.2e} against rtol 1e-12, {int(traj.num_steps)} steps")
    assert int(traj.num_steps) == 8000
    assert err <= 1e-6


@pytest.fixture(scope="module")
def finite_prototype(prototype):
    return prototype.with_options(kinematics="finite")


@pytest.mark.slow
def test_order_of_convergence_finite_kinematics(finite_prototype):
    """log error vs log h: slope 4 (ETDRK4), on a nonlinear (finite-kinematics) model."""
    ts = np.linspace(0.0, 0.1, 201)
    exc = IMPULSE
    ref = jaxhex.simulate(finite_prototype, exc, ts, rtol=1e-12, atol=1e-16, max_steps=1_000_000)
    steps = (1, 2, 4)
    errs = [
        _error(
            jaxhex.simulate(
                finite_prototype, exc, ts, solver=jaxhex.SplitExponential(substeps=s)
            ).X,
            ref.X,
        )
        for s in steps
    ]
    h = 5e-4 / np.array(steps)
    slope = np.polyfit(np.log(h), np.log(errs), 1)[0]
    print(f"errors {errs}, fitted order {slope:.2f}")
    assert 3.5 <= slope <= 4.8
    assert errs[-1] <= 1e-6  # measured 5.6e-7 at 4 substeps


def test_static_correction_variant(prototype):
    model = prototype.with_options(variant="static_correction")
    ts = np.linspace(0.0, 0.1, 201)
    ref = jaxhex.simulate(model, IMPULSE, ts, rtol=1e-12, atol=1e-16, max_steps=1_000_000)
    traj = jaxhex.simulate(model, IMPULSE, ts, solver=jaxhex.SplitExponential(substeps=4))
    err = _error(traj.X, ref.X)
    print(f"static correction, 0.1 s, 4 substeps: {err:.2e}")
    assert err <= 1e-6


@pytest.mark.slow
def test_forward_mode_derivative_against_finite_differences(finite_prototype):
    ts = np.linspace(0.0, 0.05, 101)
    solver = jaxhex.SplitExponential(substeps=2)
    c0 = finite_prototype.rods.stiffness.C

    def final_pose(scale):
        m = eqx.tree_at(lambda m: m.rods.stiffness.C, finite_prototype, c0 * scale)
        traj = jaxhex.simulate(m, IMPULSE, ts, solver=solver, adjoint=diffrax.ForwardMode())
        return traj.X[-1]

    d_ad = np.asarray(jax.jit(jax.jacfwd(final_pose))(1.0))
    eps = 1e-5
    d_fd = (np.asarray(final_pose(1.0 + eps)) - np.asarray(final_pose(1.0 - eps))) / (2 * eps)
    rel = np.max(np.abs(d_ad - d_fd)) / np.max(np.abs(d_fd))
    print(f"jacfwd vs central FD: {rel:.2e}")
    assert rel <= 1e-5


def test_vmap_over_parameters(prototype):
    ts = np.linspace(0.0, 0.02, 41)
    solver = jaxhex.SplitExponential(substeps=2)
    c0 = prototype.rods.stiffness.C

    def run(scale):
        m = eqx.tree_at(lambda m: m.rods.stiffness.C, prototype, c0 * scale)
        return jaxhex.simulate(m, IMPULSE, ts, solver=solver).X

    scales = jnp.array([0.9, 1.1])
    batched = np.asarray(jax.vmap(run)(scales))
    for k in range(2):
        np.testing.assert_allclose(batched[k], np.asarray(run(scales[k])), rtol=1e-12, atol=1e-20)


def test_rejections(prototype):
    with pytest.raises(ValueError, match="uniformly spaced"):
        jaxhex.simulate(
            prototype, IMPULSE, np.array([0.0, 1e-3, 3e-3]), solver=jaxhex.SplitExponential()
        )
    with pytest.raises(ValueError, match="RodState"):
        jaxhex.simulate(
            prototype.with_options(variant="printed"),
            IMPULSE,
            np.linspace(0, 1e-3, 3),
            solver=jaxhex.SplitExponential(),
        )
    with pytest.raises(ValueError, match="substeps"):
        jaxhex.SplitExponential(substeps=0)


@pytest.mark.slow
def test_fuzzy_prototype_measured_limit():
    """The limit found on fuzzy rods (README "Performance"): with the amplitude-dependent
    modal stiffness in the explicit remainder the error stalls far above 1e-6."""
    model = jaxhex.load_config("data/records/prototype_fuzzy.toml")
    exc = jaxhex.Excitation(jaxhex.impulse(1, 100e-6, 2e-3, start=2e-3))
    ts = np.linspace(0.0, 0.3, 601)
    ref = jaxhex.simulate(model, exc, ts, rtol=1e-12, atol=1e-16, max_steps=10_000_000)
    errs = {
        s: _error(
            jaxhex.simulate(model, exc, ts, solver=jaxhex.SplitExponential(substeps=s)).X, ref.X
        )
        for s in (4, 8)
    }
    print(f"fuzzy prototype, 0.3 s: {errs}")
    assert 1e-6 < errs[8] < 1e-3
