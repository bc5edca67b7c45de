"""Ensemble identification: stacking checks, the fuzzy-number step, and (slow) recovery
and interval coverage on FE-reference records."""

from pathlib import Path

import equinox as eqx
import numpy as np
import pytest

import jaxhex
from experiments import identify_studies

ROOT = Path(__file__).resolve().parents[1]
ENSEMBLE = sorted((ROOT / "data" / "records" / "ensemble").glob("e*.csv"))


@pytest.fixture(scope="module")
def ensemble_records():
    return [jaxhex.load_record(p) for p in ENSEMBLE[:3]]


@pytest.fixture(scope="module")
def ensemble_models(ensemble_records):
    return [jaxhex.record_model(r) for r in ensemble_records]


def test_ensemble_rejects_bad_input(ensemble_records, ensemble_models, prototype):
    free = jaxhex.parse_free("C_m,C_a")
    models = ensemble_models
    with pytest.raises(ValueError, match="no records"):
        jaxhex.identify_ensemble([], free, model=prototype)
    other = jaxhex.load_record(ROOT / "data" / "records" / "impulse_linear.csv")
    # Same channels, different length (0.3 s vs 0.15 s): named in the message.
    with pytest.raises(ValueError, match="impulse_linear.*differs in structure"):
        jaxhex.identify_ensemble(
            [ensemble_records[0], other], [jaxhex.FreeParameter("C")], model=prototype
        )
    with pytest.raises(ValueError, match="C_m: the model has no such parameter"):
        jaxhex.identify_ensemble([other], free, model=jaxhex.record_model(other))
    with pytest.raises(ValueError, match="record 0"):
        jaxhex.identify_ensemble(
            ensemble_records, [jaxhex.FreeParameter("delay", record=1)], model=models
        )
    with pytest.raises(ValueError, match="duplicate"):
        jaxhex.identify_ensemble(ensemble_records, jaxhex.parse_free("C_m,C_m"), model=models)
    with pytest.raises(ValueError, match="2 models for 3 records"):
        jaxhex.identify_ensemble(ensemble_records, free, model=models[:2])


def _fake_ensemble(estimate, se):
    m, p = estimate.shape
    return jaxhex.EnsembleIdentification(
        labels=("C_m", "C_a"),
        names=tuple(f"r{i}" for i in range(m)),
        estimate=estimate,
        standard_error=se,
        interval=np.stack([estimate - 2 * se, estimate + 2 * se], axis=-1),
        correlation=np.tile(np.eye(p), (m, 1, 1)),
        cost=np.zeros(m),
        outcomes=(jaxhex.Outcome.CONVERGED,) * m,
        messages=("",) * m,
        steps=np.ones(m, int),
        path="exact",
        wall_time=0.0,
    )


def test_fuzzy_numbers_group_by_what_the_data_determine():
    rng = np.random.default_rng(7)
    c_m = rng.triangular(0.5e6, 0.6e6, 0.7e6, size=40)
    c_a = rng.triangular(1.3e6, 1.5e6, 1.7e6, size=40)
    est = np.stack([c_m, c_a], axis=1)
    se = np.stack([0.001 * c_m, 0.001 * c_a], axis=1)
    se[:10, 1] = 0.5 * c_a[:10]  # small-amplitude records: C_a undetermined
    se[30:, 0] = 0.3 * c_m[30:]  # large-amplitude records: C_m undetermined
    result = jaxhex.ensemble_fuzzy_numbers(_fake_ensemble(est, se))
    assert result.members["C_m"] == tuple(range(30))
    assert result.members["C_a"] == tuple(range(10, 40))
    # Same numbers as fitting the class's values directly.
    direct = jaxhex.fit_membership(c_m[:30])
    assert float(result.fits["C_m"].centre) == pytest.approx(float(direct.centre), rel=1e-12)
    d = result.to_dict()
    assert d["C_a"]["records"][0] == "r10" and len(d["C_a"]["values"]) == 30
    # 30 draws of tri(1.3, 1.5, 1.7)e6: peak within 0.1e6, half-width within 50 %.
    assert abs(float(result.fits["C_a"].centre) - 1.5e6) < 0.1e6
    assert 0.1e6 < float(result.fits["C_a"].half_width) < 0.3e6
    with pytest.raises(ValueError, match="only 1 record"):
        se2 = se.copy()
        se2[1:, 0] = 1e9
        jaxhex.ensemble_fuzzy_numbers(_fake_ensemble(est, se2))
    with pytest.raises(ValueError, match="not identified"):
        jaxhex.ensemble_fuzzy_numbers(_fake_ensemble(est, se), parameters=("A_1",))


@pytest.mark.slow
def test_ensemble_recovers_each_records_stiffness(ensemble_records, ensemble_models):
    """Three FE-reference records with their own C_m, C_a, fitted together (vmapped):
    each estimate within 2 % of its record's truth and inside 4 standard errors."""
    res = jaxhex.identify_ensemble(
        ensemble_records,
        jaxhex.parse_free("C_m,C_a"),
        model=ensemble_models,
        windows=(0.25, 1.0),
        progress=False,
    )
    for i, rec in enumerate(ensemble_records):
        for j, lab in enumerate(res.labels):
            truth = jaxhex.truth_value(rec.truth, lab)
            err = res.estimate[i, j] - truth
            print(
                f"{res.names[i]} {lab}: {100 * err / truth:+.3f} % (se "
                f"{100 * res.standard_error[i, j] / truth:.3f} %)"
            )
            assert abs(err) < 0.02 * truth
            assert abs(err) < 4 * res.standard_error[i, j]
    assert res.converged.all()


def _studies():
    return identify_studies


@pytest.mark.slow
def test_interval_coverage_reduced():
    """Ten fresh noise realisations of the FE-reference record `impulse_linear`, fitted
    together: the 95 % intervals of C and c_h cover the truth in ≥ 8 of 10 (the full
    50-realisation study is experiments/identify_studies.py coverage)."""
    studies = _studies()
    result = studies.coverage_study(10)
    for lab, s in result["summary"].items():
        print(lab, s)
        assert s["coverage"] >= 0.8, (lab, s)
        # Intervals are honest: the scatter of the estimates matches the standard error.
        assert 0.5 < s["std_relative_error"] / s["mean_relative_standard_error"] < 2.0
    rows = result["rows"]
    assert all(r["converged"] for r in rows)
    assert len({round(r["C"]["estimate"], 3) for r in rows}) == 10  # distinct noise


def test_coverage_realisations_differ_only_by_noise():
    studies = _studies()
    clean = np.zeros((601, 6))
    recs = studies.realisations(2, clean=clean)
    a, b = (np.asarray(r.values) for r in recs)
    assert a.shape == (601, 6) and not np.array_equal(a, b)
    # 0.2 µm noise, quantised to 0.05 µm
    assert 0.15e-6 < a.std() < 0.25e-6
    np.testing.assert_allclose(a / 5e-8, np.round(a / 5e-8), atol=1e-6)
    assert eqx.tree_equal(recs[0].ts, recs[1].ts)


def test_cli_each_rejects_a_single_record(tmp_path, capsys):
    from jaxhex.cli import main

    rec = str(ENSEMBLE[0])
    code = main(["identify", rec, "--each", "--free", "C_m", "--out", str(tmp_path / "e.json")])
    assert code == 2
    assert "--each needs at least two records" in capsys.readouterr().err
    assert not (tmp_path / "e.json").exists()
