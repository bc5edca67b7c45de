"""Whether a record bounds a fitted fuzzy breakpoint from above: the reach test.

The crisp law is `C_m` below `A_1`, a straight ramp up to `A_2`, `C_a` above. A record
whose rods never pass `A_2` sees only the ramp: `C_m`, `A_1` and the slope
`(C_a − C_m)/(A_2 − A_1)`. Near that edge the fit can end with `A_2` just below the
largest elongation, where a handful of samples above it make the Jacobian regular and
the Gauss–Newton errors of `C_a` and `A_2` small — and wrong, since `A_2` beyond every
reached amplitude (with `C_a` on the same ramp) fits the record as well. The same holds
for `A_1` near the largest elongation: then the record may see only `C_m`.

A breakpoint fitted above `EDGE` times the largest elongation its rods reach is
therefore tested: it is pinned at `REACH` times that elongation (or halfway to an upper
bound that comes first; for `A_2` with the ramp kept), the other free parameters are
re-fitted (a one-point profile likelihood, on the fit's own compiled solver: the pin is
a stiff prior, which is data, not structure), and when `χ²` rises by less than its
95 % level the breakpoint is bounded only from below: its standard error becomes
infinite and its interval runs to the end of its domain, and so do those of the
parameters that act only beyond it. That refit fits the record as well as the estimate
does, so it lies inside the confidence region too: any other parameter it moves by more
than one standard error has its interval widened to cover both (its standard error the
widened half-width over 1.96), with a warning that says so.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from ._breakpoints import BREAKPOINTS, set_values
from ._least_squares import (
    Z95,
    LevenbergMarquardt,
    Uncertainty,
    elongations_at,
    profile_threshold,
    solve,
)

EDGE = 0.7  # breakpoints above this share of the largest elongation are tested
REACH = 1.5  # where the test pins them: beyond every amplitude the record reaches
PIN = 1e3  # the pin's weight relative to the data's sensitivity to the coordinate


def largest_elongation(problem, z) -> np.ndarray:
    """Each rod's largest `|δ|` (m) over the samples of `problem`'s records, simulated
    at `z` by each record's setup (shape (6,); NaN where a simulation fails)."""
    peak = np.zeros(6)
    for elong in elongations_at(z, problem):
        if not np.all(np.isfinite(elong)):
            return np.full(6, np.nan)
        peak = np.maximum(peak, np.max(np.abs(elong), axis=0))
    return peak


def _rod_index(p) -> list[int]:
    return list(range(6)) if p.rods is None else [r - 1 for r in p.rods]


def _find(free, name, rods):
    return next((j for j, p in enumerate(free) if p.name == name and p.rods == rods), None)


def _domain(p, reference) -> tuple[float, float]:
    ends = (float(p.to_physical(np.float64(s * np.inf), float(reference))) for s in (-1.0, 1.0))
    return tuple(sorted(ends))


def _pinned_refit(problem, z_pin, pinned, jac, options):
    """`(cost, z)`: ½ of the re-fitted `Σ r²` (without the pins' own rows) with the
    coordinates `pinned` held at `z_pin` by stiff priors, and the refit's end point;
    None when the refit is not finite."""
    p = z_pin.shape[0]
    mean, weight = np.array(problem.prior_mean), np.array(problem.prior_weight)
    for j in pinned:
        mean[j] = z_pin[j]
        weight[j] = PIN * (float(np.linalg.norm(jac[:, j])) + 1.0)
    pinned_problem = dataclasses.replace(
        problem, prior_mean=jnp.asarray(mean), prior_weight=jnp.asarray(weight)
    )
    solver = LevenbergMarquardt(options.gain_tol, options.patience)
    state = solve(solver, jnp.asarray(z_pin), pinned_problem, options.max_steps)
    r = np.asarray(state.residuals)
    keep = np.ones(r.shape[0], bool)
    n_data = r.shape[0] - p
    keep[[n_data + j for j in pinned]] = False
    total = float(r[keep] @ r[keep])
    return (0.5 * total, np.asarray(state.z)) if math.isfinite(total) else None


def _pin(free, j: int, z, theta_j: float, refs, target: float, ramp):
    """The pinned re-fit's start for breakpoint `j` at `target` (m): `(z_pin, pinned,
    partners)`, the start in unconstrained coordinates, the coordinates held there and
    the partners that lose a side of their interval as `(index, side)`; None where no
    test applies (a pin outside a partner's domain, an `A_1` that cannot pass a held
    `A_2`). `ramp`: the fitted law's `(C_m, C_a, A_1, A_2)` on the breakpoint's rods."""
    p, (c_m, c_a, a_1, a_2) = free[j], ramp
    z_pin, pinned = np.array(z, dtype=float), [j]
    j_ca = _find(free, "C_a", p.rods)
    j_a2 = _find(free, "A_2", p.rods)
    try:  # a pin outside a partner's domain (a user's bounds): no test
        if p.name == "A_2":
            # the ramp kept: C_a moves with A_2 so the law is unchanged below A_2
            new_ca = c_m + (c_a - c_m) * (target - a_1) / (a_2 - a_1)
            if j_ca is not None:
                z_pin[j_ca] = free[j_ca].to_unconstrained(new_ca, refs[j_ca])
            partners = [(j_ca, "up" if new_ca > c_a else "down")] if j_ca is not None else []
        else:
            new_a2 = max(a_2, target * a_2 / a_1)
            if new_a2 != a_2:
                if j_a2 is None:
                    return None  # A_1 cannot pass a held A_2
                pinned.append(j_a2)
                z_pin[j_a2] = free[j_a2].to_unconstrained(new_a2, refs[j_a2])
            partners = [(k, "both") for k in (j_ca, j_a2) if k is not None]
        z_pin[j] = p.to_unconstrained(max(target, theta_j), refs[j])
    except ValueError:
        return None
    return z_pin, pinned, partners


def _print_test(stream, label, value, reach, target, delta, threshold, bounded) -> None:
    """One progress line on `stream` for a reach test: the breakpoint's `value`, the
    `reach` and the `target` (m, printed in µm), `Δχ²` against its 95 % `threshold`."""
    verdict = {None: "refit failed: not decided", True: "bounded", False: "not bounded"}
    shown = "—" if delta is None else f"{delta:.3g}"
    print(
        f"  reach test: {label} = {value * 1e6:.3g} µm, the rods reach "
        f"{reach * 1e6:.3g} µm; pinned at {target * 1e6:.3g} µm Δχ² {shown} "
        f"(95 % level {threshold:.3g}): {verdict[bounded]} from above",
        file=stream,
        flush=True,
    )


def _unbounded_reason(label, value, reach, target, delta, threshold) -> str:
    """The warning of a breakpoint the record bounds at most from below (lengths in m)."""
    if value >= target:
        why = f"it lies beyond the largest elongation its rods reach ({reach * 1e6:.3g} µm)"
    else:
        why = (
            f"its rods reach {reach * 1e6:.3g} µm, and with {label} pinned at "
            f"{target * 1e6:.3g} µm the re-fitted χ² changes by {delta:+.3g} (95 % level "
            f"{threshold:.3g})"
        )
    return (
        f"{label}: bounded at most from below by this record: {why}; its standard "
        "error is infinite and its interval runs to the end of its domain"
    )


def _partner_reason(label, breakpoint_label, breakpoint_name) -> str:
    """The warning of a parameter that loses its bound with the breakpoint's."""
    what = (
        "only the ramp (C_a − C_m)/(A_2 − A_1) acts below the largest elongation"
        if breakpoint_name == "A_2"
        else "the record may not reach the amplitudes where it acts"
    )
    return (
        f"{label}: not determined by this record ({what}; {breakpoint_label} is bounded "
        "at most from below): its standard error is infinite"
    )


def _widen(k, moved, value, se, se_s, iv, iv_s, label, pinned) -> str:
    """Widen parameter `k`'s intervals (in place) to cover the pinned refit's value
    `moved` as well — a fit as good as the estimate's, so inside the confidence region —
    each shifted copy of the interval at the estimate `value` joined to it, and its
    standard errors to the widened half-width over 1.96. The warning (`label`: the
    parameter's; `pinned`: the breakpoint's label and where it was pinned, m)."""
    shift = moved - value
    shift_se = abs(shift) / se[k]
    for box, err in ((iv, se), (iv_s, se_s)):
        box[k, 0] = min(box[k, 0], box[k, 0] + shift)
        box[k, 1] = max(box[k, 1], box[k, 1] + shift)
        err[k] = max(err[k], 0.5 * (box[k, 1] - box[k, 0]) / Z95)
    return (
        f"{label}: with {pinned[0]} pinned at {pinned[1] * 1e6:.3g} µm the re-fit, as good as "
        "the estimate, puts it "
        f"{shift_se:.3g} standard errors away: its interval is widened to cover both "
        "(standard error: the widened half-width over 1.96)"
    )


def reach_tests(problem, free, z, r, jac, unc: Uncertainty, model, options, stream):
    """The reach test of every free breakpoint (module docstring) at the estimate `z`
    (residuals `r`, Jacobian `jac` of `problem`).

    Returns `(unc, reasons, tests)`: the uncertainty with the errors of what the record
    does not bound made infinite, label → the reason in words, and one dict per test
    (`parameter`, `largest_elongation`, `pinned_at`, `delta_chi2`, `threshold`,
    `bounded_above`: None when the refit failed).
    """
    names = [p.name for p in free]
    if not set(BREAKPOINTS) & set(names):
        return unc, {}, []
    theta = np.asarray(unc.estimate, dtype=float)
    refs = np.asarray(problem.references)
    fitted = set_values(model, free, theta)
    peak = largest_elongation(problem, z)
    law = fitted.rods.stiffness
    threshold = profile_threshold(unc.chi2, unc.dof, problem.noise_known)
    base = 0.5 * float(r @ r)
    se, se_s = unc.standard_error.copy(), unc.standard_error_scaled.copy()
    iv, iv_s = unc.interval.copy(), unc.interval_scaled.copy()
    reasons, tests, unbounded = {}, [], set()

    def lose(j, side):  # side: "up" (one-sided, up to the domain's end), "down", "both"
        se[j] = se_s[j] = np.inf
        lo, hi = _domain(free[j], refs[j])
        for box in (iv, iv_s):
            if side in ("down", "both"):
                box[j, 0] = lo
            if side in ("up", "both"):
                box[j, 1] = hi

    order = sorted((j for j, n in enumerate(names) if n in BREAKPOINTS), key=names.__getitem__)
    for j in order:  # A_1 first: beyond the reach, it takes C_a and A_2 with it
        p, name = free[j], names[j]
        if p.label in unbounded:
            continue
        idx = _rod_index(p)
        reach = float(np.max(peak[idx]))
        if not (math.isfinite(reach) and reach > 0 and theta[j] >= EDGE * reach):
            continue
        i0 = idx[0]
        ramp = (float(law.C_m[i0]), float(law.C_a[i0]), float(law.A_1[i0]), float(law.A_2[i0]))
        # Beyond the reach, inside the domain (a user's upper bound may come first).
        upper = _domain(p, refs[j])[1]
        target = min(REACH * reach, 0.5 * (reach + upper))
        if not target > 1.05 * reach:
            continue
        pin = _pin(free, j, z, theta[j], refs, target, ramp)
        if pin is None:
            continue
        z_pin, pinned, partners = pin
        z_refit = None
        if theta[j] >= target:
            delta = 0.0  # already beyond every reached amplitude: the law there is the same
        else:
            refit = _pinned_refit(problem, z_pin, pinned, jac, options)
            delta = None if refit is None else 2.0 * (refit[0] - base)
            z_refit = None if refit is None else refit[1]
        bounded = None if delta is None else bool(delta >= threshold)
        tests.append(
            {
                "parameter": p.label,
                "largest_elongation": reach,
                "pinned_at": target,
                "delta_chi2": delta,
                "threshold": threshold,
                "bounded_above": bounded,
            }
        )
        if stream is not None:
            _print_test(stream, p.label, theta[j], reach, target, delta, threshold, bounded)
        if bounded is not False:
            continue
        lose(j, "up")
        unbounded.add(p.label)
        reasons[p.label] = _unbounded_reason(p.label, theta[j], reach, target, delta, threshold)
        for k, side in partners:
            lose(k, side)
            unbounded.add(free[k].label)
            reasons[free[k].label] = _partner_reason(free[k].label, p.label, name)
        if z_refit is not None:
            moved = np.asarray(problem.physical(jnp.asarray(z_refit)), dtype=float)
            for k in range(len(free)):
                if free[k].label in unbounded or not np.isfinite(se[k]):
                    continue
                if abs(moved[k] - theta[k]) > se[k]:
                    reasons[free[k].label] = _widen(
                        k, moved[k], theta[k], se, se_s, iv, iv_s, free[k].label, (p.label, target)
                    )
    if not reasons:
        return unc, {}, tests
    unc = dataclasses.replace(
        unc, standard_error=se, standard_error_scaled=se_s, interval=iv, interval_scaled=iv_s
    )
    return unc, reasons, tests
