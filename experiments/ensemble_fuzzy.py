"""Ensemble → fuzzy numbers: paper 000's Fig. 7 procedure driven by dynamic records.

    python -m experiments.ensemble_fuzzy [--records data/records/ensemble] [--out-dir out/ensemble]

The twelve shipped records `data/records/ensemble/e01…e12` are impulse responses at
drive amplitudes 15…260 µm of fuzzy rods, each record with its own `C_m`, `C_a` drawn
from `tri(0.5, 0.6, 0.7)·10⁶` and `tri(1.3, 1.5, 1.7)·10⁶` N/m (FE reference model,
0.2 µm noise). Each record is identified on its own with `C_m`, `C_a` free (all twelve
Levenberg–Marquardt solves vmapped together, `A_1`, `A_2` at the config's values), the
records are grouped by the amplitude class their data determine, and a triangle is
fitted to each class (`jaxhex.ensemble_fuzzy_numbers`).

Writes `ensemble_fuzzy.json` (per-record estimates with truth, the fitted fuzzy
numbers, the triangles fitted to the records' true values for comparison) and
`ensemble_fuzzy.png` (histograms and triangles).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import jaxhex
from jaxhex import atomic_path

ROOT = Path(__file__).resolve().parents[1]


def main(records_dir=None, out_dir=None, limit: int | None = None, windows=(0.25, 0.5, 1.0)):
    records_dir = Path(records_dir or ROOT / "data" / "records" / "ensemble")
    out_dir = Path(out_dir or ROOT / "out" / "ensemble")
    paths = sorted(records_dir.glob("*.csv"))[:limit]
    if len(paths) < 2:
        raise SystemExit(f"{records_dir}: need at least two records, found {len(paths)}")
    records = [jaxhex.load_record(p) for p in paths]
    free = jaxhex.parse_free("C_m,C_a")
    t0 = time.perf_counter()
    print(f"identifying C_m, C_a on {len(records)} records together (vmapped) …", flush=True)
    models = [jaxhex.record_model(r) for r in records]
    ident = jaxhex.identify_ensemble(records, free, model=models, windows=windows)
    fuzzy = jaxhex.ensemble_fuzzy_numbers(ident)
    truths = [r.truth for r in records]
    report = ident.to_dict(truths)
    labels = ident.labels

    print(f"\n{'record':8s} {'peak s3 µm':>10s}  " + "  ".join(f"{lab:>26s}" for lab in labels))
    for i, r in enumerate(records):
        peak = float(np.max(np.abs(np.asarray(r.values)))) * 1e6
        cells = []
        for lab in labels:
            e = report["records"][i]["parameters"][lab]
            mark = "*" if i in fuzzy.members[lab] else " "
            cells.append(
                f"{e['estimate']:.4g}{mark} ({100 * e['relative_error']:+6.2f} %, "
                f"se {100 * e['standard_error'] / e['estimate']:5.2f} %)"
            )
        print(f"{ident.names[i]:8s} {peak:10.1f}  " + "  ".join(cells))
    print("  * in the parameter's amplitude class (relative standard error ≤ 2 %)")

    nominal = records[0].meta.get("nominal", {})
    comparison = {}
    for lab, fit in fuzzy.fits.items():
        j = labels.index(lab)
        idx = list(fuzzy.members[lab])
        true_values = np.array([jaxhex.truth_value(truths[i], lab) for i in idx])
        truth_fit = jaxhex.fit_membership(true_values)
        entry = {
            "identified": {"peak": float(fit.centre), "half_width": float(fit.half_width)},
            "fitted_to_true_values": {
                "peak": float(truth_fit.centre),
                "half_width": float(truth_fit.half_width),
            },
            "identified_mean": float(np.mean(ident.estimate[idx, j])),
            "true_mean": float(true_values.mean()),
            "records_in_class": len(idx),
        }
        if lab in nominal:
            entry["nominal"] = {"peak": nominal[lab], "half_width": nominal.get("d" + lab)}
        comparison[lab] = entry
        nom = entry.get("nominal", {})
        print(
            f"{lab}: identified tri(peak {fit.centre:.5g}, ±{fit.half_width:.4g}) from "
            f"{len(idx)} records; fitted to their true values tri({truth_fit.centre:.5g}, "
            f"±{truth_fit.half_width:.4g}); drawn from tri({nom.get('peak')}, "
            f"±{nom.get('half_width')})"
        )

    out_dir.mkdir(parents=True, exist_ok=True)
    result = {
        "records": report["records"],
        "fuzzy_numbers": fuzzy.to_dict(),
        "comparison": comparison,
        "wall_time_s": time.perf_counter() - t0,
        "windows": list(windows),
    }
    with atomic_path(out_dir / "ensemble_fuzzy.json") as tmp:
        tmp.write_text(json.dumps(result, indent=1))
    _plot(out_dir / "ensemble_fuzzy.png", fuzzy, comparison, truths)
    print(
        f"wrote {out_dir / 'ensemble_fuzzy.json'}, {out_dir / 'ensemble_fuzzy.png'} "
        f"({result['wall_time_s']:.0f} s)"
    )
    return result


def _plot(path, fuzzy, comparison, truths) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mega = 1e-6  # stiffnesses in 10⁶ N/m: short tick labels
    labels = list(fuzzy.fits)
    fig, axes = plt.subplots(1, len(labels), figsize=(5.5 * len(labels), 3.8))
    for ax, lab in zip(np.atleast_1d(axes), labels):
        fit = fuzzy.fits[lab]
        edges = np.asarray(fit.bin_edges) * mega
        ax.bar(
            edges[:-1],
            np.asarray(fit.heights),
            width=np.diff(edges),
            align="edge",
            alpha=0.35,
            label="identified (relative frequency)",
        )
        tri = fit.fuzzy_number()
        ax.plot(
            np.array([tri.left, tri.peak, tri.right]) * mega,
            [0, 1, 0],
            "C0-",
            lw=2,
            label="fitted triangle",
        )
        c = comparison[lab]
        t = c["fitted_to_true_values"]
        ax.plot(
            np.array([t["peak"] - t["half_width"], t["peak"], t["peak"] + t["half_width"]]) * mega,
            [0, 1, 0],
            "k--",
            lw=1,
            label="triangle of the true values",
        )
        if "nominal" in c and c["nominal"]["half_width"]:
            n = c["nominal"]
            ax.plot(
                np.array([n["peak"] - n["half_width"], n["peak"], n["peak"] + n["half_width"]])
                * mega,
                [0, 1, 0],
                "C3:",
                lw=1.5,
                label="drawn from",
            )
        idx = list(fuzzy.members[lab])
        j = fuzzy.identification.labels.index(lab)
        ax.plot(
            np.asarray(fuzzy.identification.estimate)[idx, j] * mega,
            np.full(len(idx), 0.02),
            "C0|",
            ms=12,
        )
        ax.set_xlabel(f"{lab} (10⁶ N/m)")
        ax.set_ylabel("membership / relative frequency (1)")
        ax.set_ylim(0, 1.1)
        ax.set_title(f"{lab} (10⁶ N/m): {len(idx)} records")
        ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    jaxhex.save_figure(fig, path, dpi=110)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--records", default=None, help="folder of the ensemble's records")
    parser.add_argument("--out-dir", default=None)
    parser.add_argument("--limit", type=int, default=None, help="use the first N records")
    args = parser.parse_args()
    main(args.records, args.out_dir, args.limit)
