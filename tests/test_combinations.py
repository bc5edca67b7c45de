"""What a record determines, and the outcome's words where it does not determine
everything: the determined combinations, records without signal, the misfit band on
both sides, non-finite χ², and a misfit that no other start confirms.

The assessment is tested on a stand-in problem (a residual vector and Jacobian chosen
so that every answer is known in closed form); no model is compiled here.
"""

import dataclasses
import json
import math
import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import jaxhex
from jaxhex import FitOptions, FreeParameter, Outcome
from jaxhex._identification._assessment import assess
from jaxhex._identification._combinations import (
    combination_lines,
    partners,
    signal_check,
)
from jaxhex._identification._least_squares import FitState
from jaxhex._identification._multistart import Ending, box_starts, confirm
from jaxhex._identification._outcome import misfit_band
from tests.synthetic import SENSORS
from tests.test_fuzz_api import fuzz_settings

C, C_H = 2.0e6, 3.0e6
W = np.array([C_H, C]) / (C + C_H)  # d log(C·c_h/(C + c_h)) / d(log C, log c_h)


@dataclasses.dataclass
class _Obs:
    sigma: np.ndarray


@dataclasses.dataclass
class _Data:
    values: np.ndarray
    observation: _Obs


class _Problem:
    """What `assess` reads of a `Problem`: log-transformed parameters around `refs`,
    one record of `n` samples on one channel of unit noise."""

    noise_known = True

    def __init__(self, refs, n):
        self.refs = np.asarray(refs, dtype=float)
        self.data = [_Data(np.zeros((n, 1)), _Obs(np.ones(1)))]

    def n_data(self):
        return self.data[0].values.size

    def physical(self, z):
        with np.errstate(over="ignore"):  # as the log transform: beyond the range is inf
            return self.refs * np.exp(np.asarray(z, dtype=float))

    def physical_slopes(self, z):
        return self.physical(z)


FREE = (FreeParameter("C"), FreeParameter("c_h"))


def _series_jacobian(n=400, strong=1000.0, weak=1e-3, seed=0):
    """A Jacobian in (log C, log c_h) whose rows see the series stiffness with a
    total information `strong²` and the other direction with `weak²`."""
    rng = np.random.default_rng(seed)
    g, h = np.linalg.qr(rng.standard_normal((n, 2)))[0].T
    u = np.array([W[1], -W[0]]) / np.hypot(*W)  # orthogonal to W
    return strong * np.outer(g, W) + weak * np.outer(h, u)


def _noise(jac, seed=1):
    """Standard normal residuals orthogonal to the range of `jac` (an optimum)."""
    r = np.random.default_rng(seed).standard_normal(jac.shape[0])
    q = np.linalg.qr(jac)[0]
    return r - q @ (q.T @ r)


def _assess(r, jac, refs=(C, C_H), free=FREE, **kw):
    problem = _Problem(refs, r.shape[0])
    z = np.zeros(len(free))
    kw.setdefault("max_steps_reached", False)
    kw.setdefault("rejected", 0)
    return assess(problem, free, r, jac, z, options=FitOptions(), check=False, **kw)


def test_only_the_series_stiffness_is_determined():
    # The record determines log(C·c_h/(C + c_h)) to 1/‖g‖ = 0.1 % and the orthogonal
    # direction to 1000 (i.e. not at all): the series stiffness is reported with exactly
    # that error, C and c_h as not determined (infinite errors, their domain).
    jac = _series_jacobian()
    out = _assess(_noise(jac), jac)
    series = [c for c in out["combinations"] if c["name"].startswith("series stiffness")]
    assert len(series) == 1
    (s,) = series
    assert s["value"] == pytest.approx(C * C_H / (C + C_H), rel=1e-12)
    assert s["relative_standard_error"] == pytest.approx(1e-3, rel=1e-9)
    lo, hi = s["interval_95"]
    assert lo == pytest.approx(s["value"] * math.exp(-1.959964e-3), rel=1e-9)
    assert hi == pytest.approx(s["value"] * math.exp(1.959964e-3), rel=1e-9)
    # the leading direction as a product of powers: exponents ∝ W, the largest 1
    power = next(c for c in out["combinations"] if c["name"] == "C·c_h^0.67")
    np.testing.assert_allclose(power["exponents"], W / W.max(), rtol=1e-9)
    assert power["relative_standard_error"] == pytest.approx(1e-3 / W.max(), rel=1e-9)
    lost = out["combinations"][-1]
    assert lost["name"] == "undetermined" and lost["parameters"] == ["C", "c_h"]
    unc = out["uncertainty"]
    assert np.all(np.isinf(unc.standard_error)) and np.all(np.isinf(unc.standard_error_scaled))
    np.testing.assert_array_equal(unc.interval, [[0.0, np.inf], [0.0, np.inf]])
    # a fit there is converged in what the record determines, and says what it does not
    assert out["outcome"] is Outcome.CONVERGED, out["message"]
    assert "not determined: C, c_h" in out["message"]


def test_the_first_order_test_counts_only_the_directions_the_record_determines():
    # Residuals with a component along the unresolved direction: a test over every
    # direction never holds there (the fit would crawl along the valley to its step
    # limit); counted over the determined ones it holds.
    jac = _series_jacobian()
    _, _, vt = np.linalg.svd(jac, full_matrices=False)
    weak = jac @ vt[1] / np.linalg.norm(jac @ vt[1])
    r = _noise(jac) + 3.0 * weak
    assert _assess(r, jac)["outcome"] is Outcome.STALLED
    out = _assess(r, jac, resolve=FitOptions().determinacy)
    assert out["outcome"] is Outcome.CONVERGED, out["message"]


def test_a_valley_the_linear_intervals_do_not_hold_in_is_not_determined():
    # The orthogonal direction determined to 1/3 (33 %: within the 50 % that would hold
    # a parameter, beyond the 20 % of a valley shared by C and c_h): along the curved
    # valley the Gauss–Newton intervals of C and c_h exclude the truth (a fit ended at
    # C +527 %, c_h −56 % with intervals of ±80 % and ±10 %), so only the series
    # stiffness is reported, and the first-order test waits for it alone.
    jac = _series_jacobian(weak=3.0)
    _, _, vt = np.linalg.svd(jac, full_matrices=False)
    weak = jac @ vt[1] / np.linalg.norm(jac @ vt[1])
    r = _noise(jac) + 3.0 * weak
    out = _assess(r, jac, resolve=FitOptions().determinacy)
    assert out["outcome"] is Outcome.CONVERGED, out["message"]
    assert np.all(np.isinf(out["uncertainty"].standard_error))
    lost = out["combinations"][-1]
    assert lost["name"] == "undetermined"
    assert lost["relative_standard_error"][0] == pytest.approx(1 / 3, rel=1e-9)
    # a direction one parameter has to itself at 33 % is no valley: it stays determined
    lone = _assess(_noise(jac), np.linalg.qr(jac)[0] * [1000.0, 3.0])
    assert np.all(np.isfinite(lone["uncertainty"].standard_error))


def test_the_report_lines_name_the_combination():
    jac = _series_jacobian()
    out = _assess(_noise(jac), jac)
    res_lines = combination_lines(out["combinations"])
    assert any("series stiffness C·c_h/(C + c_h) = 1.2e+06 N/m ± 0.1 %" in x for x in res_lines)
    assert any("not determined by the record: C, c_h" in x for x in res_lines)


def test_a_well_determined_uncorrelated_fit_reports_no_combination():
    rng = np.random.default_rng(4)
    jac = np.linalg.qr(rng.standard_normal((400, 2)))[0] * [800.0, 500.0]
    out = _assess(_noise(jac), jac)
    assert out["combinations"] == []
    assert np.all(np.isfinite(out["uncertainty"].standard_error))


def test_partners_are_the_stiffnesses_of_an_unresolved_direction():
    jac = _series_jacobian()
    assert partners(jac, [True, True], 0.5) == {0, 1}
    assert partners(jac, [True, False], 0.5) == set()  # a damping is held, not a partner
    assert partners(_series_jacobian(weak=100.0), [True, True], 0.5) == set()  # resolved


def test_a_zero_jacobian_is_undetermined_never_converged():
    # issue: a record with no information was "converged" with intervals [0, inf]
    out = _assess(np.random.default_rng(1).standard_normal(400), np.zeros((400, 2)))
    assert out["outcome"] is Outcome.UNDETERMINED, out["message"]
    assert Outcome.UNDETERMINED.exit_code not in (0, 2)


def test_the_misfit_band_applies_below_one():
    # χ²/dof 0 is not "within 0.9…1.1": residuals far below the stated noise
    jac = _series_jacobian(weak=200.0)
    out = _assess(np.zeros(400), jac)
    lo, _ = misfit_band(398)
    assert out["outcome"] is Outcome.MISFIT, out["message"]
    assert f"< {lo:.3f}" in out["message"]
    within = _assess(_noise(jac), jac)
    assert within["outcome"] is Outcome.CONVERGED, within["message"]


def test_a_non_finite_chi2_is_failed_without_a_numpy_warning():
    # residuals of 1e300-sized data: each is finite, their squares overflow
    jac = _series_jacobian(weak=200.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = _assess(np.full(400, 1e300), jac)
    assert out["outcome"] is Outcome.FAILED
    assert "χ² is not finite" in out["message"]


def _record(values, noise=2e-7):
    ts = np.arange(values.shape[0]) * 5e-4
    sensors = {
        s["name"]: jaxhex.Sensor(s["name"], s["point"], s["direction"], s["range"], noise, 5e-8)
        for s in SENSORS
    }
    return jaxhex.Record.from_arrays(
        ts, {n: values[:, j] for j, n in enumerate(sensors)}, sensors=sensors
    )


def test_a_record_of_zeros_or_of_noise_alone_is_refused():
    zeros = _record(np.zeros((601, 6)))
    noise = _record(2e-7 * np.random.default_rng(0).standard_normal((601, 6)))
    for rec in (zeros, noise):
        with pytest.raises(jaxhex.FitError, match="no channel carries a signal above"):
            signal_check([rec])
        with pytest.raises(jaxhex.FitError, match="no channel carries a signal above"):
            jaxhex.identify(
                [rec],
                jaxhex.parse_free("C,c_h"),
                model=jaxhex.load_prototype(),
                progress=False,
            )
    signal = np.array(noise.values)
    signal[:, 2] += 5e-6 * np.sin(np.arange(601) * 0.3)
    signal_check([_record(np.asarray(signal))])  # one channel with a signal is enough


def test_box_starts_fill_the_box_log_uniformly():
    refs = np.array([C, C_H])
    rows = box_starts(FREE, [C, C_H], refs, 64, factor=3.0, seed=0)
    factors = np.exp(rows)  # z = log(θ/θ_start)
    assert rows.shape == (64, 2)
    assert np.all((factors > 1 / 3) & (factors < 3))
    # every quadrant of (C high/low, c_h high/low) is visited, each about a quarter
    quads = np.histogram2d(rows[:, 0] > 0, rows[:, 1] > 0, bins=2)[0]
    assert np.all(quads >= 12), quads
    np.testing.assert_array_equal(rows, box_starts(FREE, [C, C_H], refs, 64, seed=0))


def _state(costs, z, r, jac, converged=True):
    n = len(costs)
    gain = np.zeros(n) if converged else np.full(n, 10.0)
    return FitState(
        z=np.asarray(z, dtype=float),
        cost=np.asarray(costs, dtype=float),
        gain=gain,
        scale=np.full(n, 2.0),
        steps=np.full(n, 5),
        accepted=np.full(n, 5),
        rejected_in_a_row=np.zeros(n, int),
        max_steps_reached=np.zeros(n, bool),
        residuals=np.stack([r] * n),
        jacobian=np.stack([jac] * n),
    )


class _Ending(Ending):
    """The end of a fit whose confirming batch ends at `costs`."""

    def __init__(self, costs, r, jac):
        problem = _Problem((C, C_H), r.shape[0])
        opts = FitOptions(quadratic_check=False, restart_count=8)  # no model to evaluate
        super().__init__(
            problem, FREE, [C, C_H], np.array([C, C_H]), None, (1.0,), None, None,
            opts, opts.determinacy, [], False, None,
        )  # fmt: skip
        self.costs, self.r, self.jac = costs, r, jac

    def run(self, zr, fractions):
        return _state(self.costs, np.zeros((len(self.costs), 2)), self.r, self.jac)


@pytest.fixture(scope="module")
def misfit_end():
    jac = _series_jacobian(weak=200.0)
    r = 3.0 * _noise(jac)  # χ²/dof ≈ 9: not noise
    out = _assess(r, jac)
    assert out["outcome"] is Outcome.MISFIT
    out |= {"z": np.zeros(2), "cost": 0.5 * float(r @ r), "n_agreeing": 1}
    return out, r, jac


def test_a_misfit_no_other_start_reaches_is_not_reached(misfit_end):
    out, r, jac = misfit_end
    # the starts over the box end elsewhere, higher: nothing agrees with the end point
    end = _Ending([out["cost"] + 500.0 * k for k in range(1, 9)], r, jac)
    res, _, restarts = confirm(end, dict(out), None, "1 start(s), spectrum start", 0)
    assert res["outcome"] is Outcome.NOT_REACHED and restarts == 8
    msg = res["message"]
    assert msg.startswith("not reached: the optimum was not reached")
    assert "local minimum, or a valley" in msg
    assert "tried: 1 start(s), spectrum start; 8 starts over the box to confirm" in msg
    assert "--starts" in msg and "prior" in msg and "measured modes" in msg
    assert Outcome.NOT_REACHED.exit_code == 8


def test_a_misfit_several_starts_agree_on_stays_a_misfit(misfit_end):
    out, r, jac = misfit_end
    end = _Ending([out["cost"]] * 3 + [out["cost"] + 800.0] * 5, r, jac)
    res, _, _ = confirm(end, dict(out), None, "1 start(s)", 0)
    assert res["outcome"] is Outcome.MISFIT and res["n_agreeing"] == 3
    assert res["message"].startswith("misfit: several starts agree on the optimum")


# Rods of almost no mass (first mode above 60 kHz) and almost no damping: the platform
# sees each rod and its hinge only through their series stiffness.
SERIES = {
    "rods.stiffness.C": C,
    "rods.hinge_stiffness": C_H,
    "rods.density": 1.0,
    "rods.joint_mass": 1e-4,
    "rods.hinge_damping": 1e-3,
    "rods.drive_damping": 1e-3,
}


@pytest.mark.slow
def test_a_record_that_determines_only_the_series_stiffness(tmp_path):
    # The Fisher information predicts C to 38 % and c_h to 57 % with ρ ≈ −1; neither is
    # held (they are partners in the series stiffness); the fit reports the series
    # stiffness with its interval, C and c_h as not determined, and converges in it.
    from tests.synthetic import make_record, prototype_config

    rec = make_record(tmp_path / "series.csv", prototype_config(**SERIES))
    res = jaxhex.identify(
        [rec],
        jaxhex.parse_free("C,c_h"),
        model=jaxhex.record_model(rec),
        start={"C": 1.6e6, "c_h": 3.6e6},
        progress=False,
    )
    print(res.summary(rec.truth))
    assert not res.held
    assert res.outcome is Outcome.CONVERGED, res.message
    assert "not determined: C, c_h" in res.message
    assert np.all(np.isinf(res.standard_error))
    (series,) = [c for c in res.combinations if c["name"].startswith("series stiffness")]
    truth = C * C_H / (C + C_H)
    assert abs(series["value"] - truth) / truth < 3 * series["relative_standard_error"] + 1e-9
    lo, hi = series["interval_95"]
    assert lo < hi and series["relative_standard_error"] < 1e-3
    assert res.combinations[-1]["name"] == "undetermined"
    report = res.to_dict(rec.truth)
    assert report["combinations"][0]["name"].startswith("series stiffness")
    assert "determined: series stiffness C·c_h/(C + c_h)" in res.summary()


def _sidecar_without_excitation(extra=None) -> dict:
    import tomllib

    from tests.synthetic import ROOT

    side = tomllib.loads((ROOT / "data" / "records" / "impulse_linear.toml").read_text())
    side.pop("excitation")
    side.pop("truth", None)
    side["config"] = str(ROOT / "data" / "prototype.toml")
    return side | (extra or {})


@pytest.mark.parametrize("kind", ["zeros", "noise"])
def test_the_command_line_refuses_a_record_without_signal(tmp_path, capsys, kind):
    # The shipped record's `t` column with every sensor column 0 (or 0.2 µm noise), no
    # excitation: "converged … χ²/dof 0.0000 within 0.906…1.094" before; now exit 2.
    from jaxhex.cli import main

    rec = jaxhex.load_record(jaxhex.example_record("impulse_linear"))
    ts = np.asarray(rec.ts)
    rng = np.random.default_rng(5)
    values = np.zeros((ts.size, 6)) if kind == "zeros" else 2e-7 * rng.standard_normal((ts.size, 6))
    names = [f"s{j}" for j in range(1, 7)]
    csv = tmp_path / "z.csv"
    jaxhex.write_record(csv, ts, dict(zip(names, values.T)), _sidecar_without_excitation())
    out = tmp_path / "z.json"
    code = main(["identify", str(csv), "--free", "C,c_h", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "no channel carries a signal above its stated noise" in err
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.parametrize("pose_noise", [None, 1e-7])
def test_a_chi2_that_overflows_is_failed(tmp_path, capsys, pose_noise):
    # Columns t, x with x uniform in ±1e300 and an impulse: "converged … χ²/dof inf" (or
    # a misfit with finite intervals) and NumPy overflow warnings before; now `failed`.
    from jaxhex.cli import main
    from tests.synthetic import IMPULSE

    ts = np.arange(200) * 5e-4
    x = np.random.default_rng(2).uniform(-1e300, 1e300, ts.size)
    side = _sidecar_without_excitation({"excitation": IMPULSE})
    side.pop("sensor")
    if pose_noise is not None:
        side["pose"] = [{"name": "x", "noise": pose_noise}]
    csv = tmp_path / "big.csv"
    jaxhex.write_record(csv, ts, {"x": x}, side, fmt="%.16e")
    out = tmp_path / "big.json"
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        code = main(["identify", str(csv), "--free", "C", "--out", str(out)])
    report = json.loads(out.read_text())
    assert code == Outcome.FAILED.exit_code == 7, capsys.readouterr().err
    assert report["outcome"] == "failed" and report["chi2"] is None
    assert "overflow encountered" not in capsys.readouterr().err


def test_a_parameter_alone_in_a_null_direction_at_the_start_is_not_determined():
    # Issue: a ξ the platform does not feel (σ/σ_max ≈ 3e-8) fell to the pseudo-inverse's
    # truncation and had a predicted error of 0, so it was fitted ("standard error
    # 957018 %") instead of held. Partners in a null direction are still fitted.
    from jaxhex._identification._assessment import _relative_se

    q = np.linalg.qr(np.random.default_rng(0).standard_normal((300, 3)))[0]
    stand_in = _Problem((1.0, 1.0, 1.0), 300)
    alone = _relative_se(q * [1e4, 3e3, 1e-4], np.zeros(3), stand_in)
    np.testing.assert_allclose(alone[:2], [1e-4, 1 / 3e3], rtol=1e-9)
    assert np.isinf(alone[2])
    pair = q[:, :2] @ np.array([[1e4, 0, 0], [0, 1, 1]])  # only (z₂ + z₃) is determined
    np.testing.assert_allclose(_relative_se(pair, np.zeros(3), stand_in), [1e-4, 0.5, 0.5])
    assert np.all(np.isinf(_relative_se(np.zeros((300, 2)), np.zeros(2), _Problem((1, 1), 300))))


@pytest.fixture(scope="module")
def prototype():
    return jaxhex.load_prototype()


@fuzz_settings(25)
@given(
    n=st.integers(min_value=50, max_value=2000),
    channels=st.integers(min_value=1, max_value=6),
    sigma=st.floats(min_value=1e-8, max_value=1e-5),
    scale=st.one_of(st.just(0.0), st.floats(min_value=0.0, max_value=0.9)),
    seed=st.integers(min_value=0, max_value=2**16),
)
def test_fuzz_records_without_signal_are_refused_and_one_signal_is_enough(
    prototype, n, channels, sigma, scale, seed
):
    # Any record whose channels hold zeros or noise below their stated σ is refused
    # before any computation, whatever its length, channel count and noise level; the
    # same record with a sinusoid of 20 σ added to one channel is let through.
    def record(values):
        sensors = {
            s["name"]: jaxhex.Sensor(
                s["name"], s["point"], s["direction"], s["range"], sigma, sigma / 4
            )
            for s in SENSORS[:channels]
        }
        columns = {name: values[:, j] for j, name in enumerate(sensors)}
        return jaxhex.Record.from_arrays(np.arange(n) * 5e-4, columns, sensors=sensors)

    values = scale * sigma * np.random.default_rng(seed).standard_normal((n, channels))
    with pytest.raises(jaxhex.FitError, match="no channel carries a signal above"):
        jaxhex.identify([record(values)], "C,c_h", model=prototype)
    signal = np.array(values)
    signal[:, 0] += 20 * sigma * np.sin(np.arange(n) * 0.3)
    signal_check([record(signal)])
