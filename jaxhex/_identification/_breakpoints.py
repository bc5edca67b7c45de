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

from ._least_squares import elongations_at, residuals_at
from ._outcome import Outcome
from ._starts import breakpoint_starts, start_point

BREAKPOINTS = ("A_1", "A_2")
# The relative prior sd that holds the breakpoints in the peaks-first fit: about 1e-6 of
# the value, far below anything a record resolves, far above float64's resolution.
PIN_SD = 1e-6


def set_values(model, free, values):
    """`model` with the physical free parameters set to `values` (nuisances skipped)."""
    for p, v in zip(free, values):
        if not p.is_nuisance:
            model = p.apply(model, jnp.asarray(v))
    return model


def amplitude_grid(problem, free, z, refs) -> np.ndarray:
    """Starts with the breakpoints on a grid over the rods' elongation amplitudes in the
    first record of `problem`, simulated at `z`; the other coordinates as in `z`."""
    elong = elongations_at(z, problem)[0]
    return breakpoint_starts(free, z, refs, elong)


def breakpoint_start(problem_for, model, free, values, options):
    """The fuzzy breakpoints' start: the best of a grid over the amplitudes the rods go
    through in the record (the cost at every grid pair, evaluated together), the other
    parameters at their start."""
    refs, z = start_point(free, values)
    problem = problem_for(free, values, model)
    grid = amplitude_grid(problem, free, z, refs)
    if not grid.size:
        return values
    zs = np.vstack([z[None], grid])
    # One at a time on a program the fit has or reuses: a batched one would be a
    # compilation of its own, as long as evaluating the whole grid.
    cost = np.array(
        [0.5 * float(r @ r) for r in (residuals_at(zz, problem, options.max_steps) for zz in zs)]
    )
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
    # The breakpoints are held by stiff priors at their start rather than left out: the
    # problem keeps the whole fit's structure, so this fit runs on the program the whole
    # fit compiles (priors are data) instead of compiling one of its own.
    pins = {free[j].label: (values[j], PIN_SD * abs(values[j])) for j in brk}
    if stream is not None:
        got = ", ".join(f"{free[j].label} {values[j]:.3g}" for j in brk)
        print(f"  peaks first, breakpoints held ({got}):", file=stream, flush=True)
    sub = identify(
        records,
        free,
        model=model,
        start={p.label: v for p, v in zip(free, values)},
        priors={**{k: v for k, v in priors.items() if k not in pins}, **pins},
        insist=list(insist),
        strategy=("window",),
        windows=windows,
        # only the values are kept: no small-angle comparison, no quadratic, reach, held,
        # tolerance or truncation check, no search that would confirm a misfit
        options=dataclasses.replace(
            options,
            path=path,
            kinematic_bias=0.0,
            quadratic_check=False,
            reach_check=False,
            held_check=False,
            tolerance_check=False,
            truncation_check=False,
            confirm_misfit=False,
        ),
        progress=stream is not None,
        stream=stream,
    )
    fitted = sub.values()
    if sub.outcome is Outcome.FAILED or not all(math.isfinite(v) for v in fitted.values()):
        return values
    return [
        values[j] if j in brk else float(fitted.get(p.label, values[j])) for j, p in enumerate(free)
    ]
