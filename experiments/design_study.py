"""A designed platform experiment with a rod channel, and the joint fits of records with
rod channels.

Usage: python -m experiments.design_study [--check 20] [--skip-joint]
       [--out experiments/results/design_rod_channel.json]

1. **The design** (`jaxhex design`'s search): the prototype, free `C`, `c_h` and one
   shared `ξ`; the six platform lasers of the shipped record `impulse_linear` and one
   laser on the driven rod (its position searched); a half-sine or a sin⁴ drive pulse in
   rod 1 (its length searched, its amplitude set by the sensor ranges), 0.3 s at 0.5 ms.
   Reported: the predicted relative standard errors of the design found beside those of
   `impulse_linear`'s own design, and the realised ones — the spread of the estimates
   over `--check` noisy records of the design, each fitted from 10 % above the truth.
   The targets: predicted and realised SE of `ξ` ≤ 20 % and of `C` ≤ 0.5 %, realised
   within ±30 % of predicted.
2. **Joint fits on the finite-element records** (model error included): the platform
   record with rod channels `rods/joint_impulse` alone (free `C`, `c_h`, `xi_1`,
   `xi_2`), and the same together with the rod test `rods/tap_linear` (parameters
   shared: the rig record determines `ξ_i` and `E`, the platform record `c_h`), each
   with the record's four modes per rod and with eight.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

import jaxhex

RESULTS = Path(__file__).resolve().parent / "results"


def design(check: int, seed: int) -> dict:
    record = jaxhex.load_record(jaxhex.example_record("impulse_linear"))
    model = jaxhex.load_prototype()
    free = jaxhex.parse_free("C,c_h,xi")
    like = jaxhex.ExperimentDesign(
        "impulse",
        1,
        jnp.asarray(2e-4),
        jnp.asarray(6e-4),
        jnp.asarray(120.0),
        jnp.asarray(0.01),
        record.sensors,
        (jaxhex.RodSensor("r1", 1, "displacement", 0.5),),
        start=2e-3,
        length=0.3,
        dt=5e-4,
    )
    space = jaxhex.DesignSpace(kinds=("impulse", "tap"))
    report = jaxhex.design_experiment(
        model, free, like, space, baseline=record, check=check, seed=seed
    )
    print(report.summary(), flush=True)
    out = report.to_dict()
    predicted = np.asarray(report.design_se)
    targets = {"xi": 0.20, "C": 0.005}
    verdict = {}
    for lab, target in targets.items():
        j = report.labels.index(lab)
        entry = {"target": target, "predicted_ok": bool(predicted[j] <= target)}
        if report.check is not None:
            real = report.check["realised_relative_se"][j]
            entry["realised_ok"] = bool(real <= target)
            entry["ratio_ok"] = bool(0.7 <= real / predicted[j] <= 1.3)
        verdict[lab] = entry
    out["targets"] = verdict
    return out


def joint(modes=(4, 8)) -> dict:
    """The FE platform record with rod channels alone, then with the rod test, for a
    model of each number of modes per rod in `modes`."""
    platform = jaxhex.load_record(jaxhex.example_record("rods/joint_impulse"))
    rig = jaxhex.load_record(jaxhex.example_record("rods/tap_linear"))
    base = jaxhex.record_model(platform)
    truth = platform.truth
    free = jaxhex.parse_free("C,c_h,xi_1,xi_2")
    start = {"C": 1.2e6, "c_h": 1.5e6, "xi_1": 0.005, "xi_2": 0.004}
    rows = {}
    cases = (("joint_impulse", [platform]), ("joint_impulse+tap_linear", [platform, rig]))
    for n in modes:
        model = base.with_options(n_modes=n)
        for name, records in cases:
            t0 = time.perf_counter()
            fit = jaxhex.identify(
                records, free, model=model, start=start, insist=list(start), progress=False
            )
            wall = time.perf_counter() - t0
            rms = {}
            for rec, fitted in zip(records, fit.fitted):
                res = (np.asarray(rec.values) - np.asarray(fitted)) / np.asarray(
                    rec.observation().sigma
                )
                values = np.sqrt(np.mean(res**2, axis=0)).tolist()
                rms |= {f"{rec.path.stem}:{c}": v for c, v in zip(rec.channels, values)}
            key = f"{name}, {n} modes"
            rows[key] = {"wall_s": wall, "rms_over_sigma": rms, **fit.to_dict(truth)}
            print(f"\n{key} ({wall:.0f} s)\n{fit.summary(truth)}", flush=True)
            print("  RMS/σ per channel: " + ", ".join(f"{c} {v:.3f}" for c, v in rms.items()))
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--skip-joint", action="store_true")
    parser.add_argument("--out", type=Path, default=RESULTS / "design_rod_channel.json")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    report = {"design": design(args.check, args.seed)}
    if not args.skip_joint:
        report["joint"] = joint()
    report["wall_time_s"] = time.perf_counter() - t0
    jaxhex.write_json(args.out, report)
    print(f"wrote {args.out} ({report['wall_time_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
