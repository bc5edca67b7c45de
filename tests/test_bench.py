"""The benchmark's NumPy baseline is the same model as jaxhex; the benchmark runs.

The NumPy transcription (experiments/bench/numpy_model.py) shares no code with jaxhex,
so agreement of the two vector fields at random states and inputs, on a model whose
rods all differ, checks both against each other to round-off.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

import jaxhex
from experiments.bench.numpy_model import (
    HalfSinePulses,
    Harmonic,
    NumpyHexapod,
    make_vector_field,
)

ROOT = Path(__file__).resolve().parents[1]


def _perturbed(model, rng):
    """Every per-rod parameter scaled by its own factor in [0.8, 1.2]."""

    def scale(leaf):
        return leaf * (0.8 + 0.4 * rng.random(leaf.shape))

    for get in (
        lambda m: m.rods.stiffness.C,
        lambda m: m.rods.hinge_stiffness,
        lambda m: m.rods.hinge_damping,
        lambda m: m.rods.drive_damping,
        lambda m: m.rods.joint_mass,
        lambda m: m.rods.density,
        lambda m: m.rods.area,
        lambda m: m.rods.modal_damping,
        lambda m: m.geometry.platform_joints,
    ):
        model = eqx.tree_at(get, model, scale(get(model)))
    return model


@pytest.mark.parametrize("n_modes", [4, 3])
def test_numpy_vector_field_equals_jaxhex(prototype, n_modes):
    rng = np.random.default_rng(n_modes)
    model = _perturbed(prototype.with_options(n_modes=n_modes), rng)
    amp, start, dur = (
        1e-5 * rng.standard_normal(6),
        1e-3 * rng.random(6),
        2e-3 + rng.random(6) * 1e-3,
    )
    b_amp, b_omega, b_phase = (
        1e-6 * rng.standard_normal(6),
        300 + 500 * rng.random(6),
        rng.random(6),
    )
    exc = jaxhex.Excitation(
        drive=jaxhex.HalfSine(amp, start, dur), base=jaxhex.Harmonic(b_amp, b_omega, b_phase)
    )
    f = make_vector_field(
        NumpyHexapod.from_jaxhex(model),
        drive=HalfSinePulses(amp, start, dur),
        base=Harmonic(b_amp, b_omega, b_phase),
    )
    flat0, unravel = ravel_pytree(model.rest_state())
    vf = jax.jit(lambda t, y: ravel_pytree(model.vector_field(t, unravel(y), exc))[0])
    # Blocks of the state: p, ṗ, angles, ω, u_R, u̇_R, q, q̇ (scales m, m/s, …).
    edges = np.cumsum([0, 3, 3, 3, 3, 6, 6, 6 * n_modes, 6 * n_modes])
    scales = np.array([1e-6, 1e-3, 1e-5, 1e-2, 1e-6, 1e-3, 1e-8, 1e-5])
    worst = 0.0
    for _ in range(5):
        y = np.concatenate(
            [s * rng.standard_normal(b - a) for s, a, b in zip(scales, edges[:-1], edges[1:])]
        )
        t = 3e-3 * rng.random()  # inside and after the pulses
        mine, ref = f(t, y), np.asarray(vf(jnp.asarray(t), jnp.asarray(y)))
        for a, b in zip(edges[:-1], edges[1:]):
            worst = max(worst, np.max(np.abs(mine[a:b] - ref[a:b])) / np.max(np.abs(ref[a:b])))
    print(f"N={n_modes}: max relative difference per block {worst:.1e}")
    assert worst < 1e-12


def _walk(x, path=""):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _walk(v, f"{path}.{k}")
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _walk(v, f"{path}[{i}]")
    else:
        yield path, x


@pytest.mark.slow
def test_quick_benchmark_runs(tmp_path):
    out = tmp_path / "results.json"
    res = subprocess.run(
        [sys.executable, "-m", "experiments.bench.bench", "--quick", "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=1200,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    assert "Targets" in res.stdout
    r = json.loads(out.read_text())
    for section in ("forward", "gradients", "sweeps", "scaling", "levers", "linear_fast_path"):
        assert section in r, section
    timed = [
        r["forward"]["jaxhex"]["median_s"],
        r["forward"]["jaxhex"]["compile_s"],
        r["forward"]["scipy_DOP853"]["median_s"],
        r["forward"]["scipy_LSODA"]["median_s"],
        r["gradients"]["grad_reverse"]["median_s"],
        r["gradients"]["jacfwd_6"]["median_s"],
        r["gradients"]["fd_scipy"]["estimated_s"],
        r["sweeps"]["loop"]["members_per_s"],
        r["levers"]["vector_field"]["us_per_eval"],
    ]
    timed += [b["members_per_s"] for b in r["sweeps"]["batches"].values()]
    timed += [b["rss_per_member_mb"] + 1e9 for b in r["sweeps"]["batches"].values()]
    timed += [v["median_s"] for v in r["scaling"]["modes"].values()]
    timed += [v["median_s"] for v in r["scaling"]["durations"].values()]
    assert all(math.isfinite(x) and x > 0 for x in timed), timed
    assert set(r["sweeps"]["batches"]) == {"1", "4"}
    assert r["gradients"]["finite"]
    # agreement of the jitted solve with SciPy, to the tolerance's global-error level
    assert r["forward"]["scipy_DOP853"]["agreement_with_jaxhex"] < 1e-5
    for path, v in _walk({k: r[k] for k in ("forward", "gradients", "scaling")}):
        if isinstance(v, float):
            assert math.isfinite(v), path
    # the fuzzy-accuracy section: every solver and tolerance measured, errors finite,
    # a default path timed for both robots
    for case in r["fuzzy_accuracy"]["cases"].values():
        assert case["summary"]["default_run_s"] > 0
        for rows in case["solvers"].values():
            assert len(rows["rtol"]) == 6
            for m in rows["rtol"].values():
                assert math.isfinite(m["error"]) and m["error"] > 0
                assert m["steps"] >= m["active_steps"] > 0
