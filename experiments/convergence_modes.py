"""Convergence in the number of rod modes N, plain truncation vs static correction.

Usage: python -m experiments.convergence_modes [--quick] [--out-dir out/modelext]
(full: ≈ 2–3 min on 2 cores; --quick: N = 1, 2 against a coarse FE reference, ≈ 40 s)

The prototype (data/prototype.toml, linear kinematics and rods, modal damping ξ = 0 as
the FE chain has none) under a 10 µm, 0.5 ms half-sine drive pulse in rod 1, 0…30 ms,
for N = 1, 2, 4, 8, 16 modes per rod and both rod variants, `"consistent"` (plain
truncation) and `"static_correction"` (two residual modes per rod, see
jaxhex/_physics/_rods/_static_correction.py). Error: per-channel RMS(jaxhex − FE)/RMS(FE) of the
platform pose against the independent finite-element reference of
tests/test_fe_reference.py (SciPy DOP853) — reused, not copied. Linear bar elements
with consistent mass converge as n_e⁻², and at 60 elements the FE error (≈ 2·10⁻⁴) is
at the level of the modal model's N ≥ 4, so the full run uses the Richardson
extrapolation `X_60 + (X_60 − X_30)/3` of 30 and 60 elements per rod and reports
`fe_floor`, the distance of X_60 from it (the error the plain 60-element reference would
carry). Solve time: the compile (first call minus a run) apart, then the median of a
few runs; on a shared machine the wall times are noisy, the accepted solver steps
(`steps`) are the load-independent cost.

Writes `convergence_modes.json` and `convergence_modes.png` (error vs N, log scale).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import jaxhex
from experiments import fe_rod, headline
from jaxhex import atomic_path, write_json

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = ("consistent", "static_correction")


def fe_module():
    """The FE reference (its model and error measure)."""
    return fe_rod


def solve(fe, model, ts):
    """`fe.jaxhex_simulate` (modal damping zero, the test's tolerances), with its steps."""
    model = eqx.tree_at(lambda m: m.rods.modal_damping, model, jnp.zeros((6, model.n_modes)))
    excitation = jaxhex.Excitation(
        jaxhex.impulse(rod=fe.ROD, amplitude=fe.AMPLITUDE, duration=fe.DURATION)
    )
    traj = jaxhex.simulate(model, excitation, ts, rtol=fe.RTOL, atol=1e-16)
    return np.asarray(traj.X), int(traj.num_steps)


def timed_solve(fe, model, n_modes, variant, ts, repeats):
    """Pose `X(ts)`, accepted steps and (compile, median run) seconds of one jaxhex
    configuration."""
    m = model.with_options(n_modes=n_modes, variant=variant)
    start = time.perf_counter()
    x, steps = solve(fe, m, ts)
    first = time.perf_counter() - start
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        solve(fe, m, ts)
        runs.append(time.perf_counter() - start)
    run = statistics.median(runs)
    return x, steps, max(first - run, 0.0), run


def plot(result, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(8.0, 3.2), dpi=90)
    ns = result["n_modes"]
    for variant, style in zip(VARIANTS, ("o-", "s--")):
        rows = result["variants"][variant]
        ax.loglog(ns, [r["error_max"] for r in rows], style, label=f"{variant} (max ch.)")
        bx.semilogx(ns, [r["run_s"] for r in rows], style, label=variant)
    if result.get("fe_floor") is not None:
        ax.axhline(result["fe_floor"], color="0.5", lw=0.8, label="60-element FE vs extrapolated")
    ax.set_xlabel("modes per rod N")
    ax.set_ylabel("RMS error / RMS(FE)")
    ax.legend(fontsize=7)
    bx.set_xlabel("modes per rod N")
    bx.set_ylabel("solve time (s, median)")
    bx.legend(fontsize=7)
    for a in (ax, bx):
        a.set_xticks(ns, [str(n) for n in ns])
        a.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


def main(quick: bool = False, out_dir=None) -> dict:
    """Run the study; write JSON and PNG into `out_dir` (default out/modelext)."""
    out_dir = Path(out_dir) if out_dir is not None else ROOT / "out" / "modelext"
    fe = fe_module()
    ns = [1, 2] if quick else [1, 2, 4, 8, 16]
    n_e = fe.N_ELEMENTS_COARSE if quick else fe.N_ELEMENTS
    ts = fe.TS[: 201 if quick else None]  # 10 ms quick, 30 ms full
    repeats = 1 if quick else 3
    model = jaxhex.load_prototype()
    par = fe.parameters(model)

    start = time.perf_counter()
    ref = fe.fe_simulate(par, n_e, ts=ts)
    fe_wall = time.perf_counter() - start
    floor = None
    if not quick:
        coarse = fe.fe_simulate(par, fe.N_ELEMENTS_COARSE, ts=ts)
        fine, ref = ref, ref + (ref - coarse) / 3.0  # Richardson, error ∝ n_e⁻²
        floor = float(np.max(fe.relative_error(fine, ref)))
    print(f"FE reference, {n_e} elements/rod: {fe_wall:.1f} s; X_60 vs Richardson {floor}")

    variants = {}
    for variant in VARIANTS:
        rows = []
        for n in ns:
            x, steps, compile_s, run_s = timed_solve(
                fe, model, n, variant, jnp.asarray(ts), repeats
            )
            err = fe.relative_error(x, ref)
            rows.append(
                {
                    "n_modes": n,
                    "error": dict(zip(fe.CHANNELS, map(float, err))),
                    "error_max": float(np.max(err)),
                    "error_rms": float(np.sqrt(np.mean(err**2))),
                    "steps": steps,
                    "compile_s": compile_s,
                    "run_s": run_s,
                }
            )
            print(
                f"{variant:>17} N={n:<2}: max err {np.max(err):.2e}, "
                f"{steps} steps, compile {compile_s:.1f} s, run {run_s:.3f} s"
            )
        variants[variant] = rows
    result = {
        "quick": quick,
        "n_modes": ns,
        "fe_elements": n_e,
        "fe_reference": "single" if quick else "richardson_30_60",
        "fe_wall_s": fe_wall,
        "fe_floor": floor,
        "excitation": {"rod": fe.ROD, "amplitude_m": fe.AMPLITUDE, "duration_s": fe.DURATION},
        "t_end_s": float(ts[-1]),
        "rtol": fe.RTOL,
        "repeats": repeats,
        "variants": variants,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "convergence_modes.json", result, indent=2)  # strict: NaN → null
    headline.write_result("convergence_modes", result, quick)  # the committed numbers
    plot(result, out_dir / "convergence_modes.png")
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N = 1, 2; coarse FE; 10 ms")
    parser.add_argument("--out-dir", default=None)
    args = parser.parse_args()
    main(quick=args.quick, out_dir=args.out_dir)
