"""The shipped Fig. 10–11 robot (`data/paper000.toml`): its measures, and how sensitive
they are to the two choices the design made — the packet spacing and the base stretch.

Usage: python -m experiments.paper000_robot [--quick] [--out-dir DIR]

`paper000_design.py` found this robot by fitting about fifteen design variables (the
layout, the mass spread, the rods' stiffness and the packet spacing) to the paper's
ranges: the robot is an existence proof, not a prediction. This script loads the robot
as a user does and measures, with the design study's exact criteria
(`paper000_design.exact_measures`, `packet_measures`):

- Fig. 10 (impulse in rod 1, 6 s): axis ratio, angle of the major axis to the soft axis,
  velocity ratio, openness and fading;
- Fig. 11 (packet in rods 1…6) at the found spacing and over a scan of spacings: the
  packet-phase ratio (near-circular ≤ 1.25) and the later phase's ratio (elliptic
  ≥ 1.25) with its spiral;
- the base stretch: the found stretches `(s₁, s₂)` scaled towards the round base,
  `s_i(λ) = 1 + λ (s_i − 1)` (λ = 0 round, 1 as found), the robot rebuilt
  (`paper000_design.build`) from the layout parameters written in the TOML's header.

Writes `paper000_robot.json` and `paper000_robot_sensitivity.png` under `--out-dir`
and the numbers to `experiments/results/paper000_robot.json` (full run only).
"""

from __future__ import annotations

import argparse
import re
import time
from pathlib import Path

import numpy as np

import jaxhex
from experiments import headline
from experiments import paper000_common as pc
from experiments import paper000_design as design

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "data" / "paper000.toml"
SPACINGS = (50e-3, 55e-3, 60e-3, 62.5e-3, 65.6e-3, 67.5e-3, 70e-3, 75e-3, 80e-3)  # s
LAMBDAS = (0.0, 0.5, 0.75, 0.9, 1.0, 1.1, 1.25, 1.5)  # base stretch, 0 round … 1 found


def header_parameters(path=ROBOT) -> np.ndarray:
    """The layout parameters (`paper000_design.PARAMETERS`, in order) written in the
    robot file's header comments (`#   name = value unit`)."""
    text = Path(path).read_text(encoding="utf-8")
    values = []
    for name in design.NAMES:
        m = re.search(rf"^#\s+{name} = ([-+0-9.eE]+)", text, re.M)
        if m is None:
            raise ValueError(f"{path}: no '{name} = …' in the header")
        values.append(float(m.group(1)))
    return np.array(values)


def found_spacing(path=ROBOT) -> float:
    """The packet spacing (s) the header states (`… pulses … X ms apart`)."""
    text = Path(path).read_text(encoding="utf-8")
    m = re.search(r"([0-9.]+) ms apart", text.replace("#", " ").replace("\n", " "))
    if m is None:
        raise ValueError(f"{path}: no packet spacing in the header")
    return round(float(m.group(1)) * 1e-3, 7)  # the same float as a 65.6e-3 literal


def stretched(p: np.ndarray, lam: float) -> np.ndarray:
    """`p` with its base stretches scaled towards 1 (round base) by `lam`."""
    q = np.array(p, dtype=float)
    for name in ("stretch_1", "stretch_2"):
        j = design.NAMES.index(name)
        q[j] = 1.0 + lam * (q[j] - 1.0)
    return q


def _packet(model, spacing, duration, fig10):
    m, _, _ = design.packet_measures(model, spacing, duration, fig10["loop_hz"], fig10["axes"])
    return {
        "spacing_s": spacing,
        "packet_ratio": m["packet_ratio"],
        "fading_ratio": m["fading_ratio"],
        "fading_median_openness": m["fading_spiral"]["median_openness"],
        "fading_final_over_peak": m["fading_spiral"]["final_over_peak"],
        "fading_spiral": m["fading_spiral"]["fading_spiral"],
        "holds": m["holds"],
    }


def stretch_scan(p, prototype, spacing, duration, lambdas, log) -> list[dict]:
    """Fig. 10's and Fig. 11's measures with the base stretch scaled by each λ."""
    rows = []
    for lam in lambdas:
        model = design.build(stretched(p, lam), prototype)
        f10 = design.exact_measures(model, duration)
        row = {
            "lambda": lam,
            "ratio": f10["ratio"],
            "angle_deg": f10["angle_deg"],
            "velocity_ratio": f10["velocity_ratio"],
            "fig10_holds": design.fig10_holds(f10)["all"],
            **{f"fig11_{k}": v for k, v in _packet(model, spacing, duration, f10).items()},
        }
        rows.append(row)
        log(
            f"λ = {lam:.2f}: ratio {row['ratio']:.3f}, angle {row['angle_deg']:.1f}°, "
            f"velocity {row['velocity_ratio']:.3f}; packet {row['fig11_packet_ratio']:.2f} / "
            f"{row['fig11_fading_ratio']:.2f}"
        )
    return rows


def _plot(path, spacing_rows, stretch_rows, found):
    plt = pc.matplotlib_pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    s = np.array([r["spacing_s"] for r in spacing_rows]) * 1e3
    a.plot(s, [r["packet_ratio"] for r in spacing_rows], "o-", label="packet phase")
    a.plot(s, [r["fading_ratio"] for r in spacing_rows], "s-", label="after the packet")
    a.axhline(1.25, color="k", lw=0.8, ls=":", label="1.25 (near-circle / elliptic)")
    a.axvline(found * 1e3, color="tab:gray", lw=0.8, ls="--", label="found spacing")
    a.set(xlabel="pulse spacing (ms)", ylabel="enclosing-ellipse axis ratio")
    a.set_title("Fig. 11 on data/paper000.toml: ratio over the spacing", fontsize=9)
    a.legend(fontsize=7)
    lam = [r["lambda"] for r in stretch_rows]
    b.plot(lam, [r["ratio"] for r in stretch_rows], "o-", label="Fig. 10 axis ratio")
    b.plot(lam, [r["velocity_ratio"] for r in stretch_rows], "^-", label="Fig. 10 velocity ratio")
    b.plot(lam, [r["fig11_packet_ratio"] for r in stretch_rows], "s-", label="Fig. 11 packet")
    b.plot(lam, [r["fig11_fading_ratio"] for r in stretch_rows], "d-", label="Fig. 11 after")
    b.axhspan(1.4, 1.7, color="tab:green", alpha=0.12, label="paper: axis ratio 1.4…1.7")
    b.axhspan(0.6, 0.7, color="tab:orange", alpha=0.12, label="paper: velocity 0.6…0.7")
    b.set_yscale("log")
    b.set(xlabel="base stretch λ (0 round, 1 as found)", ylabel="ratio")
    b.set_title("…and over the base stretch (found spacing)", fontsize=9)
    b.legend(fontsize=7)
    pc.save_figure(fig, path, dpi=90)


def main(quick: bool = False, out_dir=None) -> dict:
    """Measure the shipped robot and its sensitivity; write the JSON and the PNG."""
    start = time.perf_counter()
    out = Path(out_dir) if out_dir is not None else pc.DEFAULT_OUT

    def log(msg):
        print(f"[paper000_robot {time.perf_counter() - start:6.1f} s] {msg}", flush=True)

    duration = 1.5 if quick else 6.0
    spacings = SPACINGS[3:6] if quick else SPACINGS
    lambdas = (0.0, 1.0) if quick else LAMBDAS
    model = jaxhex.load_config(ROBOT)
    spacing = found_spacing()
    f10 = design.exact_measures(model, duration)
    holds = design.fig10_holds(f10)
    log(f"Fig. 10: ratio {f10['ratio']:.3f}, angle {f10['angle_deg']:.2f}°, holds {holds}")
    scan = sorted({*spacings, spacing})
    spacing_rows = [_packet(model, s, duration, f10) for s in scan]
    for r in spacing_rows:
        log(
            f"spacing {r['spacing_s'] * 1e3:.1f} ms: "
            f"{r['packet_ratio']:.2f} / {r['fading_ratio']:.2f}"
        )
    p = header_parameters()
    stretch_rows = stretch_scan(p, jaxhex.load_prototype(), spacing, duration, lambdas, log)
    result = {
        "study": "the Fig. 10-11 robot of data/paper000.toml: measures and sensitivity",
        "quick": quick,
        "robot": "data/paper000.toml",
        "duration_s": duration,
        "design_variables": {n: float(v) for n, v in zip(design.NAMES, p)},
        "design_variables_count": len(design.NAMES) + 1,  # + the packet spacing
        "fig10": {**design._clean(f10), "holds": holds},
        "fig11_found_spacing_s": spacing,
        "fig11_found": next(r for r in spacing_rows if r["spacing_s"] == spacing),
        "spacing_scan": spacing_rows,
        "stretch_scan": stretch_rows,
    }
    out.mkdir(parents=True, exist_ok=True)
    _plot(out / "paper000_robot_sensitivity.png", spacing_rows, stretch_rows, spacing)
    result["wall_time_s"] = time.perf_counter() - start
    jaxhex.write_json(out / "paper000_robot.json", result)
    headline.write_result("paper000_robot", result, quick)  # the committed numbers
    log(f"wrote {out / 'paper000_robot.json'}")
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1.5 s records, short scans")
    parser.add_argument("--out-dir", default=None, help="default experiments/out/paper000")
    args = parser.parse_args()
    main(quick=args.quick, out_dir=args.out_dir)
