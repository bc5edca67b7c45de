"""The rods' transverse vibration: what bending does to Fig. 10 and to identification.

    python -m experiments.paper000_bending [--quick] [--out-dir DIR]

Paper 000's first conclusion asks for the rods' longitudinal and transverse vibrations.
`jaxhex.BendingRodModel` adds the pinned–pinned bending of each rod in the two planes
normal to it (ends following the joints sideways, the reaction entering the platform).
Three models of each robot are compared:

- **axial** — the consistent model as shipped (rods have no lateral inertia);
- **rigid rods** — the bending variant with `E_b I_b` × 100 (first bending mode near
  4 kHz, no flexibility left at the platform's frequencies: what remains is each rod's
  lateral inertia, `m_r/3` at its top for a rod pinned at its base);
- **bending** — the bending variant with the Ø30×3.5 mm steel tube's
  `E_b I_b = 5.5·10³ N·m²`, two modes per plane (first at 384–416 Hz on the prototype).

Each runs the Fig. 10 impulse (rod 1, 10 µm, 0.5 ms): the pulse phase (first 1 ms) with
`jaxhex.simulate`, the rest exactly (the models are linear: `x_{n+1} = e^{A h} x_n`, `A`
the Jacobian of the vector field). Measured: the six lowest modes, the Fig. 10 measures
(`paper000_impulse.measure`), and the largest pose difference from the axial model.

**Identification.** The bending model's pose record (six channels, 0.5 ms, impulse in
rod 1) is fitted by the axial model (`jaxhex.simulate_linear`, Levenberg–Marquardt on C
and c_h, each kept within a factor 3 of the truth): the bias of C and c_h is what
ignoring bending costs. A scan of the rod mass (density × 0.1…3) and of `E_b I_b` shows
when bending can be neglected.

Writes `paper000_bending.json` and `paper000_bending.png` (default out/paper000).
`--quick`: short records, the prototype only, no scans.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
import jax.scipy.linalg
import numpy as np
import optimistix as optx

import jaxhex
from experiments import headline, paper000_impulse
from experiments import paper000_common as pc

ROOT = Path(__file__).resolve().parents[1]
PAPER000 = ROOT / "data" / "paper000.toml"
TUBE_EI = 5.5e3  # N·m²: 2.1e11 Pa × π (30⁴ − 23⁴)/64 mm⁴, the prototype's Ø30×3.5 tube
PULSE, AMPLITUDE, T_PULSE = 0.5e-3, 10e-6, 1e-3  # s, m; the exact part starts at 1 ms
SAMPLE = 5e-4  # s: paper 001's laser sensors


def variants(model, ei=TUBE_EI, n_bending=2, rigid=True):
    out = {"axial": model}
    if rigid:
        out["rigid rods"] = model.with_options(variant=jaxhex.BendingRodModel(ei * 1e2, n_bending))
    out["bending"] = model.with_options(variant=jaxhex.BendingRodModel(ei, n_bending))
    return out


def _excitation():
    return jaxhex.Excitation(drive=jaxhex.impulse(rod=1, amplitude=AMPLITUDE, duration=PULSE))


def state_matrix(model):
    """`A` of `ẏ = A y` after the pulse (inputs zero), by forward-mode differentiation
    of the vector field at rest; `unravel` maps a flat state back to the model's."""
    flat, unravel = jax.flatten_util.ravel_pytree(model.rest_state())
    exc = jaxhex.Excitation()

    def field(y):
        return jax.flatten_util.ravel_pytree(model.vector_field(1.0, unravel(y), exc))[0]

    return jax.jacfwd(field)(flat), unravel


def lowest_modes(A, n=6):
    """Frequencies (Hz) and damping ratios of the `n` lowest oscillating modes of `A`."""
    lam = np.linalg.eigvals(np.asarray(A))
    lam = lam[lam.imag > 1e-6]
    lam = lam[np.argsort(np.abs(lam))][:n]
    return (np.abs(lam) / (2 * np.pi)).tolist(), (-lam.real / np.abs(lam)).tolist()


def transition(A, dt):
    """`e^{A dt}` by scaling and squaring: the rods' fast modes make `‖A‖` large
    (≈ 10¹⁰ s⁻¹ in these units), more than `expm`'s own squarings take."""
    norm = float(jnp.max(jnp.sum(jnp.abs(A), axis=0))) * dt
    squarings = max(0, int(np.ceil(np.log2(norm / 0.5))))
    phi = jax.scipy.linalg.expm(A * (dt / 2.0**squarings))
    for _ in range(squarings):
        phi = phi @ phi
    return phi


def impulse_response(model, duration, dt):
    """Pose and pole velocity (n, 6), (n, 3) at `dt` spacing over `[0, duration]`: the
    pulse by `simulate`, the free motion after it by the exact exponential."""
    n_pulse = int(round(T_PULSE / dt))
    ts = jnp.linspace(0.0, n_pulse * dt, n_pulse + 1)
    traj = jaxhex.simulate(model, _excitation(), ts, outputs=("state",), rtol=1e-10, atol=1e-16)
    A, unravel = state_matrix(model)
    phi = transition(A, dt)
    y = jax.flatten_util.ravel_pytree(jax.tree_util.tree_map(lambda a: a[-1], traj.state))[0]
    n_free = int(round(duration / dt)) - n_pulse

    def step(y, _):
        y = phi @ y
        return y, y

    _, ys = jax.lax.scan(step, y, None, length=n_free)
    states = jax.vmap(unravel)(ys)
    X = np.concatenate([np.asarray(traj.X), np.asarray(jax.vmap(model.pose)(states))])
    V = np.concatenate(
        [np.asarray(traj.state.platform.velocity), np.asarray(states.platform.velocity)]
    )
    return np.arange(X.shape[0]) * dt, X, V, A


def compare(model, duration, dt, rigid=True) -> tuple[dict, dict]:
    axes = pc.inplane_stiffness(model)
    out, runs = {}, {}
    for name, m in variants(model, rigid=rigid).items():
        t, X, V, A = impulse_response(m, duration, dt)
        f, z = lowest_modes(A)
        meas = paper000_impulse.measure(t, X, V, axes)
        runs[name] = (t, X)
        out[name] = {
            "lowest_modes_hz": f,
            "lowest_modes_zeta": z,
            "ellipse_ratio": meas["enclosing_ellipse"]["ratio"],
            "major_angle_to_soft_axis_deg": meas["enclosing_ellipse"][
                "major_angle_to_soft_axis_deg"
            ],
            "velocity_ratio": meas["velocity_ratio_stiff_over_soft"],
            "loop_hz": meas["loop"]["f"],
        }
    ref = runs["axial"][1]
    for name, (_, X) in runs.items():
        out[name]["max_pose_difference_over_peak"] = (
            np.max(np.abs(X - ref), axis=0) / np.max(np.abs(ref), axis=0)
        ).tolist()
        base = np.array(out["axial"]["lowest_modes_hz"][:2])
        out[name]["lowest_mode_shift"] = (
            np.array(out[name]["lowest_modes_hz"][:2]) / base - 1.0
        ).tolist()
    m = variants(model)["bending"]
    omega = jaxhex.bending_frequencies(
        m.variant.bending_stiffness, m.rods.density, m.rods.area, m.rod_lengths, 1
    )
    out["first_bending_mode_hz"] = (np.asarray(omega)[:, 0] / (2 * np.pi)).tolist()
    return out, runs


def _fit_values(z, start):
    # C and c_h within a factor 3 of the truth (tanh), so that no trial step leaves the
    # range in which the exact discretisation at the sampling step is accurate.
    return start * 3.0 ** jnp.tanh(z)


def _axial_fit_residuals(z, args):
    model, data, ts, scale = args
    c, h = _fit_values(
        z, jnp.array([model.rods.stiffness.nominal()[0], model.rods.hinge_stiffness[0]])
    )
    m = eqx.tree_at(
        lambda mm: (mm.rods.stiffness, mm.rods.hinge_stiffness),
        model,
        (jaxhex.LinearStiffness(c), jnp.full(6, h)),
    )
    X = jaxhex.simulate_linear(m, _excitation(), ts, levels=16).X
    return ((X - data) / scale).ravel()


def identification_bias(model, data_model, duration) -> dict:
    """Fit the axial `model`'s C and c_h to `data_model`'s noise-free pose record."""
    ts = jnp.linspace(0.0, duration, int(round(duration / SAMPLE)) + 1)
    _, X, _, _ = impulse_response(data_model, duration, SAMPLE)
    data = jnp.asarray(X)
    scale = jnp.max(jnp.abs(data), axis=0)
    c0, h0 = float(model.rods.stiffness.nominal()[0]), float(model.rods.hinge_stiffness[0])
    sol = optx.least_squares(
        _axial_fit_residuals,
        optx.LevenbergMarquardt(rtol=1e-10, atol=1e-12),
        jnp.zeros(2),
        args=(model, data, ts, scale),
        max_steps=100,
        throw=False,
    )
    res = np.asarray(_axial_fit_residuals(sol.value, (model, data, ts, scale)))
    zero = np.asarray(_axial_fit_residuals(jnp.zeros(2), (model, data, ts, scale)))
    c, h = (float(v) for v in _fit_values(sol.value, jnp.array([c0, h0])))
    return {
        "C_fit_N_per_m": c,
        "c_h_fit_N_per_m": h,
        "C_bias": c / c0 - 1.0,
        "c_h_bias": h / h0 - 1.0,
        "rms_residual_over_peak_fit": float(np.sqrt(np.mean(res**2))),
        "rms_residual_over_peak_true_parameters": float(np.sqrt(np.mean(zero**2))),
        "converged": bool(sol.result == optx.RESULTS.successful),
    }


def _plot(path, runs, results):
    plt = pc.matplotlib_pyplot()
    names = list(runs)
    fig, axes = plt.subplots(
        1, len(names) + 1, figsize=(5 * len(names) + 4, 4.2), constrained_layout=True
    )
    um = 1e6
    for ax, robot in zip(axes, names):
        for name, (t, X) in runs[robot].items():
            ax.plot(t, X[:, 1] * um, lw=0.7, label=name)
        ax.set(xlabel="time (s)", ylabel="pole y (µm)")
        ax.set_xlim(0.0, min(0.3, t[-1]))
        ax.set_title(f"{robot}: impulse in rod 1", fontsize=9)
        ax.legend(fontsize=7)
    ax = axes[-1]
    scan = results.get("rod_mass_scan")
    if scan:
        mass = [s["density_scale"] for s in scan]
        shift = [100 * s["lowest_mode_shift"] for s in scan]
        ax.semilogx(mass, shift, "o-", label="lowest lateral mode shift, bending vs axial")
        bias = [100 * s["C_bias"] for s in scan]
        ax.semilogx(mass, bias, "s--", label="C identified by the axial model: bias")
        ax.set(xlabel="rod mass / prototype's rod mass", ylabel="relative change (%)")
        ax.axhline(0.0, color="grey", lw=0.6)
        ax.legend(fontsize=7)
        ax.set_title("prototype: what ignoring the rods' lateral motion costs", fontsize=9)
    pc.save_figure(fig, path, dpi=90)


def main(quick: bool = False, out_dir=None) -> dict:
    """Run the comparisons, the identification and the scans; write JSON and PNG."""
    t0 = time.perf_counter()
    out = Path(out_dir) if out_dir is not None else pc.DEFAULT_OUT

    def log(msg):
        print(f"[paper000_bending {time.perf_counter() - t0:6.1f} s] {msg}", flush=True)

    robots = {"prototype": (jaxhex.load_prototype(), 0.2 if quick else 1.0)}
    if not quick:
        robots["paper000 robot"] = (jaxhex.load_config(PAPER000), 2.0)
    dt = 1e-4 if quick else 5e-5
    result, runs = {"quick": quick, "tube_EI_N_m2": TUBE_EI, "robots": {}}, {}
    for name, (model, duration) in robots.items():
        res, runs[name] = compare(model, duration, dt, rigid=not quick)
        keys = ("bending",) if quick else ("axial", "rigid rods", "bending")  # axial: control
        bias = {
            key: identification_bias(model, variants(model)[key], 0.1 if quick else 0.5)
            for key in keys
        }
        result["robots"][name] = {"duration_s": duration, "fig10": res, "identification": bias}
        b = res["bending"]
        log(
            f"{name}: lowest modes axial {res['axial']['lowest_modes_hz'][:2]}, bending "
            f"{b['lowest_modes_hz'][:2]} Hz; ellipse ratio {res['axial']['ellipse_ratio']:.3f} → "
            f"{b['ellipse_ratio']:.3f}, angle {res['axial']['major_angle_to_soft_axis_deg']:.1f} → "
            f"{b['major_angle_to_soft_axis_deg']:.1f}°, velocity ratio "
            f"{res['axial']['velocity_ratio']:.3f} → {b['velocity_ratio']:.3f}; C bias (bending "
            f"data, axial model) {100 * bias['bending']['C_bias']:+.2f} %"
        )
    if not quick:
        proto = jaxhex.load_prototype()
        scan = []
        for s in (0.1, 0.3, 1.0, 3.0):
            light = eqx.tree_at(lambda m: m.rods.density, proto, proto.rods.density * s)
            fa = lowest_modes(state_matrix(light)[0])[0]
            bent = variants(light)["bending"]
            fb = lowest_modes(state_matrix(bent)[0])[0]
            bias = identification_bias(light, bent, 0.5)
            scan.append(
                {
                    "density_scale": s,
                    "rod_mass_kg": float(jnp.mean(light.rod_masses)),
                    "lowest_mode_shift": fb[0] / fa[0] - 1.0,
                    "second_mode_shift": fb[1] / fa[1] - 1.0,
                    "C_bias": bias["C_bias"],
                    "c_h_bias": bias["c_h_bias"],
                }
            )
            log(
                f"rod mass × {s}: lowest mode {100 * scan[-1]['lowest_mode_shift']:+.2f} %, "
                f"C bias {100 * bias['C_bias']:+.2f} %"
            )
        result["rod_mass_scan"] = scan
        ei_scan = []
        rigid = lowest_modes(state_matrix(variants(proto)["rigid rods"])[0])[0]
        for f in (0.01, 0.03, 0.1, 0.3, 1.0, 10.0):
            bent = proto.with_options(variant=jaxhex.BendingRodModel(TUBE_EI * f, 2))
            fb = lowest_modes(state_matrix(bent)[0])[0]
            r = bent.rods
            omega = jaxhex.bending_frequencies(
                bent.variant.bending_stiffness, r.density, r.area, bent.rod_lengths, 1
            )
            ei_scan.append(
                {
                    "EI_scale": f,
                    "first_bending_mode_hz": float(jnp.min(omega)) / (2 * np.pi),
                    "lowest_modes_hz": fb[:2],
                    "shift_from_rigid_rods": [fb[0] / rigid[0] - 1.0, fb[1] / rigid[1] - 1.0],
                }
            )
        result["EI_scan"] = ei_scan
        log(
            "EI scan, lowest mode against rigid rods: "
            + ", ".join(
                f"×{e['EI_scale']}: {100 * e['shift_from_rigid_rods'][0]:+.3f} %" for e in ei_scan
            )
        )
    _plot(out / "paper000_bending.png", runs, result)
    result["wall_time_s"] = time.perf_counter() - t0
    jaxhex.write_json(out / "paper000_bending.json", pc.to_jsonable(result))
    headline.write_result("paper000_bending", result, quick)  # the committed numbers
    log(f"wrote {out / 'paper000_bending.json'}")
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short records, prototype only")
    parser.add_argument("--out-dir", default=None, help="default experiments/out/paper000")
    args = parser.parse_args()
    main(quick=args.quick, out_dir=args.out_dir)
