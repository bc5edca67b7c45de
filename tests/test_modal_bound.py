"""The Cramér–Rao bound on a free decay's modes: against an independent Fisher matrix and
a closed form, against the scatter of least-squares fits over noise draws, and on the
shipped impulse record, whose sixth platform mode it puts out of reach."""

import json

import numpy as np
import pytest
from scipy.optimize import least_squares

import jaxhex
from experiments import modal_bound as study
from jaxhex._identification._modal_bound import modal_bound, modal_residues


def pole(f, zeta):
    """`λ = −ζω + iω√(1 − ζ²)` (rad/s) of a mode at `f` (Hz) with damping ratio `zeta`."""
    w, zeta = 2 * np.pi * np.asarray(f), np.asarray(zeta)
    return -zeta * w + 1j * w * np.sqrt(1 - zeta**2)


def decay(params, ts):
    """`A e^{−ζωt} cos(ω_d t + φ)` of `params = (f, ζ, A, φ)`: the same signal as a residue
    `R = A e^{iφ}/2` of the pole, in other coordinates."""
    f, zeta, amp, phase = params
    lam = pole(f, zeta)
    return amp * np.exp(lam.real * ts) * np.cos(lam.imag * ts + phase)


def test_single_sinusoid_matches_an_independent_fisher_matrix():
    # The Fisher matrix of (f, ζ, A, φ) by central differences of the real signal: other
    # coordinates, other derivatives, no residue elimination; the inverse's (f, ζ) block
    # is the bound. Central differences of step 1e-6 (relative) carry ~1e-9 relative
    # error, so the two agree to 1e-6.
    ts = np.arange(400) * 1e-3
    truth = np.array([37.0, 0.04, 2e-6, 0.6])
    sigma = 1e-7
    steps = 1e-6 * np.abs(truth)
    jac = np.column_stack(
        [
            (decay(truth + h * e, ts) - decay(truth - h * e, ts)) / (2 * h)
            for h, e in zip(steps, np.eye(4), strict=True)
        ]
    )
    cov = np.linalg.inv(jac.T @ jac / sigma**2)
    residue = truth[2] * np.exp(1j * truth[3]) / 2
    bound = modal_bound([pole(truth[0], truth[1])], [residue], ts, sigma)
    np.testing.assert_allclose(bound.frequency, truth[0], rtol=1e-12)
    np.testing.assert_allclose(bound.damping_ratio, truth[1], rtol=1e-12)
    np.testing.assert_allclose(bound.covariance, cov[:2, :2], rtol=1e-6)
    assert bound.frequency_std[0] == pytest.approx(np.sqrt(cov[0, 0]), rel=1e-6)
    assert bound.damping_std[0] == pytest.approx(np.sqrt(cov[1, 1]), rel=1e-6)


def test_undamped_sinusoid_matches_kays_closed_form():
    # S. M. Kay, Fundamentals of Statistical Signal Processing: Estimation Theory (1993),
    # example 3.14: for A cos(2π f₀ n + φ) in white noise σ², N samples,
    # var(f₀) ≥ 12 / ((2π)² η N (N² − 1)) (cycles/sample)², η = A²/(2σ²), for f₀ away
    # from 0 and 1/2; the decay rate as a further unknown changes it only by O(1/N).
    n, dt, f0, amp, sigma = 2000, 1e-3, 123.4, 1.0, 0.5
    eta = amp**2 / (2 * sigma**2)
    kay = np.sqrt(12 / ((2 * np.pi) ** 2 * eta * n * (n**2 - 1))) / dt  # Hz
    bound = modal_bound([2j * np.pi * f0], [amp / 2], np.arange(n) * dt, sigma)
    assert bound.frequency_std[0] == pytest.approx(kay, rel=2e-3)


def test_the_bound_scales_with_the_noise_and_grows_with_unknowns():
    ts = np.arange(300) * 1e-3
    poles = pole([30.0, 34.0], [0.05, 0.06])
    residues = [[1.0, 0.5j], [0.3, -0.8]]
    base = modal_bound(poles, residues, ts, 1e-2)
    np.testing.assert_allclose(
        modal_bound(poles, residues, ts, 3e-2).covariance, 9 * base.covariance
    )
    with_offset = modal_bound(poles, residues, ts, 1e-2, offset=True)
    assert np.all(with_offset.frequency_std >= base.frequency_std * (1 - 1e-12))
    # A channel's noise weighs its information: a noiseless-looking channel dominates.
    one = modal_bound(poles, residues[0], ts, 1e-2)
    assert np.all(base.frequency_std < one.frequency_std)


def test_poles_the_samples_cannot_determine_are_refused():
    ts = np.arange(300) * 1e-3
    poles = pole([30.0, 34.0], [0.05, 0.06])
    with pytest.raises(jaxhex.InputError, match="do not determine"):
        modal_bound(poles, [[1.0, 0.0]], ts, 1e-2)  # no amplitude at 34 Hz
    with pytest.raises(jaxhex.InputError, match="Im λ > 0"):
        modal_bound(np.conj(poles), [[1.0, 1.0]], ts, 1e-2)
    with pytest.raises(jaxhex.InputError, match="residues"):
        modal_bound(poles, [[1.0, 1.0, 1.0]], ts, 1e-2)
    with pytest.raises(jaxhex.InputError, match="sigma"):
        modal_bound(poles, [[1.0, 1.0]], ts, 0.0)


def test_residues_of_given_poles_reproduce_a_decay():
    ts = np.arange(200) * 1e-3
    poles = pole([30.0, 34.0], [0.05, 0.06])
    residues = np.array([[1.0, 0.5j], [0.3, -0.8 + 0.1j]])
    values = 2 * np.real(np.exp(np.outer(ts, poles)) @ residues.T)
    np.testing.assert_allclose(modal_residues(poles, ts, values), residues, rtol=1e-8)


def _fit(poles, residues, ts, y, sigma):
    """The least-squares estimate of poles and residues (started at the truth)."""
    r, k = poles.size, residues.shape[0]

    def unpack(x):
        lam = x[:r] + 1j * x[r : 2 * r]
        res = (x[2 * r : 2 * r + r * k] + 1j * x[2 * r + r * k :]).reshape(k, r)
        return lam, res

    def resid(x):
        lam, res = unpack(x)
        model = 2 * np.real(np.exp(np.outer(ts, lam)) @ res.T)
        return ((model - y) / sigma).ravel()

    x0 = np.concatenate([poles.real, poles.imag, residues.real.ravel(), residues.imag.ravel()])
    lam, _ = unpack(least_squares(resid, x0, method="lm", x_scale="jac").x)
    return np.abs(lam) / (2 * np.pi), -lam.real / np.abs(lam)


def test_least_squares_fits_scatter_as_the_bound_says():
    # Two close modes (30 and 33 Hz, ζ 5 and 6 %) in two channels: the least-squares
    # estimate is efficient at this SNR (bound on f ≈ 0.05–0.09 %), so over N draws its
    # sample standard deviation is the bound within the sampling error of a standard
    # deviation, ≈ 1/√(2N) = 6 % at N = 150; tolerance 4 of them.
    ts = np.arange(300) * 1e-3
    poles = pole([30.0, 33.0], [0.05, 0.06])
    residues = np.array([[1.0, 0.6 * np.exp(1j)], [0.4j, -0.8]])
    sigma = np.array([0.02, 0.03])
    clean = 2 * np.real(np.exp(np.outer(ts, poles)) @ residues.T)
    bound = modal_bound(poles, residues, ts, sigma)
    assert np.all(bound.relative_frequency_std < 0.003)
    rng = np.random.default_rng(7)
    n_draws = 150
    fits = np.array(
        [
            np.concatenate(
                _fit(poles, residues, ts, clean + sigma * rng.standard_normal(clean.shape), sigma)
            )
            for _ in range(n_draws)
        ]
    )
    empirical = fits.std(axis=0, ddof=1)
    expected = np.concatenate([bound.frequency_std, bound.damping_std])
    tolerance = 4 / np.sqrt(2 * (n_draws - 1))
    np.testing.assert_allclose(empirical / expected, 1.0, atol=tolerance)
    # And the fits centre on the truth (within 4 standard errors of their mean).
    truth = np.concatenate([bound.frequency, bound.damping_ratio])
    assert np.all(np.abs(fits.mean(axis=0) - truth) < 4 * expected / np.sqrt(n_draws))


def test_the_shipped_record_cannot_resolve_its_sixth_platform_mode(tmp_path, capsys):
    # The model's clean prediction of impulse_linear's free decay, its poles and fitted
    # residues, σ = 0.2 µm and the rounding: the first three platform modes' frequencies
    # are bounded below 0.1 %, the sixth's (87.6 Hz, next to 83.9 Hz) above 0.5 %.
    out = tmp_path / "modal_bound.json"
    result = study.main(["--out", str(out)])
    assert json.loads(out.read_text(encoding="utf-8"))["platform"] == result["platform"]
    assert "| 87.589 | 11.43 |" in capsys.readouterr().out
    assert result["fit_rms_over_sigma"] < 1e-2
    for name in ("platform", "with_rod_modes"):
        rel = np.array(result[name]["relative_frequency_std"])
        assert np.all(rel[:3] < 1e-3), rel
        assert rel[5] > 5e-3, rel
        np.testing.assert_allclose(
            result[name]["frequency"], [20.443, 25.135, 40.852, 76.073, 83.916, 87.589], atol=1e-3
        )
    # The rod modes as further unknowns can only raise the bound.
    assert np.all(
        np.array(result["with_rod_modes"]["frequency_std"])
        >= np.array(result["platform"]["frequency_std"]) * (1 - 1e-9)
    )
