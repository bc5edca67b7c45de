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

import os
from pathlib import Path

import diffrax
import jax
import numpy as np

import jaxhex
from experiments.bench import split_solver
from experiments.bench.common import alternating, module_main, rel_diff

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
    outputs, times = alternating(
        {label: (lambda solve=solve: solve(model)) for label, solve in solves.items()}, repeats
    )
    out = {}
    for label, (x, n, r) in outputs.items():
        out[label] = {
            "first_call_s": times[label]["first_call_s"],
            "steps": int(n),
            "rejected": int(r),
            "error": rel_diff(np.asarray(x), np.asarray(ref)),
            **{k: times[label][k] for k in ("runs_s", "run_s", "min_s")},
        }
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
    return module_main(__doc__, run, table, DEFAULT_OUT, argv)


if __name__ == "__main__":
    raise SystemExit(main())
