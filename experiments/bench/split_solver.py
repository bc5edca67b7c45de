"""Benchmark of `jaxhex.SplitExponential` against the default adaptive path.

Cases, each 1 s, outputs every 0.5 ms:
- `stiff_fuzzy`: data/stiff_rods.toml (N = 12, finite kinematics, fuzzy rods whose first
  mode is above the 1 kHz Nyquist rate), 100 µm half-sine of 2 ms in rod 1 at 2 ms;
- `prototype_fuzzy`: data/records/prototype_fuzzy.toml, the same excitation;
- `stiff_linear`: the stiff-rod robot with linear rods at C_m (finite kinematics);
- `prototype_linear`: the bench's forward case (shipped prototype, 10 µm, 0.5 ms
  impulse in rod 1), also against SciPy DOP853 on the NumPy vector field.

Measured per case: the reference (`simulate` at rtol 1e-12, atol 1e-16), the default
`simulate` (`default_solver(model)`, rtol 1e-8) and `SplitExponential` at several
`substeps`: run time (median of the repeats after a compiling call), steps, error
max|ΔX|/max|X| (worst channel) against the reference.

Usage: python -m experiments.bench.split_solver [--quick] [--out PATH]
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
import numpy as np

import jaxhex

DEFAULT_OUT = Path(__file__).resolve().parent / "out" / "split_solver.json"
DATA = Path(__file__).resolve().parents[2] / "data"


def _error(x, ref) -> float:
    x, ref = np.asarray(x), np.asarray(ref)
    return float(np.max(np.max(np.abs(x - ref), axis=0) / np.max(np.abs(ref), axis=0)))


def _timed(fn, repeats):
    start = time.perf_counter()
    out = jax.block_until_ready(fn())
    first = time.perf_counter() - start
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        runs.append(time.perf_counter() - start)
    return out, first, statistics.median(runs)


def _cases(duration):
    stiff = jaxhex.load_config(DATA / "stiff_rods.toml")
    proto_fuzzy = jaxhex.load_config(DATA / "records" / "prototype_fuzzy.toml")
    stiff_linear = eqx.tree_at(
        lambda m: m.rods.stiffness, stiff, jaxhex.LinearStiffness(stiff.rods.stiffness.C_m)
    )
    pulse = jaxhex.Excitation(jaxhex.impulse(1, 100e-6, 2e-3, start=2e-3))
    impulse = jaxhex.Excitation(jaxhex.impulse(1, 10e-6, 0.5e-3))
    return {
        "stiff_fuzzy": (stiff, pulse, (4, 8, 16, 32)),
        "prototype_fuzzy": (proto_fuzzy, pulse, (2, 4, 8, 16)),
        "stiff_linear": (stiff_linear, pulse, (2, 4, 8)),
        "prototype_linear": (jaxhex.load_prototype(), impulse, (1, 2, 4)),
    }


def _case(model, exc, ts, substeps, repeats):
    start = time.perf_counter()
    ref = jaxhex.simulate(model, exc, ts, rtol=1e-12, atol=1e-16, max_steps=50_000_000)
    ref_x = np.asarray(ref.X)
    out = {"reference": {"wall_s": time.perf_counter() - start, "steps": int(ref.num_steps)}}

    def default():
        t = jaxhex.simulate(model, exc, ts, max_steps=10_000_000)
        return t.X, t.num_steps, t.num_rejected

    (x, n, r), first, run = _timed(default, repeats)
    out["default"] = {
        "first_call_s": first,
        "run_s": run,
        "steps": int(n),
        "rejected": int(r),
        "error": _error(x, ref_x),
    }
    out["split"] = {}
    for s in substeps:
        solver = jaxhex.SplitExponential(substeps=s)

        def split(solver=solver):
            t = jaxhex.simulate(model, exc, ts, solver=solver, throw=False)
            return t.X, t.num_steps

        (x, n), first, run = _timed(split, repeats)
        finite = bool(np.all(np.isfinite(np.asarray(x))))
        out["split"][str(s)] = {
            "first_call_s": first,
            "run_s": run,
            "steps": int(n),
            "error": _error(x, ref_x) if finite else None,
            "finite": finite,
            "speedup_vs_default": out["default"]["run_s"] / run,
        }
    return out


def _scipy(model, ts, reps):
    from experiments.bench.common import scipy_solve

    walls, xs = [], None
    for _ in range(reps):
        xs, wall, nfev = scipy_solve(model, ts, "DOP853")
        walls.append(wall)
    return xs, {"run_s": statistics.median(walls), "runs_s": walls, "nfev": nfev}


def run(quick: bool = False) -> dict:
    """Run all cases; `quick` simulates 0.02 s with one repeat (numbers mean nothing)."""
    duration, repeats = (0.02, 1) if quick else (1.0, 3)
    ts = np.linspace(0.0, duration, int(round(duration / 5e-4)) + 1)
    result = {
        "duration_s": duration,
        "load_average_before": list(os.getloadavg()),
        "reference": "jaxhex.simulate, default_solver(model), rtol 1e-12, atol 1e-16",
        "default": "jaxhex.simulate, default_solver(model), rtol 1e-8, atol 1e-12",
    }
    for name, (model, exc, substeps) in _cases(duration).items():
        print(f"[split_solver] {name} …", flush=True)
        result[name] = _case(model, exc, ts, substeps, repeats)
        result[name]["load_average_after"] = list(os.getloadavg())
    model = jaxhex.load_prototype()
    xs, scipy = _scipy(model, ts, 1 if quick else 2)
    ref = np.asarray(
        jaxhex.simulate(
            model, _cases(duration)["prototype_linear"][1], ts, rtol=1e-12, atol=1e-16
        ).X
    )
    scipy["error"] = _error(xs, ref)
    for s, v in result["prototype_linear"]["split"].items():
        v["speedup_vs_scipy_dop853"] = scipy["run_s"] / v["run_s"]
    result["prototype_linear"]["scipy_dop853"] = scipy
    result["load_average_after"] = list(os.getloadavg())
    return result


def targets(res: dict) -> list[tuple[str, str, bool]]:
    """(target, measured, met) for the fuzzy targets: the best substeps at ≤ 1e-6."""
    rows = []
    for name, factor in (("stiff_fuzzy", 5.0), ("prototype_fuzzy", 1.0)):
        good = [v for v in res[name]["split"].values() if v["error"] is not None]
        good = [v for v in good if v["error"] <= 1e-6]
        label = f"{name}: 1 s at ≤ 1e-6, ≥ {factor:g}× the default path"
        if not good:
            errs = [v["error"] for v in res[name]["split"].values()]
            rows.append((label, f"no substeps reached 1e-6 (errors {errs})", False))
            continue
        best = max(good, key=lambda v: v["speedup_vs_default"])
        rows.append(
            (label, f"{best['speedup_vs_default']:.2f}×", best["speedup_vs_default"] >= factor)
        )
    lin = res["prototype_linear"]
    good = [v for v in lin["split"].values() if v["error"] is not None and v["error"] <= 1e-6]
    if good:
        best = max(good, key=lambda v: v["speedup_vs_scipy_dop853"])
        x = best["speedup_vs_scipy_dop853"]
        rows.append(("forward (prototype) ≥ 30× SciPy DOP853", f"{x:.1f}×", x >= 30))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()
    res = run(args.quick)
    print(json.dumps(res, indent=1))
    for row in targets(res):
        print(row)
    with jaxhex.atomic_path(args.out) as tmp:
        tmp.write_text(json.dumps(res, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
