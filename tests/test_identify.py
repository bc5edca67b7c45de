"""Identification: transforms, parameter parsing, recovery from a shipped record."""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex
from jaxhex import FreeParameter, identify, parse_free, truth_value

RECORD = "data/records/impulse_linear.csv"


@pytest.mark.parametrize(
    "param, value",
    [
        (FreeParameter("C"), 1.3e6),
        (FreeParameter("xi"), 0.004),
        (FreeParameter("A_1", lower=1e-7, upper=1e-5), 2.5e-6),
        (FreeParameter("offset", channel="s1"), -3.2e-6),
        (FreeParameter("delay"), 2.0e-4),
    ],
)
def test_transform_round_trip(param, value):
    ref = 1.0e6 if param.transform == "log" else 0.0
    z = param.to_unconstrained(value, ref)
    assert math.isclose(float(param.to_physical(jnp.asarray(z), ref)), value, rel_tol=1e-12)
    if param.transform == "bounded":  # any z stays inside the bounds
        for zz in (-50.0, 0.0, 50.0):
            v = float(param.to_physical(jnp.asarray(zz), ref))
            assert param.lower <= v <= param.upper


@pytest.mark.parametrize(
    "param, ref",
    [
        (FreeParameter("C"), 1.0e6),
        (FreeParameter("A_1", lower=1e-7, upper=1e-5), 2e-6),
        (FreeParameter("delay"), 1e-4),
    ],
)
def test_transform_numpy_equals_jax_and_slope_is_its_derivative(param, ref):
    # Host code maps NumPy coordinates with NumPy (no compilation); traced code with
    # jax.numpy. Both must be one map, and `physical_slope` its derivative.
    import jax

    for z in (-30.0, -1.3, 0.0, 0.7, 30.0):
        host = param.to_physical(np.float64(z), ref)
        assert isinstance(host, np.floating)
        traced = jax.jit(lambda zz: param.to_physical(zz, ref))(jnp.asarray(z))
        assert math.isclose(float(host), float(traced), rel_tol=1e-14, abs_tol=1e-300)
        got = float(param.physical_slope(np.float64(z), ref))
        if abs(z) < 10:
            slope = float(jax.grad(lambda zz: param.to_physical(zz, ref))(jnp.asarray(z)))
        elif param.transform == "bounded":  # autodiff of the map cancels out here
            e = math.exp(-abs(z))
            slope = (param.upper - param.lower) * e / (1.0 + e) ** 2
        else:
            continue
        assert math.isclose(got, slope, rel_tol=1e-12, abs_tol=1e-300)


def test_log_transform_beyond_float_range_is_inf_without_a_warning():
    # An interval's end z + 1.96·SE of an undetermined parameter: the value is inf (the
    # report writes an open end), in NumPy as in jax.numpy, and nothing is printed.
    import warnings

    param = FreeParameter("C")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        host = param.to_physical(np.float64(1000.0), 1e6)
    assert np.isposinf(host)
    assert np.isposinf(float(param.to_physical(jnp.asarray(1000.0), 1e6)))


def test_parse_free_and_errors():
    ps = parse_free("E,c_h@1/2,xi[0.001:0.05],offset:s3,delay")
    assert [p.label for p in ps] == ["E", "c_h@1/2", "xi", "offset:s3", "delay"]
    assert ps[2].transform == "bounded" and (ps[2].lower, ps[2].upper) == (0.001, 0.05)
    assert ps[0].transform == "log" and ps[3].transform == "none"
    with pytest.raises(ValueError, match="unknown free parameter"):
        parse_free("stiffness")
    with pytest.raises(ValueError, match="rods = 7: must be <= 6"):
        parse_free("C@7")
    with pytest.raises(ValueError, match="lower:upper"):
        parse_free("xi[0.1]")
    with pytest.raises(ValueError, match="outside its bounds"):
        FreeParameter("xi", lower=0.01, upper=0.02).to_unconstrained(0.5, 1.0)


def test_truth_aliases():
    truth = {
        "C": 1.0e6,
        "hinge_stiffness": 3e6,
        "modal_damping": [0.005] * 4,
        "E": [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
    }
    assert truth_value(truth, "c_h") == 3e6
    assert truth_value(truth, "xi") == 0.005
    assert truth_value(truth, "E@2/3") == 2.5
    assert truth_value(truth, "mass") is None


def test_recovers_rod_stiffness_from_the_fe_record(tmp_path):
    # Data from the independent FE reference (not the identification model). With the
    # hinge fixed, E (and C) must come out within 1 % from a start 30 % off, with the
    # truth inside the 95 % interval.
    record = jaxhex.load_record(RECORD)
    free = parse_free("C")
    model = jaxhex.record_model(record)
    res = identify(
        [record], free, model=model, start={"C": 1.3e6}, windows=(0.5, 1.0), progress=False
    )
    truth = record.truth["C"]
    err = (res.estimate[0] - truth) / truth
    print(
        f"C = {res.estimate[0]:.6g} ± {res.standard_error[0]:.3g} N/m (truth {truth:.6g}, "
        f"error {100 * err:+.3f} %), {res.steps} LM steps, {res.wall_time:.1f} s"
    )
    assert abs(err) < 0.01
    assert res.interval[0, 0] <= truth <= res.interval[0, 1]
    assert res.residual_rms[0] < 1.5  # residuals at the noise level (σ = 0.2 µm)
    report = res.to_dict(record.truth)
    assert report["parameters"]["C"]["truth_in_interval"] is True
    path = tmp_path / "r.json"
    jaxhex.write_identification_json(path, res, truth=record.truth)
    assert json.loads(path.read_text())["parameters"]["C"]["truth"] == truth


def test_identify_rejects_bad_requests():
    record = jaxhex.load_record(RECORD)
    model = jaxhex.record_model(record)
    with pytest.raises(ValueError, match="no channel"):
        identify([record], [FreeParameter("offset", channel="x")], model=model, progress=False)
    with pytest.raises(ValueError, match="duplicate"):
        identify([record], parse_free("C,C"), model=model, progress=False)
    with pytest.raises(ValueError, match="no records"):
        identify([], parse_free("C"), model=model, progress=False)
    with pytest.raises(ValueError, match="no model"):
        identify([record], parse_free("C"), model=None, progress=False)
    assert np.isfinite(record.values).all()


@pytest.mark.slow
def test_identify_command_prints_table_and_writes_report(tmp_path, capsys):
    from jaxhex.cli import main

    out, png = tmp_path / "fit.json", tmp_path / "fit.png"
    code = main(
        [
            "identify",
            RECORD,
            "--free",
            "C,c_h",
            "--start",
            "C=1.3e6,c_h=2.2e6",
            "--out",
            str(out),
            "--plot",
            str(png),
        ]
    )
    assert code == 0
    text = capsys.readouterr()
    assert "iter   1: ½χ²" in text.err and "95 % interval" in text.out
    assert text.out.lstrip().startswith("outcome: converged")  # the outcome comes first
    report = json.loads(out.read_text())
    assert report["outcome"] == "converged" and report["exit_code"] == 0
    assert report["path"] == "exact"  # a linear model: the exact discretisation
    for name, tol in (("C", 0.01), ("c_h", 0.05)):
        entry = report["parameters"][name]
        print(name, entry)
        assert abs(entry["relative_error"]) < tol and entry["truth_in_interval"]
    assert report["correlation"][0][1] < -0.9  # rod and hinge in series: strongly correlated
    assert any("strongly correlated" in w for w in report["warnings"])
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert main(["identify", RECORD, "--free", "C", "--start", "c_h=1", "--out", str(out)]) == 2


@pytest.mark.slow
def test_recovers_fuzzy_stiffness_from_the_decay_record():
    # decay_fuzzy: the FE reference's rods decay through both amplitude regimes.
    # Targets: C_m, C_a within 5 %, A_1, A_2 within 25 %.
    record = jaxhex.load_record("data/records/decay_fuzzy.csv")
    free = parse_free("C_m,C_a,A_1[5e-7:5e-6],A_2[4e-6:2e-5]")
    start = {"C_m": 0.75e6, "C_a": 1.2e6, "A_1": 3e-6, "A_2": 6e-6}
    res = identify([record], free, model=jaxhex.record_model(record), start=start, progress=False)
    for j, (lab, tol) in enumerate((("C_m", 0.05), ("C_a", 0.05), ("A_1", 0.25), ("A_2", 0.25))):
        t = truth_value(record.truth, lab)
        err = (res.estimate[j] - t) / t
        print(
            f"{lab}: {res.estimate[j]:.6g} (truth {t:.6g}, {100 * err:+.2f} %), "
            f"95 % [{res.interval[j, 0]:.6g}, {res.interval[j, 1]:.6g}]"
        )
        assert abs(err) < tol
    print(f"{res.steps} LM steps, {res.wall_time:.1f} s")
