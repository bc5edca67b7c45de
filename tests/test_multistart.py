"""The multi-start rules of `identify` (`_identification/_multistart.py`): when a single
start is abandoned for the restarts, and how the restarts screen their starts."""

import dataclasses

import numpy as np
import pytest

from jaxhex import FitOptions
from jaxhex._identification._least_squares import FitState
from jaxhex._identification._multistart import LOST, lost


@dataclasses.dataclass
class _Problem:
    noise_known: bool = True
    n: int = 1000

    def n_data(self):
        return np.int64(self.n)


def _state(cost, gain=1.0, scale=1.0, rows=1) -> FitState:
    one = np.ones(rows)
    return FitState(
        z=np.zeros((rows, 2)),
        cost=cost * one,
        gain=gain * one,
        scale=scale * one,
        steps=60 * one.astype(int),
        accepted=30 * one.astype(int),
        rejected_in_a_row=one.astype(int),
        max_steps_reached=one.astype(bool),
        residuals=np.zeros((rows, 10)),
        jacobian=np.zeros((rows, 10, 2)),
    )


def test_a_single_start_far_from_the_noise_is_lost():
    far = 0.5 * LOST * 1000 * 1.01  # ½χ² just above LOST per residual
    assert lost(_state(far), _Problem(), 1e-3)
    # just below the threshold, converged, several starts, noise unknown, failed: not lost
    assert not lost(_state(0.5 * LOST * 1000 * 0.99), _Problem(), 1e-3)
    assert not lost(_state(far, gain=1e-4), _Problem(), 1e-3)
    assert not lost(_state(far, rows=2), _Problem(), 1e-3)
    assert not lost(_state(far), _Problem(noise_known=False), 1e-3)
    assert not lost(_state(np.inf), _Problem(), 1e-3)


@pytest.mark.parametrize("keep", [0, 1])
def test_restart_keep_needs_two_starts_to_agree(keep):
    with pytest.raises(ValueError, match="restart_keep"):
        FitOptions(restart_keep=keep)
