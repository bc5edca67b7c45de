"""Paper 000, Fig. 10: an impulse in rod 1 → the pole's spiral in the x–y plane.

Usage: python -m experiments.paper000_impulse [--quick] [--out-dir DIR]

Simulates the shipped prototype (data/prototype.toml, unchanged) under jaxhex's default
drive impulse (half-sine, 10 µm, 0.5 ms, rod 1) for 1 s (`--quick`: 0.2 s) and measures
what the paper reports about Fig. 10 (definitions in `paper000_common.py`): the
bounding ellipse, its axis ratio and orientation against the principal stiffness axes,
the ratio of peak velocities along the stiff and soft axes, and the loop frequency
against the rods' first modal frequency. The same measures for an impulse in each rod
1…6; the paper's printed structural model (docs/model.md, printed variant) under the same impulse; a
platform-mass scan (can any platform mass put the loops at the rod frequency?); and a
scan of the base shape (`base_stretch`). Writes `impulse.json`, `impulse.png` and
`impulse_rods.png` to the output directory (default experiments/out/paper000).
"""

from __future__ import annotations

import argparse
import copy
import time
import tomllib
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import jaxhex
from experiments import headline
from experiments import paper000_common as pc

AMPLITUDE = 10e-6  # m: jaxhex's default impulse amplitude (the CLI's)
PULSE = 0.5e-3  # s: half-sine duration, the same default
# Base-joint ellipse factors (x, y) to try; the prototype's is (1.12, 0.90).
BASE_STRETCH_SCAN = ((1.0, 1.0), (0.9, 1.12), (1.0, 0.9), (1.12, 1.0), (0.8, 1.0))


def _simulate(model, rod, ts):
    exc = jaxhex.Excitation(drive=jaxhex.impulse(rod=rod, amplitude=AMPLITUDE, duration=PULSE))
    traj = jaxhex.simulate(model, exc, ts, outputs=("state",))
    return np.asarray(traj.X), np.asarray(traj.state.platform.velocity)


def measure(ts, X, V, axes) -> dict:
    """The Fig. 10 measures of one trajectory against in-plane axes (`inplane_stiffness`)."""
    xy = X[:, :2]
    box = pc.enclosing_ellipse(xy)
    cov = pc.covariance_ellipse(xy)
    v_soft, v_stiff = pc.peak_along(V, axes["soft"]), pc.peak_along(V, axes["stiff"])
    late = V[np.asarray(ts) >= 0.1]
    return {
        "enclosing_ellipse": {
            "semi_axes_m": box["semi_axes"],
            "ratio": box["ratio"],
            "major_direction_deg": pc.direction_deg(box["major"]),
            "major_angle_to_soft_axis_deg": pc.line_angle(box["major"], axes["soft"]),
        },
        "covariance_ellipse": {
            "semi_axes_m": cov["semi_axes"],
            "ratio": cov["ratio"],
            "major_direction_deg": pc.direction_deg(cov["major"]),
            "major_angle_to_soft_axis_deg": pc.line_angle(cov["major"], axes["soft"]),
        },
        "peak_velocity_soft_m_s": v_soft,
        "peak_velocity_stiff_m_s": v_stiff,
        "velocity_ratio_stiff_over_soft": v_stiff / v_soft,
        # The same after the fast components (rod modes, 40–90 Hz platform modes) faded.
        "velocity_ratio_after_0.1s": pc.peak_along(late, axes["stiff"])
        / pc.peak_along(late, axes["soft"]),
        "loop": pc.loop_frequency(ts, xy),
        # Fading spiral: open loops (minor/major per loop ≥ 0.2), decaying envelope.
        "spiral": _spiral(ts, xy, box),
    }


def _spiral(ts, xy, box) -> dict:
    loop = pc.loop_frequency(ts, xy)
    sp = pc.spiral_measures(ts, xy, box["centre"], 1.0 / loop["f"])
    return {k: v for k, v in sp.items() if k not in ("t_s", "openness", "peak_radius_m")}


def _plot(path, ts, X, axes, result, rod_f1):
    plt = pc.matplotlib_pyplot()
    um = 1e6
    fig = plt.figure(figsize=(11, 5), constrained_layout=True)
    grid = fig.add_gridspec(2, 2, width_ratios=[1.0, 1.25])
    ax = fig.add_subplot(grid[:, 0])
    ax.plot(X[:, 0] * um, X[:, 1] * um, lw=0.5, color="tab:blue")
    box = pc.enclosing_ellipse(X[:, :2])
    e = pc.ellipse_points(box["centre"], box["semi_axes"], box["major"]) * um
    ax.plot(e[:, 0], e[:, 1], color="tab:red", lw=1.2, label="minimum-area enclosing ellipse")
    cov = pc.covariance_ellipse(X[:, :2])
    e = pc.ellipse_points(X[:, :2].mean(0), cov["semi_axes"], cov["major"]) * um
    ax.plot(e[:, 0], e[:, 1], ":", color="tab:red", lw=1.2, label="covariance ellipse (2σ)")
    r = np.max(np.abs(X[:, :2])) * um * 1.15
    for key, style in (("soft", "--"), ("stiff", "-.")):
        v = axes[key]
        ax.plot(
            [-r * v[0], r * v[0]],
            [-r * v[1], r * v[1]],
            style,
            color="k",
            lw=0.8,
            label=f"{key} stiffness axis",
        )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (µm)")
    ax.set_ylabel("y (µm)")
    m = result["rod1"]
    ax.set_title(
        f"impulse in rod 1: ratio {m['enclosing_ellipse']['ratio']:.2f}, "
        f"major {m['enclosing_ellipse']['major_angle_to_soft_axis_deg']:.0f}° from soft axis",
        fontsize=9,
    )
    ax.legend(fontsize=7, loc="lower right")
    ax_t = fig.add_subplot(grid[0, 1])
    for k, v in (("soft", axes["soft"]), ("stiff", axes["stiff"])):
        ax_t.plot(ts * 1e3, X[:, :2] @ v * um, lw=0.7, label=f"along {k} axis")
    ax_t.set_ylabel("displacement (µm)")
    ax_t.set_xlabel("t (ms)")
    ax_t.set_title("pole displacement along the principal stiffness axes (µm)", fontsize=9)
    ax_t.legend(fontsize=7, loc="upper right")
    ax_f = fig.add_subplot(grid[1, 1])
    z = (X[:, 0] - X[:, 0].mean()) + 1j * (X[:, 1] - X[:, 1].mean())
    n = z.size
    spec = np.abs(np.fft.fft(z * np.hanning(n), 8 * n))
    f = np.fft.fftfreq(8 * n, ts[1] - ts[0])
    o = np.argsort(f)
    ax_f.semilogy(f[o], np.maximum(spec[o] / spec.max(), 1e-9), lw=0.7, color="tab:blue")
    ax_f.axvline(
        m["loop"]["f"] * m["loop"]["sense"],
        color="tab:red",
        lw=0.8,
        ls="--",
        label=f"loop frequency {m['loop']['f']:.1f} Hz",
    )
    for s in (-1, 1):
        ax_f.axvline(
            s * rod_f1,
            color="k",
            lw=0.8,
            ls=":",
            label="rod 1 first mode (fixed–fixed)" if s > 0 else None,
        )
    ax_f.set_xlim(-1.3 * rod_f1, 1.3 * rod_f1)
    ax_f.set_xlabel("frequency of x + iy (Hz; > 0 counter-clockwise)")
    ax_f.set_ylabel("|spectrum| / max (1)")
    ax_f.legend(fontsize=7, loc="upper right")
    pc.save_figure(fig, path)


def _plot_rods(path, runs, axes):
    plt = pc.matplotlib_pyplot()
    fig, axs = plt.subplots(2, 3, figsize=(10, 6.5), constrained_layout=True)
    um = 1e6
    for (rod, X, res), ax in zip(runs, axs.ravel()):
        ax.plot(X[:, 0] * um, X[:, 1] * um, lw=0.4)
        box = pc.enclosing_ellipse(X[:, :2])
        e = pc.ellipse_points(box["centre"], box["semi_axes"], box["major"]) * um
        ax.plot(e[:, 0], e[:, 1], color="tab:red", lw=1.0)
        r = np.max(np.abs(X[:, :2])) * um
        v = axes["soft"]
        ax.plot([-r * v[0], r * v[0]], [-r * v[1], r * v[1]], "--", color="k", lw=0.7)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (µm)", fontsize=8)
        ax.set_ylabel("y (µm)", fontsize=8)
        ax.set_title(
            f"rod {rod}: ratio {res['enclosing_ellipse']['ratio']:.2f}, "
            f"{res['enclosing_ellipse']['major_angle_to_soft_axis_deg']:.0f}° to soft, "
            f"v ratio {res['velocity_ratio_stiff_over_soft']:.2f}",
            fontsize=8,
        )
        ax.tick_params(labelsize=7)
    fig.suptitle(
        "pole trajectory in the x–y plane (µm) after an impulse in each rod\n"
        "red: minimum-area enclosing ellipse; dashed: soft stiffness axis; ratio: its axis "
        "ratio; v ratio: velocity along the stiff / the soft axis",
        fontsize=9,
    )
    pc.save_figure(fig, path, dpi=90)


def main(quick: bool = False, out_dir=None) -> dict:
    """Run the Fig. 10 study; write `impulse.json` and the PNGs; return the JSON dict."""
    start = time.perf_counter()
    out = Path(out_dir) if out_dir is not None else pc.DEFAULT_OUT
    duration, dt = (0.2, 1e-4) if quick else (1.0, 5e-5)
    ts = jnp.linspace(0.0, duration, int(round(duration / dt)) + 1)
    t_np = np.asarray(ts)

    model = jaxhex.load_prototype()
    axes = pc.inplane_stiffness(model)
    modes = pc.linear_modes(model)
    lateral = pc.lateral_modes(modes)
    rod = pc.rod_first_frequency(model)
    rod1_f1 = rod["fixed_fixed_hz"][0]
    print(
        f"prototype: in-plane stiffness soft {axes['k_soft']:.4g} N/m along "
        f"{pc.direction_deg(axes['soft']):.1f}°, stiff {axes['k_stiff']:.4g} N/m; lateral modes "
        f"{lateral[0]['f']:.2f}, {lateral[1]['f']:.2f} Hz; rod 1 first mode {rod1_f1:.1f} Hz",
        flush=True,
    )

    runs = []
    for k in range(1, 7):
        X, V = _simulate(model, k, ts)
        runs.append((k, X, measure(t_np, X, V, axes)))
        print(f"  impulse in rod {k}: {time.perf_counter() - start:.1f} s", flush=True)
    _, X1, res1 = runs[0]
    rod_band = pc.band_peak(t_np, X1[:, :2], 0.5 * rod1_f1, 1.5 * rod1_f1)

    # The paper's own structural model (eq. 8–12 as printed) under the same impulse.
    printed = model.with_options(variant="printed")
    Xp, _ = _simulate_printed(printed, ts)
    printed_res = {
        "loop": pc.loop_frequency(t_np, Xp[:, :2]),
        "rod_band": pc.band_peak(t_np, Xp[:, :2], 0.5 * rod1_f1, 1.5 * rod1_f1),
        "enclosing_ellipse_ratio": pc.enclosing_ellipse(Xp[:, :2])["ratio"],
    }
    print(f"  printed variant: {time.perf_counter() - start:.1f} s", flush=True)

    # Can any platform mass put the lowest lateral mode at the rod's first frequency?
    # Scale mass and inertia together (the same body, lighter) down to 1e-4.
    scan = []
    for s in (1.0, 0.1, 0.01, 1e-3, 1e-4):
        light = eqx.tree_at(
            lambda m: (m.platform.mass, m.platform.inertia),
            model,
            (model.platform.mass * s, model.platform.inertia * s),
        )
        f = [m["f"] for m in pc.linear_modes(light)]
        scan.append({"mass_scale": s, "mass_kg": float(model.platform.mass) * s, "lowest_hz": f[0]})

    # Does another base shape (the documented rectangular-frame stretch, varied) give
    # the paper's ellipse and velocity ratio for the rod-1 impulse? Same compiled solve.
    raw = tomllib.loads(Path(jaxhex.prototype_path()).read_text())
    stretch_scan = []
    for stretch in BASE_STRETCH_SCAN:
        data = copy.deepcopy(raw)
        data["geometry"]["base_stretch"] = list(stretch)
        other = jaxhex.config_from_dict(data)
        ax = pc.inplane_stiffness(other)
        Xs, Vs = _simulate(other, 1, ts)
        r = measure(t_np, Xs, Vs, ax)
        stretch_scan.append(
            {
                "base_stretch": list(stretch),
                "stiffness_ratio": ax["k_stiff"] / ax["k_soft"],
                "soft_direction_deg": pc.direction_deg(ax["soft"]),
                "enclosing_ratio": r["enclosing_ellipse"]["ratio"],
                "major_angle_to_soft_axis_deg": r["enclosing_ellipse"][
                    "major_angle_to_soft_axis_deg"
                ],
                "velocity_ratio_stiff_over_soft": r["velocity_ratio_stiff_over_soft"],
            }
        )
    print(f"  base-stretch scan: {time.perf_counter() - start:.1f} s", flush=True)

    lat_f = [m["f"] for m in lateral]
    result = {
        "study": "paper 000 Fig. 10: impulse in rod 1",
        "quick": quick,
        "config": str(jaxhex.prototype_path()),
        "excitation": {"rod": 1, "amplitude_m": AMPLITUDE, "duration_s": PULSE},
        "duration_s": duration,
        "dt_s": dt,
        "stiffness_axes": {
            "definition": "in-plane stiffness at the pole, z and rotations condensed out; "
            "rod C in series with hinge c_h",
            "k_soft_N_m": axes["k_soft"],
            "k_stiff_N_m": axes["k_stiff"],
            "soft_direction_deg": pc.direction_deg(axes["soft"]),
            "stiff_direction_deg": pc.direction_deg(axes["stiff"]),
            "stiffness_ratio": axes["k_stiff"] / axes["k_soft"],
            "locked_block_k_soft_N_m": axes["k_soft_locked"],
            "locked_block_k_stiff_N_m": axes["k_stiff_locked"],
            "locked_block_soft_angle_to_condensed_deg": pc.line_angle(
                axes["soft_locked"], axes["soft"]
            ),
        },
        "lateral_modes": [
            {
                "f_hz": m["f"],
                "zeta": m["zeta"],
                "direction_deg": pc.direction_deg(m["xy"]),
                "angle_to_soft_axis_deg": pc.line_angle(m["xy"], axes["soft"]),
            }
            for m in lateral
        ],
        "rod_first_frequency": rod,
        "rod1": {
            **res1,
            "loop_over_lateral_modes": [res1["loop"]["f"] / f for f in lat_f],
            "loop_over_rod_first_frequency": res1["loop"]["f"] / rod1_f1,
            "rod_band": rod_band,
        },
        "per_rod": [{"rod": k, **r} for k, _, r in runs],
        "printed_variant": printed_res,
        "platform_mass_scan": scan,
        "base_stretch_scan": stretch_scan,
        "wall_time_s": 0.0,
    }
    _plot(out / "impulse.png", t_np, X1, axes, result, rod1_f1)
    _plot_rods(out / "impulse_rods.png", runs, axes)
    result["wall_time_s"] = time.perf_counter() - start
    pc.write_json(out / "impulse.json", result)
    headline.write_result("paper000_impulse", result, quick)  # the committed numbers
    e = res1["enclosing_ellipse"]
    print(
        f"rod 1: enclosing ellipse ratio {e['ratio']:.3f}, major axis "
        f"{e['major_angle_to_soft_axis_deg']:.1f}° from the soft axis; v_stiff/v_soft "
        f"{res1['velocity_ratio_stiff_over_soft']:.3f}; loop {res1['loop']['f']:.2f} Hz "
        f"(lateral modes {lat_f[0]:.2f}, {lat_f[1]:.2f} Hz; rod first mode {rod1_f1:.1f} Hz)",
        flush=True,
    )
    print(f"wrote {out / 'impulse.json'} in {result['wall_time_s']:.1f} s", flush=True)
    return result


def _simulate_printed(model, ts):
    exc = jaxhex.Excitation(drive=jaxhex.impulse(rod=1, amplitude=AMPLITUDE, duration=PULSE))
    traj = jaxhex.simulate(model, exc, ts)
    return np.asarray(traj.X), None


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="0.2 s records (smoke test)")
    parser.add_argument("--out-dir", default=None, help="default experiments/out/paper000")
    args = parser.parse_args()
    main(quick=args.quick, out_dir=args.out_dir)
