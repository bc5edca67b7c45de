"""The reach test of fuzzy breakpoints: a breakpoint near the largest elongation the
rods reach is bounded from above only when the record sees the regime beyond it.

Before the test, a fit that ended with `A_2` just below the largest elongation reported
`C_a` and `A_2` with small Gauss–Newton errors 22–35 SE from the truth (the truth beyond
every reached amplitude): a few samples above `A_2` made the Jacobian regular.
"""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex
from jaxhex._identification._least_squares import probe, uncertainty
from jaxhex._identification._problem import make_problem
from jaxhex._identification._reach import EDGE, largest_elongation, reach_tests
from jaxhex._identification._starts import start_point
from tests.synthetic import make_record, prototype_config

PULSE = [{"kind": "impulse", "rod": 1, "amplitude": 4e-4, "duration": 2e-3, "start": 2e-3}]
C_M, C_A = 6e5, 1.5e6
OPTIONS = jaxhex.FitOptions()
FREE = jaxhex.parse_free("C_m,C_a,A_1,A_2")


def _law(a_1, a_2, c_a=C_A):
    return {
        "rods.stiffness": {
            "kind": "fuzzy",
            "C_m": C_M,
            "C_a": c_a,
            "dC_m": 1e5,
            "dC_a": 2e5,
            "A_1": a_1,
            "A_2": a_2,
        }
    }


def _reach(config) -> float:
    # Independently of the reach test's own path (the fit's residual program): a plain
    # simulation of the pulse's rod elongations.
    traj = jaxhex.simulate(
        jaxhex.config_from_dict(config),
        jaxhex.excitation_from_dicts(PULSE),
        np.arange(201) * 5e-4,
        outputs=("elongation",),
        rtol=OPTIONS.rtol,
        atol=OPTIONS.atol,
    )
    return float(np.max(np.abs(traj.elongation)))


@pytest.fixture(scope="module")
def reach0():
    """The largest elongation (m) of the linear model with the small-amplitude peak."""
    return _reach(prototype_config(**{"rods.stiffness.C": C_M}))


def _assessed(tmp_path, truth_law, estimate):
    """The record of `truth_law`, and at `estimate` (C_m, C_a, A_1, A_2): the problem,
    its residuals, Jacobian and Gauss–Newton uncertainty, the model and the reach."""
    record = make_record(
        tmp_path / "r.csv", prototype_config(**truth_law), PULSE, duration=0.1, exact=False
    )
    model = jaxhex.record_model(record)
    refs, z = start_point(FREE, estimate)
    problem = make_problem(model, FREE, refs, [record])
    state = probe(jnp.asarray(z), problem, OPTIONS.max_steps)
    r, jac = np.asarray(state.residuals), np.asarray(state.jacobian)
    unc = uncertainty(jac, r, jnp.asarray(z), problem.physical, int(problem.n_data()))
    return record, model, problem, z, r, jac, unc


def test_a_2_near_the_reach_with_the_truth_beyond_is_bounded_only_below(tmp_path, reach0):
    a_1, a_2 = 0.3 * reach0, 4 * reach0  # the rods never leave the ramp
    truth = _law(a_1, a_2)
    reach = _reach(prototype_config(**truth))
    # The estimate: A_2 just below the reach, C_a on the same ramp — the law is the
    # truth's up to A_2 and flat on the last 5 % of the amplitudes.
    a_2e = 0.95 * reach
    c_ae = C_M + (C_A - C_M) * (a_2e - a_1) / (a_2 - a_1)
    record, model, problem, z, r, jac, unc = _assessed(tmp_path, truth, [C_M, c_ae, a_1, a_2e])
    assert np.all(np.isfinite(unc.standard_error))  # the few samples above A_2 suffice
    gn_error = (unc.estimate[3] - a_2) / unc.standard_error[3]
    print(f"reach {reach:.4g} m; Gauss–Newton: A_2 {gn_error:+.1f} SE from the truth")
    after, reasons, tests = reach_tests(problem, FREE, z, r, jac, unc, model, OPTIONS, None)
    print(tests, reasons)
    (test,) = tests
    assert test["parameter"] == "A_2" and test["bounded_above"] is False
    assert test["delta_chi2"] < test["threshold"]
    assert abs(test["largest_elongation"] / reach - 1) < 0.05
    assert np.isinf(after.standard_error[1]) and np.isinf(after.standard_error[3])
    assert after.interval[3, 1] == np.inf and after.interval[1, 1] == np.inf  # C_a rises
    assert after.interval[3, 0] == unc.interval[3, 0]  # the lower bound stands
    assert after.interval[3, 0] < a_2 and after.interval[1, 0] < C_A  # now covering
    np.testing.assert_array_equal(after.standard_error[[0, 2]], unc.standard_error[[0, 2]])
    assert set(reasons) == {"C_a", "A_2"} and "bounded at most from below" in reasons["A_2"]


def test_a_2_inside_the_reach_stays_bounded(tmp_path, reach0):
    truth = _law(0.3 * reach0, 0.65 * reach0)
    record, model, problem, z, r, jac, unc = _assessed(
        tmp_path, truth, [C_M, C_A, 0.3 * reach0, 0.65 * reach0]
    )
    # The reach comes from the fit's residual program: the same elongations as a
    # simulation of its own (the estimate is the truth here).
    peak = largest_elongation(problem, z)
    assert np.max(peak) == pytest.approx(_reach(prototype_config(**truth)), rel=1e-6)
    after, reasons, tests = reach_tests(problem, FREE, z, r, jac, unc, model, OPTIONS, None)
    print(tests)
    (test,) = tests
    assert EDGE * test["largest_elongation"] <= 0.65 * reach0 < test["largest_elongation"]
    assert test["bounded_above"] is True and test["delta_chi2"] > 10 * test["threshold"]
    assert not reasons and after is unc


def test_a_1_near_the_reach_with_a_linear_record_takes_c_a_and_a_2_with_it(tmp_path, reach0):
    truth = _law(2 * reach0, 3 * reach0)  # the record is linear: C_m throughout
    record, model, problem, z, r, jac, unc = _assessed(
        tmp_path, truth, [C_M, C_A, 0.9 * reach0, 3 * reach0]
    )
    after, reasons, tests = reach_tests(problem, FREE, z, r, jac, unc, model, OPTIONS, None)
    print(tests, reasons)
    (test,) = tests  # A_2 goes with A_1: not tested again
    assert test["parameter"] == "A_1" and test["bounded_above"] is False
    assert np.isinf(after.standard_error[1:]).all() and np.isfinite(after.standard_error[0])
    assert after.interval[2, 1] == np.inf and after.interval[2, 0] == unc.interval[2, 0]
    for j in (1, 3):  # C_a and A_2 act only beyond the reach: their whole domain
        assert after.interval[j, 0] == 0.0 and after.interval[j, 1] == np.inf
    assert set(reasons) == {"C_a", "A_1", "A_2"}


@pytest.mark.slow
def test_an_ensemble_member_gets_the_reach_test(tmp_path, reach0):
    # Each record of an ensemble fitted alone gets the same test as a single fit: on
    # records that stay linear (C_m throughout), A_1 started near the largest elongation
    # is bounded only from below, and C_a and A_2 go with it — so the member falls out of
    # the amplitude class of C_a in `ensemble_fuzzy_numbers`.
    truth = _law(2 * reach0, 3 * reach0)
    records = [
        make_record(
            tmp_path / f"e{seed}.csv",
            prototype_config(**truth),
            PULSE,
            duration=0.1,
            seed=seed,
            exact=False,
        )
        for seed in (0, 1)
    ]
    models = [jaxhex.record_model(r) for r in records]
    start = {"C_m": C_M, "C_a": C_A, "A_1": 0.9 * reach0, "A_2": 3 * reach0}
    res = jaxhex.identify_ensemble(
        records, FREE, model=models, start=start, windows=(1.0,), progress=False
    )
    print(res.summary())
    for k in range(2):
        (test,) = res.reach[k]
        assert test["parameter"] == "A_1" and test["bounded_above"] is False
        assert np.isinf(res.standard_error[k, 1:]).all()
        assert np.isfinite(res.standard_error[k, 0])
        assert any("bounded at most from below" in w for w in res.warnings[k])
    row = res.to_dict()["records"][0]
    assert row["reach_tests"][0]["parameter"] == "A_1" and row["warnings"]
    # Each member's solver tolerances are checked too (reported, never refitted).
    for check in res.tolerance:
        assert 0.0 <= check["shift_se"] < 0.05 and check["refit"] is False
    assert row["tolerance_check"]["atol"] == jaxhex.FitOptions().atol
