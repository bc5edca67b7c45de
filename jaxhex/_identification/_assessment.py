"""How an identification is judged: what the record determines (before the fit), and
at the end the uncertainty, the outcome and the warnings."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from .._base._compile import jit
from .._physics._model import Hexapod
from .._physics._parameters import PARAMETERS
from .._solution._discrete import check_linear
from ._combinations import (
    PARTNER_SHARE,
    determined_combinations,
    mark_not_determined,
    partners,
    unresolved,
)
from ._least_squares import Uncertainty, gain_and_scale, probe, residuals_at, uncertainty
from ._outcome import Outcome, classify, misfit_band
from ._problem import Problem
from ._starts import start_point

BOUND_MARGIN = 1e-4  # a bounded parameter within this fraction of its range sits at the bound
PINV_RATIO = 1e-7  # σ/σ_max of a null direction at the start (rcond 1e-14 on JᵀJ)
ALONE_SHARE = 0.9  # a null direction this much one parameter's is that parameter's alone
XI_HINT = (
    "; the modal damping shows in the rods' own oscillation: fit a rod test (jaxhex rodtest: "
    "the rod in the rig, tapped, a laser at its midsection) or measure a rod channel in the "
    "platform record (jaxhex design chooses where)"
)


@jit
def _rod_frequencies(model: Hexapod):
    return model.rod_frequencies()  # one small program, not one per operation


def _nyquist_reason(model: Hexapod, records) -> str | None:
    nyquist = 0.5 / min(float(r.dt) for r in records)
    first = float(np.min(np.asarray(_rod_frequencies(model))[:, 0])) / (2 * np.pi)
    if first > nyquist:
        return (
            f"every rod's first mode ({first:.0f} Hz and up) lies above the Nyquist "
            f"frequency {nyquist:.0f} Hz of the record: the modal damping acts on motion the "
            "record cannot resolve"
        )
    return None


def _relative_se(jac, z, problem) -> np.ndarray:
    # The pseudo-inverse leaves out exact null directions at the start (a regime the start
    # does not visit, a ratio of a stiffness and a breakpoint): holding both partners
    # would freeze the combination the record does determine. Such parameters are fitted
    # and judged at the estimate, where `uncertainty` gives them infinite errors. A null
    # direction that is one parameter alone (a ξ the platform does not feel, a column of
    # zeros: no excitation, a record of zeros) has no partner: nothing determines it.
    jac = np.asarray(jac)
    z = np.asarray(z)
    theta, slope = np.asarray(problem.physical(z)), np.asarray(problem.physical_slopes(z))
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    top = float(sv[0]) if sv.size else 0.0
    null = sv <= PINV_RATIO * top if top > 0 else np.ones(sv.shape, bool)
    var = np.sum((vt[~null] / sv[~null, None]) ** 2, axis=0)
    alone = np.any(np.abs(vt[null]) >= ALONE_SHARE, axis=0)
    se = np.where(alone, np.inf, np.abs(slope) * np.sqrt(var))
    zero = theta == 0
    with np.errstate(invalid="ignore"):
        return np.where(
            zero, np.where(se > 0, np.inf, 0.0), se / np.where(zero, 1.0, np.abs(theta))
        )


def undetermined(problem, r, jac, z0, free, model, records, options, insist, priors):
    """Parameters the record does not determine, from the Fisher information `jacᵀjac`
    at the start `z0` (residuals `r`): label → `{"reason", "predicted_relative_se"}`."""
    rel = _relative_se(jac, z0, problem) if problem.noise_known else None
    # only the modal damping has a Nyquist reason (and its rod frequencies a compile)
    xi_free = any(p.name.partition("_")[0] == "xi" for p in free)
    nyq = _nyquist_reason(model, records) if xi_free else None
    # records without rod channels: say where ξ can be measured instead
    hint = "" if any(getattr(r, "rod_sensors", ()) for r in records) else XI_HINT
    # Partners in a combination the record determines (a rod and hinge in series) are
    # fitted: the combination is reported at the end, the partners as not determined.
    shared = set()
    if problem.noise_known and np.all(np.isfinite(jac)):
        stiff = [not p.is_nuisance and PARAMETERS[p.name].stiffness_like for p in free]
        shared = partners(jac, stiff, options.determinacy)
    out = {}
    for j, p in enumerate(free):
        if p.label in insist or p.label in priors or p.is_nuisance or j in shared:
            continue
        predicted = None if rel is None else float(rel[j])
        if p.name.partition("_")[0] == "xi" and nyq is not None:
            out[p.label] = {"reason": nyq + hint, "predicted_relative_se": predicted}
        elif predicted is not None and not predicted <= options.determinacy:
            out[p.label] = {
                "reason": (
                    f"the record determines it to {100 * predicted:.0f} % (predicted standard "
                    f"error from the Fisher information at the start; the limit is "
                    f"{100 * options.determinacy:.0f} %)"
                    + (hint if p.name.partition("_")[0] == "xi" else "")
                ),
                "predicted_relative_se": predicted,
            }
    return out


_STIFFNESSES = {"C", "E", "C_m", "C_a"}
_DAMPERS = {"xi", "h_h", "b_r"}


def pair_reason(a: str, b: str) -> str:
    """Why two parameters' estimates are strongly correlated, for the pair at hand."""
    pa, pb = (
        "xi" if x.startswith("xi_") else x
        for x in (a.partition("@")[0].partition(":")[0], b.partition("@")[0].partition(":")[0])
    )
    pair = {pa, pb}
    if pair & _STIFFNESSES and "c_h" in pair:
        return (
            "the rod and the hinge act in series: below the rods' first mode the record sees "
            "mainly their series stiffness C·c_h/(C + c_h)"
        )
    if pair == {"A_1", "A_2"}:
        return (
            "the record shows where the stiffness changes, not how wide the ramp between the "
            "breakpoints is"
        )
    if pair & {"C_m", "C_a"} and pair & {"A_1", "A_2"}:
        return (
            "a regime's stiffness and the breakpoint where it ends trade off: a stiffer regime "
            "left at a lower amplitude gives almost the same decay"
        )
    if pair == {"C_m", "C_a"}:
        return "the record spends too little time in one amplitude regime to separate them"
    if len(pair & _DAMPERS) == 2:
        return "both damp the same modes: the record determines their total"
    if "mass" in pair and pair & (_STIFFNESSES | {"c_h"}):
        return "mass and stiffness set the same frequencies: the record determines their ratio"
    if pair & {"offset", "delay"}:
        which = "offset" if "offset" in pair else "delay"
        return f"the {which} shifts the signal much as the other parameter does"
    return "the record determines mainly a combination of the two"


def warnings_for(labels, unc: Uncertainty, noise_known, band, chi2_dof, reasons=None):
    """The warnings of a fit, in words; `reasons`: label → the warning for a parameter
    whose infinite standard error has a known cause (e.g. the reach test)."""
    reasons = reasons or {}
    out = []
    theta, se = unc.estimate, unc.standard_error
    lost = [lab for j, lab in enumerate(labels) if np.isinf(se[j])]
    for j, lab in enumerate(labels):
        if np.isnan(se[j]):
            out.append(f"{lab}: no standard error (no finite Jacobian at the estimate)")
        elif lab in reasons:
            out.append(reasons[lab])
        elif np.isinf(se[j]):
            others = [x for x in lost if x != lab]
            partners = f"; only a combination with {', '.join(others)} is" if others else ""
            out.append(
                f"{lab}: not determined by this record (a direction of the Jacobian at the "
                f"estimate that the record does not resolve{partners}): its standard error "
                "is infinite"
            )
        elif theta[j] != 0 and se[j] > 0.5 * abs(theta[j]):
            out.append(
                f"{lab}: poorly determined (standard error {100 * se[j] / abs(theta[j]):.0f} % "
                "of the estimate)"
            )
    for a in range(len(labels)):
        for b in range(a + 1, len(labels)):
            rho = unc.correlation[a, b]
            if abs(rho) > 0.95:
                out.append(
                    f"{labels[a]} and {labels[b]} are strongly correlated (ρ = {rho:+.3f}): "
                    + pair_reason(labels[a], labels[b])
                )
    sv = unc.singular_values
    if sv.size and not sv[0] > 0:
        out.append("the Jacobian is zero: the channels do not depend on the free parameters")
    elif sv.size and sv[-1] <= 1e-10 * sv[0]:
        out.append(
            f"the Jacobian is numerically rank deficient (σ_min/σ_max = {sv[-1] / sv[0]:.1e})"
        )
    if not noise_known:
        out.append(
            "the channels' noise is not stated (pose channels): the misfit test does not "
            "apply and the intervals are scaled by √(χ²/dof)"
        )
    elif chi2_dof < band[0]:
        out.append(
            f"χ²/dof = {chi2_dof:.3f} is below what noise explains ({band[0]:.3f}): the stated "
            "noise is larger than the residuals; the nominal intervals are conservative"
        )
    return out


def _at_bound(free, theta) -> list[str]:
    out = []
    for p, v in zip(free, theta):
        if p.transform == "bounded":
            u = (float(v) - p.lower) / (p.upper - p.lower)
            if not BOUND_MARGIN < u < 1 - BOUND_MARGIN:
                side = p.lower if u <= 0.5 else p.upper
                out.append(f"{p.label} = {float(v):.6g} (bound {side:g})")
    return out


def _end_uncertainty(problem: Problem, r, jac, z, n_data: int, options, check, resolve):
    """The uncertainty at a finite end point `z` and the first-order test's predicted
    gain and scale there: `(unc, gain, s2)` (see `assess` for `check` and `resolve`)."""
    g, s, _ = gain_and_scale(r, jac, n_data, problem.noise_known, np, resolve=resolve)
    gain, s2 = float(g), float(s)

    def chi2_at(z_try):
        r_try = residuals_at(z_try, problem, options.max_steps)
        chi2 = float(r_try @ r_try)
        return chi2 if math.isfinite(chi2) else math.inf

    # The quadratic model is checked where the first-order test holds (an optimum).
    at_optimum = check and gain <= options.gain_tol * s2
    unc = uncertainty(
        jac,
        r,
        z,
        problem.physical,
        n_data,
        chi2_at=chi2_at if at_optimum else None,
        slopes=problem.physical_slopes,
    )
    return unc, gain, s2


def _failed_uncertainty(problem: Problem, p: int, z, n_data: int) -> Uncertainty:
    """The uncertainty of an end point without finite residuals or Jacobian: the
    estimate at `z`, every error, interval, correlation and singular value NaN."""
    return Uncertainty(
        estimate=np.asarray(problem.physical(np.asarray(z))),
        standard_error=np.full(p, np.nan),
        interval=np.full((p, 2), np.nan),
        standard_error_scaled=np.full(p, np.nan),
        interval_scaled=np.full((p, 2), np.nan),
        correlation=np.full((p, p), np.nan),
        singular_values=np.full(p, np.nan),
        chi2=math.inf,
        dof=max(n_data - p, 1),
    )


def _record_fits(problem: Problem, r):
    """Per record of `problem`: the RMS of its whitened residuals in `r`, its fitted
    channels (the data's units) and, where the noise is known, whether its RMS lies
    above the misfit band: `(rms, fitted, misfit_records)`, the last as indices."""
    rms, offset, misfit_records, fitted = [], 0, [], []
    for d in problem.data:
        k = d.values.size
        block = r[offset : offset + k]
        offset += k
        with np.errstate(over="ignore"):
            rms.append(float(np.sqrt(np.mean(block**2))))
        sigma = np.asarray(d.observation.sigma)
        fitted.append(np.asarray(d.values) + block.reshape(d.values.shape) * sigma)
        if problem.noise_known and rms[-1] ** 2 > misfit_band(k)[1]:
            misfit_records.append(len(rms) - 1)
    return rms, fitted, misfit_records


def _determined(problem: Problem, free, r, jac, z, unc, n_data, options, chi2_dof, s2, misfit):
    """At a finite end point: `unc` with what the record does not determine marked
    (`_mark_undetermined`), whether it determines any direction, and the combinations it
    does determine: `(unc, informative, combos)`."""
    s2_noise = 1.0 if problem.noise_known else chi2_dof
    g_all = gain_and_scale(r, jac, n_data, problem.noise_known, np)[0]
    unc, informative = _mark_undetermined(
        problem,
        free,
        z,
        unc,
        jac,
        options.determinacy,
        s2_noise,
        # a misfit's end is reported as it is (its errors nominal and scaled); a
        # converged one never covers a direction it did not converge in
        converged_all=bool(g_all <= options.gain_tol * s2) or misfit,
    )
    combos = determined_combinations(
        [p.label for p in free],
        unc.estimate,
        jac,
        [p.transform == "log" and not p.is_nuisance for p in free],
        determinacy=options.determinacy,
        s2=s2_noise,
        correlation=unc.correlation,
    )
    return unc, informative, combos


def _outcome_detail(
    outcome, *, ok, r, gain, s2, options, band, chi2_dof, rms, lost, at_bound, rejected
) -> str:
    """The words in brackets after the outcome's description: the numbers that decided
    it (χ²/dof and its band, the first-order test, the bounds reached, …)."""
    test = f"predicted gain {gain / s2:.3g} SE², test ≤ {options.gain_tol:g}" if ok else ""
    side = f"< {band[0]:.3f}" if chi2_dof < band[0] else f"> {band[1]:.3f}"
    return {
        Outcome.CONVERGED: f"χ²/dof {chi2_dof:.4f} within {band[0]:.3f}…{band[1]:.3f}"
        + (f"; not determined: {', '.join(lost)}" if lost else ""),
        Outcome.MISFIT: (
            f"χ²/dof {chi2_dof:.4f} {side}; RMS/σ per record {np.round(rms, 3).tolist()}"
        ),
        Outcome.AT_BOUND: ", ".join(at_bound),
        Outcome.STALLED: f"{test}, after {rejected} rejected trials in a row",
        Outcome.MAX_STEPS: f"{test}, at {options.max_steps} steps",
        Outcome.NOT_REACHED: "",
        Outcome.UNDETERMINED: (
            f"no parameter determined to {100 * options.determinacy:.0f} % or better"
        ),
        Outcome.FAILED: (
            "no finite prediction at the end point"
            if not np.all(np.isfinite(r))
            else "χ² is not finite at the end point"
        ),
    }[outcome]


def assess(
    problem: Problem,
    free,
    r,
    jac,
    z,
    *,
    max_steps_reached,
    rejected,
    options,
    check=True,
    resolve=math.inf,
) -> dict:
    """The uncertainty and the outcome at the end point `z` of a run, from the residuals
    `r` and Jacobian `jac` there (on the whole record). `check`: test the quadratic model
    at ±2 SE where the first-order test holds (`uncertainty`; 2p evaluations).
    `resolve`: the first-order test counts only the directions determined to this
    standard error (`gain_and_scale`); a parameter determined worse than that is
    reported as not determined (infinite standard error, its domain as interval)."""
    n_data = int(np.asarray(problem.n_data()))
    r, jac = np.asarray(r), np.asarray(jac)
    with np.errstate(over="ignore", invalid="ignore"):
        # χ² of residuals near the float range overflows: a failed end, not a number
        ok = bool(np.all(np.isfinite(r)) and np.all(np.isfinite(jac)) and np.isfinite(np.sum(r**2)))
    gain, s2 = math.inf, math.nan
    if ok:
        unc, gain, s2 = _end_uncertainty(problem, r, jac, z, n_data, options, check, resolve)
    else:
        unc = _failed_uncertainty(problem, len(free), z, n_data)
    rms, fitted, misfit_records = _record_fits(problem, r)
    band = misfit_band(unc.dof)
    chi2_dof = unc.chi2 / unc.dof
    outside = not band[0] <= chi2_dof <= band[1]  # the band holds on both sides of 1
    misfit = problem.noise_known and ok and (outside or bool(misfit_records))
    converged = ok and gain <= options.gain_tol * s2
    at_bound = _at_bound(free, unc.estimate) if ok else []
    combos, informative = [], True
    if ok:
        unc, informative, combos = _determined(
            problem, free, r, jac, z, unc, n_data, options, chi2_dof, s2, misfit
        )
    outcome = classify(
        finite=ok,
        converged=converged,
        max_steps_reached=max_steps_reached,
        at_bound=at_bound,
        misfit=misfit,
        informative=informative,
    )
    lost = [lab for lab, se in zip((p.label for p in free), unc.standard_error) if np.isinf(se)]
    detail = _outcome_detail(
        outcome,
        ok=ok,
        r=r,
        gain=gain,
        s2=s2,
        options=options,
        band=band,
        chi2_dof=chi2_dof,
        rms=rms,
        lost=lost,
        at_bound=at_bound,
        rejected=rejected,
    )
    return {
        "outcome": outcome,
        "message": f"{outcome.description} ({detail})",
        "uncertainty": unc,
        "combinations": combos,
        "chi2_dof": chi2_dof,
        "band": band,
        "rms": np.array(rms),
        "fitted": tuple(fitted),
        "gain": gain / s2 if ok and s2 > 0 else math.inf,
        "scale": s2,
    }


def _mark_undetermined(
    problem, free, z, unc: Uncertainty, jac, determinacy: float, s2, converged_all: bool
):
    """`unc` with every parameter the record does not determine marked so: infinite
    standard errors and its whole domain as interval. Not determined (nuisances
    excepted): a component of at least `PARTNER_SHARE` in a direction determined worse
    than `determinacy` that another parameter shares as much (a combination is what the
    record determines), or — where the first-order test did not hold along every
    direction (`converged_all` false: the fit stopped on the determined ones, and it is
    not a misfit) — a relative standard error above `determinacy`; a lone poorly
    determined parameter at an optimum keeps its error (and the "poorly determined"
    warning). Also whether the record determines any direction at all."""
    se = unc.standard_error if problem.noise_known else unc.standard_error_scaled
    theta = np.asarray(unc.estimate)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(theta != 0, np.asarray(se) / np.abs(theta), np.inf)
    nuisance = np.array([p.is_nuisance for p in free])
    v = unresolved(jac, determinacy, s2)
    big = np.abs(v) >= PARTNER_SHARE  # (p, weak directions)
    shared = big[:, big.sum(axis=0) >= 2]
    in_pair = np.any(shared, axis=1) if shared.size else np.zeros(len(free), bool)
    lost = ~nuisance & (in_pair | (~(rel <= determinacy) & (not converged_all)))
    # informative: some direction is determined (a parameter or a combination)
    informative = v.shape[1] < len(free)
    if not lost.any():
        return unc, informative
    return mark_not_determined(problem, z, unc, lost), informative


def kinematic_bias(jac, r_finite, r_small) -> float:
    """The largest predicted parameter shift, in standard errors, from fitting the
    small-angle model instead of the finite-kinematics one: the Gauss–Newton step
    `δ = J⁺ (r_finite − r_small)` that the difference of the two models' whitened
    residuals would cause, over `√diag((JᵀJ)⁻¹)`. `inf` if anything is not finite."""
    jac, d = np.asarray(jac), np.asarray(r_finite) - np.asarray(r_small)
    if not (np.all(np.isfinite(jac)) and np.all(np.isfinite(d))):
        return float("inf")
    u, s, vt = np.linalg.svd(jac, full_matrices=False)
    keep = s > s[0] * 1e-12
    u, s, vt = u[:, keep], s[keep], vt[keep]
    shift = vt.T @ ((u.T @ d) / s)
    se = np.sqrt(np.sum((vt.T / s) ** 2, axis=1))
    return float(np.max(np.abs(shift) / se))


def small_angle_twin(model) -> Hexapod | None:
    """`model` with small-angle kinematics, when that is all that keeps it off the exact
    path (a `Hexapod` with finite kinematics, linear rods and a modal variant)."""
    if type(model) is not Hexapod or model.kinematics != "finite":
        return None
    twin = model.with_options(kinematics="linear")
    try:
        check_linear(twin, "identify")
    except ValueError:
        return None
    return twin


def small_angle_bias(problem_for, free, values, finite, small, options) -> float:
    """`kinematic_bias` at `values`: both models' whitened residuals there (one adaptive
    and one exact evaluation) and the small-angle model's Jacobian."""
    _, z = start_point(free, values)
    z = jnp.asarray(z)
    try:
        lin = probe(z, problem_for(free, values, small, on="exact"), options.max_steps)
    except ValueError:  # e.g. a record that is not uniformly sampled
        return float("inf")
    full = probe(z, problem_for(free, values, finite, on="adaptive"), options.max_steps)
    return kinematic_bias(lin.jacobian, full.residuals, lin.residuals)
