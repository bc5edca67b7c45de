"""The tolerance check of adaptive fits: its predicted shift is the shift a tighter
solve makes, and a fit whose tolerances bias it is fitted again."""

import dataclasses

import numpy as np
import pytest

import jaxhex

POSE = ("x", "y", "z", "psi", "theta", "phi")


@pytest.fixture(scope="module")
def short_record(prototype):
    # 0.1 s of an impulse response, noise 1e-5 of the peak: a quick adaptive fit.
    ts = np.arange(200) * 5e-4
    exc = jaxhex.Excitation(jaxhex.impulse(1, 10e-6, 0.5e-3))
    x = np.asarray(jaxhex.simulate(prototype, exc, ts, rtol=1e-12, atol=1e-16).X)
    sigma = 1e-5 * np.max(np.abs(x), axis=0)
    rng = np.random.default_rng(3)
    noisy = x + sigma * rng.standard_normal(x.shape)
    return jaxhex.Record.from_arrays(
        ts,
        {c: noisy[:, j] for j, c in enumerate(POSE)},
        excitation=exc,
        pose_noise={c: float(s) for c, s in zip(POSE, sigma)},
        config=prototype,
    )


def _fit(record, model, **options):
    opts = jaxhex.FitOptions(path="adaptive", reach_check=False, quadratic_check=False, **options)
    return jaxhex.identify(
        [record],
        jaxhex.parse_free("C"),
        model=model,
        start={"C": 1.1e6},
        strategy=(),
        options=opts,
        progress=False,
    )


def test_predicted_shift_is_the_shift_of_a_tighter_solve(short_record, prototype):
    # Loose enough to bias the default solver on this linear model (eighth-order Dopri8:
    # at rtol 1e-3 its bias is only ≈ 0.01 SE).
    loose = dict(rtol=3e-2, atol=1e-8)
    tight = _fit(short_record, prototype, rtol=1e-10, atol=1e-15, tolerance_check=False)
    unchecked = _fit(short_record, prototype, tolerance_check=False, **loose)
    checked = _fit(short_record, prototype, **loose)
    assert tight.converged and checked.converged
    # The loose fit reached its minimum (first-order test) — a biased one, whose model
    # error may exceed the noise (then it is a misfit).
    assert unchecked.gain <= jaxhex.FitOptions().gain_tol
    se = tight.standard_error[0]
    actual = abs(unchecked.estimate[0] - tight.estimate[0]) / se
    t = checked.tolerance
    print(f"loose-fit bias {actual:.3g} SE, predicted {t['shift_se']:.3g} SE")
    # The loose solve biases the estimate well beyond the limit, and the check sees it:
    # its first-order prediction is the bias to within a quarter, plus the fits' own
    # stopping tolerance (≈ 0.045 SE) — ample to tell a bias above 0.05 SE.
    assert actual > 10 * jaxhex.FitOptions().gain_tol ** 0.5
    assert t["shift_se"] == pytest.approx(actual, rel=0.25, abs=0.05)
    assert (
        t["refit"]
        and t["rtol_check"] == pytest.approx(3e-4)
        and t["atol_check"] == pytest.approx(1e-10)
    )
    # The refit at the check's tolerances removes the bias.
    assert abs(checked.estimate[0] - tight.estimate[0]) / se < 0.05
    assert checked.to_dict()["tolerance_check"]["refit"] is True


def test_default_tolerances_pass_the_check(short_record, prototype):
    res = _fit(short_record, prototype)
    t = res.tolerance
    assert res.converged and not t["refit"]
    assert t["rtol"] == jaxhex.FitOptions().rtol and t["atol"] == jaxhex.FitOptions().atol
    assert 0.0 <= t["shift_se"] < 0.05
    # The exact path has no solver tolerance to check.
    exact = dataclasses.replace(jaxhex.FitOptions(), path="exact")
    res = jaxhex.identify(
        [short_record], jaxhex.parse_free("C"), model=prototype, strategy=(), options=exact
    )
    assert res.tolerance is None and res.to_dict()["tolerance_check"] is None


def test_what_a_check_leaves_to_the_user_is_a_warning():
    from jaxhex._identification._tolerance import SHIFT_LIMIT, tolerance_warnings

    base = {"rtol": 1e-8, "atol": 1e-10, "rtol_check": 1e-10, "atol_check": 1e-12}
    assert tolerance_warnings(None, refits=True) == []
    assert tolerance_warnings(base | {"shift_se": 0.5 * SHIFT_LIMIT}, refits=False) == []
    # A fit that is done again at the tighter tolerances needs no warning; a member does.
    assert tolerance_warnings(base | {"shift_se": 0.3}, refits=True) == []
    (w,) = tolerance_warnings(base | {"shift_se": 0.3}, refits=False)
    assert "0.3 SE" in w and "tighter" in w
    # The check's own solve failed: the bias is unchecked, whoever refits.
    for refits in (True, False):
        (w,) = tolerance_warnings(base | {"shift_se": float("inf")}, refits=refits)
        assert "failed" in w and "unchecked" in w
