"""The stages of `identify` (`_identify.py`), in the order it runs them, each with the
data it takes and gives explicit:

1. `request` — the arguments checked, the start values, the prediction path: a
   `Setting` that every later stage reads;
2. `kinematics` — finite kinematics fitted with small angles where that shifts the
   estimates by less than `FitOptions.kinematic_bias_start`;
3. `corrected_start` — the modal or spectrum start, peaks first, the breakpoint grid;
4. `hold_undetermined` — what the record does not determine at the start, held;
5. `first_pass` — the starts over the growing windows (and the smooth ramp first);
6. `restart` — the restarts of a fit that did not converge;
7. `end_checks` — the small-angle choice again at the estimate, the solver tolerances,
   then the reach and truncation checks and the warnings (`assessed`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._base._errors import FitError
from .._physics._parameters import PARAMETERS
from .._physics._stiffness import FuzzyStiffness
from .._solution._discrete import choose_path
from ._arguments import identify_arguments
from ._assessment import undetermined, warnings_for
from ._breakpoints import BREAKPOINTS, amplitude_grid, breakpoint_start, peaks_first
from ._combinations import signal_check
from ._held_check import held_check
from ._least_squares import probe, residuals_at
from ._modal_start import first_stage
from ._model_choice import reduction_at_estimate, small_angles_at_estimate, with_held
from ._multistart import Ending, agree_with, finish, lost, restart_starts, stage
from ._outcome import Outcome, misfit_band
from ._problem import make_problem
from ._reach import reach_tests
from ._result import FitOptions, Identification
from ._starts import prior_arrays, spectrum_start, start_point, window_box
from ._tolerance import tightened, tolerance_check, tolerance_warnings
from ._truncation import truncation_check, truncation_warnings

STRATEGIES = ("modal", "spectrum", "peaks", "window", "smooth", "restart")


@dataclasses.dataclass
class Setting:
    """What every stage reads: the checked request (records, free parameters, options,
    strategy, the windows ending on the whole record, priors, the labels insisted on,
    the given start by label), the prediction path chosen so far (`kinematics` and
    `end_checks` may change it), where progress goes and when the fit began."""

    records: tuple
    free: tuple
    options: FitOptions
    strategy: tuple
    windows: tuple
    priors: dict
    insist: set
    given: dict
    path: str
    progress: bool
    stream: object
    t_start: float

    def problem(self, fit_free, fit_values, fit_model, window=(0.0, 1.0), on=None):
        """The residual problem of `fit_free` from `fit_values` on `fit_model` over the
        leading `window` of the records (its stiffnesses walled in the plausible box
        when shorter than the whole), on the path `on` (default: the chosen one)."""
        refs, _ = start_point(fit_free, fit_values)
        box = None  # the whole record searches freely
        if window[1] < 1.0:
            box = window_box(fit_free, refs, self.given, self.options.restart_factor)
        return make_problem(
            fit_model,
            fit_free,
            refs,
            self.records,
            window=window,
            priors=prior_arrays(fit_free, refs, self.priors),
            box=box,
            path=self.path if on is None else on,
            rtol=self.options.rtol,
            atol=self.options.atol,
            max_steps=self.options.sim_max_steps,
        )

    @property
    def out(self):
        """The progress stream, or None when the fit is quiet."""
        return self.stream if self.progress else None

    def say(self, text: str) -> None:
        if self.progress:
            print(text, file=self.stream, flush=True)


def request(asked, starts, spread, options, progress, stream, t_start):
    """`identify`'s arguments `asked` (records, free, model, start, priors, insist,
    strategy, windows) checked (`ValueError` for a bad request): `(setting, values)`,
    the `Setting` and the start values (the model's where none is given)."""
    records, free, model, start, priors, insist, strategy, windows = asked
    records, (free, named), windows, start, strategy = identify_arguments(
        records, free, windows, starts, spread, start, strategy
    )
    priors = dict(priors or {})
    insist = set(insist)
    if not records:
        raise ValueError("identify: no records")
    if model is None:
        raise ValueError(
            "identify: no model; pass the robot (e.g. jaxhex.record_model(record) or "
            "jaxhex.load_config(path))"
        )
    if not free:
        raise ValueError("identify: no free parameters")
    labels = tuple(p.label for p in free)
    if len(set(labels)) != len(labels):
        raise ValueError(f"identify: duplicate free parameters {labels}")
    unknown = sorted((set(priors) | insist | set(start or {})) - set(labels))
    if unknown:
        raise ValueError(f"identify: {unknown} are not free parameters ({list(labels)})")
    bad = sorted(set(strategy) - set(STRATEGIES))
    if bad:
        raise ValueError(f"identify: unknown strategy {bad}; choose from {list(STRATEGIES)}")
    for p in free:
        if p.record >= len(records):
            raise ValueError(f"{p.label}: record index {p.record} but only {len(records)} records")
        if p.name == "offset" and p.channel not in records[p.record].channels:
            raise ValueError(f"{p.label}: record has no channel {p.channel!r}")
    signal_check(records)  # a record of zeros or of noise alone determines nothing
    start = {**named, **(start or {})}  # `start` wins over starts named in `free`
    values = [float(start.get(p.label, p.value_in(model))) for p in free]
    start_point(free, values)  # validates each start against its transform's domain
    windows = tuple(windows)
    if not windows or windows[-1] != 1.0:
        windows = (*windows, 1.0)  # the last stage is always the whole record
    given = {p.label: v for p, v in zip(free, values)}
    path = choose_path(options.path, model)
    setting = Setting(
        records,
        free,
        options,
        strategy,
        windows,
        priors,
        insist,
        given,
        path,
        progress,
        stream,
        t_start,
    )
    return setting, values


def corrected_start(setting: Setting, model, values, identify: Callable):
    """The start corrected from the record: the modal start (or the spectrum start),
    then for free breakpoints the other parameters fitted first (`peaks`, an inner
    `identify`) and the breakpoints from a grid. `(values, start_stage)`."""
    free, strategy, options = setting.free, setting.strategy, setting.options
    record = setting.records[0]
    values, start_stage = first_stage(
        strategy, model, free, values, record, setting.progress, setting.stream
    )
    stiff = any(not p.is_nuisance and PARAMETERS[p.name].stiffness_like for p in free)
    if "spectrum" in strategy and not start_stage["used"] and stiff:

        def predict(vals):  # record 0's channels from the residuals
            problem = setting.problem(free, vals, model)
            r = residuals_at(start_point(free, vals)[1], problem, options.max_steps)
            d = problem.data[0]
            n = d.values.size
            sigma = np.asarray(d.observation.sigma)
            return np.asarray(d.values) + r[:n].reshape(d.values.shape) * sigma

        values = spectrum_start(
            predict, model, free, record, values, setting.stream, setting.progress
        )
    if any(p.name in BREAKPOINTS for p in free) and ({"spectrum", "peaks"} & set(strategy)):
        if "peaks" in strategy:
            values = peaks_first(
                identify,
                setting.records,
                free,
                values,
                model,
                setting.priors,
                setting.insist,
                setting.windows,
                options,
                setting.path,
                setting.out,
            )
        if "spectrum" in strategy:
            values = breakpoint_start(setting.problem, model, free, values, options)
            got = ", ".join(
                f"{p.label} {v:.3g}" for p, v in zip(free, values) if p.name in BREAKPOINTS
            )
            setting.say(f"  breakpoint start (grid over the rods' amplitudes): {got}")
    return values, start_stage


def hold_undetermined(setting: Setting, model, values):
    """From the Fisher information at the start, the parameters the record does not
    determine, held at their start (`_assessment.undetermined`):
    `(held, fit_free, fit_values, fit_model, start_failed)`. `FitError` when it
    determines none."""
    free, options = setting.free, setting.options
    full = setting.problem(free, values, model)
    _, z_all = start_point(free, values)
    at_start = probe(jnp.asarray(z_all), full, options.max_steps)
    r0, jac0 = np.asarray(at_start.residuals), np.asarray(at_start.jacobian)
    start_failed = not (np.all(np.isfinite(r0)) and np.all(np.isfinite(jac0)))
    held = {}
    if not start_failed:
        held = undetermined(
            full,
            r0,
            jac0,
            z_all,
            free,
            model,
            setting.records,
            options,
            setting.insist,
            setting.priors,
        )
    for p, v in zip(free, values):
        if p.label in held:
            held[p.label]["value"] = float(v)
    fit_model = with_held(model, free, held)
    fit_free = tuple(p for p in free if p.label not in held)
    fit_values = [v for p, v in zip(free, values) if p.label not in held]
    if not fit_free:
        reasons = ", ".join(f"{k}: {v['reason']}" for k, v in held.items())
        raise FitError(
            "identify: the record determines none of the free parameters "
            f"({reasons}); give priors or insist"
        )
    for lab, h in held.items():
        setting.say(f"  held {lab} = {h['value']:.6g}: not determined — {h['reason']}")
    return held, fit_free, fit_values, fit_model, start_failed


def first_pass(setting: Setting, final, fit_values, fit_model, z, solvers, restarting):
    """Every row of `z` over the growing windows (with `"smooth"` the smooth ramp
    first), ending on `final`, the whole record's problem: `(state, z, z_lost, steps,
    history)`. `z_lost`: a single start that ended a leading window far from the noise
    (`_multistart.lost`), where the restarts take over; the state is then one step on
    the whole record, to compare them with."""
    fit_free = final.free
    strategy, options = setting.strategy, setting.options
    verbose, batch = solvers
    smooth_first = (
        "smooth" in strategy
        and isinstance(fit_model.rods.stiffness, FuzzyStiffness)
        and not fit_model.rods.stiffness.smooth
        and any(p.name in ("C_m", "C_a", "A_1", "A_2", "dC_m", "dC_a") for p in fit_free)
    )
    laws = [True, False] if smooth_first else [None]
    history: list[float] = []
    steps, state, z_lost = 0, None, None
    for smooth in laws:
        stage_model = fit_model
        if smooth is not None:
            stage_model = eqx.tree_at(
                lambda m: m.rods.stiffness,
                fit_model,
                dataclasses.replace(fit_model.rods.stiffness, smooth=smooth),
            )
        windowed = "window" in strategy and smooth is not False
        fractions = tuple(setting.windows) if windowed else (1.0,)
        for frac in fractions:
            problem = setting.problem(fit_free, fit_values, stage_model, (0.0, frac))
            if setting.progress:
                kind = "" if smooth is None else (" (smooth ramp)" if smooth else " (crisp law)")
                n_res = int(np.asarray(problem.n_data()))
                msg = f"{frac:.0%} of the record{kind}, {n_res} residuals, {z.shape[0]} start(s)"
                setting.say(f"  stage: {msg}")
            state = stage(
                problem,
                verbose,
                batch,
                z,
                options.max_steps,
                history,
                setting.progress,
                setting.stream,
            )
            steps += int(np.max(np.asarray(state.steps)))
            z = np.asarray(state.z)
            if (
                frac < 1.0
                and smooth is None
                and restarting
                and lost(state, problem, options.gain_tol)
            ):
                z_lost = z  # the restarts, with this point among them, take over
                break
    if z_lost is not None:  # one step on the whole record, to compare the restarts with
        setting.say(f"  far from the noise on {frac:.0%} of the record: restarting")
        state = stage(final, verbose, batch, z, 1, history, setting.progress, setting.stream)
    return state, z, z_lost, steps, history


def restart(setting: Setting, end: Ending, result, state, kept, seed, spread):
    """The restarts of a fit that did not converge: the rows `kept` (the start, the
    given start, the point a lost start left), box or local starts and for breakpoints
    a grid over the rods' amplitudes, over the windows; the better end is kept.
    `(result, state, restarts)`."""
    options, final, fit_free = setting.options, end.final, end.free
    end.say(
        f"  outcome {result['outcome'].value}: restarting (the start, the given start"
        + ("" if kept.shape[0] < 3 else ", the point left")
        + f" and {options.restart_count - kept.shape[0]} starts "
        + (
            f"over the box ×/÷{options.restart_factor:g} around the start"
            if options.restart_kind == "box"
            else f"within ±{spread:.0%} of the start"
        )
        + "; for breakpoints a grid over the rods' amplitudes)"
    )
    zr = restart_starts(end, kept, seed, spread)
    if any(p.name in BREAKPOINTS for p in fit_free):
        # Breakpoints: a grid over the amplitudes the rods go through, from the best
        # point so far (the stiffness peaks are usually right by then).
        z_best = np.asarray(state.z)[int(np.nanargmin(np.asarray(state.cost)))]
        grid = amplitude_grid(final, fit_free, z_best, end.refs)
        zr = np.vstack([z_best[None], grid]) if grid.size else zr
    restarts = int(zr.shape[0])
    # Over the same growing windows as the first pass: a start that converges on
    # the windows can stall on the whole record at once (a packet's later pulses).
    state_r = end.run(zr, end.windows)
    again = finish(final, fit_free, state_r, options, end.resolve)
    again["n_agreeing"] = max(again["n_agreeing"], agree_with(again, state_r, options.gain_tol))
    if again["cost"] < result["cost"] or (
        again["outcome"] is Outcome.CONVERGED and result["outcome"] is not Outcome.CONVERGED
    ):
        result, state = again, state_r
    else:
        result["n_agreeing"] = agree_with(result, state_r, options.gain_tol)
    return result, state, restarts


def end_checks(setting: Setting, end: Ending, result, held, models, choices):
    """At the estimate: the small-angle choice again and the band reduction's bias (each
    refit from there with the model given where it matters, `_model_choice`), then the
    solver tolerances (refit at tighter ones where they matter). `models`: the
    finite-kinematics, the full and the fitted model; `choices`: the small-angle and the
    reduction dicts. `(result, final, fit_model, tolerance)`."""
    finite_model, full_model, fit_model = models
    small, reduction = choices
    result, final, fit_model = small_angles_at_estimate(
        setting, end, result, held, (finite_model, fit_model), small
    )
    result, final, fit_model = reduction_at_estimate(
        setting, end, (result, final), held, (full_model, fit_model), reduction
    )
    options, tolerance = setting.options, None
    adaptive = setting.path == "adaptive" and result["outcome"] is not Outcome.FAILED
    if adaptive and options.tolerance_check:
        tolerance = tolerance_check(final, result, options.max_steps, setting.out)
        if tolerance["refit"]:
            final = tightened(final)
            result = end.refit(final, result["z"])
    return result, final, fit_model, tolerance


def assessed(setting: Setting, final, fit_free, fit_model, result, tolerance, held):
    """The reach tests of free breakpoints, the check of what acts only with a held
    parameter, the truncation check and the warnings at the end: `(uncertainty, band,
    warnings, reach, truncation)`."""
    options = setting.options
    unc, reasons, reach = result["uncertainty"], {}, []
    if options.reach_check and result["outcome"] is not Outcome.FAILED:
        unc, reasons, reach = reach_tests(
            final,
            fit_free,
            result["z"],
            result["residuals"],
            result["jacobian"],
            unc,
            fit_model,
            options,
            setting.out,
        )
    if options.held_check and result["outcome"] is not Outcome.FAILED:
        unc, coupled = held_check(setting, held, fit_free, result["z"], unc, final)
        reasons = {**coupled, **reasons}
    band = misfit_band(unc.dof)
    fit_labels = tuple(p.label for p in fit_free)
    warns = warnings_for(fit_labels, unc, final.noise_known, band, unc.chi2 / unc.dof, reasons)
    truncation = truncation_check(final, result, unc, options, setting.out)
    warns += tolerance_warnings(tolerance, refits=True) + truncation_warnings(truncation)
    return unc, band, warns, reach, truncation


def resolve_for(setting: Setting) -> float:
    """The first-order test counts the directions the record determines (as the
    start's determinacy rule judges them); with a parameter insisted on, every one."""
    return math.inf if setting.insist else setting.options.determinacy


def conclusion(setting: Setting, end: Ending, result, held, models, choices, run):
    """The end of `identify`: `end_checks` and `assessed` on the best end `result`,
    then the `Identification` (`models`: the finite-kinematics, the full and the fitted
    model; `choices`: the small-angle and the reduction dicts; `run`: the number of
    starts and restarts, the start stage)."""
    result, final, fit_model, tolerance = end_checks(setting, end, result, held, models, choices)
    small_angle, reduction = choices
    fit_free = end.free
    unc, band, warns, reach, truncation = assessed(
        setting, final, fit_free, fit_model, result, tolerance, held
    )
    _, z0 = start_point(fit_free, end.values)
    return Identification(
        outcome=result["outcome"],
        message=result["message"],
        labels=tuple(p.label for p in fit_free),
        estimate=unc.estimate,
        start=np.asarray(final.physical(np.asarray(z0))),
        standard_error=unc.standard_error if final.noise_known else unc.standard_error_scaled,
        interval=unc.interval if final.noise_known else unc.interval_scaled,
        standard_error_scaled=unc.standard_error_scaled,
        interval_scaled=unc.interval_scaled,
        error_basis="nominal" if final.noise_known else "scaled",
        correlation=unc.correlation,
        jacobian_singular_values=unc.singular_values,
        held=held,
        chi2=unc.chi2,
        dof=unc.dof,
        misfit_band=band,
        residual_rms=result["rms"],
        gain=result["gain"],
        cost=result["cost"],
        cost_history=tuple(end.history),
        n_residuals=int(unc.dof + len(fit_free)),
        fitted=result["fitted"],
        path=setting.path,
        steps=end.steps,
        starts=run["starts"],
        starts_converged=result["n_converged"],
        starts_at_best=result["n_at_best"],
        restarts=run["restarts"],
        strategy=setting.strategy or ("whole record",),
        priors={k: (float(v[0]), float(v[1])) for k, v in setting.priors.items()},
        warnings=tuple(warns),
        wall_time=time.perf_counter() - setting.t_start,
        small_angle=small_angle,
        reduction=reduction,
        reach=tuple(reach),
        tolerance=tolerance,
        truncation=truncation,
        start_stage=run["start_stage"],
        combinations=tuple(result["combinations"]),
    )
