"""Paper 001's braking recommendation: an aperiodic stop, and what the platform sees.

    python -m experiments.paper001_braking [--quick] [--out-dir out/paper001]

Paper 001 recommends braking devices at the end of the stroke and hydrostatic hinges
in the drives, which "change the nature of the piston braking process δ(t) from the
oscillating to the aperiodic or near-aperiodic" and reduce the shock loads. The case is
that of `experiments/paper001_stop.py` (the octahedron of `data/octahedron.toml`, master
drive U0U on the stop of `data/paper001_stop.toml`, coupled model with `d_1 = −δ(t)` and
the impact twist as initial state). Two scans:

1. **stop damping** — `b_e` set for damping ratios ξ from the shipped 0.05 to 10
   (underdamped, critically damped, overdamped: `jaxhex.stop_response` has each closed
   form), the impact speed `V_0` as shipped;
2. **impact speed** — `V_0` scaled by 1, 0.5, 0.2 and 0 at the shipped ξ: what a
   brake that slows the piston before it meets the stop does.

Per run: the drive (2 % settling time of `δ`, its overshoot, the largest stop force
`c_e δ + b_e δ̇` over `F_c`), and the platform (largest deviation of the pole from
eq. 5's pose `max_t |Δp − Δp_∞|`, the largest rotation deviation, the translation and
rotation settling times as in `paper001_stop` (5 % band), the hinge-U path's largest
excursion, and the pole's z content above 500 Hz — the drive's own ripple).

`main(quick=False, out_dir=None) -> dict` writes `paper001_braking.json` and
`paper001_braking.png` atomically. `--quick`: 0.2 s records and three damping ratios.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

import jaxhex
from experiments import headline
from experiments import paper000_common as pc
from experiments import paper001_stop as stop

XI = (0.05, 0.2, 0.5, 1.0, 2.0, 10.0)
XI_QUICK = (0.05, 1.0, 2.0)
V0_SCALE = (1.0, 0.5, 0.2, 0.0)
RIPPLE_HZ = 500.0  # above the platform modes (≤ 120 Hz), below the drive (1.59 kHz)


def with_damping(drive: jaxhex.StopDrive, xi: float) -> jaxhex.StopDrive:
    """The same stop with `b_e = 2 ξ sqrt(m_e c_e)`."""
    b_e = 2.0 * xi * jnp.sqrt(drive.mass * drive.c_e)
    return jaxhex.StopDrive(drive.m1, drive.m2, b_e, drive.c_e, drive.F_c, drive.V_0)


def with_speed(drive: jaxhex.StopDrive, scale: float) -> jaxhex.StopDrive:
    """The same stop met at `scale · V_0`."""
    return jaxhex.StopDrive(drive.m1, drive.m2, drive.b_e, drive.c_e, drive.F_c, drive.V_0 * scale)


def drive_measures(drive: jaxhex.StopDrive) -> dict:
    """Settling (2 % of δ_m, exact for ξ ≥ 1, envelope bound below), overshoot of δ over
    δ_m (%), largest stop force over `F_c` (dense grid over 5 settling times)."""
    t_s = float(jaxhex.stop_settling_time(drive, 0.02))
    ts = jnp.linspace(0.0, 5.0 * t_s, 20001)
    delta = jaxhex.stop_response(drive, ts)
    rate = np.gradient(np.asarray(delta), np.asarray(ts))
    K = float(drive.gain)
    force = float(drive.c_e) * np.asarray(delta) + float(drive.b_e) * rate
    return {
        "xi": float(drive.damping_ratio),
        "b_e_N_s_per_m": float(drive.b_e),
        "settling_2pct_s": t_s,
        "overshoot_pct": float(100.0 * max(0.0, np.max(np.asarray(delta)) - K) / K),
        "peak_stop_force_over_F_c": float(np.max(force) / float(drive.F_c)),
        "stop_force_at_impact_over_F_c": float(
            float(drive.b_e) * float(drive.entry_speed) / float(drive.F_c)
        ),
    }


def platform_measures(model, ts, X, final) -> dict:
    """The platform's response to one stop (see module docs)."""
    ts = np.asarray(ts)
    dev = np.asarray(X) - final[None, :]
    metrics = {
        c: stop.transient_metrics(ts, X[:, i], final[i]) for i, c in enumerate(stop.CHANNELS)
    }
    hinge = stop.hinge_displacement(model.geometry, X)
    hinge_final = stop.hinge_displacement(model.geometry, final[None, :])[0]
    z = dev[:, 2] - dev[:, 2].mean()
    spec = np.fft.rfft(z * np.hanning(z.size))
    f = np.fft.rfftfreq(z.size, ts[1] - ts[0])
    ripple = float(np.sqrt(np.sum(np.abs(spec[f > RIPPLE_HZ]) ** 2) / np.sum(np.abs(spec) ** 2)))
    return {
        "pole_max_deviation_m": float(np.max(np.linalg.norm(dev[:, :3], axis=1))),
        "rotation_max_deviation_rad": float(np.max(np.linalg.norm(dev[:, 3:], axis=1))),
        "translation_settling_s": max(metrics[c]["settling_time_s"] for c in ("x", "y", "z")),
        "rotation_settling_s": max(metrics[c]["settling_time_s"] for c in ("psi", "theta", "phi")),
        "hinge_U_max_excursion_m": float(np.max(np.linalg.norm(hinge - hinge_final, axis=1))),
        "z_content_above_500hz": ripple,
    }


def _plot(path, curves, runs, speed_runs):
    plt = pc.matplotlib_pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    ax = axes[0, 0]
    for xi, (t, delta) in curves.items():
        ax.plot(t * 1e3, delta * 1e6, lw=1, label=f"stop damping ratio {xi:g}")
    ax.set(xlabel="time after impact (ms)", ylabel="stop deformation δ (µm)")
    ax.set_title("master drive on the stop", fontsize=9)
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    for xi, r in runs.items():
        ax.plot(r["ts"], r["dev_norm"] * 1e6, lw=0.8, label=f"stop damping ratio {xi:g}")
    ax.set(xlabel="time after impact (s)", ylabel="pole distance from its final pose (µm)")
    ax.set_title("platform: pole deviation from eq. 5's pose", fontsize=9)
    ax.legend(fontsize=7)
    ax = axes[1, 0]
    xs = list(runs)
    pole = [runs[x]["measures"]["pole_max_deviation_m"] * 1e6 for x in xs]
    settle = [runs[x]["measures"]["translation_settling_s"] for x in xs]
    (line1,) = ax.semilogx(xs, pole, "o-", color="tab:blue", label="largest pole deviation")
    ax.set(xlabel="stop damping ratio ξ", ylabel="largest pole deviation (µm)")
    ax2 = ax.twinx()
    (line2,) = ax2.semilogx(
        xs, settle, "s--", color="tab:red", label="translation settling time (5 % band)"
    )
    ax2.set_ylabel("translation settling time (s)")
    ax.set_ylim(0.0, 1.2 * max(pole))
    ax2.set_ylim(0.0, 1.2 * max(settle))
    ax.set_title("what the stop damping changes on the platform", fontsize=9)
    ax.legend(handles=[line1, line2], fontsize=7, loc="lower left")
    ax = axes[1, 1]
    for s, r in speed_runs.items():
        ax.plot(r["ts"], r["dev_norm"] * 1e6, lw=0.8, label=f"impact speed × {s:g}")
    ax.set(xlabel="time after impact (s)", ylabel="pole distance from its final pose (µm)")
    ax.set_title("platform: slower impact at the shipped stop damping", fontsize=9)
    ax.legend(fontsize=7)
    pc.save_figure(fig, path, dpi=90)


def main(quick: bool = False, out_dir=None) -> dict:
    """Run both scans; write `paper001_braking.json` and `.png`; return the numbers."""
    t0 = time.perf_counter()
    out = Path("out/paper001" if out_dir is None else out_dir)
    model = jaxhex.load_config(stop.OCTAHEDRON)
    drive = stop.load_stop(stop.STOP)
    final = stop.static_pose(model, float(drive.gain))["eq5"]
    duration = 0.2 if quick else 1.0
    ts = jnp.linspace(0.0, duration, int(round(duration / 2.5e-4)) + 1)

    def run(d):
        X = np.asarray(stop.coupled_run(model, d, ts).X)
        return {
            "ts": np.asarray(ts),
            "dev_norm": np.linalg.norm(X[:, :3] - final[None, :3], axis=1),
            "measures": platform_measures(model, ts, X, final),
        }

    runs, curves, rows = {}, {}, []
    for xi in XI_QUICK if quick else XI:
        d = with_damping(drive, xi)
        dm = drive_measures(d)
        t = np.linspace(0.0, 0.012, 1201)
        curves[xi] = (t, np.asarray(jaxhex.stop_response(d, t)))
        runs[xi] = run(d)
        rows.append({**dm, **runs[xi]["measures"]})
        print(
            f"[paper001_braking {time.perf_counter() - t0:6.1f} s] ξ = {xi:g}: drive settles "
            f"{dm['settling_2pct_s'] * 1e3:.2f} ms, peak stop force "
            f"{dm['peak_stop_force_over_F_c']:.2f} F_c; pole deviation "
            f"{runs[xi]['measures']['pole_max_deviation_m'] * 1e6:.2f} µm, translation settles "
            f"{runs[xi]['measures']['translation_settling_s']:.3f} s",
            flush=True,
        )
    speed_runs, speed_rows = {}, []
    for s in V0_SCALE[:2] if quick else V0_SCALE:
        d = with_speed(drive, s)
        speed_runs[s] = run(d)
        speed_rows.append({"V_0_scale": s, **drive_measures(d), **speed_runs[s]["measures"]})
        print(
            f"[paper001_braking {time.perf_counter() - t0:6.1f} s] V_0 × {s:g}: pole deviation "
            f"{speed_runs[s]['measures']['pole_max_deviation_m'] * 1e6:.2f} µm",
            flush=True,
        )
    base = rows[0]
    result = {
        "quick": quick,
        "duration_s": duration,
        "definitions": {
            "settling_2pct_s": "drive: last time |delta - delta_m| > 2 % delta_m (exact for "
            "xi >= 1; envelope bound for xi < 1)",
            "pole_max_deviation_m": "max_t |p(t) - p_eq5|",
            "translation_settling_s": "max over x, y, z of the 5 % band settling time "
            "(paper001_stop)",
            "z_content_above_500hz": "RMS share of the z deviation spectrum above 500 Hz",
        },
        "config": {"octahedron": str(stop.OCTAHEDRON.name), "stop": str(stop.STOP.name)},
        "damping_scan": rows,
        "speed_scan": speed_rows,
        "relative_to_shipped": [
            {
                "xi": r["xi"],
                "pole_max_deviation": r["pole_max_deviation_m"] / base["pole_max_deviation_m"],
                "translation_settling": r["translation_settling_s"]
                / base["translation_settling_s"],
                "rotation_settling": r["rotation_settling_s"] / base["rotation_settling_s"],
            }
            for r in rows
        ],
    }
    _plot(out / "paper001_braking.png", curves, runs, speed_runs)
    result["wall_time_s"] = time.perf_counter() - t0
    path = pc.write_json(out / "paper001_braking.json", result)
    headline.write_result("paper001_braking", result, quick)  # the committed numbers
    print(f"[paper001_braking {result['wall_time_s']:6.1f} s] wrote {path}", flush=True)
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short records (smoke test)")
    parser.add_argument("--out-dir", default=None, help="output directory (default out/paper001)")
    args = parser.parse_args()
    main(quick=args.quick, out_dir=args.out_dir)
