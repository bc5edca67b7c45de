"""Identification that tells the truth: parameters the record cannot determine, stalls,
failed simulations, misfits, priors, profiles and the outcome the command line reports.

Records here are synthetic (tests/synthetic.py) because what is tested is how a record
is *handled*; recovery from finite-element records is tested in test_identify.py and by
the robustness benchmark (experiments/robustness.py).
"""

import json

import numpy as np
import pytest

import jaxhex
from jaxhex import Outcome
from jaxhex.cli import main
from tests.synthetic import make_record, prototype_config

# Rods ten times stiffer than the prototype's: their first mode (≈ 2.2 kHz) lies above
# the 1 kHz Nyquist rate of 0.5 ms sampling, so the modal damping acts on nothing the
# record resolves. Hinge damping 2500 N·s/m.
STIFF = {"rods.stiffness.C": 2e7, "rods.hinge_damping": 2500.0}


@pytest.fixture(scope="module")
def stiff_record(tmp_path_factory):
    return make_record(tmp_path_factory.mktemp("stiff") / "stiff.csv", prototype_config(**STIFF))


def _errors(res, record):
    out = {}
    for j, lab in enumerate(res.labels):
        t = jaxhex.truth_value(record.truth, lab)
        out[lab] = ((res.estimate[j] - t) / t, (res.estimate[j] - t) / res.standard_error[j])
    return out


@pytest.mark.slow
def test_unobservable_damping_is_held_not_driven_to_a_bound(stiff_record):
    # Previously ξ went to its bound 1.0 with standard error 0 and "successful".
    model = jaxhex.record_model(stiff_record)
    free = jaxhex.parse_free("C,c_h,xi")
    start = {"C": 1.3 * 2e7, "c_h": 0.7 * 3e6, "xi": 0.0035}
    res = jaxhex.identify([stiff_record], free, model=model, start=start, progress=False)
    print(res.summary(stiff_record.truth))
    assert res.outcome is Outcome.CONVERGED, res.message
    assert "xi" in res.held and "Nyquist" in res.held["xi"]["reason"]
    # held at its start: the modal start fits ξ to the platform modes' dampings with a
    # weak prior, which moves a ξ that acts only above Nyquist by ~1e-6 of itself
    assert res.held["xi"]["value"] == pytest.approx(0.0035, rel=1e-4)
    assert res.start_stage["used"] and "xi" in res.start_stage["rows"]
    assert res.labels == ("C", "c_h") and res.path == "exact"
    errors = _errors(res, stiff_record)
    assert abs(errors["C"][0]) < 0.01 and abs(errors["c_h"][0]) < 0.05
    assert all(abs(e_se) < 3 for _, e_se in errors.values()), errors
    report = res.to_dict(stiff_record.truth)
    assert report["parameters"]["xi"]["held"] is True
    assert report["exit_code"] == 0


def test_a_prior_keeps_an_undetermined_parameter_free(stiff_record):
    model = jaxhex.record_model(stiff_record)
    free = jaxhex.parse_free("C,c_h,xi")
    prior = {"xi": (0.004, 0.001)}
    res = jaxhex.identify(
        [stiff_record], free, model=model, priors=prior, strategy=("window",), progress=False
    )
    assert not res.held and "xi" in res.labels
    j = res.labels.index("xi")
    # The record adds (almost) nothing: the posterior is the prior.
    assert abs(res.estimate[j] - 0.004) < 0.2 * 0.001
    assert 0.9 * 0.001 < res.standard_error[j] < 1.01 * 0.001
    assert res.to_dict()["parameters"]["xi"]["prior"] == {"mean": 0.004, "sd": 0.001}


def test_misfit_is_an_outcome_with_its_own_exit_code(tmp_path, stiff_record):
    # The robot states twice the hinge damping and only C is free: the fit finds its
    # optimum (C compensates, several starts agree), but the residuals are far above the
    # noise. Plot and JSON are still written.
    config = prototype_config(**{**STIFF, "rods.hinge_damping": 2 * STIFF["rods.hinge_damping"]})
    robot = tmp_path / "robot.toml"
    robot.write_text(jaxhex.toml_dumps(config))
    out, png = tmp_path / "fit.json", tmp_path / "fit.png"
    args = ["identify", str(stiff_record.path), "--config", str(robot), "--free", "C"]
    code = main([*args, "--strategy", "spectrum,window", "--out", str(out), "--plot", str(png)])
    report = json.loads(out.read_text())
    assert report["outcome"] == "misfit" and code == Outcome.MISFIT.exit_code == 3
    assert report["chi2_per_dof"] > report["misfit_band"][1]
    # Nominal and scaled intervals are both reported; the scaled one is wider by √(χ²/dof).
    entry = report["parameters"]["C"]
    ratio = entry["standard_error_scaled"] / entry["standard_error"]
    assert ratio == pytest.approx(np.sqrt(report["chi2"] / report["dof"]), rel=1e-9)
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert "Infinity" not in out.read_text() and "NaN" not in out.read_text()


@pytest.mark.slow
def test_a_fit_whose_best_compensation_is_a_rigid_rod_says_not_reached(tmp_path, stiff_record):
    # The robot states a hinge 40 % too soft (below the record's series stiffness) and
    # only C is free: the cost falls all the way to C → ∞ (rigid rods), still far above
    # the noise. The starts end at different points of that slope, none agree, and the
    # outcome says the optimum was not reached — never a confirmed misfit.
    config = prototype_config(**STIFF, **{"rods.hinge_stiffness": 1.8e6})
    robot = tmp_path / "robot.toml"
    robot.write_text(jaxhex.toml_dumps(config))
    out = tmp_path / "fit.json"
    args = ["identify", str(stiff_record.path), "--config", str(robot), "--free", "C"]
    code = main([*args, "--strategy", "spectrum,window", "--out", str(out)])
    report = json.loads(out.read_text())
    assert report["outcome"] == "not_reached" and code == Outcome.NOT_REACHED.exit_code == 8
    assert "a valley the fit still moves along" in report["message"]
    assert report["parameters"]["C"]["estimate"] > 10 * STIFF["rods.stiffness.C"]
    assert report["chi2_per_dof"] > report["misfit_band"][1]


@pytest.mark.slow
def test_a_failed_simulation_is_an_outcome_not_an_exception(tmp_path, stiff_record):
    # Every simulation hits the step limit: the fit reports `failed`, the JSON is written.
    model = jaxhex.record_model(stiff_record)
    options = jaxhex.FitOptions(path="adaptive", sim_max_steps=20)
    res = jaxhex.identify(
        [stiff_record],
        jaxhex.parse_free("C,c_h"),
        model=model,
        strategy=("window",),
        options=options,
        progress=False,
    )
    assert res.outcome is Outcome.FAILED and res.outcome.exit_code == 7
    jaxhex.write_identification_json(tmp_path / "f.json", res)
    report = json.loads((tmp_path / "f.json").read_text())
    assert report["outcome"] == "failed" and report["parameters"]["C"]["standard_error"] is None


@pytest.mark.slow
def test_profile_interval_matches_the_gaussian_one_where_the_cost_is_quadratic(stiff_record):
    model = jaxhex.record_model(stiff_record)
    free = jaxhex.parse_free("C,c_h")
    res = jaxhex.identify([stiff_record], free, model=model, progress=False)
    assert res.converged
    pr = jaxhex.profile([stiff_record], free, "C", model=model, result=res, points=11, span=0.03)
    lo, hi = pr.interval
    glo, ghi = res.interval[0]
    print(f"profile [{lo:.6g}, {hi:.6g}] vs Gaussian [{glo:.6g}, {ghi:.6g}]")
    assert lo is not None and hi is not None
    assert abs((hi - lo) / (ghi - glo) - 1) < 0.1
    assert lo < res.estimate[0] < hi
    assert np.min(pr.delta_chi2) == 0.0 and pr.delta_chi2[0] > pr.threshold


FUZZY = {
    "rods.stiffness": {
        "kind": "fuzzy",
        "C_m": 6e5,
        "C_a": 1.5e6,
        "dC_m": 1e5,
        "dC_a": 2e5,
        "A_1": 5e-6,
        "A_2": 3.5e-5,
    }
}
LONG_PULSE = [{"kind": "impulse", "rod": 1, "amplitude": 4e-4, "duration": 2e-3, "start": 2e-3}]


@pytest.mark.slow
def test_fuzzy_fit_reaches_the_truth_from_far_starts(tmp_path):
    # A decay through both amplitude regimes; starts 25–50 % off. Before: after the first
    # step the cost never moved (trial after trial rejected), and a flat-cost rule called
    # that convergence with C_m +77 %, A_1 +575 %. Now the breakpoints start on a grid
    # over the rods' amplitudes and a stall is never called converged.
    record = make_record(tmp_path / "f.csv", prototype_config(**FUZZY), LONG_PULSE, exact=False)
    model = jaxhex.record_model(record)
    free = jaxhex.parse_free("C_m,C_a,A_1,A_2")
    start = {"C_m": 9e5, "C_a": 1.1e6, "A_1": 7.5e-6, "A_2": 2e-5}
    res = jaxhex.identify([record], free, model=model, start=start, progress=False)
    print(res.summary(record.truth))
    assert res.outcome is Outcome.CONVERGED, res.message
    tol = {"C_m": 0.05, "C_a": 0.05, "A_1": 0.25, "A_2": 0.25}
    for lab, (rel, in_se) in _errors(res, record).items():
        assert abs(rel) < tol[lab] and abs(in_se) < 3, (lab, rel, in_se)
