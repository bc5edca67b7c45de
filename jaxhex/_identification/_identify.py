"""Identification of physical parameters from measured displacement records.

Weighted least squares `½ Σ ((prediction − measurement)/σ)²` over one or several
records (parameters shared), solved by the Levenberg–Marquardt core of
`_least_squares.py` on the residual problem of `_problem.py`. The prediction runs on the
exact sample-rate discretisation when the model is linear (`path="exact"`), else on the
adaptive solver.

Oscillatory records make the cost non-convex in the stiffnesses (a wrong frequency puts
the model out of phase). The strategy is, in order (the default: all but `"modal"`
and `"smooth"`):

1. **modal start** (`"modal"`, opt-in, linear rods) — the free stiffnesses and dampings fitted to
   the modes measured in the record (`_modal_start.py`); where fewer modes pair than
   needed, the **spectrum start**: stiffness-like parameters scaled by the squared ratio
   of the dominant measured and model frequencies (fuzzy rods: `C_a` early, `C_m` late,
   iterated); free breakpoints start at the best point of an amplitude grid;
2. **peaks first** (`"peaks"`; free breakpoints) — before that grid, the other free
   parameters are fitted with the breakpoints held at their start, so that the grid is
   evaluated at fitted stiffness peaks (at wrong peaks it prefers compensating ones);
3. **determinacy** — from the Fisher information at the start, a parameter whose
   predicted relative standard error exceeds `FitOptions.determinacy`, or the modal
   damping when every rod's first mode lies above the Nyquist frequency, is not
   determined by the record: it is held at its start value (or fitted with a prior)
   unless the caller insists;
4. **window continuation** — the fit is first made on a short leading window of the
   record (where phase errors are small), then on longer ones, ending on the whole; the
   windows search the stiffnesses inside the plausible box (`window_box`: ×/÷
   `restart_factor` around the given and the stage's start), the whole record freely;
5. **smooth continuation** (optional, `"smooth"`; fuzzy rods) — the C² ramp between
   the breakpoints first, then the crisp law;
6. **restart** — when the outcome is not `converged` (or a leading window ends far
   from the noise: `_multistart.lost`), the start, the user's start and 14 starts over
   the plausible box (a factor 3 each way of the user's start, scrambled Sobol;
   `FitOptions.restart_kind`; free breakpoints: the amplitude grid around the best
   point so far) are solved together on the windows, the best `restart_keep` going on
   after the first, and the best end is kept if it is better;
7. **confirmation** — a misfit stands only where another start reaches the same
   optimum (box starts, if no batch so far did; `FitOptions.confirm_misfit`): else
   `not_reached` (`_multistart.py`).

The first-order test counts the directions of the information matrix that the record
determines (standard error at most `FitOptions.determinacy`): along the others the fit
would crawl along a valley to its step limit. What the record determines there is
reported as combinations (`_combinations.py`). The outcome (`Outcome`) is decided at
the end from the first-order test, the bounds, the misfit band and the agreement of
the starts; see `_outcome.py`.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Mapping, Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._base._errors import FitError
from .._data._records import Record
from .._physics._model import Hexapod
from .._physics._parameters import PARAMETERS
from .._physics._stiffness import FuzzyStiffness
from .._solution._discrete import choose_path
from ._arguments import identify_arguments
from ._assessment import (
    small_angle_bias,
    small_angle_twin,
    undetermined,
    warnings_for,
)
from ._breakpoints import BREAKPOINTS, amplitude_grid, breakpoint_start, peaks_first
from ._combinations import signal_check
from ._free import FreeParameter
from ._least_squares import LevenbergMarquardt, probe, residuals_at
from ._modal_start import first_stage
from ._multistart import (
    Ending,
    agree_with,
    box_starts,
    confirm,
    finish,
    lost,
    restart_starts,
    stage,
    tried,
)
from ._outcome import Outcome, misfit_band
from ._problem import make_problem
from ._reach import reach_tests
from ._result import FitOptions, Identification
from ._starts import (
    prior_arrays,
    random_starts,
    spectrum_start,
    start_point,
    window_box,
)
from ._tolerance import tightened, tolerance_check, tolerance_warnings
from ._truncation import truncation_check, truncation_warnings

STRATEGIES = ("modal", "spectrum", "peaks", "window", "smooth", "restart")
DEFAULT_STRATEGY = ("spectrum", "peaks", "window", "restart")


def identify(
    records: Sequence[Record],
    free: Sequence[FreeParameter | str] | Mapping[str, float | None] | str,
    *,
    model: Hexapod,
    start: Mapping[str, float] | None = None,
    priors: Mapping[str, tuple[float, float]] | None = None,
    insist: Sequence[str] = (),
    starts: int = 1,
    start_spread: float = 0.5,
    seed: int = 0,
    strategy: Sequence[str] = DEFAULT_STRATEGY,
    windows: Sequence[float] = (0.25, 0.5, 1.0),
    options: FitOptions | None = None,
    progress: bool = False,
    stream=None,
) -> Identification:
    """Identify `free` parameters from `records` (jointly, parameters shared).

    **Arguments:**

    - `records`: loaded `Record`s (`load_record`).
    - `free`: labels (`["C", "c_h"]`), a mapping label → start (`{"C": 1.3e6, "c_h":
      None}`), `FreeParameter`s, or a `--free` string `"C,xi[0:0.1]"` (`free_parameters`).
    - `model`: the starting model (e.g. `jaxhex.record_model(records[0])`, or a robot
      configuration); the free parameters are set on it.
    - `start`: starting values by label (default: the model's values).
    - `priors`: Gaussian priors by label, `(mean, sd)` in physical units, applied in
      the parameter's unconstrained space (a MAP fit); a parameter with a prior is
      never held.
    - `insist`: labels to fit even when the record does not determine them.
    - `starts`: number of starts; with more than one, the other starts are drawn over
      the plausible box (`FitOptions.restart_kind="box"`, the default: log-uniform within
      a factor `FitOptions.restart_factor` each way of the start, scrambled Sobol,
      seeded), or log-uniformly within ±`start_spread` (relative) of the start
      (`restart_kind="local"`), solved together with `jax.vmap`, and the best kept.
    - `strategy`: any of `"modal"`, `"spectrum"`, `"peaks"`, `"window"` (over the
      fractions `windows`), `"smooth"`, `"restart"` (module docstring); `()` fits the
      whole record once. Which start was used, and why, is `Identification.start_stage`.
    - `options`: `FitOptions` (solver and simulation settings, the path).
    - `progress`: print the stages and one line per iteration to `stream` (stderr);
      off by default, the library is silent (the command line turns it on).

    **Returns:** an `Identification`, whatever the outcome: read `outcome` and `message`
    (and `summary()`); nothing is raised for a fit that does not converge, a parameter
    at a bound or a failed simulation. Raises `ValueError` for a bad request (no records,
    duplicate or unknown parameters, starts outside a parameter's domain, …).
    """
    stream = sys.stderr if stream is None else stream
    t_start = time.perf_counter()
    options = FitOptions() if options is None else options
    records, (free, named), windows, start, strategy = identify_arguments(
        records, free, windows, starts, start_spread, start, strategy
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
    path = choose_path(options.path, model)
    given = {p.label: v for p, v in zip(free, values)}

    def problem_for(fit_free, fit_values, fit_model, window=(0.0, 1.0), on=None):
        refs, _ = start_point(fit_free, fit_values)
        box = window_box(fit_free, refs, given, options.restart_factor)
        return make_problem(
            fit_model,
            fit_free,
            refs,
            records,
            window=window,
            priors=prior_arrays(fit_free, refs, priors),
            box=box if window[1] < 1.0 else None,  # the whole record searches freely
            path=path if on is None else on,
            rtol=options.rtol,
            atol=options.atol,
            max_steps=options.sim_max_steps,
        )

    finite_model, small_angle = None, None
    twin = small_angle_twin(model) if path == "adaptive" and options.path == "auto" else None
    if twin is not None and options.kinematic_bias > 0:
        if progress:
            print(
                "  finite kinematics: comparing the small-angle model at the start…",
                file=stream,
                flush=True,
            )
        bias = small_angle_bias(problem_for, free, values, model, twin, options)
        if progress:
            verdict = "fitted with small angles" if bias < options.kinematic_bias else "kept"
            print(
                f"  predicted shift of the small-angle model ≤ {bias:.3g} SE "
                f"(tolerance {options.kinematic_bias:g}): finite kinematics {verdict}",
                file=stream,
                flush=True,
            )
        if bias < options.kinematic_bias:
            finite_model, model, path = model, twin, "exact"
            small_angle = {"bias_se_start": bias, "tolerance": options.kinematic_bias}
    if progress:
        print(
            f"  path: {path}; compiling the residuals and their Jacobian…", file=stream, flush=True
        )

    user_values = list(values)
    values, start_stage = first_stage(strategy, model, free, values, records[0], progress, stream)
    stiff = any(not p.is_nuisance and PARAMETERS[p.name].stiffness_like for p in free)
    if "spectrum" in strategy and not start_stage["used"] and stiff:

        def predict(vals):  # record 0's channels from the residuals
            problem = problem_for(free, vals, model)
            r = residuals_at(start_point(free, vals)[1], problem, options.max_steps)
            d = problem.data[0]
            n = d.values.size
            sigma = np.asarray(d.observation.sigma)
            return np.asarray(d.values) + r[:n].reshape(d.values.shape) * sigma

        values = spectrum_start(predict, model, free, records[0], values, stream, progress)
    if any(p.name in BREAKPOINTS for p in free) and ({"spectrum", "peaks"} & set(strategy)):
        if "peaks" in strategy:
            values = peaks_first(
                identify,
                records,
                free,
                values,
                model,
                priors,
                insist,
                windows,
                options,
                path,
                stream if progress else None,
            )
        if "spectrum" in strategy:
            values = breakpoint_start(problem_for, model, free, values, options)
            if progress:
                got = ", ".join(
                    f"{p.label} {v:.3g}" for p, v in zip(free, values) if p.name in BREAKPOINTS
                )
                print(f"  breakpoint start (grid over the rods' amplitudes): {got}", file=stream)

    # Determinacy at the start: hold what the record cannot determine.
    full = problem_for(free, values, model)
    _, z_all = start_point(free, values)
    at_start = probe(jnp.asarray(z_all), full, options.max_steps)
    r0, jac0 = np.asarray(at_start.residuals), np.asarray(at_start.jacobian)
    start_failed = not (np.all(np.isfinite(r0)) and np.all(np.isfinite(jac0)))
    held = {}
    if not start_failed:
        held = undetermined(full, r0, jac0, z_all, free, model, records, options, insist, priors)
    fit_model = model
    for j, p in enumerate(free):
        if p.label in held:
            held[p.label]["value"] = float(values[j])
            fit_model = p.apply(fit_model, jnp.asarray(values[j]))
    fit_free = tuple(p for p in free if p.label not in held)
    fit_values = [v for p, v in zip(free, values) if p.label not in held]
    if not fit_free:
        reasons = ", ".join(f"{k}: {v['reason']}" for k, v in held.items())
        raise FitError(
            "identify: the record determines none of the free parameters "
            f"({reasons}); give priors or insist"
        )
    if progress:
        for lab, h in held.items():
            print(f"  held {lab} = {h['value']:.6g}: not determined — {h['reason']}", file=stream)

    refs, z0 = start_point(fit_free, fit_values)
    rng = np.random.default_rng(seed)
    z = z0[None]
    user = [v for p, v in zip(free, user_values) if p.label not in held]  # the box's centre
    if starts > 1 and options.restart_kind == "box":
        box = box_starts(fit_free, user, refs, starts - 1, options.restart_factor, seed)
        z = np.vstack([z, box])
    elif starts > 1:
        z = np.vstack([z, random_starts(fit_free, fit_values, refs, starts - 1, start_spread, rng)])

    smooth_first = (
        "smooth" in strategy
        and isinstance(fit_model.rods.stiffness, FuzzyStiffness)
        and not fit_model.rods.stiffness.smooth
        and any(p.name in ("C_m", "C_a", "A_1", "A_2", "dC_m", "dC_a") for p in fit_free)
    )
    laws = [True, False] if smooth_first else [None]
    # The first-order test counts the directions the record determines (as the start's
    # determinacy rule judges them); with a parameter insisted on, every direction.
    resolve = math.inf if insist else options.determinacy
    verbose = LevenbergMarquardt(
        options.gain_tol, options.patience, progress=progress, resolve=resolve
    )
    batch = LevenbergMarquardt(options.gain_tol, options.patience, resolve=resolve)
    windows = tuple(windows)
    if not windows or windows[-1] != 1.0:
        windows = (*windows, 1.0)  # the last stage is always the whole record
    history: list[float] = []
    steps, state, z_lost = 0, None, None
    restarting, gain_tol = "restart" in strategy and starts == 1, options.gain_tol
    for smooth in laws:
        stage_model = fit_model
        if smooth is not None:
            stage_model = eqx.tree_at(
                lambda m: m.rods.stiffness,
                fit_model,
                dataclasses.replace(fit_model.rods.stiffness, smooth=smooth),
            )
        fractions = tuple(windows) if ("window" in strategy and smooth is not False) else (1.0,)
        for frac in fractions:
            problem = problem_for(fit_free, fit_values, stage_model, (0.0, frac))
            if progress:
                kind = "" if smooth is None else (" (smooth ramp)" if smooth else " (crisp law)")
                n_res = int(np.asarray(problem.n_data()))
                msg = f"{frac:.0%} of the record{kind}, {n_res} residuals, {z.shape[0]} start(s)"
                print(f"  stage: {msg}", file=stream, flush=True)
            state = stage(problem, verbose, batch, z, options.max_steps, history, progress, stream)
            steps += int(np.max(np.asarray(state.steps)))
            z = np.asarray(state.z)
            if frac < 1.0 and smooth is None and restarting and lost(state, problem, gain_tol):
                z_lost = z  # the restarts, with this point among them, take over
                break
    final = problem_for(fit_free, fit_values, fit_model)
    if z_lost is not None:  # one step on the whole record, to compare the restarts with
        if progress:
            print(f"  far from the noise on {frac:.0%} of the record: restarting", file=stream)
        state = stage(final, verbose, batch, z, 1, history, progress, stream)
    end = Ending(
        final,
        fit_free,
        fit_values,
        refs,
        lambda frac: problem_for(fit_free, fit_values, fit_model, (0.0, frac)),
        windows if "window" in strategy else (1.0,),
        verbose,
        batch,
        options,
        resolve,
        history,
        progress,
        stream,
        steps,
        box_center=user,
    )
    result = finish(final, fit_free, state, options, resolve)
    restarts = 0
    tried_text = f"{z.shape[0]} start(s)" + (", spectrum start" if "spectrum" in strategy else "")
    if restarting and result["outcome"] is not Outcome.CONVERGED:
        end.say(
            f"  outcome {result['outcome'].value}: restarting (the start, the given start"
            + ("" if z_lost is None else ", the point left")
            + f" and {options.restart_count - 2 - (z_lost is not None)} starts "
            + (
                f"over the box ×/÷{options.restart_factor:g} around the start"
                if options.restart_kind == "box"
                else f"within ±{start_spread:.0%} of the start"
            )
            + "; for breakpoints a grid over the rods' amplitudes)"
        )
        # The given start is among them: a spectrum start can lower the cost and still
        # lead into another basin (a mode ordering that differs between model and record).
        z_user = np.array([p.to_unconstrained(v, r) for p, v, r in zip(fit_free, user, refs)])
        kept = [z0, z_user] + ([] if z_lost is None else [z_lost])
        zr = restart_starts(end, np.vstack(kept), seed, start_spread)
        if any(p.name in BREAKPOINTS for p in fit_free):
            # Breakpoints: a grid over the amplitudes the rods go through, from the best
            # point so far (the stiffness peaks are usually right by then).
            z_best = np.asarray(state.z)[int(np.nanargmin(np.asarray(state.cost)))]
            grid = amplitude_grid(final, fit_free, z_best, refs)
            zr = np.vstack([z_best[None], grid]) if grid.size else zr
        restarts = int(zr.shape[0])
        # Over the same growing windows as the first pass: a start that converges on
        # the windows can stall on the whole record at once (a packet's later pulses).
        state_r = end.run(zr, end.windows)
        again = finish(final, fit_free, state_r, options, resolve)
        again["n_agreeing"] = max(again["n_agreeing"], agree_with(again, state_r, options.gain_tol))
        if again["cost"] < result["cost"] or (
            again["outcome"] is Outcome.CONVERGED and result["outcome"] is not Outcome.CONVERGED
        ):
            result = again
            state = state_r
        else:
            result["n_agreeing"] = agree_with(result, state_r, options.gain_tol)
        tried_text = tried(tried_text, restarts, options.restart_kind, options.restart_factor)
    result, state, confirming = confirm(end, result, state, tried_text, seed)
    restarts += confirming
    if start_failed and progress:
        print("  the simulation failed at the start point", file=stream)
    if small_angle is not None and result["outcome"] is not Outcome.FAILED:
        # The small-angle choice again at the estimate: a far start can pass it where the
        # optimum does not; then the fit goes on from there with the finite kinematics.
        for lab, h in held.items():
            p = next(q for q in free if q.label == lab)
            finite_model = p.apply(finite_model, jnp.asarray(h["value"]))
        theta = [float(v) for v in final.physical(np.asarray(result["z"]))]
        at_end = small_angle_bias(problem_for, fit_free, theta, finite_model, fit_model, options)
        small_angle["bias_se_estimate"] = at_end
        small_angle["refit"] = not at_end < options.kinematic_bias
        if small_angle["refit"]:
            end.say(f"  small-angle shift at the estimate {at_end:.3g} SE: refit, finite angles")
            fit_model, path = finite_model, "adaptive"
            final = problem_for(fit_free, fit_values, fit_model, on=path)
            result = end.refit(final, result["z"])
    tolerance = None
    if path == "adaptive" and options.tolerance_check and result["outcome"] is not Outcome.FAILED:
        tolerance = tolerance_check(final, result, options.max_steps, stream if progress else None)
        if tolerance["refit"]:
            final = tightened(final)
            result = end.refit(final, result["z"])
    steps = end.steps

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
            stream if progress else None,
        )
    band = misfit_band(unc.dof)
    fit_labels = tuple(p.label for p in fit_free)
    warns = warnings_for(fit_labels, unc, final.noise_known, band, unc.chi2 / unc.dof, reasons)
    truncation = truncation_check(final, result, unc, options, stream if progress else None)
    warns += tolerance_warnings(tolerance, refits=True) + truncation_warnings(truncation)
    start_theta = np.asarray(final.physical(np.asarray(z0)))
    return Identification(
        outcome=result["outcome"],
        message=result["message"],
        labels=tuple(p.label for p in fit_free),
        estimate=unc.estimate,
        start=start_theta,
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
        cost_history=tuple(history),
        n_residuals=int(unc.dof + len(fit_free)),
        fitted=result["fitted"],
        path=path,
        steps=steps,
        starts=int(z.shape[0]),
        starts_converged=result["n_converged"],
        starts_at_best=result["n_at_best"],
        restarts=restarts,
        strategy=strategy or ("whole record",),
        priors={k: (float(v[0]), float(v[1])) for k, v in priors.items()},
        warnings=tuple(warns),
        wall_time=time.perf_counter() - t_start,
        small_angle=small_angle,
        reach=tuple(reach),
        tolerance=tolerance,
        truncation=truncation,
        start_stage=start_stage,
        combinations=tuple(result["combinations"]),
    )
