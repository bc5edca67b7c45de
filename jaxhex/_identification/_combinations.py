"""What a record determines when it does not determine every parameter: combinations.

The fit's Jacobian `J` (whitened residuals against the unconstrained coordinates `z`;
`z = log(θ/θ_ref)` for positive parameters) has singular directions `v_k` with
singular values `σ_k`: along `v_k` the record determines `v_k·z` to a standard error
`s/σ_k`. A direction whose standard error exceeds the determinacy limit (the relative
error above which a parameter is held at the start, `FitOptions.determinacy`) is one
the record does not resolve; the others are what it determines. In log-parameters such
a direction is a product of powers `Π θ_j^{a_j}`; where the physics names one it is
named — a rod stiffness and the hinge in series determine `C·c_h/(C + c_h)`, whose
logarithm moves as `(c_h·d log C + C·d log c_h)/(C + c_h)`.

A combination is reported when some direction is not resolved, or when a pair of
parameters is correlated beyond `RHO_REPORT` (a valley the fit may still crawl along).
"""

from __future__ import annotations

import math

import numpy as np

from ._least_squares import VALLEY_SE, VALLEY_SHARE, Z95, Uncertainty
from ._outcome import misfit_band

RHO_REPORT = 0.99  # |ρ| beyond which the determined combinations are reported
SHARE_MIN = 0.05  # a direction with one exponent above this (of the largest) is that parameter
NAMED_MIN = 0.005  # exponents below this (printed as 0.00) are left out of a product's name
# A parameter with at least this component in an unresolved direction is not determined;
# two stiffnesses with as much in one are partners in a combination (fitted, not held).
PARTNER_SHARE = 0.1
_STIFFNESSES = ("C", "E", "C_m", "C_a")


def weak_directions(sv, determinacy: float, scale: float = 1.0, vt=None) -> np.ndarray:
    """Which singular directions the record does not resolve: standard error
    `√scale/σ_k` above `determinacy` (`scale`: 1 with a stated noise, else χ²/dof), or
    `σ_k = 0`; given the directions `vt` (rows), also a valley: shared by two
    parameters and determined worse than `VALLEY_SE` (`gain_and_scale`)."""
    sv = np.asarray(sv, dtype=float)
    with np.errstate(divide="ignore"):
        se = math.sqrt(max(scale, 0.0)) / sv
    weak = ~(se <= determinacy)
    if vt is not None:
        shared = np.sum(np.abs(np.asarray(vt)) >= VALLEY_SHARE, axis=1) >= 2
        weak |= shared & ~(se <= VALLEY_SE)
    return weak


def unresolved(jac, determinacy: float, scale: float = 1.0) -> np.ndarray:
    """(p, p') the components of the unit directions the record does not resolve
    (`weak_directions`), one column each."""
    jac = np.asarray(jac, dtype=float)
    if not (jac.size and np.all(np.isfinite(jac))):
        return np.zeros((jac.shape[-1], 0))
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    return vt[weak_directions(sv, determinacy, scale, vt)].T


def partners(jac, stiffness_like, determinacy: float) -> set[int]:
    """Stiffness-like parameters (indices) that share an unresolved direction with
    another stiffness-like one, each with a component of at least `PARTNER_SHARE`: the
    record determines a combination of them (a series stiffness), so holding one would
    bias the other; they are fitted and the combination reported."""
    v = unresolved(jac, determinacy)
    mask = np.asarray(stiffness_like, dtype=bool)
    out: set[int] = set()
    for k in range(v.shape[1]):
        big = np.flatnonzero(mask & (np.abs(v[:, k]) >= PARTNER_SHARE))
        if big.size >= 2:
            out |= {int(j) for j in big}
    return out


def mark_not_determined(problem, z, unc: Uncertainty, lost) -> Uncertainty:
    """`unc` with the parameters `lost` (mask) marked as not determined: infinite
    standard errors and the whole domain of each (at `z` on `problem`) as interval."""
    lost = np.asarray(lost, dtype=bool)
    z = np.asarray(z, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        lo = np.asarray(problem.physical(np.where(lost, -np.inf, z)))
        hi = np.asarray(problem.physical(np.where(lost, np.inf, z)))
    domain = np.stack([np.minimum(lo, hi), np.maximum(lo, hi)], axis=1)

    def mark(se_, interval):
        return np.where(lost, np.inf, se_), np.where(lost[:, None], domain, interval)

    se1, i1 = mark(unc.standard_error, unc.interval)
    se2, i2 = mark(unc.standard_error_scaled, unc.interval_scaled)
    return Uncertainty(
        unc.estimate, se1, i1, se2, i2, unc.correlation, unc.singular_values, unc.chi2, unc.dof
    )


def _base(label: str) -> str:
    return label.partition("@")[0].partition(":")[0]


def _product(labels, exponents) -> str:
    parts = []
    for lab, a in zip(labels, exponents):
        if abs(a) < NAMED_MIN:
            continue
        parts.append(lab if abs(a - 1) < 5e-3 else f"{lab}^{a:.2f}")
    return "·".join(parts) or "1"


def _series(labels, theta, cov_z, log_params, s2) -> list[dict]:
    """The series stiffness of every stiffness–hinge pair (both log-transformed)."""
    out = []
    for a, la in enumerate(labels):
        for b, lb in enumerate(labels):
            if not (_base(la) in _STIFFNESSES and _base(lb) == "c_h"):
                continue
            if not (log_params[a] and log_params[b]):
                continue
            k, h = float(theta[a]), float(theta[b])
            w = np.zeros(len(labels))
            w[a], w[b] = h / (k + h), k / (k + h)  # d log(k_s) / d z
            var = float(w @ cov_z @ w) * s2
            se_log = math.sqrt(max(var, 0.0)) if math.isfinite(var) else math.inf
            value = k * h / (k + h)
            out.append(
                {
                    "name": f"series stiffness {la}·{lb}/({la} + {lb})",
                    "parameters": [la, lb],
                    "exponents": [float(w[a]), float(w[b])],
                    "value": value,
                    "unit": "N/m",
                    "relative_standard_error": se_log,
                    "interval_95": _interval(value, se_log),
                }
            )
    return out


def _interval(value: float, se_log: float) -> list[float]:
    """The 95 % interval of a positive combination whose logarithm has error `se_log`."""
    half = min(Z95 * se_log, 700.0)  # an undetermined end is 0 or inf, never an overflow
    return [value * math.exp(-half), value * math.exp(half)]


def determined_combinations(
    labels, theta, jac, log_params, *, determinacy: float, s2: float = 1.0, correlation=None
) -> list[dict]:
    """The combinations the record determines at the end point of a fit.

    **Arguments:**

    - `labels`, `theta` (p,): the fitted parameters and their values (physical units).
    - `jac` (m, p): the whitened residuals' Jacobian in the unconstrained coordinates.
    - `log_params` (p,) bool: which parameters are log-transformed (their coordinate is
      `log θ`, so a direction is a product of powers).
    - `determinacy`: the standard error (in `z`) beyond which a direction is not resolved.
    - `s2`: the variance scale (1 with a stated noise, χ²/dof otherwise).
    - `correlation` (p, p), optional: report also when a pair's |ρ| exceeds `RHO_REPORT`.

    **Returns:** a list of dicts, empty when every direction is resolved and no pair is
    that strongly correlated. Each has `name`, `parameters`, `exponents` (of the
    product of powers, the largest 1, or the series stiffness's weights),
    `value`, `relative_standard_error` (of the combination, from the resolved
    directions) and `interval_95`; the last entry of kind `"undetermined"` lists the
    directions the record does not resolve.
    """
    jac = np.asarray(jac, dtype=float)
    theta = np.asarray(theta, dtype=float)
    log_params = np.asarray(log_params, dtype=bool)
    labels = list(labels)
    if not (jac.size and np.all(np.isfinite(jac))):
        return []
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    weak = weak_directions(sv, determinacy, s2, vt)
    rho = 0.0
    if correlation is not None and len(labels) > 1:
        c = np.asarray(correlation, dtype=float)
        off = np.abs(c[~np.eye(len(labels), dtype=bool)])
        rho = float(np.nanmax(off)) if off.size else 0.0
    if not weak.any() and not rho > RHO_REPORT:
        return []
    strong = ~weak
    cov_z = (vt[strong].T / sv[strong] ** 2) @ vt[strong] if strong.any() else np.zeros((0, 0))
    out = []
    if strong.any():
        out += _series(labels, theta, cov_z, log_params, s2)
    for k in np.flatnonzero(strong):
        v = vt[k]
        if not np.all(log_params[np.abs(v) >= SHARE_MIN * np.max(np.abs(v))]):
            continue  # a direction through a bounded or nuisance coordinate: no product
        top = v[np.argmax(np.abs(v))]
        a = v / top
        if np.sum(np.abs(a) >= SHARE_MIN) < 2:
            continue  # one parameter's own direction: its line in the table says it
        se_log = math.sqrt(s2) / (sv[k] * abs(top))
        log_value = float(np.sum(a * np.log(np.where(theta > 0, theta, 1.0))))
        value = math.exp(log_value) if log_value < 700 else math.inf
        out.append(
            {
                "name": _product(labels, a),
                "parameters": labels,
                "exponents": [float(x) for x in a],
                "value": value,
                "unit": "",
                "relative_standard_error": se_log,
                "interval_95": _interval(value, se_log),
            }
        )
    if weak.any():
        out.append(
            {
                "name": "undetermined",
                "parameters": [
                    lab for j, lab in enumerate(labels) if np.any(np.abs(vt[weak, j]) > SHARE_MIN)
                ],
                "directions": [[float(x) for x in vt[k]] for k in np.flatnonzero(weak)],
                "relative_standard_error": [
                    (math.sqrt(s2) / float(sv[k]) if sv[k] > 0 else math.inf)
                    for k in np.flatnonzero(weak)
                ],
            }
        )
    return out


def combination_lines(combos) -> list[str]:
    """The report's lines for `determined_combinations`."""
    rows = []
    for c in combos:
        if c["name"] == "undetermined":
            rows.append(
                "  not determined by the record: "
                + ", ".join(c["parameters"])
                + " individually (their standard errors are infinite; only the "
                "combinations above are determined)"
            )
            continue
        lo, hi = c["interval_95"]
        unit = f" {c['unit']}" if c["unit"] else ""
        rows.append(
            f"  determined: {c['name']} = {c['value']:.6g}{unit} ± "
            f"{100 * c['relative_standard_error']:.3g} % (95 %: [{lo:.6g}, {hi:.6g}])"
        )
    return rows


def signal_check(records) -> None:
    """Refuse records whose channels carry no signal above their stated noise: in every
    channel with a stated noise σ the samples' mean square over σ² lies within the band
    that noise alone explains (`misfit_band`), or the samples are all zero. Channels
    without a stated noise (pose channels) are not judged; a record set with none is let
    through. Raises `FitError` naming the records."""
    from .._base._errors import FitError

    judged, quiet = 0, []
    for i, rec in enumerate(records):
        obs = rec.observation()
        if not obs.noise_known:
            continue
        values = np.asarray(rec.values, dtype=float)
        sigma = np.asarray(obs.sigma, dtype=float)
        with np.errstate(over="ignore"):
            power = np.mean((values / sigma) ** 2, axis=0)
        judged += 1
        upper = misfit_band(values.shape[0])[1]
        if np.all(power <= upper):
            quiet.append(f"{getattr(rec, 'path', None) or f'record {i}'}")
    if judged and len(quiet) == judged:
        raise FitError(
            f"identify: {', '.join(quiet)}: no channel carries a signal above its stated "
            "noise (every channel's mean square is what the noise alone gives, or zero), so "
            "the record determines no parameter; check the columns and the sensors' noise"
        )
