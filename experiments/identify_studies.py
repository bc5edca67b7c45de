"""Identification studies on the FE-reference record `impulse_linear` (the identification targets).

    python -m experiments.identify_studies starts   [--n 16] [--out F]
    python -m experiments.identify_studies coverage [--n 50] [--free C,c_h] [--out F]

`starts`: n random starts within ±50 % of the truth for (C, c_h), solved together by
the vmapped multi-start; counts the starts that reach the global minimum (cost within
1e-6 relative of the best).

`coverage`: n fresh noise realisations of the same record — the FE reference's clean
readings (re-simulated by `experiments/make_records.py`) plus 0.2 µm noise and 0.05 µm
quantisation with seeds 1…n — identified all at once (`jaxhex.identify_ensemble`, the n
Levenberg–Marquardt solves vmapped) from the same start 30 % off; reports how often each
95 % interval covers the truth, and the scatter of the estimates against the standard
errors.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import jaxhex
from experiments import make_records
from jaxhex import identify, parse_free, truth_value

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "data" / "records" / "impulse_linear.csv"
FREE = "C,c_h"


def _generator():
    return make_records


def starts_study(n: int) -> dict:
    record = jaxhex.load_record(RECORD)
    free = parse_free(FREE)
    truth = {p.label: truth_value(record.truth, p.label) for p in free}
    t0 = time.perf_counter()
    res = identify(
        [record],
        free,
        model=jaxhex.record_model(record),
        start=truth,
        starts=n,
        start_spread=0.5,
        seed=1,
        strategy=("window",),
        progress=True,
    )
    out = {
        "starts": res.starts,
        "starts_converged": res.starts_converged,
        "starts_at_global_minimum": res.starts_at_best,
        "estimate": dict(zip(res.labels, res.estimate.tolist())),
        "truth": truth,
        "wall_time_s": time.perf_counter() - t0,
    }
    print(
        f"{res.starts_at_best}/{res.starts} starts reached the global minimum "
        f"({res.starts_converged} converged), {out['wall_time_s']:.0f} s"
    )
    return out


def clean_readings(gen=None):
    """The FE reference's noise-free readings of `impulse_linear` (re-simulated)."""
    gen = gen or _generator()
    record = jaxhex.load_record(RECORD)
    c = truth_value(record.truth, "C")
    spec = next(s for s in gen.record_specs(np.full(6, c)) if s.name == "impulse_linear")
    return gen.run_record(spec, gen.load_robot(), gen.N_ELEMENTS, gen.SUBSTEPS)["clean"]


def realisations(n: int, clean=None, gen=None, first_seed: int = 1):
    """`n` noise realisations of `impulse_linear`: its clean readings plus 0.2 µm noise
    and 0.05 µm quantisation, seeds `[20261214, first_seed…]`."""
    gen = gen or _generator()
    clean = clean_readings(gen) if clean is None else clean
    record = jaxhex.load_record(RECORD)
    sensors = gen.sensor_tables()
    out = []
    for seed in range(first_seed, first_seed + n):
        values = gen.measure(clean, sensors, np.random.default_rng([20261214, seed]))
        out.append(eqx.tree_at(lambda r: r.values, record, jnp.asarray(values)))
    return out


def coverage_study(n: int, free_spec: str = FREE, records=None) -> dict:
    """Identify `free_spec` on `n` noise realisations at once (vmapped) from the same
    start 30 % off the truth; count how often each 95 % interval covers the truth."""
    records = realisations(n) if records is None else records
    free = parse_free(free_spec)
    truth = {p.label: truth_value(records[0].truth, p.label) for p in free}
    start = {lab: (1.3 if k % 2 == 0 else 0.7) * v for k, (lab, v) in enumerate(truth.items())}
    t0 = time.perf_counter()
    model = jaxhex.record_model(records[0])
    res = jaxhex.identify_ensemble(records, free, model=model, start=start)
    rows = []
    for i in range(len(records)):
        row = {"seed": i + 1, "converged": bool(res.converged[i])}
        for j, lab in enumerate(res.labels):
            lo, hi = res.interval[i, j]
            row[lab] = {
                "estimate": float(res.estimate[i, j]),
                "standard_error": float(res.standard_error[i, j]),
                "lo": float(lo),
                "hi": float(hi),
                "covered": bool(lo <= truth[lab] <= hi),
            }
        rows.append(row)
    summary = {}
    for lab in truth:
        err = np.array([(r[lab]["estimate"] - truth[lab]) / truth[lab] for r in rows])
        se = np.array([r[lab]["standard_error"] / truth[lab] for r in rows])
        summary[lab] = {
            "coverage": float(np.mean([r[lab]["covered"] for r in rows])),
            "mean_relative_error": float(err.mean()),
            "std_relative_error": float(err.std(ddof=1)) if len(err) > 1 else 0.0,
            "mean_relative_standard_error": float(se.mean()),
        }
        s = summary[lab]
        print(
            f"{lab}: 95 % interval covers the truth in {100 * s['coverage']:.0f} % of {n}; "
            f"error {100 * s['mean_relative_error']:+.3f} ± {100 * s['std_relative_error']:.3f} %"
            f" (scatter) vs standard error {100 * s['mean_relative_standard_error']:.3f} %"
        )
    return {
        "n": n,
        "free": free_spec,
        "truth": truth,
        "start": start,
        "summary": summary,
        "rows": rows,
        "wall_time_s": time.perf_counter() - t0,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("study", choices=("starts", "coverage"))
    parser.add_argument("--n", type=int, default=None)
    parser.add_argument("--free", default=FREE, help="free parameters (coverage)")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    n = args.n or (16 if args.study == "starts" else 50)
    result = starts_study(n) if args.study == "starts" else coverage_study(n, args.free)
    out = Path(args.out or f"out/{args.study}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    from jaxhex import write_json

    write_json(out, result)  # strict JSON: a non-finite number is null
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
