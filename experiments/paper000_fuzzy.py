"""Paper 000, fuzzy effect: the same impulse at small and large amplitude, and the
α-level envelopes of the fuzzy stiffness.

Usage: python -m experiments.paper000_fuzzy [--quick] [--out-dir DIR]

The prototype with fuzzy rods (data/records/prototype_fuzzy.toml: the shipped
prototype's commented fuzzy alternative, `C_m` = 0.6 MN/m below `A_1` = 2 µm, `C_a` =
1.5 MN/m above `A_2` = 8 µm) under a half-sine impulse in rod 1 (0.5 ms) at two
amplitudes:

- **small**: 10 µm, jaxhex's default impulse;
- **large**: the amplitude that, scaled from the small run's largest rod elongation
  in the spiral phase (t > 20 ms, after the rod-dominated modes faded), would put that
  elongation at 2·A_2, i.e. well inside the large-amplitude regime (rounded up to
  10 µm).

For each: the loop frequency (`paper000_common.loop_frequency`) over the whole record
and in consecutive windows, and the zero-crossing frequency of the motion along the
soft stiffness axis (one lateral mode: the large run's chirp as its amplitude decays),
early (20…100 ms) and late (the last 0.2 s), against the lateral modes of the linear
model at `C = C_m` and `C = C_a`; the fraction of time the
rods spend below `A_1` and above `A_2`; and the fuzzy sweep (`jaxhex.fuzzy_sweep`,
transformation method, the configuration's own stiffness interval `spread` =
tri(−1, 0, 1), α = 0, 0.5, 1) with the α = 0 loop-frequency interval. Writes
`fuzzy.json`, `fuzzy.png`, `fuzzy_sweep_small.png`, `fuzzy_sweep_large.png`.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import jaxhex
from experiments import headline
from experiments import paper000_common as pc

CONFIG = pc.ROOT / "data" / "records" / "prototype_fuzzy.toml"
SMALL = 10e-6  # m: jaxhex's default impulse amplitude
PULSE = 0.5e-3  # s: its duration
ALPHAS = (0.0, 0.5, 1.0)
SPIRAL_START = 0.02  # s


def _run(model, amplitude, ts):
    exc = jaxhex.Excitation(drive=jaxhex.impulse(rod=1, amplitude=amplitude, duration=PULSE))
    traj = jaxhex.simulate(model, exc, ts, outputs=("elongation",), max_steps=400_000)
    return np.asarray(traj.X), np.asarray(traj.elongation)


def _windows(ts, xy, window):
    """Loop frequency in consecutive windows of length `window` (s)."""
    out = []
    for a in np.arange(ts[0], ts[-1] - window + 1e-12, window):
        s = (ts >= a) & (ts < a + window)
        lf = pc.loop_frequency(ts[s], xy[s])
        out.append({"t_mid_s": float(a + 0.5 * window), "f_hz": lf["f"]})
    return out


def _soft_frequency(ts, X, soft, early, late):
    """Zero-crossing frequency of the motion along the soft axis (one lateral mode):
    its median over `SPIRAL_START…early` and over `late…end` (s), and every half period."""
    t_mid, f = pc.crossing_frequencies(ts, X[:, :2] @ soft, SPIRAL_START)
    return {
        "early_hz": float(np.median(f[t_mid < early])),
        "late_hz": float(np.median(f[t_mid > late])),
        "early_window_s": [SPIRAL_START, early],
        "late_window_s": [late, float(ts[-1])],
        "t_s": t_mid,
        "f_hz": f,
    }


def _linear_lateral(model, c):
    """Lateral mode frequencies (Hz) of the model with linear rods of stiffness `c`."""
    linear = eqx.tree_at(lambda m: m.rods.stiffness, model, jaxhex.LinearStiffness(c))
    return [m["f"] for m in pc.lateral_modes(pc.linear_modes(linear))]


def main(quick: bool = False, out_dir=None) -> dict:
    """Run the fuzzy-effect study; write `fuzzy.json` and the PNGs; return the dict."""
    start = time.perf_counter()
    out = Path(out_dir) if out_dir is not None else pc.DEFAULT_OUT
    duration, dt = (0.3, 1e-4) if quick else (1.0, 1e-4)
    sweep_duration = 0.1 if quick else 0.4
    ts = jnp.linspace(0.0, duration, int(round(duration / dt)) + 1)
    t_np = np.asarray(ts)

    model = jaxhex.load_config(CONFIG)
    st = model.rods.stiffness
    c_m, c_a = float(st.C_m[0]), float(st.C_a[0])
    a_1, a_2 = float(st.A_1[0]), float(st.A_2[0])
    f_cm, f_ca = _linear_lateral(model, c_m), _linear_lateral(model, c_a)
    print(
        f"fuzzy prototype: C_m {c_m:.3g}, C_a {c_a:.3g} N/m; linear lateral modes "
        f"{f_cm[0]:.2f}/{f_cm[1]:.2f} Hz at C_m, {f_ca[0]:.2f}/{f_ca[1]:.2f} Hz at C_a",
        flush=True,
    )

    # The spiral phase: after the rod-dominated modes (≈ 360 Hz, ζ ≈ 0.1, 1/(ζω) ≈ 4 ms)
    # have faded, so the elongation is the one the platform's loops impose on the rods.
    after = t_np > SPIRAL_START
    X_s, d_s = _run(model, SMALL, ts)
    peak_small = float(np.abs(d_s[after]).max())
    large = math.ceil(2.0 * a_2 / peak_small * SMALL / 10e-6) * 10e-6
    print(
        f"  small run ({SMALL * 1e6:.0f} µm): largest elongation in the spiral phase "
        f"{peak_small * 1e6:.3f} µm → large amplitude {large * 1e6:.0f} µm "
        f"({time.perf_counter() - start:.1f} s)",
        flush=True,
    )
    X_l, d_l = _run(model, large, ts)
    print(f"  large run: {time.perf_counter() - start:.1f} s", flush=True)

    window = 0.2 if not quick else 0.1
    soft = pc.inplane_stiffness(model)["soft"]
    early, late = 0.1, duration - (0.2 if not quick else 0.1)
    lateral_soft = {}
    for key, c in (("at_C_m", c_m), ("at_C_a", c_a)):
        linear = eqx.tree_at(lambda m: m.rods.stiffness, model, jaxhex.LinearStiffness(c))
        modes = pc.lateral_modes(pc.linear_modes(linear))
        lateral_soft[key] = min(modes, key=lambda m: pc.line_angle(m["xy"], soft))["f"]
    runs = {}
    for name, amp, X, d in (("small", SMALL, X_s, d_s), ("large", large, X_l, d_l)):
        a = np.abs(d[after])
        runs[name] = {
            "amplitude_m": amp,
            "peak_xy_m": float(np.abs(X[:, :2]).max()),
            "peak_xy_over_amplitude": float(np.abs(X[:, :2]).max() / amp),
            "peak_rotation_rad": float(np.abs(X[:, 3:]).max()),
            "peak_elongation_spiral_phase_m": float(a.max()),
            "fraction_below_A1": float(np.mean(a < a_1)),
            "fraction_above_A2": float(np.mean(a > a_2)),
            "loop": pc.loop_frequency(t_np, X[:, :2]),
            "loop_windows": _windows(t_np, X[:, :2], window),
            "soft_axis_frequency": _soft_frequency(t_np, X, soft, early, late),
            "enclosing_ellipse_ratio": pc.enclosing_ellipse(X[:, :2])["ratio"],
        }

    # Fuzzy sweep: the configuration's own stiffness interval C(A) ± (1 − α) ΔC(A).
    spread = jaxhex.FuzzyParameter("spread", -1.0, 0.0, 1.0)
    ts_sw = jnp.linspace(0.0, sweep_duration, int(round(sweep_duration / 2.5e-4)) + 1)
    sweeps = {}
    for name, amp in (("small", SMALL), ("large", large)):
        exc = jaxhex.Excitation(drive=jaxhex.impulse(rod=1, amplitude=amp, duration=PULSE))
        res = jaxhex.fuzzy_sweep(model, exc, ts_sw, [spread], ALPHAS, chunk=8)
        jaxhex.plot_sweep(res, [spread], channels=(0, 1), path=out / f"fuzzy_sweep_{name}.png")
        width = res.upper[:, :, :2] - res.lower[:, :, :2]  # (L, n, 2)
        peak = np.abs(np.stack([res.lower, res.upper])[..., :2]).max()
        # α = 0 ends of the loop frequency: the two extreme members.
        ends, soft_ends = [], []
        for shift in (-1.0, 1.0):
            m = jaxhex.apply_parameters(model, [spread], jnp.array([shift]))
            X, _ = _run(m, amp, ts)
            ends.append(pc.loop_frequency(t_np, X[:, :2])["f"])
            soft_ends.append(_soft_frequency(t_np, X, soft, early, late)["early_hz"])
        sweeps[name] = {
            "alphas": list(ALPHAS),
            "members": res.members[:, 0].tolist(),
            "max_width_over_peak": [float(width[j].max() / peak) for j in range(len(ALPHAS))],
            "loop_frequency_alpha0_hz": sorted(ends),
            "soft_axis_early_frequency_alpha0_hz": sorted(soft_ends),
            "wall_time_s": float(res.wall_time),
        }
        print(f"  sweep {name}: {time.perf_counter() - start:.1f} s", flush=True)

    result = {
        "study": "paper 000 fuzzy effect: impulse at small and large amplitude",
        "quick": quick,
        "config": str(CONFIG),
        "stiffness": {
            "C_m": c_m,
            "C_a": c_a,
            "A_1": a_1,
            "A_2": a_2,
            "ratio_C_a_over_C_m": c_a / c_m,
        },
        "linear_lateral_modes_hz": {"at_C_m": f_cm, "at_C_a": f_ca},
        "linear_soft_axis_mode_hz": lateral_soft,
        "excitation": {"rod": 1, "duration_s": PULSE, "small_m": SMALL, "large_m": large},
        "duration_s": duration,
        "dt_s": dt,
        "runs": runs,
        "loop_ratio_large_over_small": runs["large"]["loop"]["f"] / runs["small"]["loop"]["f"],
        "soft_axis_early_ratio_large_over_small": runs["large"]["soft_axis_frequency"]["early_hz"]
        / runs["small"]["soft_axis_frequency"]["early_hz"],
        "sweep": sweeps,
        "sweep_duration_s": sweep_duration,
        "wall_time_s": 0.0,
    }
    _plot(out / "fuzzy.png", t_np, X_s, X_l, result)
    result["wall_time_s"] = time.perf_counter() - start
    pc.write_json(out / "fuzzy.json", result)
    headline.write_result("paper000_fuzzy", result, quick)  # the committed numbers
    s, g = runs["small"], runs["large"]
    print(
        f"soft-axis frequency early/late: small {s['soft_axis_frequency']['early_hz']:.2f}/"
        f"{s['soft_axis_frequency']['late_hz']:.2f} Hz, large "
        f"{g['soft_axis_frequency']['early_hz']:.2f}/{g['soft_axis_frequency']['late_hz']:.2f} Hz "
        f"(linear soft mode {lateral_soft['at_C_m']:.2f} Hz at C_m, "
        f"{lateral_soft['at_C_a']:.2f} Hz at C_a)",
        flush=True,
    )
    print(
        f"loop frequency: small {s['loop']['f']:.2f} Hz, large {g['loop']['f']:.2f} Hz "
        f"(linear model: {min(f_cm):.2f}…{max(f_cm):.2f} Hz at C_m, {min(f_ca):.2f}…"
        f"{max(f_ca):.2f} Hz at C_a); α = 0 intervals: small "
        f"{sweeps['small']['loop_frequency_alpha0_hz']}, large "
        f"{sweeps['large']['loop_frequency_alpha0_hz']}",
        flush=True,
    )
    print(f"wrote {out / 'fuzzy.json'} in {result['wall_time_s']:.1f} s", flush=True)
    return result


def _plot(path, ts, X_s, X_l, result):
    plt = pc.matplotlib_pyplot()
    fig = plt.figure(figsize=(11, 5), constrained_layout=True)
    grid = fig.add_gridspec(2, 2, width_ratios=[1.0, 1.25])
    ax = fig.add_subplot(grid[:, 0])
    runs = result["runs"]
    for name, X, colour in (("small", X_s, "tab:blue"), ("large", X_l, "tab:red")):
        amp = runs[name]["amplitude_m"]
        ax.plot(
            X[:, 0] / amp,
            X[:, 1] / amp,
            lw=0.4,
            color=colour,
            label=f"{name}: {amp * 1e6:.0f} µm, loops {runs[name]['loop']['f']:.1f} Hz",
        )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x / impulse amplitude")
    ax.set_ylabel("y / impulse amplitude")
    ax.set_title("same impulse, small and large amplitude (normalised)", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    ax_t = fig.add_subplot(grid[0, 1])
    for name, X, colour in (("small", X_s, "tab:blue"), ("large", X_l, "tab:red")):
        amp = runs[name]["amplitude_m"]
        ax_t.plot(ts * 1e3, X[:, 1] / amp, lw=0.5, color=colour, label=f"y, {name}")
    ax_t.set_ylabel("y / amplitude")
    ax_t.legend(fontsize=7, loc="upper right")
    ax_f = fig.add_subplot(grid[1, 1], sharex=ax_t)
    for name, colour in (("small", "tab:blue"), ("large", "tab:red")):
        sf = runs[name]["soft_axis_frequency"]
        ax_f.plot(
            np.asarray(sf["t_s"]) * 1e3,
            sf["f_hz"],
            ".",
            ms=2,
            color=colour,
            label=f"{name}: {sf['early_hz']:.1f} Hz early, {sf['late_hz']:.1f} Hz late",
        )
    ls = result["linear_soft_axis_mode_hz"]
    ax_f.axhline(
        ls["at_C_m"], color="k", lw=0.7, ls=":", label=f"linear, C_m: {ls['at_C_m']:.1f} Hz"
    )
    ax_f.axhline(
        ls["at_C_a"], color="k", lw=0.7, ls="--", label=f"linear, C_a: {ls['at_C_a']:.1f} Hz"
    )
    ax_f.set_xlabel("t (ms)")
    ax_f.set_ylabel("soft-axis frequency (Hz)")
    ax_f.set_title("zero-crossing frequency of the motion along the soft axis", fontsize=8)
    ax_f.legend(fontsize=7, loc="upper right")
    pc.save_figure(fig, path)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="0.3 s records (smoke test)")
    parser.add_argument("--out-dir", default=None, help="default experiments/out/paper000")
    args = parser.parse_args()
    main(quick=args.quick, out_dir=args.out_dir)
