"""The command line's own helpers: the segmented solve of long simulations."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex
import jaxhex._commands as commands


def test_segmented_solve_matches_one_solve(prototype, monkeypatch):
    """The command line's segmented solve agrees with one `simulate` to the tolerance."""
    monkeypatch.setattr(commands, "SEGMENT_SAMPLES", 11)
    ts = jnp.linspace(0.0, 0.0095, 20)  # 2 segments of 11 samples, the last run past the end
    exc = jaxhex.excitation_from_dicts([{"kind": "impulse"}])
    X, steps, _ = commands.solve_in_segments(prototype, exc, ts, max_steps=10_000)
    ref = jaxhex.simulate(prototype, exc, ts).X
    assert X.shape == (20, 6) and steps > 0
    scale = float(np.max(np.abs(ref)))
    np.testing.assert_allclose(X, ref, rtol=0, atol=1e-5 * scale)
    with pytest.raises(jaxhex.SimulationError, match="max_steps=30"):
        commands.solve_in_segments(prototype, exc, ts, max_steps=30)
