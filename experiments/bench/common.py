"""What the bench modules share: the reference settings, the SciPy reference solve, the
error measure, the alternating-repeats timer and the command line of a bench module."""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

DT_OUT = 5e-4  # s, output interval
RTOL, ATOL = 1e-8, 1e-12
IMPULSE = dict(rod=1, amplitude=10e-6, duration=0.5e-3)  # m, s


def scipy_solve(model, ts, method, rtol=RTOL, atol=ATOL):
    from scipy.integrate import solve_ivp

    from experiments.bench.numpy_model import HalfSinePulses, NumpyHexapod, make_vector_field

    p = NumpyHexapod.from_jaxhex(model)
    amp = np.zeros(6)
    amp[IMPULSE["rod"] - 1] = IMPULSE["amplitude"]
    f = make_vector_field(p, drive=HalfSinePulses(amp, 0.0, IMPULSE["duration"]))
    start = time.perf_counter()
    sol = solve_ivp(
        f, (ts[0], ts[-1]), np.zeros(p.size), method=method, t_eval=ts, rtol=rtol, atol=atol
    )
    wall = time.perf_counter() - start
    if not sol.success:
        raise RuntimeError(f"solve_ivp({method}) failed: {sol.message}")
    X = np.concatenate([sol.y[0:3], sol.y[6:9]]).T
    return X, wall, int(sol.nfev)


def rel_diff(a, b):
    """max over channels of max|a − b| / max|b| (1)."""
    return float(np.max(np.max(np.abs(a - b), axis=0) / np.max(np.abs(b), axis=0)))


def alternating(variants: dict, repeats: int) -> tuple[dict, dict]:
    """Time the zero-argument callables `variants` (label → fn): a first call of each
    (compile and run), then `repeats` rounds in which each runs once in turn, so that a
    slow phase of a shared machine falls on all alike. Returns `(outputs of the first
    calls, {label: {first_call_s, runs_s, run_s (median), min_s}})`."""
    import jax

    outputs, times = {}, {}
    for label, fn in variants.items():
        start = time.perf_counter()
        outputs[label] = jax.block_until_ready(fn())
        times[label] = {"first_call_s": time.perf_counter() - start, "runs_s": []}
    for _ in range(repeats):
        for label, fn in variants.items():
            start = time.perf_counter()
            jax.block_until_ready(fn())
            times[label]["runs_s"].append(time.perf_counter() - start)
    for t in times.values():
        t["run_s"] = statistics.median(t["runs_s"])
        t["min_s"] = min(t["runs_s"])
    return outputs, times


def module_main(doc: str, run, table, default_out, argv=None) -> int:
    """The command line of a bench module: `[--quick] [--out PATH]`; runs `run(quick)`,
    writes its result as JSON (atomically) and prints `table(result)`."""
    import jaxhex

    parser = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="smoke run, numbers mean nothing")
    parser.add_argument("--out", default=str(default_out))
    args = parser.parse_args(argv)
    result = run(quick=args.quick)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with jaxhex.atomic_path(out) as tmp:
        tmp.write_text(json.dumps(result, indent=2) + "\n")
    print(table(result))
    print(f"load average before {result['load_average_before']}; wrote {out}")
    return 0
