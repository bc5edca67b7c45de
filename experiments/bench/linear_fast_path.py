"""Benchmark of the linear fast path : `simulate_linear` vs `jaxhex.simulate`.

Setting: the prototype (6 rods × 4 modes), a 10 µm, 0.5 ms half-sine pulse in rod 1,
1 s simulated, output every 0.5 ms (2001 times). Measured: compile time (first call
minus the median run), median-of-5 run time of each path (`simulate` at rtol 1e-8, the
default), their ratio, the agreement of each with a reference solve at rtol 1e-12
(max over time of |X − X_ref| / max|X_ref|, worst channel), and the run time of a
`jax.grad` of a least-squares loss through each with respect to the rod stiffnesses.

Usage: python -m experiments.bench.linear_fast_path [--quick] [--out PATH]
Writes JSON atomically (default experiments/bench/out/linear_fast_path.json).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxhex
from jaxhex import atomic_path

DEFAULT_OUT = Path(__file__).resolve().parent / "out" / "linear_fast_path.json"


def _timed(fn, repeats):
    """(first-call time, median and all of `repeats` further calls) in s."""
    start = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - start
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        runs.append(time.perf_counter() - start)
    return first, statistics.median(runs), runs


def _error(x, ref):
    x, ref = np.asarray(x), np.asarray(ref)
    per_channel = np.max(np.abs(x - ref), axis=0) / np.max(np.abs(ref), axis=0)
    return float(np.max(per_channel)), per_channel.tolist()


def run(quick: bool = False) -> dict:
    """Run the benchmark; `quick` simulates 0.1 s with 3 repeats instead of 1 s and 5.

    **Returns:** a JSON-able dict of the measurements (times in s).
    """
    duration, repeats = (0.1, 3) if quick else (1.0, 5)
    dt = 0.5e-3
    model = jaxhex.load_prototype()
    exc = jaxhex.Excitation(jaxhex.impulse(1, 10e-6, 0.5e-3))
    ts = jnp.linspace(0.0, duration, int(round(duration / dt)) + 1)

    def fast():
        return jaxhex.simulate_linear(model, exc, ts).X

    def adaptive():
        return jaxhex.simulate(model, exc, ts, rtol=1e-8).X

    first_fast, run_fast, runs_fast = _timed(fast, repeats)
    first_ad, run_ad, runs_ad = _timed(adaptive, repeats)
    disc = jaxhex.discretise(model, dt)
    _, run_reuse, _ = _timed(
        lambda: jaxhex.simulate_linear(model, exc, ts, discretisation=disc).X, repeats
    )

    ref = jaxhex.simulate(model, exc, ts, rtol=1e-12, atol=1e-20, max_steps=1_000_000)
    err_fast, chan_fast = _error(fast(), ref.X)
    err_ad, chan_ad = _error(adaptive(), ref.X)

    scale = float(jnp.max(jnp.abs(ref.X)))

    def loss(path):
        def fn(c):
            m = eqx.tree_at(lambda mm: mm.rods.stiffness.C, model, c)
            return jnp.sum((path(m) / scale) ** 2)

        return jax.jit(jax.grad(fn))

    c0 = model.rods.stiffness.C
    grad_fast = loss(lambda m: jaxhex.simulate_linear(m, exc, ts).X)
    grad_ad = loss(lambda m: jaxhex.simulate(m, exc, ts, rtol=1e-8).X)
    g_first_fast, g_run_fast, _ = _timed(lambda: grad_fast(c0), max(repeats - 2, 1))
    g_first_ad, g_run_ad, _ = _timed(lambda: grad_ad(c0), 1)
    g_fast, g_ad = np.asarray(grad_fast(c0)), np.asarray(grad_ad(c0))

    return {
        "setting": {
            "model": "prototype",
            "n_modes": model.n_modes,
            "excitation": "impulse rod 1, 10 µm, 0.5 ms",
            "duration_s": duration,
            "n_outputs": int(ts.shape[0]),
            "dt_s": dt,
            "adaptive_rtol": 1e-8,
            "reference_rtol": 1e-12,
            "quick": quick,
            "repeats": repeats,
            "backend": jax.default_backend(),
            "load_average_1min": os.getloadavg()[0],
        },
        "linear": {
            "compile_s": first_fast - run_fast,
            "run_s": run_fast,
            "runs_s": runs_fast,
            "run_reusing_discretisation_s": run_reuse,
            "error_vs_reference": err_fast,
            "error_per_channel": chan_fast,
            "grad_compile_s": g_first_fast - g_run_fast,
            "grad_run_s": g_run_fast,
        },
        "adaptive": {
            "compile_s": first_ad - run_ad,
            "run_s": run_ad,
            "runs_s": runs_ad,
            "num_steps": int(jaxhex.simulate(model, exc, ts, rtol=1e-8).num_steps),
            "reference_num_steps": int(ref.num_steps),
            "error_vs_reference": err_ad,
            "error_per_channel": chan_ad,
            "grad_compile_s": g_first_ad - g_run_ad,
            "grad_run_s": g_run_ad,
        },
        "speedup": run_ad / run_fast,
        "grad_speedup": g_run_ad / g_run_fast,
        "grad_relative_difference": float(np.max(np.abs(g_fast - g_ad)) / np.max(np.abs(g_ad))),
    }


def _write_json(path: Path, data: dict) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="0.1 s, 3 repeats")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON output path")
    args = parser.parse_args()
    res = run(args.quick)
    lin, ad = res["linear"], res["adaptive"]
    print(f"{'':28s}{'simulate_linear':>18s}{'simulate (1e-8)':>18s}")
    rows = [
        ("compile (s)", lin["compile_s"], ad["compile_s"]),
        ("run, median (s)", lin["run_s"], ad["run_s"]),
        ("error vs rtol-1e-12 ref", lin["error_vs_reference"], ad["error_vs_reference"]),
        ("grad compile (s)", lin["grad_compile_s"], ad["grad_compile_s"]),
        ("grad run (s)", lin["grad_run_s"], ad["grad_run_s"]),
    ]
    for name, a, b in rows:
        print(f"{name:28s}{a:18.3g}{b:18.3g}")
    print(f"run with a reused discretisation: {lin['run_reusing_discretisation_s']:.3g} s")
    print(f"speed-up {res['speedup']:.1f}×, gradient speed-up {res['grad_speedup']:.1f}×")
    _write_json(args.out, res)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
