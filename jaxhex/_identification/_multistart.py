"""Starts over the plausible box, and whether the starts agree on an optimum.

The time-domain cost of an oscillatory record has many basins in the stiffnesses; a
start that is already wrong has its restarts drawn around it, in its own basin. The
restarts here fill the box a user's start implies instead: every free parameter
log-uniform within a factor `factor` each way of the start (a bounded one clipped to
its bounds, a nuisance at its start), drawn as a scrambled Sobol sequence (Owen
scrambling; `scipy.stats.qmc.Sobol`) so that a handful of starts already covers every
corner — C high and c_h low as well as both high.

A misfit (residuals the noise does not explain) is the model's fault only where several
starts reach the same optimum: `agreeing` counts them.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import jax.numpy as jnp
import numpy as np

from ._assessment import assess
from ._least_squares import FitState, solve, solve_all
from ._outcome import ADVICE, Outcome, not_reached_message

BOX_FACTOR = 3.0  # the plausible box: a factor 3 each way of the start


def box_starts(free, values, refs, count: int, factor: float = BOX_FACTOR, seed: int = 0):
    """`count` starts (rows of unconstrained coordinates) log-uniform over the box
    `[v/factor, v·factor]` of each start value `v` (physical units), from a scrambled
    Sobol sequence seeded with `seed`."""
    from scipy.stats import qmc  # scipy is a dependency; its import is not free

    if count <= 0:
        return np.zeros((0, len(free)))
    sampler = qmc.Sobol(d=max(len(free), 1), scramble=True, seed=seed)
    with warnings.catch_warnings():  # any count: the balance of 2^m points is not needed
        warnings.simplefilter("ignore", UserWarning)
        u = sampler.random(count)
    rows = []
    for row in u:
        out = []
        for p, v, r, x in zip(free, values, refs, row):
            if p.is_nuisance:
                out.append(p.to_unconstrained(v, float(r)))
                continue
            target = v * math.exp((2.0 * x - 1.0) * math.log(factor))
            if p.transform == "bounded":
                width = p.upper - p.lower
                target = float(np.clip(target, p.lower + 1e-6 * width, p.upper - 1e-6 * width))
            out.append(p.to_unconstrained(target, float(r)))
        rows.append(out)
    return np.array(rows, dtype=float)


def _near(cost: np.ndarray, ref: float, scale: float) -> np.ndarray:
    """Runs whose cost lies within half a standard error's rise `½ s²` of `ref` (the
    scale `s²` at least 1)."""
    scale = max(float(scale), 1.0) if math.isfinite(scale) else 1.0
    with np.errstate(invalid="ignore"):
        return np.isfinite(cost) & (np.abs(cost - ref) <= 0.5 * scale)


def agreeing(state: FitState, gain_tol: float) -> int:
    """How many runs of a batch ended converged (first-order test) at the best cost,
    within half a standard error's rise `½ s²` of it."""
    cost = np.asarray(state.cost)
    finite = np.isfinite(cost)
    if not finite.any():
        return 0
    best = int(np.argmin(np.where(finite, cost, np.inf)))
    near = _near(cost, cost[best], float(np.asarray(state.scale)[best]))
    return int(np.sum(near & state.converged(gain_tol)))


def tried(first: str, restarts: int, kind: str, factor: float) -> str:
    """What a fit tried, in words, for its outcome's message."""
    if not restarts:
        return first
    where = (
        f"over the box ×/÷{factor:g} around the start (scrambled Sobol)"
        if kind == "box"
        else "within ±50 % of the start"
    )
    return f"{first}, then {restarts} restarts {where}"


def stage(problem, solver_verbose, solver_batch, z, max_steps, history, progress, stream):
    """One stage from every row of `z`: verbose for one start, batched for several."""
    if z.shape[0] == 1:
        state = _expand(solve(solver_verbose, jnp.asarray(z[0]), problem, max_steps))
    else:
        state = solve_all(solver_batch, jnp.asarray(z), problem, max_steps)
    cost = np.asarray(state.cost)
    ok = np.isfinite(cost)
    history.append(float(cost[ok].min()) if ok.any() else math.inf)
    if progress and z.shape[0] > 1:
        best = f"; best ½χ² {cost[ok].min():.6g}" if ok.any() else ""
        print(
            f"    {int(ok.sum())}/{z.shape[0]} starts ended finite{best}", file=stream, flush=True
        )
    return state


def _expand(state: FitState) -> FitState:
    """A single run's state with a leading batch axis of 1 (NumPy)."""
    return FitState(*(np.asarray(getattr(state, f.name))[None] for f in dataclasses.fields(state)))


def finish(problem, free, state: FitState, options, resolve: float = math.inf) -> dict:
    """The best start of the last stage (the whole record) assessed: uncertainty and
    outcome from the residuals and Jacobian the run ended with (`assess`; `resolve`: the
    standard error beyond which a direction is not determined)."""
    costs = np.asarray(state.cost)
    finite = np.isfinite(costs)
    best = int(np.argmin(np.where(finite, costs, np.inf)))
    out = assess(
        problem,
        free,
        np.asarray(state.residuals)[best],
        np.asarray(state.jacobian)[best],
        np.asarray(state.z)[best],
        max_steps_reached=bool(np.asarray(state.max_steps_reached)[best]),
        rejected=int(np.asarray(state.rejected_in_a_row)[best]),
        options=options,
        check=options.quadratic_check,
        resolve=resolve,
    )
    out["z"] = np.asarray(state.z)[best]
    out["residuals"] = np.asarray(state.residuals)[best]
    out["jacobian"] = np.asarray(state.jacobian)[best]
    out["cost"] = float(costs[best])
    out["n_converged"] = int(np.sum(state.converged(options.gain_tol)))
    out["n_at_best"] = int(np.sum(_near(costs, costs[best], out["scale"])))
    out["n_agreeing"] = agreeing(state, options.gain_tol)
    return out


@dataclasses.dataclass
class Ending:
    """What the end of `identify` needs to restart and to confirm a misfit: the whole
    record's problem `final`, the fitted parameters, their start `values` and `refs`
    (and the `box_center` of the box starts, the user's start),
    `stage_problem(frac)` for a leading window, the `windows` of the restart, both
    solvers, the options and the progress stream. `steps` and `history` accumulate."""

    final: object
    free: tuple
    values: list
    refs: np.ndarray
    stage_problem: object
    windows: tuple
    verbose: object
    batch: object
    options: object
    resolve: float
    history: list
    progress: bool
    stream: object
    steps: int = 0
    box_center: list | None = None  # the user's start (default: `values`)

    def run(self, zr, fractions) -> FitState:
        """`zr`'s rows fitted over the leading windows `fractions` in turn; after the
        first of several windows only the `FitOptions.restart_keep` best rows go on.

        A batch runs until its slowest row ends, and the starts in wrong basins are the
        ones that crawl to the step limit: screening them on the shortest window keeps
        the longer windows' cost to a few rows (the right basin's starts fit the short
        window best)."""
        state = None
        keep = self.options.restart_keep
        for i, frac in enumerate(fractions):
            problem = self.final if frac == 1.0 else self.stage_problem(frac)
            state = stage(
                problem,
                self.verbose,
                self.batch,
                zr,
                self.options.max_steps,
                self.history,
                self.progress,
                self.stream,
            )
            self.steps += int(np.max(np.asarray(state.steps)))
            zr = np.asarray(state.z)
            if i == 0 and len(fractions) > 1 and zr.shape[0] > keep:
                cost = np.asarray(state.cost)
                best = np.argsort(np.where(np.isfinite(cost), cost, np.inf), kind="stable")
                zr = zr[best[:keep]]
                self.say(f"    the {keep} best of {len(cost)} go on to the longer windows")
        return state

    def refit(self, problem, z) -> dict:
        """The fit again from `z` on `problem` (tighter solver tolerances, the finite
        kinematics): its end assessed (`finish`)."""
        z = np.asarray(z)[None]
        state = stage(
            problem,
            self.verbose,
            self.batch,
            z,
            self.options.max_steps,
            self.history,
            self.progress,
            self.stream,
        )
        self.steps += int(np.max(np.asarray(state.steps)))
        return finish(problem, self.free, state, self.options, self.resolve)

    def say(self, text: str) -> None:
        if self.progress:
            print(text, file=self.stream, flush=True)


LOST = 10.0  # χ² per residual: a start this far from the noise is in another basin


def lost(state: FitState, problem, gain_tol: float) -> bool:
    """A single start that ended a leading window unconverged (step limit or stall)
    with χ² per residual above `LOST`: the longer windows would crawl on from a point
    the restarts can replace, so the first pass goes to them directly (records with a
    stated noise only; the χ² scale means nothing without it)."""
    cost = np.asarray(state.cost)
    if cost.shape[0] != 1 or not problem.noise_known or not np.isfinite(cost[0]):
        return False
    n = float(np.asarray(problem.n_data()))
    return bool(not state.converged(gain_tol)[0] and 2.0 * cost[0] / max(n, 1.0) > LOST)


def restart_starts(end: Ending, z_keep, seed: int, spread: float) -> np.ndarray:
    """The restarts: the rows `z_keep` (the start, the user's start) and then starts of
    `FitOptions.restart_kind`, `FitOptions.restart_count` in all."""
    opts = end.options
    n = max(opts.restart_count - len(z_keep), 0)
    if opts.restart_kind == "box":
        # the box a user's start implies: around it, not around a corrected start that
        # may be wrong by more (a spectrum start that scaled every stiffness alike)
        center = end.values if end.box_center is None else end.box_center
        more = box_starts(end.free, center, end.refs, n, opts.restart_factor, seed)
    else:
        from ._starts import random_starts

        rng = np.random.default_rng(seed)
        more = random_starts(end.free, end.values, end.refs, n, spread, rng)
    return np.vstack([np.asarray(z_keep, dtype=float).reshape(-1, len(end.free)), more])


def agree_with(result: dict, state: FitState, gain_tol: float) -> int:
    """Runs of `state` that ended converged within `½ s²` of `result`'s cost, plus
    `result` itself when its first-order test held."""
    if not np.isfinite(result["cost"]):
        return 0
    near = _near(np.asarray(state.cost), result["cost"], result["scale"])
    return int(np.sum(near & state.converged(gain_tol)))


def confirm(end: Ending, result: dict, state: FitState, tried_text: str, seed: int):
    """A `misfit` stands only where another start reaches the same optimum: otherwise
    (`FitOptions.confirm_misfit`) the whole record is fitted from `restart_count`
    box starts (with the end point among them) and the better end kept; still
    unconfirmed, the outcome is `not_reached`.
    A step limit or stall with residuals outside the noise band says what was tried and
    what to do. Returns `(result, state, restarts)`."""
    restarts = 0
    if (
        end.options.confirm_misfit
        and result["outcome"] is Outcome.MISFIT
        and result["n_agreeing"] < 2
    ):
        end.say("  misfit: confirming the optimum from starts over the box")
        zr = restart_starts(end, np.asarray(result["z"])[None], seed + 1, 0.5)
        restarts = int(zr.shape[0])
        state_c = end.run(zr, (1.0,))
        again = finish(end.final, end.free, state_c, end.options, end.resolve)
        if again["cost"] < result["cost"] - 0.5 * max(float(result["scale"]), 1.0):
            result, state = again, state_c
        result["n_agreeing"] = agree_with(result, state_c, end.options.gain_tol)
        tried_text += f"; {restarts} starts over the box to confirm"
    outcome = result["outcome"]
    if outcome is Outcome.MISFIT and result["n_agreeing"] < 2:
        result["outcome"] = Outcome.NOT_REACHED
        result["message"] = not_reached_message(
            result["chi2_dof"], result["band"], tried_text, result["n_agreeing"]
        )
    elif outcome in (Outcome.MAX_STEPS, Outcome.STALLED) and not (
        result["band"][0] <= result["chi2_dof"] <= result["band"][1]
    ):
        result["message"] += f"; the optimum was not reached (tried: {tried_text}). Try " + ADVICE
    return result, state, restarts
