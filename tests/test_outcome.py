"""Outcomes: exit codes, the misfit band, the order of the classification."""

import numpy as np
import pytest

from jaxhex._identification._outcome import Outcome, classify, misfit_band


def test_outcome_codes_are_distinct_and_leave_user_errors_alone():
    codes = {o: o.exit_code for o in Outcome}
    assert codes[Outcome.CONVERGED] == 0 and len(set(codes.values())) == len(codes)
    assert 2 not in codes.values() and 130 not in codes.values()  # user error, Ctrl-C


def test_misfit_band_is_four_sigma_of_chi2_per_dof():
    lo, hi = misfit_band(3600)
    assert hi == pytest.approx(1 + 4 * np.sqrt(2 / 3600)) and lo == pytest.approx(2 - hi)
    # Pure noise: χ²/dof of 3600 standard normal residuals falls inside in (almost) all
    # of 2000 draws.
    rng = np.random.default_rng(3)
    ratios = (rng.standard_normal((2000, 3600)) ** 2).mean(axis=1)
    assert np.mean((ratios > lo) & (ratios < hi)) > 0.999


def test_classification_order():
    kw = dict(finite=True, converged=True, max_steps_reached=False, at_bound=[], misfit=False)
    assert classify(**kw) is Outcome.CONVERGED
    assert classify(**{**kw, "misfit": True}) is Outcome.MISFIT
    assert classify(**{**kw, "misfit": True, "at_bound": ["xi"]}) is Outcome.AT_BOUND
    assert classify(**{**kw, "converged": False, "at_bound": ["xi"]}) is Outcome.STALLED
    assert classify(**{**kw, "converged": False, "max_steps_reached": True}) is Outcome.MAX_STEPS
    assert classify(**{**kw, "finite": False}) is Outcome.FAILED


def test_no_information_is_undetermined_before_any_other_verdict():
    kw = dict(finite=True, converged=True, max_steps_reached=False, at_bound=[], misfit=False)
    assert classify(**kw, informative=False) is Outcome.UNDETERMINED
    assert classify(**{**kw, "finite": False}, informative=False) is Outcome.FAILED
    assert Outcome.NOT_REACHED.exit_code == 8 and Outcome.UNDETERMINED.exit_code == 9
    # the words: a misfit is confirmed by several starts; not reached says so
    assert "several starts agree" in Outcome.MISFIT.description
    assert Outcome.NOT_REACHED.description.startswith("not reached: the optimum was not reached")


def test_a_misfit_is_said_before_a_lost_direction():
    # A parameter run off to where the record says nothing (C → ∞ beside a hinge stated
    # too soft) with residuals far above the noise: the model does not fit.
    kw = dict(finite=True, converged=True, max_steps_reached=False, at_bound=[], misfit=True)
    assert classify(**kw, informative=False) is Outcome.MISFIT
