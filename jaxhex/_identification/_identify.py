"""Identification of physical parameters from measured displacement records.

Weighted least squares `½ Σ ((prediction − measurement)/σ)²` over one or several
records (parameters shared), solved by the Levenberg–Marquardt core of
`_least_squares.py` on the residual problem of `_problem.py`. The prediction runs on the
exact sample-rate discretisation when the model is linear (`path="exact"`), else on the
adaptive solver. `identify` runs the stages of `_stages.py` in turn.

Before the strategy, `_model_choice.py` picks the model fitted: a finite-kinematics
robot that is otherwise linear with small angles on the exact path, and on the adaptive
path the rods with their modes far above the records' band condensed
(`FitOptions.reduction`); both are checked at the estimate, where a refit with the
model given follows if the simplification would move it by 0.1 standard errors or more.

Oscillatory records make the cost non-convex in the stiffnesses (a wrong frequency puts
the model out of phase). The strategy is, in order (the default: all but
`"smooth"`):

1. **modal start** (`"modal"`, linear rods) — the free stiffnesses and dampings fitted to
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

import sys
import time
from collections.abc import Mapping, Sequence

import numpy as np

from .._data._records import Record
from .._physics._model import Hexapod
from ._free import FreeParameter
from ._least_squares import LevenbergMarquardt
from ._model_choice import kinematics, reduced_rods
from ._multistart import Ending, box_starts, confirm, finish, tried
from ._outcome import Outcome
from ._result import FitOptions, Identification
from ._stages import (
    STRATEGIES,
    conclusion,
    corrected_start,
    first_pass,
    hold_undetermined,
    request,
    resolve_for,
    restart,
)
from ._starts import random_starts, start_point

__all__ = ["DEFAULT_STRATEGY", "STRATEGIES", "identify"]

DEFAULT_STRATEGY = ("modal", "spectrum", "peaks", "window", "restart")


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
    t_start = time.perf_counter()
    options = FitOptions() if options is None else options
    asked = (records, free, model, start, priors, insist, strategy, windows)
    stream = sys.stderr if stream is None else stream
    setting, values = request(asked, starts, start_spread, options, progress, stream, t_start)
    strategy = setting.strategy
    model, finite_model, small_angle = kinematics(setting, model, values)
    model, full_model, reduction = reduced_rods(setting, model)
    values, start_stage = corrected_start(setting, model, values, identify)
    held, fit_free, fit_values, fit_model, start_failed = hold_undetermined(setting, model, values)

    refs, z0 = start_point(fit_free, fit_values)
    user = [setting.given[p.label] for p in fit_free]  # the box's centre
    z = z0[None]
    if starts > 1 and options.restart_kind == "box":
        box = box_starts(fit_free, user, refs, starts - 1, options.restart_factor, seed)
        z = np.vstack([z, box])
    elif starts > 1:
        rng = np.random.default_rng(seed)
        z = np.vstack([z, random_starts(fit_free, fit_values, refs, starts - 1, start_spread, rng)])
    resolve = resolve_for(setting)
    solvers = (
        LevenbergMarquardt(options.gain_tol, options.patience, progress=progress, resolve=resolve),
        LevenbergMarquardt(options.gain_tol, options.patience, resolve=resolve),
    )
    restarting = "restart" in strategy and starts == 1
    final = setting.problem(fit_free, fit_values, fit_model)
    state, z, z_lost, steps, history = first_pass(
        setting, final, fit_values, fit_model, z, solvers, restarting
    )
    end = Ending(
        final,
        fit_free,
        fit_values,
        refs,
        lambda frac: setting.problem(fit_free, fit_values, fit_model, (0.0, frac)),
        setting.windows if "window" in strategy else (1.0,),
        *solvers,
        options,
        resolve,
        history,
        progress,
        setting.stream,
        steps,
        box_center=user,
    )
    result = finish(final, fit_free, state, options, resolve)
    restarts = 0
    tried_text = f"{z.shape[0]} start(s)" + (", spectrum start" if "spectrum" in strategy else "")
    if restarting and result["outcome"] is not Outcome.CONVERGED:
        # The given start is among them: a spectrum start can lower the cost and still
        # lead into another basin (a mode ordering that differs between model and record).
        z_user = np.array([p.to_unconstrained(v, r) for p, v, r in zip(fit_free, user, refs)])
        kept = np.vstack([z0, z_user] + ([] if z_lost is None else [z_lost]))
        result, state, restarts = restart(setting, end, result, state, kept, seed, start_spread)
        tried_text = tried(tried_text, restarts, options.restart_kind, options.restart_factor)
    result, state, confirming = confirm(end, result, state, tried_text, seed)
    restarts += confirming
    if start_failed:
        setting.say("  the simulation failed at the start point")
    run = {"starts": int(z.shape[0]), "restarts": restarts, "start_stage": start_stage}
    models, choices = (finite_model, full_model, fit_model), (small_angle, reduction)
    return conclusion(setting, end, result, held, models, choices, run)
