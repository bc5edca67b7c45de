"""Paper 001's time-scale separation: the sequential method against coupled models.

    python -m experiments.paper001_timescales [--quick] [--out-dir out/paper001]

The same case as `experiments/paper001_stop.py` (octahedron of `data/octahedron.toml`,
master drive on its stop from `data/paper001_stop.toml`), three ways:

- **sequential** — paper 001's method, each process alone, each started at `t = 0`
  (two variants: finals from eq. 5 as the paper states it, or from each stage's own
  statics, see `sequential`):
  (1) the drive on the stop, closed form (corrected eq. 4), taken as infinitely fast,
  so the platform sees the step `δ_m 1(t)`; (2) translation alone, rotations held at
  zero: along each principal axis `e_j` of the translational stiffness `K_tt` a
  second-order oscillator like eq. 3, `M ẍ_j + b_j ẋ_j + k_j x_j = f_j 1(t)`, with
  `b_j = e_jᵀ D_tt e_j`, initial speed from the impact twist (eq. 1), solved by the
  closed form of eq. 4; (3) rotation alone, the translation settled at the end value of
  (2): Euler's equations with the full inertia tensor (eq. 6–8, gyroscopic term kept),
  `I ω̇ + ω × I ω = M_r 1(t) − K_rt x_f − K_rr θ − D_rr ω`, `θ̇ = ω`, `ω(0)` from the
  impact twist (eq. 2);
- **coupled, massless rods** — the same six-degree-of-freedom platform on the same
  load-path springs and dashpots with no separation: `M Ẍ + D Ẋ + K X = αᵀ(k d + b ḋ)`,
  `d_1 = −δ(t)` from the closed form, impact twist as initial velocity;
- **coupled, jaxhex** — the full model of `paper001_stop.coupled_run` (modal rods with
  mass, hinges, the drive length change `−δ(t)`).

The platform-level matrices come from the rods' load paths: rod `C` with drive damping
`b_r` in series with the hinge `c_h`, `h_h`; `k = C c_h/(C + c_h)`, and at low frequency
the series dashpot `b = k² (b_r/C² + h_h/c_h²)`; `K = αᵀ diag(k) α`, `D = αᵀ diag(b) α`.

Differences sequential − coupled(massless) measure the separation assumption;
coupled(massless) − jaxhex measure the rods' own dynamics. Per channel: final value,
largest deviation, overshoot, dominant period, settling time (definitions in
`paper001_stop`), and the relative differences.

`main(quick=False, out_dir=None) -> dict` writes `paper001_timescales.json` and
`paper001_timescales.png` atomically. `--quick`: 0.25 s instead of 1.5 s.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxhex
from experiments import headline, paper001_stop
from jaxhex import atomic_path, write_json

HERE = Path(__file__).resolve().parent


stop = paper001_stop
CHANNELS = stop.CHANNELS


def load_path_matrices(model: jaxhex.Hexapod):
    """`(M6, D, K, alpha, k, b)`: the platform on massless rods (see module docs)."""
    rods = model.rods
    C = rods.stiffness.nominal()
    k = C * rods.hinge_stiffness / (C + rods.hinge_stiffness)
    b = k**2 * (rods.drive_damping / C**2 + rods.hinge_damping / rods.hinge_stiffness**2)
    alpha = jaxhex.inverse_jacobian(model.geometry)
    K = alpha.T @ (k[:, None] * alpha)
    D = alpha.T @ (b[:, None] * alpha)
    M6 = jax.scipy.linalg.block_diag(model.platform.mass * jnp.eye(3), model.platform.inertia)
    return M6, D, K, alpha, k, b


def oscillator_step(m, b, k, f, v0, t):
    """`x(t)` of `m ẍ + b ẋ + k x = f 1(t)`, `x(0) = 0`, `ẋ(0) = v0`, underdamped:
    the corrected closed form of paper 001 eq. 4 with `K = f/k`, `T = sqrt(m/k)`,
    `ξ = b/(2 sqrt(m k))` (the same formula as `jaxhex.stop_response`)."""
    K, T, xi = f / k, np.sqrt(m / k), b / (2.0 * np.sqrt(m * k))
    if not 0.0 <= xi < 1.0:
        raise ValueError(f"oscillator_step: damping ratio ξ = {xi} must lie in [0, 1)")
    wd = np.sqrt(1.0 - xi**2) / T
    R = np.sqrt(T**2 * v0**2 - 2 * xi * T * v0 * K + K**2) / np.sqrt(1.0 - xi**2)
    phase = np.arctan2(-K * np.sqrt(1.0 - xi**2), T * v0 - xi * K)
    return K + R * np.exp(-xi * np.asarray(t) / T) * np.sin(wd * np.asarray(t) + phase)


def _solve(rhs, y0, ts, args):
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rhs),
        diffrax.Tsit5(),
        t0=float(ts[0]),
        t1=float(ts[-1]),
        dt0=1e-5,
        y0=y0,
        args=args,
        saveat=diffrax.SaveAt(ts=jnp.asarray(ts)),
        stepsize_controller=diffrax.PIDController(rtol=1e-9, atol=1e-15),
        max_steps=400_000,
    )
    return np.asarray(sol.ys)


def _rotation_rhs(t, y, args):
    inertia, Krr, Drr, moment = args
    theta, omega = y[:3], y[3:]
    gyro = jnp.cross(omega, inertia @ omega)
    rate = jnp.linalg.solve(inertia, moment - Krr @ theta - Drr @ omega - gyro)
    return jnp.concatenate([omega, rate])


def sequential(model, drive, ts, finals: str = "eq5") -> dict:
    """Paper 001's sequential method; returns `X (n, 6)` and the stage finals.

    `finals` says where each stage ends:

    - `"eq5"` — as paper 001 states it: the translation oscillators run "to their
      finite values x_m, y_m, z_m" of the static pose, eq. 5 (`J[:, 1]·(−δ_m)`), and the
      rotation stage to eq. 5's angles. Each oscillator along a principal axis `e_j`
      of `K_tt` is driven by `f_j = k_j e_j·x_eq5`, the rotation stage by
      `M_r = K_rr θ_eq5`, so that each ends exactly at eq. 5.
    - `"split"` — each stage's own statics: the translation ends at `K_tt⁻¹ f_t` with
      the rotations held at zero, the rotation at `K_rr⁻¹ (f_r − K_rt x_f)` with the
      translation held there (`f` the drive's step wrench `αᵀ k (−δ_m e_1)`).
    """
    if finals not in ("eq5", "split"):
        raise ValueError(f"sequential: finals must be 'eq5' or 'split', got {finals!r}")
    M6, D, K, alpha, k, b = (np.asarray(a) for a in load_path_matrices(model))
    delta_m = float(drive.gain)
    twist0 = np.asarray(stop.impact_twist(model.geometry, drive.V_0))
    force = alpha.T @ (k * (-delta_m * np.eye(6)[stop.MASTER]))  # step wrench of the drive
    eq5 = stop.static_pose(model, delta_m)["eq5"]
    mass = float(model.platform.mass)
    # stage 2: translation alone, along the principal axes of K_tt
    k_axes, axes = np.linalg.eigh(K[:3, :3])
    if finals == "eq5":
        x_final = eq5[:3]
        f_trans = K[:3, :3] @ x_final
    else:
        f_trans = force[:3]
        x_final = np.linalg.solve(K[:3, :3], f_trans)
    x = np.zeros((len(ts), 3))
    for j in range(3):
        e = axes[:, j]
        xj = oscillator_step(mass, e @ D[:3, :3] @ e, k_axes[j], e @ f_trans, e @ twist0[:3], ts)
        x += xj[:, None] * e[None, :]
    # stage 3: rotation alone, translation settled at x_final
    if finals == "eq5":
        moment = K[3:, 3:] @ eq5[3:]
    else:
        moment = force[3:] - K[3:, :3] @ x_final
    args = tuple(
        jnp.asarray(a) for a in (np.asarray(model.platform.inertia), K[3:, 3:], D[3:, 3:], moment)
    )
    y0 = jnp.concatenate([jnp.zeros(3), jnp.asarray(twist0[3:])])
    rot = _solve(_rotation_rhs, y0, ts, args)
    theta_final = np.linalg.solve(K[3:, 3:], moment)
    return {
        "X": np.concatenate([x, rot[:, :3]], axis=1),
        "final": np.concatenate([x_final, theta_final]),
        "principal_stiffness_N_per_m": k_axes.tolist(),
        "principal_axes": axes.T.tolist(),
    }


def _platform_rhs(t, y, args):
    M6, D, K, alpha, k, b, drive, mask = args
    X, V = y[:6], y[6:]
    d, d_rate = jax.jvp(lambda tt: -mask * jaxhex.stop_response(drive, tt), (t,), (1.0,))
    rhs = alpha.T @ (k * d + b * d_rate) - D @ V - K @ X
    return jnp.concatenate([V, jnp.linalg.solve(M6, rhs)])


def coupled_massless(model, drive, ts) -> np.ndarray:
    """The 6-DOF platform on the massless load paths, no separation: `X (n, 6)`."""
    args = (*load_path_matrices(model), drive, stop.master_mask())
    twist0 = stop.impact_twist(model.geometry, drive.V_0)
    y0 = jnp.concatenate([jnp.zeros(6), twist0])
    return _solve(_platform_rhs, y0, jnp.asarray(ts), args)[:, :6]


def platform_modes(model: jaxhex.Hexapod, n: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies (Hz) and decay rates `σ = −Re λ` (1/s) of the `n` lowest modes of the
    full linear model (`jaxhex.assemble_linear`)."""
    lam = np.linalg.eigvals(np.asarray(jaxhex.assemble_linear(model).state_matrix()))
    lam = lam[np.imag(lam) > 0]
    lam = lam[np.argsort(np.abs(lam))][:n]
    return np.abs(lam) / (2 * np.pi), -np.real(lam)


def _bisect(fn, lo, hi, target, n=20):
    """Geometric bisection for `fn(s) = target` with `fn` monotonic on `[lo, hi]`."""
    f_lo = fn(lo) - target
    for _ in range(n):
        mid = np.sqrt(lo * hi)
        f_mid = fn(mid) - target
        if np.sign(f_mid) == np.sign(f_lo):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return float(np.sqrt(lo * hi))


def parameter_changes(model, drive, ts, X_ml, X_ml_v0, iterations: int = 20) -> dict:
    """The single-parameter changes that would move jaxhex onto paper 001's numbers.

    - translation settling 0.1 s: the drive damping `b_r` (all rods) that makes the
      slowest platform mode decay in `ln(1/band)/σ = 0.1 s`;
    - ψ ≈ 2.5 oscillations in ≈ 1 s (period 0.4 s): the factor on the inertia tensor
      that puts the lowest platform mode at 2.5 Hz;
    (both by geometric bisection, `iterations` halvings of the log-interval);
    - ψ overshoot 60 % and φ overshoot 25 %: the impact speed `V_0` on a grid from
      `V_0/100` to `10 V_0` (the response of the linear massless model is affine in
      `V_0`: `X = X|_{V0=0} + V_0/V_0^ref (X − X|_{V0=0})`); `reached` says whether
      the grid gets within 2 points of the target;
    - a step response's overshoot `exp(−πξ/sqrt(1 − ξ²))` gives the damping ratio a
      single mode needs for a target overshoot (`damping_ratio_for_overshoot`).
    """
    band = stop.BAND
    freqs, sigma = platform_modes(model)

    def settle(b_scale):
        m = eqx.tree_at(lambda m: m.rods.drive_damping, model, model.rods.drive_damping * b_scale)
        return float(np.log(1.0 / band) / np.min(platform_modes(m)[1]))

    b_scale = _bisect(settle, 1.0, 100.0, 0.1, iterations)

    def lowest(i_scale):
        m = eqx.tree_at(lambda m: m.platform.inertia, model, model.platform.inertia * i_scale)
        return float(platform_modes(m)[0][0])

    i_scale = _bisect(lowest, 1.0, 1e6, 2.5, iterations)
    eq5 = stop.static_pose(model, float(drive.gain))["eq5"]
    v_ref = float(drive.V_0)
    grid = np.geomspace(v_ref / 100, v_ref * 10, 600)
    over = {}
    for name, i, target in (("psi", 3, 60.0), ("phi", 5, 25.0)):
        values = np.array(
            [
                stop.transient_metrics(
                    ts, X_ml_v0[:, i] + v / v_ref * (X_ml[:, i] - X_ml_v0[:, i]), eq5[i]
                )["overshoot_pct"]
                for v in grid
            ]
        )
        j = int(np.argmin(np.abs(values - target)))
        over[name] = {
            "V_0_m_per_s": float(grid[j]),
            "overshoot_pct": float(values[j]),
            "target_pct": target,
            "reached": bool(abs(values[j] - target) < 2.0),
            "overshoot_range_pct": [float(np.min(values)), float(np.max(values))],
        }

    def xi_for(pct):
        r = np.log(pct / 100.0) / np.pi
        return float(np.sqrt(r**2 / (1.0 + r**2)))

    return {
        "damping_ratio_for_overshoot": {"psi_60pct": xi_for(60.0), "phi_25pct": xi_for(25.0)},
        "lowest_modes_hz": freqs.tolist(),
        "lowest_modes_decay_per_s": sigma.tolist(),
        "lowest_modes_damping_ratio": (sigma / (2 * np.pi * freqs)).tolist(),
        "translation_settling_estimate_s": float(np.log(1.0 / band) / np.min(sigma)),
        "drive_damping_for_0p1s": {
            "factor": b_scale,
            "b_r_N_s_per_m": float(model.rods.drive_damping[0]) * b_scale,
        },
        "inertia_factor_for_2p5hz": i_scale,
        "V_0_for_overshoot": over,
    }


def _rel(a, b):
    if a is None or b is None or b == 0:
        return None
    return float((a - b) / abs(b))


def compare(metrics_a: dict, metrics_b: dict) -> dict:
    """Relative differences `(a − b)/|b|` of final, deviation, period, settling per channel."""
    out = {}
    for c in CHANNELS:
        a, b = metrics_a[c], metrics_b[c]
        out[c] = {
            key: _rel(a[key], b[key])
            for key in ("final", "max_deviation", "period_s", "settling_time_s")
        }
        ov_a, ov_b = a["overshoot_pct"], b["overshoot_pct"]
        out[c]["overshoot_pct_points"] = None if None in (ov_a, ov_b) else ov_a - ov_b
    return out


def _plot(path: Path, ts, runs: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 2, figsize=(9, 6.5), sharex=True, constrained_layout=True)
    scale = (1e6, 1e6, 1e6, 1e3, 1e3, 1e3)
    units = ("µm", "µm", "µm", "mrad", "mrad", "mrad")
    labels = ("x", "y", "z", "ψ", "θ", "φ")
    styles = {"jaxhex": "-", "massless": "--", "sequential": ":", "sequential_split": "-."}
    names = {
        "jaxhex": "coupled, rods with mass",
        "massless": "coupled, massless rods",
        "sequential": "sequential, finals from eq. 5 (as the paper states)",
        "sequential_split": "sequential, finals from each stage's statics",
    }
    for i, ax in enumerate(axes.T.reshape(-1)):
        for name, X in runs.items():
            ax.plot(ts, X[:, i] * scale[i], styles[name], lw=1, label=names[name])
        ax.set_ylabel(f"{labels[i]} ({units[i]})")
    axes[0, 0].legend(fontsize=7)
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("t (s)")
    fig.suptitle("Sequential (paper 001) vs coupled: master drive on the stop")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=80)
    plt.close(fig)


def _progress(msg: str, t0: float) -> None:
    print(f"[paper001_timescales {time.perf_counter() - t0:6.1f} s] {msg}", flush=True)


def main(quick: bool = False, out_dir=None) -> dict:
    """Run the comparison; write `paper001_timescales.json` and `.png`; return the numbers."""
    t0 = time.perf_counter()
    out = Path("out/paper001" if out_dir is None else out_dir)
    model = jaxhex.load_config(stop.OCTAHEDRON)
    drive = stop.load_stop(stop.STOP)
    duration = 0.25 if quick else 1.5
    dt = 2.5e-4
    ts = np.linspace(0.0, duration, int(round(duration / dt)) + 1)
    eq5 = stop.static_pose(model, float(drive.gain))["eq5"]

    seq = sequential(model, drive, ts, "eq5")
    split = sequential(model, drive, ts, "split")
    _progress("sequential method (drive → translation → rotation), both finals, done", t0)
    X_ml = coupled_massless(model, drive, ts)
    _progress("coupled model on massless rods done", t0)
    X_jh = np.asarray(stop.coupled_run(model, drive, jnp.asarray(ts)).X)
    _progress("coupled jaxhex model done", t0)
    still = jaxhex.StopDrive(drive.m1, drive.m2, drive.b_e, drive.c_e, drive.F_c, 0.0)
    changes = parameter_changes(
        model, drive, ts, X_ml, coupled_massless(model, still, ts), 12 if quick else 20
    )
    _progress("parameter changes that would match the paper done", t0)

    runs = {
        "jaxhex": X_jh,
        "massless": X_ml,
        "sequential": seq["X"],
        "sequential_split": split["X"],
    }
    finals = {
        "jaxhex": eq5,
        "massless": eq5,
        "sequential": seq["final"],
        "sequential_split": split["final"],
    }
    metrics = {
        name: {
            c: stop.transient_metrics(ts, X[:, i], finals[name][i]) for i, c in enumerate(CHANNELS)
        }
        for name, X in runs.items()
    }

    def times(name):
        m = metrics[name]
        return {
            "translation_settling_s": max(m[c]["settling_time_s"] for c in ("x", "y", "z")),
            "rotation_settling_s": max(m[c]["settling_time_s"] for c in ("psi", "theta", "phi")),
            "psi_over_phi_settling": m["psi"]["settling_time_s"] / m["phi"]["settling_time_s"],
        }

    peak = np.max(np.abs(X_ml), axis=0)
    result = {
        "quick": quick,
        "duration_s": duration,
        "definitions": "as paper001_stop.json; relative differences are (a - b)/|b|",
        "drive_fade_envelope_2pct_s": float(jaxhex.stop_settling_time(drive, 0.02)),
        "eq5_pose": eq5.tolist(),
        "sequential_final_pose": seq["final"].tolist(),
        "sequential_final_vs_eq5_rel": ((seq["final"] - eq5) / np.abs(eq5)).tolist(),
        "sequential_split_final_pose": split["final"].tolist(),
        "sequential_split_final_vs_eq5_rel": ((split["final"] - eq5) / np.abs(eq5)).tolist(),
        "principal_stiffness_N_per_m": seq["principal_stiffness_N_per_m"],
        "metrics": metrics,
        "time_scales": {name: times(name) for name in runs},
        "sequential_vs_massless": compare(metrics["sequential"], metrics["massless"]),
        "sequential_split_vs_massless": compare(metrics["sequential_split"], metrics["massless"]),
        "sequential_vs_jaxhex": compare(metrics["sequential"], metrics["jaxhex"]),
        "sequential_split_vs_jaxhex": compare(metrics["sequential_split"], metrics["jaxhex"]),
        "massless_vs_jaxhex": compare(metrics["massless"], metrics["jaxhex"]),
        "max_abs_difference_over_peak": {
            "sequential_vs_massless": (np.max(np.abs(seq["X"] - X_ml), axis=0) / peak).tolist(),
            "sequential_split_vs_massless": (
                np.max(np.abs(split["X"] - X_ml), axis=0) / peak
            ).tolist(),
            "sequential_vs_jaxhex": (np.max(np.abs(seq["X"] - X_jh), axis=0) / peak).tolist(),
            "sequential_split_vs_jaxhex": (
                np.max(np.abs(split["X"] - X_jh), axis=0) / peak
            ).tolist(),
            "massless_vs_jaxhex": (np.max(np.abs(X_ml - X_jh), axis=0) / peak).tolist(),
        },
        "parameter_changes": changes,
        "figure": "paper001_timescales.png",
    }
    _plot(out / "paper001_timescales.png", ts, runs)
    write_json(out / "paper001_timescales.json", result, indent=2)  # strict: NaN → null
    headline.write_result("paper001_timescales", result, quick)  # the committed numbers
    for name in runs:
        ts_ = result["time_scales"][name]
        _progress(
            f"{name:>10}: translation settles {ts_['translation_settling_s']:.3f} s, rotation "
            f"{ts_['rotation_settling_s']:.3f} s, ψ/φ {ts_['psi_over_phi_settling']:.2f}",
            t0,
        )
    for key in ("sequential_vs_massless", "sequential_split_vs_massless"):
        diff = result["max_abs_difference_over_peak"][key]
        _progress(
            f"{key} max |ΔX|/peak: " + ", ".join(f"{c} {d:.2f}" for c, d in zip(CHANNELS, diff)),
            t0,
        )
    _progress(f"wrote {out / 'paper001_timescales.json'}", t0)
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short record for smoke tests")
    parser.add_argument("--out-dir", default=None, help="output directory (default out/paper001)")
    args = parser.parse_args()
    main(quick=args.quick, out_dir=args.out_dir)
