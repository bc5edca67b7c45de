"""The Cramér–Rao bound on the modal parameters a free decay can give.

A free decay sampled at `t_i` in `k` channels is modelled as a sum of `r` damped
oscillations whose poles `λ_j` are shared by the channels, each channel with its own
complex residues `R_cj` (amplitude and phase), in white Gaussian noise of standard
deviation `σ_c` per channel:

    y_c(t_i) = Σ_j 2 Re(R_cj exp(λ_j t_i)) [+ b_c] + e_ci,    e_ci ~ N(0, σ_c²).

For unknown poles, residues (and offsets `b_c` when asked for), the Fisher information
of the poles with the residues eliminated is (the residues enter linearly; G. H. Golub
and V. Pereyra, "The differentiation of pseudo-inverses and nonlinear least squares
problems whose variables separate", SIAM Journal on Numerical Analysis 10(2), 1973)

    F = Σ_c (P_c − Π_c P_c)ᵀ (P_c − Π_c P_c) / σ_c²,

with `P_c` the derivatives of channel `c` by `Re λ_j` and `Im λ_j` and `Π_c` the
orthogonal projection on the span of its residue (and offset) columns. `F⁻¹` is the
Cramér–Rao bound on the covariance of any unbiased estimate of the poles (S. M. Kay,
*Fundamentals of Statistical Signal Processing: Estimation Theory*, 1993, ch. 3; for a
damped sinusoid, D. Yao and S. M. Pandit, "Cramér–Rao lower bounds for a damped
sinusoidal process", IEEE Transactions on Signal Processing 43(4), 1995), and the
delta method carries it to `f_n = |λ|/2π` and `ζ = −Re λ/|λ|`, the quantities
`modal_identify` reports. The bound is evaluated at given (true) parameters: it says how
well the record could determine the modes at best, whatever the estimator (ERA, a
least-squares fit), and it scales with `σ`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._base._errors import InputError

#: Least reciprocal condition number of the scaled Fisher matrix: below it the poles
#: are not determined (a pole with no amplitude, two equal poles).
_RCOND = 1e-13


@dataclasses.dataclass(frozen=True, eq=False)
class ModalBound:
    """The Cramér–Rao bound on a free decay's modes (`modal_bound`), in the poles' order.

    `frequency` — undamped natural frequency `|λ|/2π` (Hz), `(r,)`; `damping_ratio` —
    `ζ = −Re λ/|λ|` (1), `(r,)`; `frequency_std` (Hz) and `damping_std` (1) — the least
    standard deviation an unbiased estimate of each can have from the samples, `(r,)`;
    `covariance` — the bound on the joint covariance of
    `(f_1, …, f_r, ζ_1, …, ζ_r)` (Hz², Hz, 1), `(2r, 2r)`; `pole_covariance` — that of
    `(Re λ_1, …, Re λ_r, Im λ_1, …, Im λ_r)` ((rad/s)²), `(2r, 2r)`; `sigma` — the noise
    per channel used (channel units), `(k,)`; `n_samples`; `offset` — whether a constant
    offset per channel was a further unknown.
    """

    frequency: np.ndarray
    damping_ratio: np.ndarray
    frequency_std: np.ndarray
    damping_std: np.ndarray
    covariance: np.ndarray
    pole_covariance: np.ndarray
    sigma: np.ndarray
    n_samples: int
    offset: bool

    @property
    def relative_frequency_std(self) -> np.ndarray:
        """`frequency_std / frequency` (1), `(r,)`."""
        return self.frequency_std / self.frequency


def _checked(poles, residues, ts, sigma):
    poles = np.asarray(poles, dtype=complex)
    if poles.ndim != 1 or poles.size == 0:
        raise InputError(f"poles must be a non-empty 1-D array, got shape {poles.shape}")
    if not np.all(np.isfinite(poles)) or np.any(poles.imag <= 0):
        raise InputError(
            "poles must be finite with Im λ > 0 (one of each complex-conjugate pair, rad/s)"
        )
    residues = np.asarray(residues, dtype=complex)
    if residues.ndim == 1:
        residues = residues[None, :]
    if residues.ndim != 2 or residues.shape[1] != poles.size:
        raise InputError(
            f"residues must be (channels, {poles.size}) for {poles.size} poles, "
            f"got shape {residues.shape}"
        )
    if not np.all(np.isfinite(residues)):
        raise InputError("residues must be finite")
    ts = np.asarray(ts, dtype=float)
    if ts.ndim != 1 or not np.all(np.isfinite(ts)):
        raise InputError("ts must be a 1-D array of finite sample times (s)")
    sigma = np.broadcast_to(np.asarray(sigma, dtype=float), (residues.shape[0],)).copy()
    if not np.all(np.isfinite(sigma)) or np.any(sigma <= 0):
        raise InputError("sigma must be positive and finite (channel units)")
    return poles, residues, ts, sigma


def modal_bound(poles, residues, ts, sigma, *, offset: bool = False) -> ModalBound:
    """Cramér–Rao bound on the frequencies and damping ratios of a free decay.

    The record is modelled as `y_c(t) = Σ_j 2 Re(R_cj exp(λ_j t))` (plus an unknown
    constant `b_c` per channel when `offset`) in white Gaussian noise of standard
    deviation `sigma` per channel; poles, residues (and offsets) are the unknowns.

    Parameters
    ----------
    poles : array_like of complex, shape (r,)
        The continuous-time poles `λ_j = −ζ ω_n + i ω_n √(1 − ζ²)` (rad/s), one of each
        complex-conjugate pair (`Im λ > 0`), distinct.
    residues : array_like of complex, shape (k, r) or (r,)
        `R_cj`, the complex amplitude of pole `j` in channel `c` at `t = 0` (channel
        units); one row for a single channel.
    ts : array_like, shape (n,)
        The sample times (s), on the same origin as the residues.
    sigma : float or array_like, shape (k,)
        The noise standard deviation of each channel (channel units).
    offset : bool, optional
        Whether each channel carries an unknown constant offset too (default no).

    Returns
    -------
    ModalBound
        The modes' `frequency` (Hz) and `damping_ratio` (1) and the bounds on their
        standard deviations and covariance.

    Raises
    ------
    InputError
        On malformed arguments, or when the samples do not determine the poles (a pole
        with no amplitude in any channel, two equal poles, too few samples).
    """
    poles, residues, ts, sigma = _checked(poles, residues, ts, sigma)
    r = poles.size
    e = np.exp(np.outer(ts, poles))  # (n, r)
    te = ts[:, None] * e
    nuisance = np.concatenate([2 * e.real, -2 * e.imag], axis=1)
    if offset:
        nuisance = np.concatenate([nuisance, np.ones((ts.size, 1))], axis=1)
    if ts.size < nuisance.shape[1] + 2 * r:
        raise InputError(
            f"{ts.size} samples per channel cannot determine {2 * r} pole and "
            f"{nuisance.shape[1]} residue parameters"
        )
    # The residues enter linearly: project the pole derivatives off their columns once
    # (the same for every channel), through an orthonormal basis of those columns.
    q, _ = np.linalg.qr(nuisance)
    fisher = np.zeros((2 * r, 2 * r))
    for res, s in zip(residues, sigma, strict=True):
        rte = res[None, :] * te
        p = np.concatenate([2 * rte.real, -2 * rte.imag], axis=1) / s
        p -= q @ (q.T @ p)
        fisher += p.T @ p
    scale = np.sqrt(np.diag(fisher))
    if np.any(scale == 0) or 1 / np.linalg.cond(fisher / np.outer(scale, scale)) < _RCOND:
        raise InputError(
            "the samples do not determine the poles (a pole with no amplitude in any "
            "channel, or two equal poles)"
        )
    pole_cov = np.linalg.inv(fisher / np.outer(scale, scale)) / np.outer(scale, scale)
    pole_cov = (pole_cov + pole_cov.T) / 2
    # f = |λ|/2π and ζ = −a/|λ| of λ = a + i b: their gradients by (a, b).
    a, b = poles.real, poles.imag
    w = np.abs(poles)
    grad = np.zeros((2 * r, 2 * r))
    idx = np.arange(r)
    grad[idx, idx] = a / w / (2 * np.pi)
    grad[idx, r + idx] = b / w / (2 * np.pi)
    grad[r + idx, idx] = -(b**2) / w**3
    grad[r + idx, r + idx] = a * b / w**3
    cov = grad @ pole_cov @ grad.T
    std = np.sqrt(np.diag(cov))
    return ModalBound(
        frequency=w / (2 * np.pi),
        damping_ratio=-a / w,
        frequency_std=std[:r],
        damping_std=std[r:],
        covariance=cov,
        pole_covariance=pole_cov,
        sigma=sigma,
        n_samples=int(ts.size),
        offset=bool(offset),
    )


def modal_residues(poles, ts, values, *, offset: bool = False) -> np.ndarray:
    """The residues of given poles that fit a free decay best (linear least squares).

    Parameters
    ----------
    poles : array_like of complex, shape (r,)
        The poles (rad/s), one of each complex-conjugate pair (`Im λ > 0`).
    ts : array_like, shape (n,)
        The sample times (s); the residues refer to `t = 0`.
    values : array_like, shape (n, k) or (n,)
        The samples, one column per channel (channel units).
    offset : bool, optional
        Fit a constant per channel too (not returned).

    Returns
    -------
    numpy.ndarray of complex, shape (k, r)
        `R_cj` with `values[:, c] ≈ Σ_j 2 Re(R_cj exp(λ_j ts))`, the form `modal_bound`
        takes.
    """
    poles = np.asarray(poles, dtype=complex)
    ts = np.asarray(ts, dtype=float)
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    if values.ndim != 2 or values.shape[0] != ts.size:
        raise InputError(f"values must be ({ts.size}, channels), got shape {values.shape}")
    e = np.exp(np.outer(ts, poles))
    basis = np.concatenate([2 * e.real, -2 * e.imag], axis=1)
    if offset:
        basis = np.concatenate([basis, np.ones((ts.size, 1))], axis=1)
    coef, *_ = np.linalg.lstsq(basis, values, rcond=None)
    r = poles.size
    return (coef[:r] + 1j * coef[r : 2 * r]).T
