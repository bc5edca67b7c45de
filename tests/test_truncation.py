"""The truncation check after a fit: its predicted shift from N to 2N modes per rod is
the shift a fit with 2N modes makes, it warns where soft rods make the truncation
matter and stays quiet for stiff rods."""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

import jaxhex
from jaxhex._identification._truncation import SHIFT_LIMIT, truncation_shift, truncation_warnings

POSE = ("x", "y", "z", "psi", "theta", "phi")
TRUTH_MODES = 16  # "the real rod": many modes, against the fits' N = 4
FREE = "C,m_j"  # the joint mass takes up the missing modes' inertia: the bias shows there
OPTIONS = jaxhex.FitOptions(reach_check=False, quadratic_check=False)


def _record(prototype, stiffness_factor):
    """0.1 s (200 samples at 2 kHz, Nyquist 1 kHz) of an impulse response of the
    prototype with its rods' `C` scaled by `stiffness_factor`, simulated with
    `TRUTH_MODES` modes per rod; noise 3e-3 of each channel's peak."""
    c0 = jaxhex.FreeParameter("C").value_in(prototype)
    truth = jaxhex.FreeParameter("C").apply(
        prototype.with_options(n_modes=TRUTH_MODES), c0 * stiffness_factor
    )
    ts = np.arange(200) * 5e-4
    exc = jaxhex.Excitation(jaxhex.impulse(1, 10e-6, 0.5e-3))
    x = np.asarray(jaxhex.simulate_linear(truth, exc, ts).X)
    sigma = 3e-3 * np.max(np.abs(x), axis=0)
    noisy = x + sigma * np.random.default_rng(3).standard_normal(x.shape)
    record = jaxhex.Record.from_arrays(
        ts,
        {c: noisy[:, j] for j, c in enumerate(POSE)},
        excitation=exc,
        pose_noise={c: float(s) for c, s in zip(POSE, sigma)},
        config=truth,
    )
    return record, truth, c0 * stiffness_factor


def _fit(record, truth, c, n_modes, options=OPTIONS):
    # The exact path (a linear model): a few seconds a fit, the compiled program shared
    # by every fit of the same number of modes.
    return jaxhex.identify(
        [record],
        FREE,
        model=truth.with_options(n_modes=n_modes),
        start={"C": 1.05 * c},
        strategy=(),
        options=options,
    )


@pytest.fixture(scope="module")
def soft(prototype):
    # Rods at 1/4 of the prototype's C: first rod mode 244 Hz, the fourth 977 Hz, inside
    # the band — the truncation at N = 4 matters.
    record, truth, c = _record(prototype, 0.25)
    return record, truth, c, _fit(record, truth, c, 4)


def test_soft_rods_predicted_shift_is_the_shift_of_a_2n_fit(soft):
    record, truth, c, fit = soft
    t = fit.truncation
    assert fit.converged  # χ²/dof in the band: the truncation hides in the estimate
    assert t["n_modes"] == 4 and t["n_modes_check"] == 8 and t["skipped"] is None
    assert t["shift_se"] > 1.0 and t["warned"]
    (w,) = [w for w in fit.warnings if "modal series" in w]
    assert f"{t['shift_se']:.3g} SE" in w and "too narrow" in w and "n_modes=8" in w
    # The fit with 2N modes (no check of its own: it would compile a 16-mode program).
    refit = _fit(record, truth, c, 8, dataclasses.replace(OPTIONS, truncation_check=False))
    assert refit.converged and refit.truncation is None
    assert refit.to_dict()["truncation_check"] is None
    actual = np.abs(refit.estimate - fit.estimate) / fit.standard_error
    predicted = np.array([t["per_parameter"][lab] for lab in fit.labels])
    print(f"\npredicted {predicted} SE, 2N fit {actual} SE, check {t['seconds']:.2f} s")
    # Measured: C 0.721 against 0.759, m_j 2.07 against 2.20 SE.
    assert predicted == pytest.approx(actual, rel=0.3, abs=0.05)
    report = fit.to_dict()["truncation_check"]
    assert report["shift_se"] == t["shift_se"] and report["warned"] is True


def test_stiff_rods_truncation_is_negligible(prototype):
    # Rods at 16 times the prototype's C: first rod mode 1.95 kHz, above the Nyquist
    # frequency; the same fit (N = 4, the same compiled programs) predicts ≈ 0.06 SE.
    record, truth, c = _record(prototype, 16.0)
    fit = _fit(record, truth, c, 4)
    t = fit.truncation
    assert fit.converged and t["skipped"] is None
    assert 0.0 <= t["shift_se"] < SHIFT_LIMIT and not t["warned"]
    assert not [w for w in fit.warnings if "modal series" in w]


def test_skipped_without_a_modal_series_and_at_the_most_modes():
    unc = SimpleNamespace(standard_error=np.ones(1), standard_error_scaled=np.ones(1))
    out = truncation_shift(SimpleNamespace(model=object()), np.zeros(1), None, None, unc)
    assert out["skipped"] == "the model has no modal series of the rods"
    assert out["shift_se"] is None and not out["warned"]
    most = SimpleNamespace(model=SimpleNamespace(n_modes=64))
    out = truncation_shift(most, np.zeros(1), None, None, unc)
    assert "already the most modes" in out["skipped"] and truncation_warnings(out) == []


def test_warnings():
    base = {"n_modes": 2, "n_modes_check": 4, "skipped": None}
    assert truncation_warnings(None) == []
    assert truncation_warnings(base | {"shift_se": 0.05, "warned": False}) == []
    (w,) = truncation_warnings(base | {"shift_se": 0.3, "warned": True})
    assert "0.3 SE" in w and "2 modes per rod" in w and "n_modes=4" in w
    (w,) = truncation_warnings(base | {"shift_se": float("inf"), "warned": True})
    assert "failed" in w and "unchecked" in w
