"""How well the shipped impulse record could resolve the robot's modes: the Cramér–Rao bound.

Usage: python -m experiments.modal_bound [--record data/records/impulse_linear.csv]
       [--out experiments/results/modal_bound.json]
(≈ 10 s on 2 cores: one exact simulation, the model's modes, the ERA's start time)

`jaxhex modal` finds five of the six platform modes of `impulse_linear`; this script
asks whether any estimator could find the sixth. The record's setting: the free decay
`modal_identify` uses (from its `t_start` on), the record's sensors, and the noise of
each sensor with its rounding, `σ = √(noise² + resolution²/12)`. The decay is taken as
jaxhex's model of the record (`record_model`) predicts it without noise (the exact
path): its poles are the model's modes (`jaxhex.modes`), and the residues of all of them
are fitted to the prediction by linear least squares (`modal_residues`; the fit leaves
an RMS below 10⁻³ σ). `modal_bound` then gives the least standard deviation of an
unbiased estimate of each platform mode's frequency and damping ratio, with

- `platform`: the six platform poles and their residues the unknowns (the rod modes,
  360 Hz and above, taken as known), the smaller bound;
- `with_rod_modes`: the six lowest rod modes' poles and residues unknown too.

A bound scales with σ, so `sigma_for_half_percent` is the noise (m) at which the
frequency bound of each mode would be 0.5 %. Writes `modal_bound.json` atomically.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import jaxhex

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "data" / "records" / "impulse_linear.csv"
OUT = ROOT / "experiments" / "results" / "modal_bound.json"
N_PLATFORM = 6
N_ROD = 6  # the lowest rod modes made unknowns in `with_rod_modes`
TARGET = 0.005  # the relative frequency standard deviation of `sigma_for_half_percent`


def record_setting(record):
    """The free decay of `record` as its model predicts it: the model's poles (rad/s,
    `Im λ > 0`, ascending in frequency), the times from the decay's first sample (s),
    the clean channels there (channel units) and σ per channel (noise and rounding)."""
    model = jaxhex.record_model(record)
    modes = jaxhex.modes(model)
    if np.asarray(modes.overdamped).size:
        raise ValueError("the model has overdamped modes; this study expects none")
    poles = np.asarray(modes.eigenvalue)
    free = jaxhex.parse_free("C")  # any free parameter, at the model's own value
    clean = jaxhex.predict_records(
        [record], free, [free[0].value_in(model)], model=model, path="exact"
    )[0]
    ts = np.asarray(record.ts)
    first = int(np.searchsorted(ts, jaxhex.modal_identify(record).t_start - 1e-12))
    sigma = np.array([np.hypot(s.noise, s.resolution / np.sqrt(12)) for s in record.sensors])
    return poles, ts[first:] - ts[first], np.asarray(clean)[first:], sigma


def bounds(record) -> dict:
    """The bounds on the platform modes of `record` (see the module's docstring)."""
    poles, t, clean, sigma = record_setting(record)
    residues = jaxhex.modal_residues(poles, t, clean)
    fit = np.einsum("cj,tj->tc", residues, np.exp(np.outer(t, poles)))
    misfit = float(np.sqrt(np.mean((clean - 2 * fit.real) ** 2)) / np.mean(sigma))
    out = {
        "n_samples": int(t.size),
        "sigma": sigma.tolist(),
        "fit_rms_over_sigma": misfit,
        "n_model_poles": int(poles.size),
    }
    for name, n in (("platform", N_PLATFORM), ("with_rod_modes", N_PLATFORM + N_ROD)):
        b = jaxhex.modal_bound(poles[:n], residues[:, :n], t, sigma)
        rel = b.relative_frequency_std[:N_PLATFORM]
        out[name] = {
            "frequency": b.frequency[:N_PLATFORM].tolist(),
            "damping_ratio": b.damping_ratio[:N_PLATFORM].tolist(),
            "frequency_std": b.frequency_std[:N_PLATFORM].tolist(),
            "relative_frequency_std": rel.tolist(),
            "damping_std": b.damping_std[:N_PLATFORM].tolist(),
            "sigma_for_half_percent": (float(np.mean(sigma)) * TARGET / rel).tolist(),
        }
    return out


def table(result: dict) -> str:
    """The bounds as a Markdown table (the platform-only bound, then the one with the
    rod modes unknown)."""
    p, w = result["platform"], result["with_rod_modes"]
    lines = [
        "| f_n (Hz) | ζ (%) | std f_n (%) | std ζ (% points) | std f_n, rod modes unknown (%) "
        "| σ for 0.5 % (µm) |",
        "|---|---|---|---|---|---|",
    ]
    for j in range(N_PLATFORM):
        lines.append(
            f"| {p['frequency'][j]:.3f} | {100 * p['damping_ratio'][j]:.2f} "
            f"| {100 * p['relative_frequency_std'][j]:.3f} | {100 * p['damping_std'][j]:.3f} "
            f"| {100 * w['relative_frequency_std'][j]:.3f} "
            f"| {1e6 * p['sigma_for_half_percent'][j]:.3g} |"
        )
    return "\n".join(lines)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--record", type=Path, default=RECORD)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    result = {"record": args.record.name, **bounds(jaxhex.load_record(args.record))}
    result["wall_time_s"] = round(time.perf_counter() - start, 1)
    print(
        f"{result['record']}: {result['n_samples']} samples of the free decay, σ = "
        f"{1e6 * np.mean(result['sigma']):.4f} µm, fit RMS {result['fit_rms_over_sigma']:.1e} σ"
    )
    print(table(result))
    jaxhex.write_json(args.out, result)
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
