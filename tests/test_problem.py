"""The residual problem: its Jacobian through the crisp fuzzy law against finite
differences; a record's own input columns on the exact path."""

import dataclasses

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex
from jaxhex._identification._least_squares import evaluate
from jaxhex._identification._problem import make_problem, record_data
from tests.synthetic import SENSORS, make_record, prototype_config


@pytest.mark.slow
def test_jacobian_through_the_crisp_fuzzy_law_matches_finite_differences(tmp_path):
    # The forward-mode Jacobian of the residuals through the non-smooth law (the kinks at
    # A_1, A_2 move with the parameters) against central differences, on a record that
    # decays through both regimes, at a start 30 % off (where fits used to stall).
    fuzzy = {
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
    pulse = [{"kind": "impulse", "rod": 1, "amplitude": 4e-4, "duration": 2e-3, "start": 2e-3}]
    record = make_record(
        tmp_path / "f.csv", prototype_config(**fuzzy), pulse, duration=0.1, exact=False
    )
    model = jaxhex.record_model(record)
    free = jaxhex.parse_free("C_m,C_a,A_1,A_2")
    refs = np.array([0.78e6, 1.05e6, 6.5e-6, 2.5e-5])
    problem = make_problem(model, free, refs, [record], rtol=1e-11, atol=1e-16)
    z = jnp.zeros(4)
    r, jac = (np.asarray(a) for a in evaluate(z, problem))
    h = 1e-5
    for j in range(4):
        dz = np.zeros(4)
        dz[j] = h
        up = np.asarray(evaluate(jnp.asarray(dz), problem)[0])
        down = np.asarray(evaluate(jnp.asarray(-dz), problem)[0])
        fd = (up - down) / (2 * h)
        rel = np.linalg.norm(jac[:, j] - fd) / np.linalg.norm(fd)
        print(f"{free[j].label}: |J − FD|/|FD| = {rel:.2e}")
        assert rel < 1e-3


def _sampled_drive_record(path) -> jaxhex.Record:
    # 0.1 s at 0.5 ms from t = 0.1 s, written at the default 11 digits (the times are
    # rounded off the exact grid): a 40 Hz drive in rods 1 and 4 as d1, d4 columns.
    model = jaxhex.load_prototype()
    ts = 0.1 + np.arange(201) * 5e-4
    d = np.zeros((ts.size, 6))
    d[:, 0] = 5e-6 * np.sin(2 * np.pi * 40 * (ts - ts[0]))
    d[:, 3] = 0.5 * d[:, 0]
    exc = jaxhex.Excitation(jaxhex.Sampled(ts, d))
    traj = jaxhex.simulate_linear(model, exc, jnp.asarray(ts), split_knots=True)
    sensors = tuple(
        jaxhex.Sensor(
            s["name"], s["point"], s["direction"], s["range"], s["noise"], s["resolution"]
        )
        for s in SENSORS
    )
    names = tuple(s.name for s in sensors)
    obs = jaxhex.Observation(names, sensors, jnp.ones(6))
    clean = np.asarray(jaxhex.predict_channels(traj.X, obs))
    noisy = clean + 2e-7 * np.random.default_rng(0).standard_normal(clean.shape)
    channels = {**dict(zip(names, noisy.T)), "d1": d[:, 0], "d4": d[:, 3]}
    sidecar = {"config": "jaxhex:prototype", "sensor": SENSORS, "excitation": [{"kind": "sampled"}]}
    return jaxhex.load_record(jaxhex.write_record(path, ts, channels, sidecar))


def test_a_records_own_input_columns_are_not_split_on_the_exact_path(tmp_path):
    # The d columns become a spline with a knot on every sample time: the record's
    # residuals need no split samples (decided once, on the concrete record), and
    # give the residuals and Jacobian of splitting every sample.
    record = _sampled_drive_record(tmp_path / "d.csv")
    assert isinstance(record.excitation.drive, jaxhex.Sampled)
    assert record_data(record).split_knots is False
    model = jaxhex.load_prototype()
    free = jaxhex.parse_free("C,c_h")
    refs = np.array([1.2 * float(np.mean(model.rods.stiffness.C)), 3e6])
    problem = make_problem(model, free, refs, [record], path="exact")
    split = dataclasses.replace(problem.data[0], split_knots=True)
    forced = eqx.tree_at(lambda p: p.data, problem, (split,))
    z = jnp.zeros(2)
    r, jac = (np.asarray(a) for a in evaluate(z, problem))
    r_split, jac_split = (np.asarray(a) for a in evaluate(z, forced))
    assert np.max(np.abs(r)) > 1.0  # the start is off: the residuals carry the signal
    np.testing.assert_allclose(r, r_split, rtol=0, atol=1e-10 * np.max(np.abs(r)))
    np.testing.assert_allclose(jac, jac_split, rtol=0, atol=1e-10 * np.max(np.abs(jac)))


@pytest.mark.slow
def test_a_sampled_drive_record_is_fitted_on_the_exact_path(tmp_path):
    record = _sampled_drive_record(tmp_path / "d.csv")
    model = jaxhex.load_prototype()
    start = {"C": 1.2 * float(np.mean(model.rods.stiffness.C))}
    fit = jaxhex.identify([record], "C,c_h", model=model, start=start, strategy=())
    assert fit.path == "exact" and fit.outcome == jaxhex.Outcome.CONVERGED
    truth = [float(np.mean(model.rods.stiffness.C)), float(np.mean(model.rods.hinge_stiffness))]
    np.testing.assert_allclose(fit.estimate, truth, rtol=0.05)
