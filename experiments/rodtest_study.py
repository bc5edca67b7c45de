"""The rod test over fresh noise: errors and interval coverage of E and ξ_i.

Usage: python -m experiments.rodtest_study [--n 20] [--records tap_linear,tap_small,tap_large]
       [--out experiments/results/rodtest_coverage.json]

For each shipped rod-test record (`data/records/rods/`, experiments/make_rod_records.py)
the clean FE readings are regenerated (the generator is deterministic) and `--n` fresh
noise realisations are drawn exactly as the generator draws them (Gaussian noise of the
sensor's σ, rounded to its resolution; seeds `[SEED, 700 + k]`). Each realisation is
fitted by `jaxhex.rodtest` (E and ξ_1…ξ_4 of rod 1) from a start 20 % off in E and
ξ = 0.005 for every mode. Reported per record and parameter: the outcome counts, the
mean and spread of the relative errors, the largest error, the mean standard error, and
how often the 95 % interval covers the truth. The issue's targets: E within 0.5 %,
ξ_1 within 10 %, ξ_2 within 20 %, coverage ≥ 85 %.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import jaxhex
from experiments import make_records as mr
from experiments import make_rod_records as mrr

RESULTS = Path(__file__).resolve().parent / "results"
TARGETS = {"E": 0.005, "xi_1": 0.10, "xi_2": 0.20}


def realisations(name: str, n: int, seed0: int = 700):
    """The shipped record and `n` copies with fresh noise on its clean FE readings."""
    spec = next(s for s in mrr.RIG_SPECS if s.name == name)
    record = jaxhex.load_record(mrr.DEFAULT_OUT / f"{name}.csv")
    clean = mrr.simulate_rig(spec, mrr.DEFAULT_OUT / spec.config)["clean"]
    sensors = mrr.rig_sensor_tables(spec.rod)
    out = []
    for k in range(n):
        read = mr.measure(clean, sensors, np.random.default_rng([mr.SEED, seed0 + k]))
        out.append(eqx.tree_at(lambda r: r.values, record, jnp.asarray(read)))
    return record, out


def fit(record, model, rod=1):
    """`rodtest` from a start 20 % above the true E and ξ = 0.005 for every mode."""
    start = {"E": 1.2 * jaxhex.truth_value(record.truth, f"E@{rod}"), "xi": 0.005}
    return jaxhex.rodtest([record], model=model, start=start, progress=False)


def study(name: str, n: int) -> dict:
    record, copies = realisations(name, n)
    model = jaxhex.record_model(record)
    truth = record.truth
    rows = []
    for k, rec in enumerate(copies):
        t0 = time.perf_counter()
        res = fit(rec, model)
        level = res.levels[0]
        ident = level.identification
        row = {"outcome": ident.outcome.value, "wall_s": time.perf_counter() - t0}
        labels = ["E@1"] + [f"xi_{i}@1" for i in range(1, model.n_modes + 1)]
        for lab in labels:
            t = jaxhex.truth_value(truth, lab)
            key = lab.partition("@")[0]
            if lab in ident.labels:
                j = ident.labels.index(lab)
                lo, hi = ident.interval[j]
                row[key] = {
                    "estimate": float(ident.estimate[j]),
                    "relative_error": float(ident.estimate[j] / t - 1),
                    "relative_se": float(ident.standard_error[j] / t),
                    "covered": bool(lo <= t <= hi),
                }
            else:
                row[key] = {"held": True}
        rows.append(row)
        print(
            f"  {name} #{k + 1}: {row['outcome']}, "
            + ", ".join(
                f"{key} {100 * v['relative_error']:+.3f} %"
                for key, v in row.items()
                if isinstance(v, dict) and "relative_error" in v
            )
            + f" ({row['wall_s']:.1f} s)",
            flush=True,
        )
    summary = {}
    for key in ["E"] + [f"xi_{i}" for i in range(1, model.n_modes + 1)]:
        fitted = [r[key] for r in rows if "relative_error" in r[key]]
        if not fitted:
            summary[key] = {"held_in": len(rows)}
            continue
        err = np.array([f["relative_error"] for f in fitted])
        entry = {
            "fitted_in": len(fitted),
            "mean_relative_error": float(err.mean()),
            "spread_of_relative_error": float(err.std(ddof=1)) if err.size > 1 else None,
            "max_abs_relative_error": float(np.abs(err).max()),
            "mean_relative_se": float(np.mean([f["relative_se"] for f in fitted])),
            "coverage": float(np.mean([f["covered"] for f in fitted])),
        }
        if key in TARGETS:
            entry["target_max_abs_relative_error"] = TARGETS[key]
            entry["meets_error_target"] = bool(entry["max_abs_relative_error"] <= TARGETS[key])
            entry["meets_coverage_target"] = bool(entry["coverage"] >= 0.85)
        summary[key] = entry
    outcomes = {o: sum(r["outcome"] == o for r in rows) for o in {r["outcome"] for r in rows}}
    return {"record": name, "n": n, "outcomes": outcomes, "summary": summary, "fits": rows}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=20)
    parser.add_argument("--records", default="tap_linear,tap_small,tap_large")
    parser.add_argument("--out", type=Path, default=RESULTS / "rodtest_coverage.json")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    report = {"n_realisations": args.n, "targets": TARGETS, "records": []}
    for name in args.records.split(","):
        res = study(name, args.n)
        report["records"].append(res)
        for key, s in res["summary"].items():
            if "coverage" in s:
                print(
                    f"{name} {key}: coverage {100 * s['coverage']:.0f} %, max |error| "
                    f"{100 * s['max_abs_relative_error']:.3f} %, mean SE "
                    f"{100 * s['mean_relative_se']:.3f} %",
                    flush=True,
                )
    report["wall_time_s"] = time.perf_counter() - t0
    jaxhex.write_json(args.out, report)
    print(f"wrote {args.out} ({report['wall_time_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
