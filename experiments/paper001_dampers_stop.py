"""Paper 001's inertial dampers on paper 001's own case: the master drive meeting its stop.

Usage: python -m experiments.paper001_dampers_stop [--quick] [--out-dir out/modelext]

`paper001_dampers.py` puts the four recommended layouts on the prototype under a rod
impulse; this script puts them where paper 001 recommends them, on the positioning of
the octahedron (`data/octahedron.toml`) when its master drive U₀U meets the stop of
`data/paper001_stop.toml` (`paper001_stop.coupled_run`: drive `d = −δ(t)`, the impact
twist as the initial state). The dampers are laid out and tuned as in
`paper001_dampers` (total mass 5 % of the platform's, Den Hartog on the least damped
platform mode with each layout's modal mass ratio); at the impact each damper mass moves
with its attachment point (`v + ω × r`), springs relaxed.

Measures against eq. 5's final pose `X_∞` (`paper001_stop.static_pose`): the largest
translation `max |Δp − Δp_∞|` (µm) and rotation (µrad) deviation, and the settling
times — the last time the deviation norm exceeds 5 % of the no-damper case's largest.

Writes `paper001_dampers_stop.json` and `.png` under `--out-dir` and the numbers to
`experiments/results/paper001_dampers_stop.json` (full run only). `--quick`: 0.2 s.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

import jaxhex
from experiments import headline
from experiments import paper001_dampers as dampers
from experiments import paper001_stop as stop

ROOT = Path(__file__).resolve().parents[1]


def damped_initial_state(damped: jaxhex.DampedHexapod, model, twist0):
    """The coupled run's impact state, each damper mass moving with its attachment."""
    hexapod = stop.coupled_initial_state(model, twist0)
    rates = jnp.stack([jaxhex.attachment_matrix(r) @ twist0 for r in np.asarray(damped.position)])
    rest = damped.rest_state()
    return type(rest)(hexapod, type(rest.dampers)(rest.dampers.displacement, rates))


def run(damped, model, drive, ts):
    twist0 = stop.impact_twist(model.geometry, drive.V_0)
    excitation = jaxhex.Excitation(drive=stop.StopSignal(drive, stop.master_mask()))
    y0 = damped_initial_state(damped, model, twist0)
    traj = jaxhex.simulate(damped, excitation, ts, y0=y0, max_steps=400_000)
    return np.asarray(traj.X)


def _plot(path, ts, curves):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 3.8), dpi=90)
    for name, dev in curves.items():
        ax.plot(ts, np.linalg.norm(dev[:, :3], axis=1) * 1e6, lw=0.8, label=name)
    ax.set(xlabel="t (s)", ylabel="|Δp − Δp_∞| (µm)")
    ax.set_title("master drive on the stop (octahedron): pole deviation, dampers", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    jaxhex.save_figure(fig, path)


def main(quick: bool = False, out_dir=None) -> dict:
    """Run the four layouts and no damper on the stop case; write JSON and PNG."""
    t0 = time.perf_counter()
    out = Path(out_dir) if out_dir is not None else ROOT / "out" / "modelext"
    model = jaxhex.load_config(stop.OCTAHEDRON)
    drive = stop.load_stop(stop.STOP)
    final = np.asarray(stop.static_pose(model, float(drive.gain))["eq5"])
    duration, dt = (0.2, 2.5e-4) if quick else (1.5, 2.5e-4)
    ts = jnp.linspace(0.0, duration, int(round(duration / dt)) + 1)
    omega1, zeta1, phi, _ = dampers.dominant_mode(model)
    phi_x = phi[:6]
    m_total = dampers.MASS_RATIO * float(model.platform.mass)
    print(f"dominant mode {omega1 / 2 / np.pi:.2f} Hz, ζ = {zeta1:.4f}", flush=True)
    layouts = {"no damper": ([], [], [], [])}
    for name, positions in dampers.configurations(model, phi_x).items():
        masses = [m_total / len(positions)] * len(positions)
        mu = dampers.modal_mass_ratio(positions, masses, phi_x)
        f, xi = (float(v) for v in jaxhex.den_hartog(mu))
        k = [m * (f * omega1) ** 2 for m in masses]
        c = [2 * xi * m * omega1 for m in masses]
        layouts[name] = (positions, masses, k, c)
    rows, curves, ref = {}, {}, None
    for name, (positions, masses, k, c) in layouts.items():
        dev = run(dampers.padded(model, positions, masses, k, c), model, drive, ts) - final
        curves[name] = dev
        if ref is None:  # the no-damper case sets the settling band
            ref = (
                np.linalg.norm(dev[:, :3], axis=1).max(),
                np.linalg.norm(dev[:, 3:], axis=1).max(),
            )
        rows[name] = dampers.measures(np.asarray(ts), dev, ref) | {
            "mu": dampers.modal_mass_ratio(positions, masses, phi_x) if positions else 0.0
        }
        print(f"{name:>24}: {rows[name]}", flush=True)
    base = rows["no damper"]
    for row in rows.values():
        row["settling_translation_over_none"] = row["settling_translation_s"] / max(
            base["settling_translation_s"], 1e-12
        )
        row["peak_translation_over_none"] = row["peak_translation_um"] / base["peak_translation_um"]
    result = {
        "study": "paper 001's dampers on its stop-positioning case (octahedron)",
        "quick": quick,
        "duration_s": duration,
        "mass_ratio_total": dampers.MASS_RATIO,
        "dominant_mode": {"frequency_hz": omega1 / (2 * np.pi), "zeta": zeta1},
        "settling_band": dampers.SETTLE,
        "configurations": rows,
        "wall_time_s": time.perf_counter() - t0,
    }
    out.mkdir(parents=True, exist_ok=True)
    jaxhex.write_json(out / "paper001_dampers_stop.json", result)
    headline.write_result("paper001_dampers_stop", result, quick)  # the committed numbers
    _plot(out / "paper001_dampers_stop.png", np.asarray(ts), curves)
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="0.2 s records")
    parser.add_argument("--out-dir", default=None)
    args = parser.parse_args()
    main(quick=args.quick, out_dir=args.out_dir)
