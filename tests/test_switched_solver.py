"""`SwitchedExponential` (jaxhex/_solution/_switched_solver.py): exponential steps where the rod
law is linear, adaptive steps elsewhere. Checked against `simulate` at tight tolerance
on the prototype's fuzzy configuration: in the linear regime it is `SplitExponential`
step for step and converges with order 4; where the amplitude crosses the law's kinks
its error follows the adaptive steps' tolerance; a failed adaptive step fails the solve.
"""

import numpy as np
import pytest

import jaxhex

CONFIG = "data/records/prototype_fuzzy.toml"
PULSE = jaxhex.Excitation(jaxhex.impulse(1, 100e-6, 2e-3, start=1e-3))  # |δ| ≫ A_1
# |δ| < A_1, the pulse's kinks on output times (a kink inside a step is stepped
# adaptively)
SMALL = jaxhex.Excitation(jaxhex.impulse(1, 0.5e-6, 4e-3, start=2e-3))


def _error(x, ref):
    x, ref = np.asarray(x), np.asarray(ref)
    return float(np.max(np.max(np.abs(x - ref), axis=0) / np.max(np.abs(ref), axis=0)))


@pytest.fixture(scope="module")
def fuzzy():
    return jaxhex.load_config(CONFIG)


def test_linear_below_is_where_the_law_is_its_zero_amplitude_value():
    for smooth in (False, True):
        law = jaxhex.FuzzyStiffness(
            2e7, 5e7, 2e6, 4e6, [4e-6, 5e-6, 6e-6, 4.5e-6, 5.5e-6, 5e-6], 30e-6, 0.4, smooth
        )
        a1 = np.asarray(law.linear_below())
        np.testing.assert_array_equal(a1, np.asarray(law.A_1))
        for frac in (0.0, 0.5, 1.0):
            np.testing.assert_array_equal(law.secant(frac * a1), law.nominal())
        assert np.all(np.asarray(law.secant(1.01 * a1)) > np.asarray(law.nominal()))
    assert np.all(np.isinf(np.asarray(jaxhex.LinearStiffness(3e7).linear_below())))


def test_arguments_are_checked(fuzzy):
    for kwargs in ({"substeps": 0}, {"margin": 0.0}, {"margin": 1.5}, {"inner_max_steps": 0}):
        with pytest.raises(ValueError, match="SwitchedExponential"):
            jaxhex.SwitchedExponential(**kwargs)
    with pytest.raises(ValueError, match="uniform"):
        jaxhex.simulate(
            fuzzy, PULSE, np.array([0.0, 1e-3, 3e-3]), solver=jaxhex.SwitchedExponential()
        )


@pytest.mark.slow
def test_linear_regime_is_split_exponential_and_converges_with_order_four(fuzzy):
    ts = np.linspace(0.0, 0.04, 21)  # 2 ms outputs: steps large enough to see the order
    ref = jaxhex.simulate(fuzzy, SMALL, ts, outputs=("elongation",), rtol=1e-12, atol=1e-18)
    a1 = np.asarray(fuzzy.rods.stiffness.A_1)
    assert np.max(np.abs(np.asarray(ref.elongation)) / a1) < 0.5  # the premise
    errors = []
    for s in (1, 2, 4):
        sw = jaxhex.simulate(fuzzy, SMALL, ts, solver=jaxhex.SwitchedExponential(substeps=s))
        split = jaxhex.simulate(fuzzy, SMALL, ts, solver=jaxhex.SplitExponential(substeps=s))
        # every step exponential: the same numbers as SplitExponential
        np.testing.assert_allclose(np.asarray(sw.X), np.asarray(split.X), rtol=0, atol=1e-20)
        errors.append(_error(sw.X, ref.X))
    orders = np.log2(np.asarray(errors[:-1]) / np.asarray(errors[1:]))
    assert np.all(orders > 3.5), (errors, orders)  # measured: 4.1, 4.1


@pytest.mark.slow
def test_nonlinear_regime_follows_the_adaptive_tolerance(fuzzy):
    ts = np.linspace(0.0, 0.3, 601)
    ref = jaxhex.simulate(fuzzy, PULSE, ts, outputs=("elongation",), rtol=1e-12, atol=1e-16)
    a1 = np.asarray(fuzzy.rods.stiffness.A_1)
    el = np.abs(np.asarray(ref.elongation)) / a1
    # crosses the kinks, then decays below A_1 (after ≈ 0.21 s): both kinds of step
    assert el.max() > 10 and el[-100:].max() < 0.9
    split = jaxhex.simulate(fuzzy, PULSE, ts, solver=jaxhex.SplitExponential(substeps=2))
    errors = []
    for rtol in (1e-5, 1e-7, 1e-9):
        solver = jaxhex.SwitchedExponential(substeps=2, rtol=rtol, atol=1e-4 * rtol)
        errors.append(_error(jaxhex.simulate(fuzzy, PULSE, ts, solver=solver).X, ref.X))
    assert errors[0] > errors[1] > errors[2], errors
    assert errors[2] < 1e-7, errors
    # the exponential steps alone are far off on this run (the kinks)
    assert _error(split.X, ref.X) > 100 * errors[2]


@pytest.mark.slow
def test_an_adaptive_step_out_of_budget_fails_the_solve(fuzzy):
    ts = np.linspace(0.0, 0.01, 21)
    solver = jaxhex.SwitchedExponential(inner_max_steps=2)
    traj = jaxhex.simulate(fuzzy, PULSE, ts, solver=solver, throw=False)
    assert not bool(traj.ok)
    with pytest.raises(jaxhex.SimulationError):
        jaxhex.simulate(fuzzy, PULSE, ts, solver=solver)
