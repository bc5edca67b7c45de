"""Whether what a record determines depends on the held parameters: the held check.

A parameter that the information at the start does not determine is held at its start
value, and the others are fitted with it fixed: their standard errors are conditional
on that value. Where a fitted parameter acts on the record only because of where a held
one sits — the large-amplitude stiffness `C_a` on a record whose rods stay below the
true first breakpoint, with `A_1` held at a start below the largest elongation: the
fit flattens the ramp (`C_a ≈ C_m`) and `C_a` gets a small conditional error — the
Jacobian at the estimate cannot show it.

At the estimate the fit is therefore repeated twice from there, with every held value
multiplied by `MOVE` and divided by it (a factor a start from the drawings may be off
by). A fitted parameter that the record does not determine at one of those ends (a
component of at least `PARTNER_SHARE` in a direction the refit's Jacobian does not
resolve, as at the end of a fit) is reported as not determined: infinite standard
error, its domain as interval, the held partners named in its warning. One whose
estimate moves by more than `SHIFT` standard errors keeps its error with a warning that
the error is conditional on the held values.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ._combinations import PARTNER_SHARE, mark_not_determined, unresolved
from ._least_squares import LevenbergMarquardt, Uncertainty, solve
from ._model_choice import with_held

MOVE = 2.0  # the factor the held values are moved by, each way
SHIFT = 1.0  # standard errors an estimate may move by before it is not determined


def _moved_fit(final, setting, held, factor, z):
    """`(estimate, jacobian)` of the refit from `z` on `final` with every held value ×
    `factor` (physical values; None when the refit is not finite)."""
    moved = {lab: {"value": h["value"] * factor} for lab, h in held.items()}
    problem = eqx.tree_at(lambda q: q.model, final, with_held(final.model, setting.free, moved))
    options = setting.options
    solver = LevenbergMarquardt(options.gain_tol, options.patience)
    state = solve(solver, jnp.asarray(z), problem, options.max_steps)
    z_new, jac = np.asarray(state.z), np.asarray(state.jacobian)
    finite = np.all(np.isfinite(np.asarray(state.residuals))) and np.all(np.isfinite(jac))
    if not (finite and np.all(np.isfinite(z_new))):
        return None
    return np.asarray(final.physical(jnp.asarray(z_new))), jac


def held_check(setting, held, fit_free, z, unc: Uncertainty, final):
    """`(unc, reasons)`: `unc` (of the fitted parameters `fit_free` at the
    estimate, unconstrained `z` on the fitted problem `final`) with every fitted
    parameter that the record does not determine with the held values ×`MOVE` or
    ÷`MOVE` marked as not determined; `reasons`: label → the warning for each parameter
    marked or moved by more than `SHIFT` standard errors. Nothing changes when nothing is
    held."""
    if not held:
        return unc, {}
    se = np.asarray(unc.standard_error if final.noise_known else unc.standard_error_scaled)
    theta = np.asarray(unc.estimate)
    scale = 1.0 if final.noise_known else max(unc.chi2 / unc.dof, 0.0)
    nuisance = np.array([p.is_nuisance for p in fit_free])
    names = ", ".join(held)
    setting.say(f"  held check: refitting with {names} ×{MOVE:g} and ÷{MOVE:g}…")
    shift = np.zeros(len(fit_free))
    lost = np.zeros(len(fit_free), dtype=bool)
    where = {}
    for factor, word in ((MOVE, f"×{MOVE:g}"), (1.0 / MOVE, f"÷{MOVE:g}")):
        moved = _moved_fit(final, setting, held, factor, z)
        if moved is None:
            shift[:] = np.inf
            continue
        estimate, jac = moved
        with np.errstate(divide="ignore", invalid="ignore"):
            shift = np.maximum(shift, np.nan_to_num(np.abs(estimate - theta) / se, nan=0.0))
        v = unresolved(jac, setting.options.determinacy, scale)
        weak = np.any(np.abs(v) >= PARTNER_SHARE, axis=1) & ~nuisance & np.isfinite(se)
        for j in np.flatnonzero(weak & ~lost):
            where[j] = word
        lost |= weak
    reasons = {}
    for j, p in enumerate(fit_free):
        if lost[j]:
            reasons[p.label] = (
                f"{p.label}: not determined by this record: with {names} (held as not "
                f"determined) put {where[j]} the record does not determine it, so what it "
                "determines here rests on the held values; its standard error is infinite"
            )
        elif shift[j] > SHIFT and np.isfinite(se[j]):
            reasons[p.label] = (
                f"{p.label}: its estimate moves by {shift[j]:.3g} standard errors when {names} "
                f"(held as not determined) are put ×{MOVE:g} or ÷{MOVE:g}: its interval is "
                "conditional on the held values"
            )
    got = ", ".join(f"{p.label} {s:.2g} SE" for p, s in zip(fit_free, shift))
    lost_labels = ", ".join(p.label for p, x in zip(fit_free, lost) if x)
    lost_words = f"; not determined at the moved values: {lost_labels}" if lost_labels else ""
    setting.say(f"  held check: largest shift of each estimate {got}{lost_words}")
    if not lost.any():
        return unc, reasons
    return mark_not_determined(final, z, unc, lost), reasons
