"""Which model `identify` fits, chosen at the start and checked at the estimate.

Two simplifications make a fit cheaper than the model the user gave, and each is undone
where it would move the estimate:

- **small angles** — a robot with finite kinematics but otherwise linear is fitted with
  small-angle kinematics on the exact path when that change is predicted to shift the
  estimate by less than `FitOptions.kinematic_bias_start` standard errors at the start;
  at the estimate the prediction is repeated against `FitOptions.kinematic_bias`, and
  above it the fit goes on from the estimate with the finite kinematics (adaptive path);
- **rod modes above the band** — on the adaptive path the rod modes far above the
  records' band are condensed (`FitOptions.reduction`, by default `BandReduction()`):
  explicit steps then no longer follow kHz rod modes the records cannot resolve. At the
  estimate the full model's residuals predict the shift the reduction causes
  (`_reduction_check`); above 0.1 standard errors the fit goes on from the estimate with
  every mode.

Both predictions are the tolerance check's rule: the Gauss–Newton step that the change
of the residuals calls for, over the standard errors. The functions take `identify`'s
`Setting` (`_stages`) and, at the estimate, its `Ending` (`_multistart`).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .._physics._model import Hexapod
from .._physics._rods._band_reduced import BandReducedRodModel
from ._assessment import small_angle_bias, small_angle_twin
from ._outcome import Outcome
from ._reduction_check import SHIFT_LIMIT, shift_to


def with_held(model, free, held):
    """`model` with the parameters of `free` that `held` names set to their held
    values."""
    for p in free:
        if p.label in held:
            model = p.apply(model, jnp.asarray(held[p.label]["value"]))
    return model


def kinematics(setting, model, values):
    """Finite kinematics fitted with small angles (the exact path) where the
    small-angle model is predicted to shift the estimates by less than
    `FitOptions.kinematic_bias_start` at the start: `(model, finite_model, small_angle)`
    (`finite_model` and `small_angle` None where the model is kept); sets the path."""
    options, finite_model, small_angle = setting.options, None, None
    auto = setting.path == "adaptive" and options.path == "auto"
    twin = small_angle_twin(model) if auto else None
    if twin is not None and options.kinematic_bias > 0:
        setting.say("  finite kinematics: comparing the small-angle model at the start…")
        bias = small_angle_bias(setting.problem, setting.free, values, model, twin, options)
        limit = options.kinematic_bias_start
        verdict = (
            f"fitted with small angles, checked at the estimate against "
            f"{options.kinematic_bias:g} SE"
            if bias < limit
            else "kept"
        )
        setting.say(
            f"  predicted shift of the small-angle model ≤ {bias:.3g} SE at the start "
            f"(threshold {limit:g}): finite kinematics {verdict}"
        )
        if bias < limit:
            finite_model, model, setting.path = model, twin, "exact"
            small_angle = {
                "bias_se_start": bias,
                "tolerance_start": limit,
                "tolerance": options.kinematic_bias,
            }
    setting.say(f"  path: {setting.path}; compiling the residuals and their Jacobian…")
    return model, finite_model, small_angle


def reduced_rods(setting, model):
    """On the adaptive path, `model` with the rod modes above the records' band condensed
    as `FitOptions.reduction` chooses (the finest record's output times set the band):
    `(model, full_model, reduction)` — `full_model` the model given where modes were
    condensed (else None), `reduction` the choice as a dict (None off the adaptive path,
    for a model reduced already, or for a model that is not a plain `Hexapod`)."""
    # Only a plain Hexapod is reduced: a robot with dampers wraps one, a rod rig is not one.
    if setting.path != "adaptive" or type(model) is not Hexapod:
        return model, None, None
    if isinstance(model.variant, BandReducedRodModel):
        return model, None, None
    finest = min(setting.records, key=lambda r: float(np.min(np.diff(np.asarray(r.ts)))))
    reduced, choice = setting.options.reduction.choose(model, np.asarray(finest.ts))
    setting.say(f"  rod modes: {choice.reason}")
    info = {
        "n_dynamic": choice.n_dynamic,
        "n_modes": choice.n_modes,
        "band_hz": choice.band_hz,
        "cutoff_hz": choice.cutoff_hz,
        "stiffness_error": choice.stiffness_error,
        "reason": choice.reason,
    }
    return reduced, (model if choice.reduced else None), info


def small_angles_at_estimate(setting, end, result, held, models, small):
    """The small-angle choice again at the estimate (a far start can pass it where the
    optimum does not): above `FitOptions.kinematic_bias` the fit goes on from there with
    the finite kinematics. `(result, final, fit_model)`; `models` the finite-kinematics
    and the fitted model."""
    finite_model, fit_model = models
    final, options = end.final, setting.options
    if small is None or result["outcome"] is Outcome.FAILED:
        return result, final, fit_model
    finite_model = with_held(finite_model, setting.free, held)
    theta = [float(v) for v in final.physical(np.asarray(result["z"]))]
    at_end = small_angle_bias(setting.problem, end.free, theta, finite_model, fit_model, options)
    small["bias_se_estimate"] = at_end
    small["refit"] = not at_end < options.kinematic_bias
    if small["refit"]:
        end.say(f"  small-angle shift at the estimate {at_end:.3g} SE: refit, finite angles")
        fit_model, setting.path = finite_model, "adaptive"
        final = setting.problem(end.free, end.values, fit_model)
        result = end.refit(final, result["z"])
    return result, final, fit_model


def reduction_at_estimate(setting, end, fit, held, models, reduction):
    """The band reduction's bias at the estimate (the full model's residuals there):
    above `SHIFT_LIMIT` standard errors the fit goes on from the estimate with every
    rod mode. `fit`: the result and its whole-record problem; `models`: the full and
    the fitted model; `reduction` (the choice) gains `shift_se`, `per_parameter` and
    `refit`. `(result, final, fit_model)`."""
    (result, final), (full_model, fit_model) = fit, models
    if full_model is None or result["outcome"] is Outcome.FAILED:
        return result, final, fit_model
    full_model = with_held(full_model, setting.free, held)
    full = setting.problem(end.free, end.values, full_model)
    unc = result["uncertainty"]
    se = unc.standard_error if final.noise_known else unc.standard_error_scaled
    check = shift_to(final, full, result["z"], result["residuals"], result["jacobian"], se)
    reduction.update(check)
    setting.say(
        f"  band reduction: {reduction['n_dynamic']} of {reduction['n_modes']} modes shift the "
        f"estimate by ≤ {check['shift_se']:.3g} SE against all (limit {SHIFT_LIMIT:g})"
    )
    if check["refit"]:
        end.say("  refit from the estimate with every rod mode")
        fit_model, final = full_model, full
        result = end.refit(final, result["z"])
    return result, final, fit_model
