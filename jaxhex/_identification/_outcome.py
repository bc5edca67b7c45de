"""The outcome of an identification: what happened, in words, with an exit code.

An identification is `converged` only when the scale-free first-order test holds at
the end (the Gauss–Newton model predicts less than `gain_tol · s²` reduction of `½χ²`),
no parameter sits at a bound, and the residuals are what the stated noise explains.
Everything else is said as what it is.
"""

from __future__ import annotations

import enum
import math


class Outcome(enum.Enum):
    """The outcome of a fit, worst last. `exit_code` is the command line's status."""

    CONVERGED = "converged"
    MISFIT = "misfit"
    AT_BOUND = "at_bound"
    STALLED = "stalled"
    MAX_STEPS = "max_steps"
    FAILED = "failed"

    @property
    def exit_code(self) -> int:
        return EXIT_CODES[self]

    @property
    def description(self) -> str:
        return DESCRIPTIONS[self]


EXIT_CODES = {
    Outcome.CONVERGED: 0,
    Outcome.MISFIT: 3,
    Outcome.AT_BOUND: 4,
    Outcome.STALLED: 5,
    Outcome.MAX_STEPS: 6,
    Outcome.FAILED: 7,
}
DESCRIPTIONS = {
    Outcome.CONVERGED: "converged: the first-order test holds and the residuals are noise",
    Outcome.MISFIT: (
        "misfit: the optimum was found, but the residuals are larger than the stated noise "
        "explains — the model does not fit this record (or the noise is understated)"
    ),
    Outcome.AT_BOUND: "at a bound: a parameter ended at a bound of its range",
    Outcome.STALLED: (
        "stalled: the trust region rejected every trial while the model still predicts a "
        "gain — not an optimum"
    ),
    Outcome.MAX_STEPS: (
        "not converged: the step limit was reached before the first-order test held"
    ),
    Outcome.FAILED: (
        "failed: the simulation failed (step limit or non-finite state) at the end point"
    ),
}
# Misfit band: χ²/dof beyond 1 ± this many standard deviations √(2/dof) of pure noise.
MISFIT_SIGMAS = 4.0


def misfit_band(dof: int) -> tuple[float, float]:
    """The range of `χ²/dof` that noise alone explains for `dof` degrees of freedom
    (`1 ± 4 √(2/dof)`; a false alarm of about 3e-5)."""
    half = MISFIT_SIGMAS * math.sqrt(2.0 / max(dof, 1))
    return max(1.0 - half, 0.0), 1.0 + half


def classify(
    *,
    finite: bool,
    converged: bool,
    max_steps_reached: bool,
    at_bound: list[str],
    misfit: bool,
) -> Outcome:
    """The outcome from the run's end state (the worst that applies)."""
    if not finite:
        return Outcome.FAILED
    if not converged:
        return Outcome.MAX_STEPS if max_steps_reached else Outcome.STALLED
    if at_bound:
        return Outcome.AT_BOUND
    if misfit:
        return Outcome.MISFIT
    return Outcome.CONVERGED
