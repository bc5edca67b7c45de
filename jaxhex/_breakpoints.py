"""The start of a fuzzy fit whose breakpoints `A_1`, `A_2` are free.

A wrong breakpoint is a local minimum that random starts around it seldom leave, so
the breakpoints start at the best point of a grid over the amplitudes the rods go
through in the record (`breakpoint_start`). That grid is only meaningful at stiffness
peaks near their values: at peaks far from the truth it prefers breakpoints that
compensate them (e.g. below every amplitude of the record, so that the large-amplitude
peak plays the small one). `peaks_first` therefore fits the other free parameters with
the breakpoints held at their start before the grid is evaluated.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from ._least_squares import LevenbergMarquardt, solve_all
from ._outcome import Outcome
from ._simulate import simulate
from ._starts import breakpoint_starts, start_point

BREAKPOINTS = ("A_1", "A_2")


def set_values(model, free, values):
    """`model` with the physical free parameters set to `values` (nuisances skipped)."""
    for p, v in zip(free, values):
        if not p.is_nuisance:
            model = p.apply(model, jnp.asarray(v))
    return model


def elongation(model, record, options) -> np.ndarray:
    """The rods' elongations `δ` (m, (n, 6)) at `record`'s samples, simulated with
    `model` at the fit's tolerances (non-finite where the simulation fails)."""
    traj = simulate(
        model,
        record.excitation,
        record.ts,
        outputs=("elongation",),
        rtol=options.rtol,
        atol=options.atol,
        throw=False,
    )
    return np.asarray(traj.elongation)


def amplitude_grid(model, free, values, z, refs, records, options) -> np.ndarray:
    """Starts with the breakpoints on a grid over the rods' elongation amplitudes in
    `records[0]`, simulated at `values`; the other coordinates as in `z`."""
    elong = elongation(set_values(model, free, values), records[0], options)
    return breakpoint_starts(free, z, refs, elong)


def breakpoint_start(problem_for, model, free, values, records, options):
    """The fuzzy breakpoints' start: the best of a grid over the amplitudes the rods go
    through in the record (the cost at every grid pair, evaluated together), the other
    parameters at their start."""
    refs, z = start_point(free, values)
    grid = amplitude_grid(model, free, values, z, refs, records, options)
    if not grid.size:
        return values
    zs = np.vstack([z[None], grid])
    problem = problem_for(free, values, model)
    probe_all = LevenbergMarquardt(gain_tol=np.inf)  # evaluates each start once
    state = solve_all(probe_all, jnp.asarray(zs), problem, options.max_steps)
    cost = np.asarray(state.cost)
    if not np.isfinite(cost).any():
        return values
    best = zs[int(np.nanargmin(np.where(np.isfinite(cost), cost, np.nan)))]
    return [float(v) for v in problem.physical(np.asarray(best))]


def peaks_first(
    identify, records, free, values, model, priors, insist, windows, options, path, stream
):
    """The other free parameters fitted with the breakpoints held at their start, by
    `identify` (passed in, as this module sits below `_identify`) on the growing windows.

    A breakpoint grid evaluated at stiffness peaks far from the truth picks the pair that
    best compensates them (e.g. breakpoints below the record's amplitudes, so that the
    large-amplitude peak plays the small one); fitted peaks make the grid meaningful.
    Returns the values with the fitted ones in place, or `values` unchanged when that
    fit fails (the start is then as good as it was).
    """
    brk = [j for j, p in enumerate(free) if p.name in BREAKPOINTS]
    rest = [j for j, p in enumerate(free) if p.name not in BREAKPOINTS]
    if not brk or not rest:
        return values
    held_model = set_values(model, [free[j] for j in brk], [values[j] for j in brk])
    sub_free = [free[j] for j in rest]
    labels = {p.label for p in sub_free}
    if stream is not None:
        got = ", ".join(f"{free[j].label} {values[j]:.3g}" for j in brk)
        print(f"  peaks first, breakpoints held ({got}):", file=stream, flush=True)
    sub = identify(
        records,
        sub_free,
        model=held_model,
        start={free[j].label: values[j] for j in rest},
        priors={k: v for k, v in priors.items() if k in labels},
        insist=[k for k in insist if k in labels],
        strategy=("window",),
        windows=windows,
        # only the values are kept: no small-angle comparison, no quadratic check
        options=dataclasses.replace(options, path=path, kinematic_bias=0.0, quadratic_check=False),
        progress=stream is not None,
        stream=stream,
    )
    fitted = sub.values()
    if sub.outcome is Outcome.FAILED or not all(math.isfinite(v) for v in fitted.values()):
        return values
    return [float(fitted.get(p.label, v)) for p, v in zip(free, values)]
