"""The command line's own helpers: the segmented solve of long simulations."""

import jax.numpy as jnp
import numpy as np

import jaxhex
import jaxhex._cli._commands as commands


def test_segmented_solve_matches_one_solve(prototype, monkeypatch):
    """The segmented solve (each segment from the state the last one ended in) agrees
    with one `simulate` to well within the tolerance; the last segment runs past the
    end and is cut."""
    monkeypatch.setattr(commands, "SEGMENT_SAMPLES", 41)
    # 101 samples as test_cli_readme's simulate (its compiled solve is reused): three
    # segments of 41 samples, the last one 20 samples past the end
    ts = jnp.linspace(0.0, 0.05, 101)
    exc = jaxhex.excitation_from_dicts([{"kind": "impulse"}])
    X, steps, rejected = commands.solve_in_segments(prototype, exc, ts, max_steps=200_000)
    ref = jaxhex.simulate(prototype, exc, ts)
    assert X.shape == (101, 6) and steps > 0
    scale = float(np.max(np.abs(ref.X)))
    err = float(np.max(np.abs(X - np.asarray(ref.X))))
    print(f"segmented vs one solve: max |ΔX| = {err:.3g} of peak {scale:.3g}")
    assert err < 1e-5 * scale
    # the segments together take about the steps of one solve (each restarts its step size)
    assert 0.8 * int(ref.num_steps) < steps < 1.5 * int(ref.num_steps)
