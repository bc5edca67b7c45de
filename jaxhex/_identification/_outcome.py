"""The outcome of an identification: what happened, in words, with an exit code.

An identification is `converged` only when the scale-free first-order test holds at
the end (the Gauss–Newton model predicts less than `gain_tol · s²` reduction of `½χ²`
along every direction the record determines), no parameter sits at a bound, and the
residuals are what the stated noise explains (χ²/dof inside the noise band, on both
sides). `misfit` is said only where several starts agree on the optimum; a misfit that
no other start confirms is `not_reached` (a local minimum or a valley). A record whose
Jacobian determines no direction is `undetermined`. Everything else is said as what it
is.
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
    NOT_REACHED = "not_reached"
    UNDETERMINED = "undetermined"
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
    Outcome.NOT_REACHED: 8,
    Outcome.UNDETERMINED: 9,
}
DESCRIPTIONS = {
    Outcome.CONVERGED: "converged: the first-order test holds and the residuals are noise",
    Outcome.MISFIT: (
        "misfit: several starts agree on the optimum, but the residuals are not what the "
        "stated noise explains — the model does not fit this record, or the noise is "
        "misstated"
    ),
    Outcome.NOT_REACHED: (
        "not reached: the optimum was not reached — the residuals are not noise and no "
        "other start agrees with this end point (a local minimum, or a valley the fit still "
        "moves along)"
    ),
    Outcome.UNDETERMINED: (
        "undetermined: the record determines none of the free parameters or their "
        "combinations (the Jacobian carries no information above the noise)"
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
        "failed: no finite χ² at the end point (the simulation failed — step limit or "
        "non-finite state — or the residuals overflow)"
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
    informative: bool = True,
) -> Outcome:
    """The outcome from the run's end state (the worst that applies). `informative`:
    the Jacobian determines at least one direction. Whether a misfit is confirmed by
    other starts is decided by the caller (`confirm_misfit`)."""
    if not finite:
        return Outcome.FAILED
    if not converged:
        return Outcome.MAX_STEPS if max_steps_reached else Outcome.STALLED
    if at_bound:
        return Outcome.AT_BOUND
    if misfit:  # residuals the noise does not explain say more than a lost direction
        return Outcome.MISFIT
    if not informative:
        return Outcome.UNDETERMINED
    return Outcome.CONVERGED


ADVICE = (
    "more starts over the plausible box (--starts N / identify(starts=N)), a prior on "
    "the parameter that trades off (--prior / priors=), or a start from the record's "
    "measured modes"
)


def not_reached_message(chi2_dof: float, band, tried: str, agreeing: int) -> str:
    """The message of a `not_reached` outcome: what the residuals say, what was tried
    and what the user can do."""
    return (
        f"{Outcome.NOT_REACHED.description} (χ²/dof {chi2_dof:.4f} outside "
        f"{band[0]:.3f}…{band[1]:.3f}; tried: {tried}; {agreeing} start(s) at the best "
        f"cost). Try {ADVICE}"
    )
