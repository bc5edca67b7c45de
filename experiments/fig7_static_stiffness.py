"""Paper 000 Fig. 7: stiffness histograms of static tests and their membership functions.

Usage: python -m experiments.fig7_static_stiffness [--data data/static_tests.csv]
           [--truth data/static_tests_truth.json | --truth ''] [--rod 1] [--threshold A]
           [--bins N] [--out out/fig7_static_stiffness.png] [--json out/fig7_static_fit.json]

Splits the tests into amplitude classes, plots the two histograms of `C_k = ΔF_k/Δl_k`
normalised by their fullest bins (`N_m`, `N_a`), the fitted triangles `μ_m`, `μ_a`
(solid) and, if a truth file is given, the triangles the data were drawn from
(dashed). `E = C l/s_e` uses the length and section of one rod of the shipped
prototype (`--rod`, 1…6). Writes the PNG and the fit as JSON; prints a summary.
"""

import argparse
import json
from pathlib import Path

import matplotlib

import jaxhex
from jaxhex import atomic_path, fit_static_tests, load_static_tests, write_static_fit_json

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(ROOT / "data" / "static_tests.csv"))
    parser.add_argument("--truth", default=str(ROOT / "data" / "static_tests_truth.json"))
    parser.add_argument("--rod", type=int, default=1, help="prototype rod for l and s_e (1…6)")
    parser.add_argument("--threshold", type=float, default=None, help="class split (m)")
    parser.add_argument("--bins", type=int, default=None)
    parser.add_argument("--out", default="out/fig7_static_stiffness.png")
    parser.add_argument("--json", default="out/fig7_static_fit.json")
    args = parser.parse_args()
    if not 1 <= args.rod <= 6:
        parser.error(f"--rod must be 1…6, got {args.rod}")

    model = jaxhex.load_prototype()
    k = args.rod - 1
    length, area = float(model.rod_lengths[k]), float(model.rods.area[k])
    tests = load_static_tests(args.data)
    fit = fit_static_tests(tests, length, area, threshold=args.threshold, bins=args.bins)
    truth = json.loads(Path(args.truth).read_text()) if args.truth else None

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scale = 1e-6  # plot in MN/m
    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    classes = (("small", "m", fit.small, "tab:blue"), ("large", "a", fit.large, "tab:red"))
    for name, sub, m, colour in classes:
        edges = m.bin_edges * scale
        ax.bar(
            edges[:-1],
            m.heights,
            width=edges[1:] - edges[:-1],
            align="edge",
            color=colour,
            alpha=0.35,
            edgecolor=colour,
            label=f"$N_{sub}$: {name} amplitude, {m.n} tests",
        )
        c, dc = float(m.centre), float(m.half_width)
        ax.plot(
            [(c - dc) * scale, c * scale, (c + dc) * scale],
            [0, 1, 0],
            color=colour,
            lw=2,
            label=(
                f"$\\mu_{sub}$ fit: $C_{sub}$ = {c * scale:.3f}, "
                f"$\\Delta C_{sub}$ = {dc * scale:.3f}"
            ),
        )
        if truth is not None:
            left, peak, right = truth["classes"][name]["triangle"]
            ax.plot(
                [left * scale, peak * scale, right * scale],
                [0, 1, 0],
                "--",
                color="black",
                lw=1,
                label="truth" if name == "small" else None,
            )
    ax.set_xlabel("stiffness $C_k = \\Delta F_k / \\Delta l_k$ (MN/m)")
    ax.set_ylabel("relative frequency $N$, membership $\\mu$")
    ax.set_ylim(0, 1.15)
    ax.set_title(
        f"static tests, split at {float(fit.threshold) * 1e6:.2f} µm: "
        f"$C_a/C_m$ = {float(fit.C_a / fit.C_m):.2f}; rod {args.rod}: "
        f"$E_m$ = {float(fit.E_m) * 1e-9:.2f} GPa, $E_a$ = {float(fit.E_a) * 1e-9:.2f} GPa",
        fontsize=10,
    )
    ax.legend(fontsize=8, loc="upper center")
    with atomic_path(args.out) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
    write_static_fit_json(args.json, fit, truth)

    for name, sub, m, _ in classes:
        line = f"{name}: n = {m.n}, C_{sub} = {float(m.centre):.4g} N/m, "
        line += f"ΔC_{sub} = {float(m.half_width):.4g} N/m"
        if truth is not None:
            t = truth["classes"][name]
            line += f" (truth {t['C']:.4g}, {t['dC']:.4g})"
        print(line)
    print(
        f"E_m = {float(fit.E_m):.4g} Pa, E_a = {float(fit.E_a):.4g} Pa (l = {length:.4g} m, "
        f"s_e = {area:.3g} m²); wrote {args.out}, {args.json}"
    )


if __name__ == "__main__":
    main()
