"""The fuzzy-rod simulation at a required accuracy: what the adaptive solvers cost there.

The speed target for fuzzy rods asks for a 1 s simulation at ≤ 1e-6 relative error.
This bench measures how fast the existing adaptive solvers reach that accuracy when
their tolerance is loosened, so that a new integrator has a measured bar to beat.

Cases (split-solver bench robots and excitation, 1 s, outputs every 0.5 ms):
- `stiff_fuzzy`: data/stiff_rods.toml (N = 12, finite kinematics, fuzzy rods whose first
  mode is above the 1 kHz Nyquist rate), 100 µm half-sine of 2 ms in rod 1 at 2 ms;
- `prototype_fuzzy`: data/records/prototype_fuzzy.toml, the same excitation.

Per case: the reference (`simulate` at rtol 1e-12, atol 1e-16; ≈ 27 million steps and
about 20 minutes for `stiff_fuzzy` on 2 cores, so it is kept in
`experiments/bench/out/` and reused), then Tsit5 and Dopri8 at rtol 1e-8 … 1e-3 (atol
= 1e-4 rtol): run time (median of the repeats after a compiling call; the tolerance is
traced, so one compile per solver), accepted and rejected steps over the whole second
and over its first `ACTIVE` = 0.05 s (the active phase, where the amplitude crosses the law's
kinks), and the error max|ΔX|/max|X| (worst channel) against the reference. The
summary gives, per solver, the loosest tolerance whose error is ≤ 1e-6 and its speed-up
over the default path (`default_solver`, rtol 1e-8). Then `jaxhex.SwitchedExponential`
(exponential steps where the law is linear) at several `substeps` and adaptive
tolerances against the default path, their repeats alternating. One process, one run;
the load average is recorded.

Usage: python -m experiments.bench.fuzzy_accuracy [--quick] [--out PATH]
"""

from __future__ import annotations

import hashlib
import os
import statistics
import time
from pathlib import Path

import diffrax
import jax
import numpy as np

import jaxhex
from experiments.bench import split_solver
from experiments.bench.common import alternating, module_main, rel_diff

DEFAULT_OUT = Path(__file__).resolve().parent / "fuzzy_accuracy.json"
CACHE = Path(__file__).resolve().parent / "out"
SOLVERS = {"Tsit5": diffrax.Tsit5, "Dopri8": diffrax.Dopri8}
RTOLS = (1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3)
TARGET = 1e-6
ACTIVE = 0.05  # s: the active phase measured on its own
SWITCHED = ((1, 1e-6), (1, 1e-7), (2, 1e-5), (2, 1e-6), (2, 1e-7))  # (substeps, rtol)


def _fingerprint(model, exc) -> str:
    """SHA-256 of every array in the model and the excitation: a cached reference of an
    edited robot or input is not reused."""
    digest = hashlib.sha256()
    for leaf in jax.tree_util.tree_leaves((model, exc)):
        digest.update(np.ascontiguousarray(np.asarray(leaf, dtype=float)).tobytes())
    return digest.hexdigest()


def _reference(name, model, exc, ts) -> np.ndarray:
    path = CACHE / f"fuzzy_reference_{name}_{ts[-1]:g}s.npz"
    key = _fingerprint(model, exc)
    if path.exists():
        with np.load(path) as data:
            if np.array_equal(data["ts"], ts) and str(data.get("key", "")) == key:
                return data["X"]
    print(f"[fuzzy_accuracy] reference for {name} (long) …", flush=True)
    start = time.perf_counter()
    ref = jaxhex.simulate(model, exc, ts, rtol=1e-12, atol=1e-16, max_steps=10**8)
    x = np.asarray(ref.X)
    print(
        f"[fuzzy_accuracy] reference: {int(ref.num_steps)} steps, "
        f"{time.perf_counter() - start:.0f} s",
        flush=True,
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    with jaxhex.atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, ts=ts, X=x, key=np.asarray(key))
    return x


def _compiled(model, exc, solver):
    @jax.jit
    def solve(rtol, ts):
        t = jaxhex.simulate(
            model, exc, ts, solver=solver, rtol=rtol, atol=1e-4 * rtol, max_steps=10**7
        )
        return t.X, t.num_steps, t.num_rejected

    return solve


def _case(model, exc, ts, ref, repeats, active_s) -> dict:
    active = ts[ts <= active_s + 1e-12]
    out = {}
    for label, make in SOLVERS.items():
        solve = _compiled(model, exc, make())
        start = time.perf_counter()
        first = jax.block_until_ready(solve(RTOLS[0], ts))
        rows = {"first_call_s": time.perf_counter() - start, "rtol": {}}
        for rtol in RTOLS:
            # the compiling call's output serves the first tolerance
            x, n, r = first if rtol == RTOLS[0] else jax.block_until_ready(solve(rtol, ts))
            runs = []
            for _ in range(repeats):
                start = time.perf_counter()
                jax.block_until_ready(solve(rtol, ts))
                runs.append(time.perf_counter() - start)
            _, n_a, r_a = solve(rtol, active)
            rows["rtol"][f"{rtol:g}"] = {
                "run_s": statistics.median(runs),
                "runs_s": runs,
                "steps": int(n),
                "rejected": int(r),
                "active_steps": int(n_a),
                "active_rejected": int(r_a),
                "error": rel_diff(np.asarray(x), ref),
            }
        out[label] = rows
    return out


def _switched(model, exc, ts, ref, repeats, configs) -> dict:
    """`SwitchedExponential` at `(substeps, rtol)` configs against the default path, the
    repeats alternating (this machine has slow phases lasting seconds)."""
    variants = {"default": lambda: jaxhex.simulate(model, exc, ts, max_steps=10**7)}
    for substeps, rtol in configs:
        solver = jaxhex.SwitchedExponential(substeps=substeps, rtol=rtol, atol=1e-4 * rtol)
        variants[f"S={substeps}, rtol={rtol:g}"] = lambda solver=solver: jaxhex.simulate(
            model, exc, ts, solver=solver, max_steps=10**6
        )
    outputs, times = alternating(variants, repeats)
    base = times["default"]["run_s"]
    return {
        label: {
            "first_call_s": times[label]["first_call_s"],
            "error": rel_diff(np.asarray(outputs[label].X), ref),
            "runs_s": times[label]["runs_s"],
            "run_s": times[label]["run_s"],
            "speedup": base / times[label]["run_s"],
        }
        for label in variants
    }


def _summary(case: dict, default: str) -> dict:
    base = case["solvers"][default]["rtol"][f"{RTOLS[0]:g}"]["run_s"]
    best = {}
    for label, rows in case["solvers"].items():
        ok = [(float(k), m) for k, m in rows["rtol"].items() if m["error"] <= TARGET]
        if not ok:
            best[label] = None
            continue
        rtol, m = max(ok, key=lambda km: km[0])
        best[label] = {"rtol": rtol, "run_s": m["run_s"], "speedup": base / m["run_s"]}
    return {"default_run_s": base, "loosest_within_target": best}


def run(quick: bool = False) -> dict:
    """Both cases, both solvers, the tolerance ladder; `quick`: 0.01 s, one repeat,
    reference at rtol 1e-10 (numbers mean nothing)."""
    duration, repeats, active_s = (0.01, 1, 0.005) if quick else (1.0, 3, ACTIVE)
    result = {"load_average_before": list(os.getloadavg()), "target": TARGET, "cases": {}}
    cases = split_solver._cases(duration)
    for name in ("stiff_fuzzy", "prototype_fuzzy"):
        model, exc, _ = cases[name]
        ts = np.linspace(0.0, duration, int(round(duration / 5e-4)) + 1)
        if quick:
            ref = np.asarray(jaxhex.simulate(model, exc, ts, rtol=1e-10, atol=1e-14).X)
        else:
            ref = _reference(name, model, exc, ts)
        print(f"[fuzzy_accuracy] {name} …", flush=True)
        default = type(jaxhex.default_solver(model)).__name__
        case = {"duration_s": duration, "default": default}
        case["solvers"] = _case(model, exc, ts, ref, repeats, active_s)
        configs = ((1, 1e-5), (2, 1e-6)) if quick else SWITCHED
        case["switched"] = _switched(model, exc, ts, ref, 2 * repeats + 1, configs)
        case["summary"] = _summary(case, default)
        case["load_average_after"] = list(os.getloadavg())
        result["cases"][name] = case
    return result


def table(result: dict) -> str:
    """Markdown tables of a `run` result."""
    lines = [
        "| case | solver | rtol | run (s) | steps + rejected (first 0.05 s) | error |",
        "|---|---|---|---|---|---|",
    ]
    for name, case in result["cases"].items():
        for label, rows in case["solvers"].items():
            for rtol, m in rows["rtol"].items():
                lines.append(
                    f"| {name} | {label} | {rtol} | {m['run_s']:.3f} | {m['steps']} + "
                    f"{m['rejected']} ({m['active_steps']} + {m['active_rejected']}) "
                    f"| {m['error']:.1e} |"
                )
    lines += ["", "| case | default path (s) | solver: loosest rtol within target, run, speed-up |"]
    lines.append("|---|---|---|")
    for name, case in result["cases"].items():
        s = case["summary"]
        parts = []
        for label, b in s["loosest_within_target"].items():
            parts.append(
                f"{label}: none"
                if b is None
                else f"{label}: {b['rtol']:g}, {b['run_s']:.3f} s, {b['speedup']:.1f}×"
            )
        lines.append(f"| {name} | {s['default_run_s']:.3f} | {'; '.join(parts)} |")
    lines += ["", "| case | path | run (s), median | first call (s) | error | speed-up |"]
    lines.append("|---|---|---|---|---|---|")
    for name, case in result["cases"].items():
        for label, m in case["switched"].items():
            path = label if label == "default" else f"SwitchedExponential {label}"
            lines.append(
                f"| {name} | {path} | {m['run_s']:.3f} | {m['first_call_s']:.2f} "
                f"| {m['error']:.1e} | {m['speedup']:.1f}× |"
            )
    return "\n".join(lines)


def main(argv=None) -> int:
    return module_main(__doc__, run, table, DEFAULT_OUT, argv)


if __name__ == "__main__":
    raise SystemExit(main())
