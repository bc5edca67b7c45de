"""Benchmark behind `jaxhex.default_solver`: Tsit5 against Dopri8 on smooth and kinked
vector fields.

Cases (outputs every 0.5 ms):
- `prototype_linear`: the shipped prototype, 1 s, 10 µm impulse of 0.5 ms in rod 1 (the
  bench's forward case);
- `prototype_fuzzy`: data/records/prototype_fuzzy.toml, 1 s, 100 µm half-sine of 2 ms in
  rod 1 at 2 ms;
- `stiff_linear`: data/stiff_rods.toml with linear rods at C_m (N = 12, finite
  kinematics), 0.05 s, the same half-sine;
- `stiff_fuzzy`: data/stiff_rods.toml as shipped (fuzzy rods), 0.05 s, the same half-sine.

For each case and solver, at `simulate`'s default tolerances (rtol 1e-8, atol 1e-12):
the first call (compile and run), the median and fastest of the repeats after it (the
two solvers' repeats alternate), the accepted and rejected steps, and the error
max|ΔX|/max|X| (worst channel) against Dopri8 at rtol 1e-12, atol 1e-16. All in one
process, one run; the load average is recorded.

Usage: python -m experiments.bench.solver_choice [--quick] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import diffrax
import jax
import numpy as np

import jaxhex
from experiments.bench import split_solver
from experiments.bench.bench import _rel_diff

DEFAULT_OUT = Path(__file__).resolve().parent / "solver_choice.json"
SOLVERS = {"Tsit5": diffrax.Tsit5, "Dopri8": diffrax.Dopri8}


def _cases(quick: bool):
    # The split-solver bench's robots and excitations, at this bench's durations.
    long, short = (0.02, 0.01) if quick else (1.0, 0.05)
    cases = split_solver._cases(long)
    return {
        name: (cases[name][0], cases[name][1], long if name.startswith("prototype") else short)
        for name in ("prototype_linear", "prototype_fuzzy", "stiff_linear", "stiff_fuzzy")
    }


def _measure(model, exc, ts, ref, repeats) -> dict:
    """Both solvers on one case. Their repeats alternate, so that a slow phase of a
    shared machine falls on both alike."""

    def compiled(solver):
        @jax.jit
        def solve(m):
            t = jaxhex.simulate(m, exc, ts, solver=solver, max_steps=2_000_000)
            return t.X, t.num_steps, t.num_rejected

        return solve

    solves = {label: compiled(make()) for label, make in SOLVERS.items()}
    out = {}
    for label, solve in solves.items():
        start = time.perf_counter()
        x, n, r = jax.block_until_ready(solve(model))
        out[label] = {
            "first_call_s": time.perf_counter() - start,
            "steps": int(n),
            "rejected": int(r),
            "error": _rel_diff(np.asarray(x), np.asarray(ref)),
            "runs_s": [],
        }
    for _ in range(repeats):
        for label, solve in solves.items():
            start = time.perf_counter()
            jax.block_until_ready(solve(model))
            out[label]["runs_s"].append(time.perf_counter() - start)
    for m in out.values():
        m["run_s"] = statistics.median(m["runs_s"])
        m["min_s"] = min(m["runs_s"])
    return out


def run(quick: bool = False) -> dict:
    """All cases, both solvers; `quick` shortens every case (numbers mean nothing)."""
    repeats = 1 if quick else 9
    result = {"load_average_before": list(os.getloadavg()), "cases": {}}
    for name, (model, exc, duration) in _cases(quick).items():
        print(f"[solver_choice] {name} …", flush=True)
        ts = np.linspace(0.0, duration, int(round(duration / 5e-4)) + 1)
        ref = jaxhex.simulate(
            model, exc, ts, solver=diffrax.Dopri8(), rtol=1e-12, atol=1e-16, max_steps=10**7
        ).X
        case = {
            "duration_s": duration,
            "default": type(jaxhex.default_solver(model)).__name__,
            "solvers": _measure(model, exc, ts, ref, repeats),
        }
        case["load_average_after"] = list(os.getloadavg())
        result["cases"][name] = case
    return result


def table(result: dict) -> str:
    """Markdown table of a `run` result."""
    lines = [
        "| case | solver | first call (s) | run (s), median / min | steps + rejected | error |",
        "|---|---|---|---|---|---|",
    ]
    for name, case in result["cases"].items():
        for label, m in case["solvers"].items():
            mark = " (default)" if label == case["default"] else ""
            lines.append(
                f"| {name}, {case['duration_s']:g} s | {label}{mark} | {m['first_call_s']:.2f} "
                f"| {m['run_s']:.4f} / {m['min_s']:.4f} | {m['steps']} + {m['rejected']} "
                f"| {m['error']:.1e} |"
            )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="smoke run, numbers mean nothing")
    parser.add_argument("--out", default=str(DEFAULT_OUT))
    args = parser.parse_args(argv)
    result = run(quick=args.quick)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with jaxhex.atomic_path(out) as tmp:
        tmp.write_text(json.dumps(result, indent=2) + "\n")
    print(table(result))
    print(f"load average before {result['load_average_before']}; wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
