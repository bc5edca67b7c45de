"""Paper 000, Fig. 11: sequential packet impulses in rods 1…6 → the pole's trajectory.

Usage: python -m experiments.paper000_packets [--quick] [--out-dir DIR]

Simulates the shipped prototype (data/prototype.toml, unchanged) under jaxhex's default
packet (half-sine pulses of 10 µm, 0.5 ms, in rods 1…6, 20 ms apart) for 1 s
(`--quick`: 0.4 s) and measures what the paper reports about Fig. 11:

- **kinks** at the impulse instants: the change of the in-plane velocity (magnitude
  `|Δv|` and turn of direction) across each pulse, against the same over an equally
  long window half-way between pulses;
- the **near-circular region**: the minimum-area enclosing ellipse (and covariance
  ellipse) of the trajectory while the packet acts, `[0, t_6 + τ + spacing]`, against
  the single impulse of Fig. 10 over the same window;
- the **fading elliptic spiral** after it (the paper's point 7 on): its ellipse, and
  the decay time of the radius envelope against the lateral modes' `1/(ζω)`;
- the packet-phase and fading-phase ellipse ratios for other pulse spacings.

Writes `packets.json` and `packets.png` to the output directory (default
experiments/out/paper000).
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

AMPLITUDE = 10e-6  # m: jaxhex's default packet amplitude (the CLI's)
PULSE = 0.5e-3  # s
SPACING = 20e-3  # s
RODS = (1, 2, 3, 4, 5, 6)
OUTPUTS = ("state",)  # the same outputs in every solve: one compile
SCAN_SPACINGS = (5e-3, 10e-3, 15e-3, 25e-3, 30e-3, 40e-3)  # s, besides the default 20 ms


def _turn_deg(v_before, v_after) -> float:
    """Angle (deg, 0…180) between two in-plane velocity vectors."""
    c = float(v_before @ v_after) / (np.linalg.norm(v_before) * np.linalg.norm(v_after))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def kinks(ts, V, starts, pulse, spacing) -> list[dict]:
    """The in-plane velocity across each pulse `[t_j − g, t_j + τ + g]` (g: one output
    step): the change `|Δv|` (m/s) and the turn of its direction (deg), and the same over
    an equally long window at `t_j + spacing/2` (a control on the smooth spiral)."""
    dt = ts[1] - ts[0]
    out = []
    for j, t_j in enumerate(starts):

        def change(t0, t1):
            i0, i1 = int(np.searchsorted(ts, t0)), int(np.searchsorted(ts, t1))
            a, b = V[i0, :2], V[i1, :2]
            # At t = 0 the platform is at rest: no direction before the first pulse.
            turn = _turn_deg(a, b) if np.linalg.norm(a) > 0 else None
            return float(np.linalg.norm(b - a)), turn

        dv, turn = change(max(t_j - dt, ts[0]), t_j + pulse + dt)
        mid = t_j + 0.5 * spacing
        dv_c, turn_c = change(mid - dt, mid + pulse + dt)
        out.append(
            {
                "rod": RODS[j],
                "t_s": float(t_j),
                "dv_m_s": dv,
                "turn_deg": turn,
                "control_dv_m_s": dv_c,
                "control_turn_deg": turn_c,
                "dv_over_control": dv / dv_c,
            }
        )
    return out


def envelope_decay(ts, xy, t0, window) -> dict:
    """Decay of the radius envelope after `t0`: the peak radius in consecutive windows,
    fitted by `r ∝ exp(−t/τ)` (least squares on log r). Returns τ (s) and the peaks."""
    r = np.linalg.norm(xy, axis=1)
    edges = np.arange(t0, ts[-1] - window + 1e-12, window)
    t_mid, peak = [], []
    for a in edges:
        s = (ts >= a) & (ts < a + window)
        t_mid.append(a + 0.5 * window)
        peak.append(float(r[s].max()))
    if len(peak) < 3:
        raise ValueError(
            f"envelope_decay: need at least 3 windows of {window:.3g} s after t = {t0:.3g} s, "
            f"the record ends at {ts[-1]:.3g} s"
        )
    slope, _ = np.polyfit(t_mid, np.log(peak), 1)
    return {"tau_s": float(-1.0 / slope), "window_s": window, "t_s": t_mid, "peak_radius_m": peak}


def main(quick: bool = False, out_dir=None) -> dict:
    """Run the Fig. 11 study; write `packets.json` and `packets.png`; return the dict."""
    start = time.perf_counter()
    out = Path(out_dir) if out_dir is not None else pc.DEFAULT_OUT
    duration, dt = (0.4, 1e-4) if quick else (1.0, 5e-5)
    ts = jnp.linspace(0.0, duration, int(round(duration / dt)) + 1)
    t_np = np.asarray(ts)

    model = jaxhex.load_prototype()
    axes = pc.inplane_stiffness(model)
    lateral = pc.lateral_modes(pc.linear_modes(model))

    exc = jaxhex.Excitation(drive=jaxhex.packet(AMPLITUDE, PULSE, SPACING, rods=RODS))
    traj = jaxhex.simulate(model, exc, ts, outputs=OUTPUTS)
    X, V = np.asarray(traj.X), np.asarray(traj.state.platform.velocity)
    print(f"  packet simulated: {time.perf_counter() - start:.1f} s", flush=True)
    single = jaxhex.Excitation(drive=jaxhex.impulse(rod=1, amplitude=AMPLITUDE, duration=PULSE))
    X1 = np.asarray(jaxhex.simulate(model, single, ts, outputs=OUTPUTS).X)
    print(f"  single impulse simulated: {time.perf_counter() - start:.1f} s", flush=True)

    starts = [j * SPACING for j in range(len(RODS))]
    t_split = starts[-1] + PULSE + SPACING  # the paper's point 7
    during, after = t_np <= t_split, t_np > t_split

    def ellipses(xy):
        box, cov = pc.enclosing_ellipse(xy), pc.covariance_ellipse(xy)
        return {
            "enclosing_ratio": box["ratio"],
            "enclosing_semi_axes_m": box["semi_axes"],
            "enclosing_major_angle_to_soft_axis_deg": pc.line_angle(box["major"], axes["soft"]),
            "covariance_ratio": cov["ratio"],
            "covariance_major_angle_to_soft_axis_deg": pc.line_angle(cov["major"], axes["soft"]),
        }

    # The spacing is an excitation choice, not a prototype parameter: scan it to see
    # which spacings leave a near-circular packet region (same compiled solve).
    scan = []
    for spacing in SCAN_SPACINGS:
        t_end = 5 * spacing + PULSE + spacing
        if t_end >= 0.8 * duration:
            continue
        e = jaxhex.Excitation(drive=jaxhex.packet(AMPLITUDE, PULSE, spacing, rods=RODS))
        Xs = np.asarray(jaxhex.simulate(model, e, ts, outputs=OUTPUTS).X)
        part = t_np <= t_end
        scan.append(
            {
                "spacing_s": spacing,
                "packet_phase_enclosing_ratio": pc.enclosing_ellipse(Xs[part, :2])["ratio"],
                "fading_phase_enclosing_ratio": pc.enclosing_ellipse(Xs[~part, :2])["ratio"],
            }
        )
    print(f"  spacing scan: {time.perf_counter() - start:.1f} s", flush=True)

    k = kinks(t_np, V, starts, PULSE, SPACING)
    # Decay windows of one period of the slower lateral mode: the envelope, not the cycle.
    window = 1.0 / lateral[0]["f"]
    decay = envelope_decay(t_np, X[:, :2], t_split, window)
    modal_tau = [1.0 / (2 * np.pi * m["f"] * m["zeta"]) for m in lateral]
    result = {
        "study": "paper 000 Fig. 11: sequential packet impulses in rods 1…6",
        "quick": quick,
        "config": str(jaxhex.prototype_path()),
        "excitation": {
            "rods": list(RODS),
            "amplitude_m": AMPLITUDE,
            "duration_s": PULSE,
            "spacing_s": SPACING,
        },
        "duration_s": duration,
        "dt_s": dt,
        "kinks": k,
        "kink_dv_over_control_median": float(np.median([e["dv_over_control"] for e in k])),
        "kink_turn_median_deg": float(np.median([e["turn_deg"] for e in k[1:]])),
        "control_turn_median_deg": float(np.median([e["control_turn_deg"] for e in k[1:]])),
        "packet_phase_end_s": t_split,
        "packet_phase": ellipses(X[during, :2]),
        "single_impulse_same_window": ellipses(X1[during, :2]),
        "fading_phase": {
            **ellipses(X[after, :2]),
            "decay": decay,
            "spiral": {
                k: v
                for k, v in pc.spiral_measures(
                    t_np[after],
                    X[after, :2],
                    pc.enclosing_ellipse(X[after, :2])["centre"],
                    1.0 / lateral[0]["f"],
                ).items()
                if k not in ("t_s", "openness", "peak_radius_m")
            },
        },
        "lateral_modes_tau_s": modal_tau,
        "lateral_modes_hz": [m["f"] for m in lateral],
        "spacing_scan": scan,
        "wall_time_s": 0.0,
    }
    _plot(out / "packets.png", t_np, X, starts, t_split, axes, result)
    result["wall_time_s"] = time.perf_counter() - start
    pc.write_json(out / "packets.json", result)
    headline.write_result("paper000_packets", result, quick)  # the committed numbers
    p, f = result["packet_phase"], result["fading_phase"]
    print(
        f"kinks: |Δv| across a pulse / between pulses, median "
        f"{result['kink_dv_over_control_median']:.1f}; median turn "
        f"{result['kink_turn_median_deg']:.1f}° at the pulses vs "
        f"{result['control_turn_median_deg']:.1f}° between them; packet phase ellipse ratio "
        f"{p['enclosing_ratio']:.3f} (single impulse "
        f"{result['single_impulse_same_window']['enclosing_ratio']:.3f}); "
        f"fading phase ratio {f['enclosing_ratio']:.3f}, envelope τ = {decay['tau_s']:.3f} s "
        f"(lateral modes 1/(ζω) = {modal_tau[0]:.3f}, {modal_tau[1]:.3f} s)",
        flush=True,
    )
    print(f"wrote {out / 'packets.json'} in {result['wall_time_s']:.1f} s", flush=True)
    return result


def _plot(path, ts, X, starts, t_split, axes, result):
    plt = pc.matplotlib_pyplot()
    um = 1e6
    fig = plt.figure(figsize=(11, 5), constrained_layout=True)
    grid = fig.add_gridspec(2, 2, width_ratios=[1.0, 1.25])
    ax = fig.add_subplot(grid[:, 0])
    during = ts <= t_split
    ax.plot(
        X[during, 0] * um,
        X[during, 1] * um,
        lw=0.6,
        color="tab:orange",
        label="packet phase (kinks 1…6)",
    )
    ax.plot(
        X[~during, 0] * um,
        X[~during, 1] * um,
        lw=0.5,
        color="tab:blue",
        label="fading spiral (from point 7)",
    )
    for j, t_j in enumerate(starts):
        i = int(np.searchsorted(ts, t_j + 0.5e-3))
        ax.plot(X[i, 0] * um, X[i, 1] * um, "o", ms=4, color="k")
        ax.annotate(
            str(j + 1),
            (X[i, 0] * um, X[i, 1] * um),
            fontsize=8,
            xytext=(3, 3),
            textcoords="offset points",
        )
    i7 = int(np.searchsorted(ts, t_split))
    ax.plot(X[i7, 0] * um, X[i7, 1] * um, "s", ms=4, color="tab:red")
    ax.annotate(
        "7",
        (X[i7, 0] * um, X[i7, 1] * um),
        fontsize=8,
        color="tab:red",
        xytext=(3, 3),
        textcoords="offset points",
    )
    for part, colour in ((during, "tab:orange"), (~during, "tab:blue")):
        box = pc.enclosing_ellipse(X[part, :2])
        e = pc.ellipse_points(box["centre"], box["semi_axes"], box["major"]) * um
        ax.plot(e[:, 0], e[:, 1], "--", color=colour, lw=1.0)
    r = np.max(np.abs(X[:, :2])) * um * 1.1
    v = axes["soft"]
    ax.plot(
        [-r * v[0], r * v[0]],
        [-r * v[1], r * v[1]],
        ":",
        color="k",
        lw=0.8,
        label="soft stiffness axis",
    )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (µm)")
    ax.set_ylabel("y (µm)")
    ax.set_title(
        f"packet: ellipse ratio {result['packet_phase']['enclosing_ratio']:.2f} during, "
        f"{result['fading_phase']['enclosing_ratio']:.2f} after",
        fontsize=9,
    )
    ax.legend(fontsize=7, loc="lower right")
    ax_t = fig.add_subplot(grid[0, 1])
    ax_t.plot(ts * 1e3, X[:, 0] * um, lw=0.6, label="x")
    ax_t.plot(ts * 1e3, X[:, 1] * um, lw=0.6, label="y")
    for t_j in starts:
        ax_t.axvline(t_j * 1e3, color="k", lw=0.5, ls=":")
    ax_t.axvline(t_split * 1e3, color="tab:red", lw=0.8, ls="--")
    ax_t.set_ylabel("displacement (µm)")
    ax_t.legend(fontsize=7, loc="upper right")
    ax_r = fig.add_subplot(grid[1, 1], sharex=ax_t)
    d = result["fading_phase"]["decay"]
    ax_r.semilogy(
        ts * 1e3,
        np.maximum(np.linalg.norm(X[:, :2], axis=1) * um, 1e-6),
        lw=0.5,
        color="grey",
        label="radius",
    )
    ax_r.semilogy(
        np.asarray(d["t_s"]) * 1e3,
        np.asarray(d["peak_radius_m"]) * um,
        "o-",
        ms=3,
        color="tab:blue",
        label=f"envelope, τ = {d['tau_s'] * 1e3:.0f} ms",
    )
    ax_r.set_xlabel("t (ms)")
    ax_r.set_ylabel("radius (µm)")
    ax_r.legend(fontsize=7, loc="upper right")
    pc.save_figure(fig, path)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="0.4 s records (smoke test)")
    parser.add_argument("--out-dir", default=None, help="default experiments/out/paper000")
    args = parser.parse_args()
    main(quick=args.quick, out_dir=args.out_dir)
