"""Generate the synthetic static stiffness tests shipped in `data/static_tests.csv`.

Usage: python -m experiments.make_static_tests [--seed 20240607] [--n 300]
           [--out data/static_tests.csv] [--truth data/static_tests_truth.json]

A stand-in for the measurements behind paper 000 Fig. 7 (the paper prints no data).
Per amplitude class, `n` tests with (all from `numpy.random.default_rng(seed)`):

- amplitude `A` log-uniform in 0.5–2 µm (small class) or 8–30 µm (large class);
- true stiffness `C` drawn from the triangle tri(0.5, 0.6, 0.7)·1e6 N/m (small) or
  tri(1.3, 1.5, 1.7)·1e6 N/m (large): `C_a/C_m = 2.5`, inside paper 000's 2…3, and
  the `C_m`, `C_a`, `ΔC_m`, `ΔC_a` of the fuzzy example in `data/prototype.toml`;
- the load swings the rod from −A to +A: true length change `2A`, force change
  `ΔF = C·2A`;
- measured length change `Δl = 2A + e`, `e ~ N(0, σ²)`, `σ = 0.02 µm`: a 0.2 µm-class
  laser triangulation reading averaged over 100 load cycles. (An unaveraged 0.2 µm
  error would be 5–20 % of the 1–4 µm small-amplitude `Δl`, wider than the triangle's
  own ±17 %, and the histogram would show the sensor, not the rod.)

The rows are shuffled, so the classes are interleaved as in a real test log. The
truth (these parameters, the seed, and the stiffness the draws realised) goes to the
JSON file.
"""

import argparse
import json
from pathlib import Path

import numpy as np

from jaxhex import atomic_path

SEED = 20240607
CLASSES = {
    # name: (amplitude range (m), triangle (left, peak, right) of C (N/m))
    "small": ((0.5e-6, 2.0e-6), (0.5e6, 0.6e6, 0.7e6)),
    "large": ((8.0e-6, 30.0e-6), (1.3e6, 1.5e6, 1.7e6)),
}
NOISE = 0.02e-6  # m, standard deviation of the measured length change


def make(seed: int = SEED, n: int = 300):
    """Return `(rows, truth)`: rows (amplitude, ΔF, Δl) in m, N, m, and the truth dict."""
    rng = np.random.default_rng(seed)
    rows, truth = [], {"seed": seed, "generator": "numpy.random.default_rng", "classes": {}}
    for name, ((a_lo, a_hi), (left, peak, right)) in CLASSES.items():
        amplitude = np.exp(rng.uniform(np.log(a_lo), np.log(a_hi), n))
        stiffness = rng.triangular(left, peak, right, n)
        force = stiffness * 2.0 * amplitude
        length = 2.0 * amplitude + rng.normal(0.0, NOISE, n)
        rows.append(np.column_stack([amplitude, force, length]))
        truth["classes"][name] = {
            "n": n,
            "amplitude_range": [a_lo, a_hi],
            "C": peak,
            "dC": 0.5 * (right - left),
            "triangle": [left, peak, right],
            "sample_mean_true_C": float(stiffness.mean()),
        }
    truth["length_change_noise_std"] = NOISE
    truth["model"] = "force_change = C*2*amplitude; length_change = 2*amplitude + N(0, std^2)"
    truth["units"] = {"C": "N/m", "amplitude": "m", "length_change_noise_std": "m"}
    data = np.concatenate(rows)
    return data[rng.permutation(len(data))], truth


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--n", type=int, default=300, help="tests per amplitude class")
    parser.add_argument("--out", default="data/static_tests.csv")
    parser.add_argument("--truth", default="data/static_tests_truth.json")
    args = parser.parse_args()
    data, truth = make(args.seed, args.n)
    with atomic_path(args.out) as tmp:
        np.savetxt(
            tmp,
            data,
            delimiter=",",
            fmt="%.7e",
            header="amplitude,force_change,length_change",
            comments="",
        )
    with atomic_path(args.truth) as tmp:
        tmp.write_text(json.dumps(truth, indent=2) + "\n", encoding="utf-8")
    print(
        f"wrote {args.out} ({len(data)} tests, {Path(args.out).stat().st_size} bytes), {args.truth}"
    )


if __name__ == "__main__":
    main()
