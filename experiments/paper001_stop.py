"""Paper 001, positioning on the stop: the master drive, the impact twist, the transients.

    python -m experiments.paper001_stop [--quick] [--out-dir out/paper001]

The octahedron of `data/octahedron.toml` (paper 001 Fig. 5; numbers from the prototype)
with the master drive U0U (rod 1) positioning on its stop, parameters in
`data/paper001_stop.toml`. Computes and writes, with a progress line per stage:

1. the drive oscillation on the stop (paper 001 eq. 3–4; docs/model.md): the corrected
   closed form against a Dopri8 solve, the printed form's branch error, the fade time;
2. the kinematic twist at the impact (the master drive shortening at `V_0`, the other
   five locked) and the velocity of hinge U beside the paper's
   `V_U ≈ (0.7, −0.5, −0.85) V_0`, in the base frame and in the master drive's frame;
3. the final static pose, eq. 5: `X_∞ = J[:, 0] · (−δ_m)`, against the static solve of
   the full linear model (rods, hinges, modes) and the end of the simulation;
4. the coupled model: `jaxhex.simulate` with the drive length change `d_1 = −δ(t)`
   (the stop deformation, closed form), the impact twist as initial state (rod tops
   moving with their joints), the other drives locked; its translational transients
   (Fig. 7, 9), cross-angular transients ψ, φ (Fig. 11) and the hinge U path in the
   y–z plane (Fig. 12).

Transient measures (`transient_metrics`, per channel `x(t)` with final value `x_∞`):

- deviation scale `A = max_t |x(t) − x_∞|`;
- settling time: the last time `|x − x_∞| > band·A` (band 5 %), i.e. the channel stays
  inside `x_∞ ± band·A` afterwards; `settled = false` if it is still outside at the
  end of the record (the time is then the record length);
- overshoot (%): `100 · max(0, max_t s(x(t) − x_∞))/|x_∞|`, `s = sign(x_∞)`, how far the
  channel goes beyond its final value, relative to it (null if `|x_∞| < 1e-3 A`);
- oscillations and period, counted inside the channel's own transient `[0, t_settle]`
  (paper 001: "about 2.5 oscillations during the transient process"): oscillations =
  zero crossings of `x − x_∞` in the window / 2; period = twice the mean spacing of
  those crossings (`window_oscillations`);
- record period: `1/f_p`, `f_p` the peak of the amplitude spectrum of `x − x_∞` over
  the whole record (Hann window, zero-padded ×8, DC excluded), kept for reference: in a
  channel that mixes two modes it is the longer-lived one, not what the transient shows.

`main(quick=False, out_dir=None) -> dict` writes `paper001_stop.json` and the PNGs into
`out_dir` (default `out/paper001`), each atomically. `--quick` shortens the record
(0.25 s instead of 1.5 s) for smoke tests.
"""

from __future__ import annotations

import argparse
import time
import tomllib
from pathlib import Path

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

import jaxhex
from experiments import headline
from experiments import paper000_common as pc
from jaxhex import atomic_path, write_json

ROOT = Path(__file__).resolve().parents[1]
OCTAHEDRON = ROOT / "data" / "octahedron.toml"
STOP = ROOT / "data" / "paper001_stop.toml"
MASTER = 0  # rod index of the master drive U0U
BAND = 0.05  # settling band, fraction of the largest deviation from the final value
CHANNELS = ("x", "y", "z", "psi", "theta", "phi")

# What paper 001 reports (experiments/README.md), for the table.
PAPER = {
    "drive_fade_s": [0.008, 0.01],
    "translation_settling_s": 0.1,
    "psi_transient_s": 1.0,
    "psi_oscillations": 2.5,
    "psi_overshoot_pct": 60.0,
    "phi_overshoot_pct": 25.0,
    "phi_oscillations": 1.2,
    "psi_over_phi_time": [3.0, 4.0],
    "V_U_over_V0": [0.7, -0.5, -0.85],
    "eq5_over_delta_m": [2 * 3**0.5, -2 / 3**0.5, -((3 / 2) ** 0.5), 0.0, -((3 / 2) ** 0.5), 2.0],
}

_STOP_KEYS = {"m1", "m2", "pressure", "area", "c_e", "b_e", "V_0"}


def load_stop(path: str | Path = STOP) -> jaxhex.StopDrive:
    """The stop drive of `[stop]` in a TOML file (keys `m1, m2, pressure, area, c_e, b_e,
    V_0`, SI). Raises `ValueError` naming the file and key on a missing, unknown or
    non-numeric entry (and `StopDrive`'s own checks)."""
    path = Path(path)
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    stop = data.get("stop")
    if not isinstance(stop, dict):
        raise ValueError(f"{path}: needs a [stop] table")
    missing, unknown = sorted(_STOP_KEYS - set(stop)), sorted(set(stop) - _STOP_KEYS)
    if missing or unknown:
        raise ValueError(f"{path}: [stop] missing {missing}, unknown {unknown}")
    for key, value in stop.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{path}: [stop] {key} = {value!r} must be a number")
    return jaxhex.StopDrive.from_pressure(
        stop["m1"],
        stop["m2"],
        stop["b_e"],
        stop["c_e"],
        stop["pressure"],
        stop["area"],
        stop["V_0"],
    )


class StopSignal(jaxhex.AbstractSignal):
    """Drive length change of the master drive on its stop: `d = −δ(t)·mask` (m).

    `δ(t)` is the corrected closed form (`jaxhex.stop_response`), `t ≥ 0` from the
    impact; the drive shortens by the stop deformation and ends at `−δ_m`.
    """

    drive: jaxhex.StopDrive
    mask: Float[Array, "6"]

    def __call__(self, t):
        return -self.mask * jaxhex.stop_response(self.drive, t)


def master_mask(rod: int = MASTER) -> Array:
    return jnp.zeros(6).at[rod].set(1.0)


def impact_twist(geometry: jaxhex.Geometry, V_0, rod: int = MASTER) -> Array:
    """Platform twist `(v, ω)` (m/s, rad/s) with drive `rod` shortening at `V_0` and the
    other five locked: `Ẋ = J (−V_0 e_rod)` (paper 001 Fig. 5)."""
    rates = jnp.zeros(6).at[rod].set(-jnp.asarray(V_0, dtype=float))
    return jaxhex.twist_from_rod_rates(geometry, rates)


def drive_frame(geometry: jaxhex.Geometry, rod: int = MASTER) -> np.ndarray:
    """Rows `(e_x, e_y, e_z)`: `e_z` vertical, `e_x` along the horizontal projection of the
    master drive from its platform hinge to its base joint, `e_y = e_z × e_x`: the frame
    whose x–z plane holds the master drive."""
    a = np.asarray(geometry.base_joints[rod])
    b = np.asarray(geometry.pole + geometry.platform_joints[rod])
    ex = (a - b) * np.array([1.0, 1.0, 0.0])
    ex /= np.linalg.norm(ex)
    ez = np.array([0.0, 0.0, 1.0])
    return np.stack([ex, np.cross(ez, ex), ez])


def kinematics_report(geometry: jaxhex.Geometry, rod: int = MASTER) -> dict:
    """Impact twist per unit `V_0` and the hinge velocities, in two frames."""
    tw = np.asarray(impact_twist(geometry, 1.0, rod))
    joints = np.asarray(jaxhex.joint_velocities(geometry, jnp.asarray(tw)))
    v_u = joints[rod]
    frame = drive_frame(geometry, rod)
    paper = np.array(PAPER["V_U_over_V0"])
    v_u_drive = frame @ v_u
    axis = np.asarray(geometry.axes[rod])
    rates = np.asarray(jaxhex.inverse_jacobian(geometry)) @ tw
    cos = float(v_u_drive @ paper / (np.linalg.norm(v_u_drive) * np.linalg.norm(paper)))
    return {
        "twist_over_V0": tw.tolist(),
        "pole_velocity_over_V0": tw[:3].tolist(),
        "angular_velocity_over_V0_per_m": tw[3:].tolist(),
        "V_U_base_frame_over_V0": v_u.tolist(),
        "V_U_drive_frame_over_V0": v_u_drive.tolist(),
        "V_U_magnitude_over_V0": float(np.linalg.norm(v_u)),
        "V_U_paper_magnitude_over_V0": float(np.linalg.norm(paper)),
        "V_U_along_master_axis_over_V0": float(v_u @ axis),
        "angle_to_paper_deg_drive_frame": float(np.degrees(np.arccos(np.clip(cos, -1, 1)))),
        "rod_rates_over_V0": rates.tolist(),
        "drive_frame_rows": frame.tolist(),
        "hinge_velocities_base_frame_over_V0": joints.tolist(),
    }


def hinge_velocity_along_stroke(geometry: jaxhex.Geometry, lams, rod: int = MASTER) -> list:
    """Exact kinematics away from the stop: for the master drive at `λ = L/L_0` (the
    other five at their octahedron lengths) the pose by Newton on the exact rod lengths,
    and the velocity of hinge `rod` (drive frame, per unit `V_0`) there. Tests whether
    the paper's graph reading at some `λ ≠ 1` would explain its `V_U`."""

    a, b, p0 = geometry.base_joints, geometry.platform_joints, geometry.pole

    def lengths(X):
        r = p0 + X[:3] + b @ jaxhex.rotation_matrix_from_vector(X[3:]).T - a
        return jnp.linalg.norm(r, axis=1)

    def hinge(X):
        return p0 + X[:3] + jaxhex.rotation_matrix_from_vector(X[3:]) @ b[rod]

    @jax.jit
    def solve(target):
        def newton(X, _):
            return X - jnp.linalg.solve(jax.jacfwd(lengths)(X), lengths(X) - target), None

        X, _ = jax.lax.scan(newton, jnp.zeros(6), None, length=25)
        X_rate = jnp.linalg.solve(jax.jacfwd(lengths)(X), -jnp.eye(6)[rod])
        return jax.jacfwd(hinge)(X) @ X_rate

    nominal = lengths(jnp.zeros(6))
    frame = drive_frame(geometry, rod)
    rows = []
    for lam in lams:
        v = frame @ np.asarray(solve(nominal.at[rod].multiply(lam)))
        rows.append({"lambda": float(lam), "V_U_drive_frame_over_V0": v.tolist()})
    return rows


def static_pose(model: jaxhex.Hexapod, delta_m, rod: int = MASTER) -> dict:
    """Eq. 5, `X_∞ = J[:, rod] (−δ_m)`, and the static solve `K q = f` of the full linear
    model (platform, rod tops, modes) under the drive length change `d_rod = −δ_m`:
    the rod spring `½ C (u_R − d)²` loads the rod top with `C d`."""
    J = np.asarray(jaxhex.jacobian(model.geometry))
    eq5 = J[:, rod] * (-float(delta_m))
    lin = jaxhex.assemble_linear(model)
    f = np.zeros(lin.K.shape[0])
    f[6 + rod] = float(model.rods.stiffness.nominal()[rod]) * (-float(delta_m))
    q = np.linalg.solve(np.asarray(lin.K), f)
    return {"eq5": eq5, "linear_static": q[:6], "jacobian_column": J[:, rod]}


def transient_metrics(ts, x, final, band: float = BAND) -> dict:
    """Overshoot, settling, oscillations and period of one channel (see module docs)."""
    ts, x = np.asarray(ts, dtype=float), np.asarray(x, dtype=float)
    dev = x - final
    scale = float(np.max(np.abs(dev)))
    outside = np.nonzero(np.abs(dev) > band * scale)[0]
    last = int(outside[-1]) if outside.size else 0
    settled = last < ts.size - 1
    t_settle = float(ts[min(last + 1, ts.size - 1)])
    overshoot = None
    if abs(final) >= 1e-3 * scale and scale > 0:
        overshoot = float(100.0 * max(0.0, np.max(np.sign(final) * dev)) / abs(final))
    n_fft = 8 * ts.size
    spectrum = np.abs(np.fft.rfft(dev * np.hanning(ts.size), n_fft))
    freqs = np.fft.rfftfreq(n_fft, float(ts[1] - ts[0]))
    f_peak = float(freqs[1 + int(np.argmax(spectrum[1:]))])
    window = window_oscillations(ts, dev, t_settle)
    i_peak = int(np.argmax(np.abs(x)))
    return {
        "final": float(final),
        "peak": float(x[i_peak]),
        "peak_time_s": float(ts[i_peak]),
        "max_deviation": scale,
        "overshoot_pct": overshoot,
        "settling_time_s": t_settle,
        "settled": bool(settled),
        "oscillations": window["oscillations"],
        "period_s": window["period_s"],
        "crossings_in_transient": window["crossings"],
        "record_period_s": 1.0 / f_peak,
        "oscillations_at_record_period": t_settle * f_peak,
    }


def window_oscillations(ts, dev, t_end) -> dict:
    """Oscillations of `dev = x − x_∞` inside the channel's own transient `[0, t_end]`.

    The zero crossings of `dev` (linear interpolation) in the window are counted:
    `oscillations = crossings/2` (two crossings per full oscillation) and
    `period = 2 (t_last − t_first)/(crossings − 1)`, the mean spacing of successive
    crossings doubled (`None` with fewer than two crossings). For a damped sinusoid the
    crossings are exactly half a period apart, so both are exact there.
    """
    ts, dev = np.asarray(ts, dtype=float), np.asarray(dev, dtype=float)
    keep = ts <= t_end
    t, d = ts[keep], dev[keep]
    i = np.nonzero(np.signbit(d[:-1]) != np.signbit(d[1:]))[0]
    i = i[d[i] != d[i + 1]]
    tc = t[i] - d[i] * (t[i + 1] - t[i]) / (d[i + 1] - d[i])
    period = float(2.0 * (tc[-1] - tc[0]) / (tc.size - 1)) if tc.size >= 2 else None
    return {"crossings": int(tc.size), "oscillations": 0.5 * tc.size, "period_s": period}


def path_shapes(geometry: jaxhex.Geometry, ts, X, final, rod: int = MASTER) -> dict:
    """What Figs. 9 and 12 show, measured.

    - Fig. 9 (pole path from O₁ to O₂ "within an ellipsoidal region"): the 2σ
      covariance ellipsoid of the pole path (semi-axes, middle/major and minor/major
      ratios: a straight segment has middle/major → 0) and the minimum-area x–y
      ellipse.
    - Fig. 12 (hinge A in the y–z plane, "spiral character, completed when the platform
      enters the position"): `paper000_common.spiral_measures` of the hinge path about
      its final point, in windows of the path's loop period (strongest rotating
      component of y + i z).
    """
    ts = np.asarray(ts)
    pole = np.asarray(X)[:, :3]
    xy = pc.enclosing_ellipse(pole[:, :2])
    hinge = hinge_displacement(geometry, X, rod)
    hinge_final = hinge_displacement(geometry, np.asarray(final)[None, :], rod)[0]
    yz = hinge[:, 1:] - hinge_final[1:]
    loop = pc.loop_frequency(ts, yz)
    spiral = pc.spiral_measures(ts, yz, np.zeros(2), 1.0 / loop["f"])
    return {
        "pole_covariance_ellipsoid": pc.covariance_ellipsoid(pole),
        "pole_xy_enclosing_ratio": xy["ratio"],
        "hinge_yz_loop_frequency_hz": loop["f"],
        "hinge_yz_spiral": spiral,
    }


def coupled_initial_state(model: jaxhex.Hexapod, twist0) -> jaxhex.State:
    """At the impact: platform at the nominal pose with the kinematic twist; every rod
    top moving with its platform joint (`u̇_R = η̇ = α Ẋ0`, hinges relaxed), modes at rest."""
    rest = model.rest_state()
    eta_rate = jaxhex.inverse_jacobian(model.geometry) @ twist0
    platform = jaxhex.PlatformState(
        rest.platform.position, twist0[:3], rest.platform.attitude, twist0[3:]
    )
    rods = eqx.tree_at(lambda r: r.top_rate, rest.rods, eta_rate)
    return jaxhex.State(platform, rods)


def coupled_run(model: jaxhex.Hexapod, drive: jaxhex.StopDrive, ts, rod: int = MASTER):
    """The coupled model: `simulate` with `d_rod = −δ(t)` and the impact twist as `y0`."""
    twist0 = impact_twist(model.geometry, drive.V_0, rod)
    excitation = jaxhex.Excitation(drive=StopSignal(drive, master_mask(rod)))
    return jaxhex.simulate(
        model,
        excitation,
        ts,
        y0=coupled_initial_state(model, twist0),
        outputs=("elongation", "hinge_force"),
        max_steps=400_000,
    )


def hinge_displacement(geometry: jaxhex.Geometry, X, rod: int = MASTER) -> np.ndarray:
    """Displacement of platform hinge `rod` (m), small angles: `Δp + θ × b`, shape (n, 3)."""
    X = np.asarray(X)
    return X[:, :3] + np.cross(X[:, 3:], np.asarray(geometry.platform_joints[rod]))


def drive_ode(drive: jaxhex.StopDrive, ts) -> np.ndarray:
    """`δ(ts)` from a tight Dopri8 solve of paper 001 eq. 3."""
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(jaxhex.stop_ode_rhs),
        diffrax.Dopri8(),
        t0=0.0,
        t1=float(ts[-1]),
        dt0=float(drive.time_constant) / 20.0,
        y0=jnp.array([0.0, float(drive.entry_speed)]),
        args=drive,
        saveat=diffrax.SaveAt(ts=jnp.asarray(ts)),
        stepsize_controller=diffrax.PIDController(rtol=1e-12, atol=1e-16),
        max_steps=200_000,
    )
    return np.asarray(sol.ys[:, 0])


def drive_report(drive: jaxhex.StopDrive) -> tuple[dict, dict]:
    ts = np.linspace(0.0, 0.02, 2001)
    closed = np.asarray(jaxhex.stop_response(drive, ts))
    ode = drive_ode(drive, ts)
    printed = np.asarray(jaxhex.stop_response_printed(drive, ts))
    K = float(drive.gain)
    m = transient_metrics(ts, closed, K)
    report = {
        "m_e_kg": float(drive.mass),
        "V_e_m_per_s": float(drive.entry_speed),
        "F_c_N": float(drive.F_c),
        "delta_m_m": K,
        "T_s": float(drive.time_constant),
        "xi": float(drive.damping_ratio),
        "damped_frequency_hz": float(drive.damped_frequency / (2 * np.pi)),
        "fade_envelope_2pct_s": float(jaxhex.stop_settling_time(drive, 0.02)),
        "fade_envelope_1pct_s": float(jaxhex.stop_settling_time(drive, 0.01)),
        "fade_band5_s": m["settling_time_s"],
        "oscillations": m["oscillations"],
        "overshoot_pct": m["overshoot_pct"],
        "closed_vs_ode_max_rel_err": float(np.max(np.abs(closed - ode)) / np.max(np.abs(ode))),
        "printed_vs_ode_max_rel_err": float(np.max(np.abs(printed - ode)) / np.max(np.abs(ode))),
        "branch_sign_TVe_minus_xiK": float(
            drive.time_constant * drive.entry_speed - drive.damping_ratio * K
        ),
    }
    return report, {"ts": ts, "closed": closed, "ode": ode, "printed": printed}


def mechanical_bandwidth(model: jaxhex.Hexapod) -> dict:
    """Paper 001 Table 1 puts the mechanical part (with the hydraulic drives) at
    1…20 Hz and 50…500 ms. Returned: the six platform-dominated mode frequencies (Hz) of
    the octahedron and of the shipped prototype (`assemble_linear`, share of kinetic
    energy in the platform > 0.5), the lowest rod-dominated mode of each, and the
    drive-on-the-stop frequency is in the `drive` entry."""
    out = {"paper_band_hz": [1.0, 20.0], "paper_time_ms": [50.0, 500.0]}
    for name, m in (("octahedron", model), ("prototype", jaxhex.load_prototype())):
        modes = pc.linear_modes(m)
        plat = [x["f"] for x in modes if x["platform_share"] > 0.5]
        rods = [x["f"] for x in modes if x["platform_share"] <= 0.5]
        out[name] = {"platform_modes_hz": plat[:6], "lowest_rod_mode_hz": rods[0]}
    return out


def _save_png(fig, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=90)


def _plots(out: Path, drive_curves, kin, ts, X, final, hinge, hinge_final, drive) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    um, mrad, ms = 1e6, 1e3, 1e3

    fig, ax = plt.subplots(figsize=(6.5, 3.6), constrained_layout=True)
    t = drive_curves["ts"] * ms
    ax.plot(t, drive_curves["closed"] * um, lw=1.6, label="closed form (corrected eq. 4)")
    ax.plot(t[::25], drive_curves["ode"][::25] * um, "k.", ms=3, label="ODE (Dopri8)")
    ax.plot(t, drive_curves["printed"] * um, "--", lw=1, label="eq. 4 as printed (arctan)")
    ax.axhline(float(drive.gain) * um, color="grey", lw=0.8)
    ax.axvspan(8, 10, color="tab:green", alpha=0.15, label="paper: fades in 8…10 ms")
    ax.set(xlabel="t (ms)", ylabel="stop deformation δ (µm)", title="Master drive on the stop")
    ax.legend(fontsize=7)
    _save_png(fig, out / "paper001_drive.png")
    written.append("paper001_drive.png")

    fig, axes = plt.subplots(3, 1, figsize=(6.5, 5.5), sharex=True, constrained_layout=True)
    for i, (axx, name) in enumerate(zip(axes, ("x", "y", "z"))):
        axx.plot(ts, X[:, i] * um, lw=1)
        axx.axhline(final[i] * um, color="k", ls="--", lw=0.8, label="eq. 5")
        axx.set_ylabel(f"{name} (µm)")
    axes[0].legend(fontsize=7)
    axes[0].set_title("Pole (centre of mass) translation, coupled model (cf. Fig. 7)")
    axes[-1].set_xlabel("t (s)")
    _save_png(fig, out / "paper001_translation.png")
    written.append("paper001_translation.png")

    fig = plt.figure(figsize=(8, 3.8), constrained_layout=True)
    ax1 = fig.add_subplot(1, 2, 1)
    ax1.plot(X[:, 0] * um, X[:, 1] * um, lw=0.6)
    ax1.plot([0], [0], "go", label="O1 (impact)")
    ax1.plot([final[0] * um], [final[1] * um], "r*", ms=9, label="O2 (eq. 5)")
    ax1.set(xlabel="x (µm)", ylabel="y (µm)", title="pole in the x–y plane")
    ax1.set_aspect("equal", "datalim")
    ax1.legend(fontsize=7)
    ax2 = fig.add_subplot(1, 2, 2, projection="3d")
    ax2.plot(X[:, 0] * um, X[:, 1] * um, X[:, 2] * um, lw=0.5)
    ax2.set(xlabel="x (µm)", ylabel="y (µm)", zlabel="z (µm)", title="spatial (cf. Fig. 9)")
    _save_png(fig, out / "paper001_trajectory.png")
    written.append("paper001_trajectory.png")

    fig, axes = plt.subplots(3, 1, figsize=(6.5, 5.5), sharex=True, constrained_layout=True)
    for axx, i, name in zip(axes, (3, 4, 5), ("ψ", "θ", "φ")):
        axx.plot(ts, X[:, i] * mrad, lw=1)
        axx.axhline(final[i] * mrad, color="k", ls="--", lw=0.8)
        axx.set_ylabel(f"{name} (mrad)")
    axes[0].set_title("Cross-angular displacements, coupled model (cf. Fig. 11)")
    axes[-1].set_xlabel("t (s)")
    _save_png(fig, out / "paper001_angles.png")
    written.append("paper001_angles.png")

    fig, ax = plt.subplots(figsize=(4.8, 4.2), constrained_layout=True)
    ax.plot(hinge[:, 1] * um, hinge[:, 2] * um, lw=0.6)
    ax.plot([0], [0], "go", label="impact")
    ax.plot([hinge_final[1] * um], [hinge_final[2] * um], "r*", ms=9, label="final (eq. 5)")
    ax.set(xlabel="y (µm)", ylabel="z (µm)", title="Hinge U of the master drive (cf. Fig. 12)")
    ax.set_aspect("equal", "datalim")
    ax.legend(fontsize=7)
    _save_png(fig, out / "paper001_hinge_yz.png")
    written.append("paper001_hinge_yz.png")
    plt.close("all")
    return written


def _progress(msg: str, t0: float) -> None:
    print(f"[paper001_stop {time.perf_counter() - t0:6.1f} s] {msg}", flush=True)


def main(quick: bool = False, out_dir=None) -> dict:
    """Run the study; write `paper001_stop.json` and the PNGs; return the numbers."""
    t0 = time.perf_counter()
    out = Path("out/paper001" if out_dir is None else out_dir)
    model = jaxhex.load_config(OCTAHEDRON)
    drive = load_stop(STOP)
    _progress(f"loaded {OCTAHEDRON.name} and {STOP.name}", t0)

    drive_json, drive_curves = drive_report(drive)
    _progress(
        f"drive: δ_m = {drive_json['delta_m_m'] * 1e6:.2f} µm, ξ = {drive_json['xi']:.3f}, "
        f"fade (2 % envelope) {drive_json['fade_envelope_2pct_s'] * 1e3:.2f} ms, closed form vs "
        f"ODE {drive_json['closed_vs_ode_max_rel_err']:.1e}",
        t0,
    )

    kin = kinematics_report(model.geometry)
    kin["along_stroke"] = hinge_velocity_along_stroke(model.geometry, (0.9, 1.0, 1.1, 1.2))
    _progress(
        "V_U/V0 base frame "
        + np.array2string(np.array(kin["V_U_base_frame_over_V0"]), precision=3)
        + ", drive frame "
        + np.array2string(np.array(kin["V_U_drive_frame_over_V0"]), precision=3)
        + f", |V_U| {kin['V_U_magnitude_over_V0']:.3f} (paper {PAPER['V_U_over_V0']})",
        t0,
    )

    delta_m = float(drive.gain)
    static = static_pose(model, delta_m)
    final = static["eq5"]

    duration = 0.25 if quick else 1.5
    dt = 2.5e-4
    ts = jnp.linspace(0.0, duration, int(round(duration / dt)) + 1)
    t_sim = time.perf_counter()
    traj = coupled_run(model, drive, ts)
    X = np.asarray(traj.X)
    t_sim = time.perf_counter() - t_sim
    _progress(f"coupled simulation {duration} s: {int(traj.num_steps)} steps, {t_sim:.1f} s", t0)

    metrics = {name: transient_metrics(ts, X[:, i], final[i]) for i, name in enumerate(CHANNELS)}
    hinge = hinge_displacement(model.geometry, X)
    hinge_final = hinge_displacement(model.geometry, final[None, :])[0]
    end_err = float(np.max(np.abs(X[-1] - final) / np.maximum(np.abs(final), 1e-300)))
    trans_settle = max(metrics[c]["settling_time_s"] for c in ("x", "y", "z"))
    ratio = metrics["psi"]["settling_time_s"] / metrics["phi"]["settling_time_s"]

    shapes = path_shapes(model.geometry, ts, X, final)
    table1 = mechanical_bandwidth(model)
    result = {
        "quick": quick,
        "duration_s": duration,
        "dt_s": dt,
        "band": BAND,
        "definitions": {
            "deviation_scale": "A = max_t |x(t) - x_inf|",
            "settling_time_s": "last time |x - x_inf| > band*A (band 0.05)",
            "overshoot_pct": "100 max(0, max_t sign(x_inf)(x - x_inf)) / |x_inf|",
            "oscillations": "zero crossings of x - x_inf in [0, settling time] / 2",
            "period_s": "2 x mean spacing of those zero crossings",
            "record_period_s": "1/f_peak of the Hann-windowed spectrum of x - x_inf, whole record",
            "drive_fade": "envelope R exp(-xi t/T) below 2 % (1 %) of K; band: as channels",
        },
        "paper": PAPER,
        "config": {"octahedron": str(OCTAHEDRON.relative_to(ROOT)), "stop": str(STOP.name)},
        "drive": drive_json,
        "kinematics": kin,
        "static": {
            "delta_m_m": delta_m,
            "eq5_pose": final.tolist(),
            "jacobian_column_master": static["jacobian_column"].tolist(),
            "linear_static_pose": static["linear_static"].tolist(),
            "linear_static_vs_eq5_max_abs": float(np.max(np.abs(static["linear_static"] - final))),
            "simulation_end_pose": X[-1].tolist(),
            "simulation_end_vs_eq5_max_rel": end_err,
            "hinge_U_final_m": hinge_final.tolist(),
        },
        "coupled": {
            "metrics": metrics,
            "translation_settling_s": trans_settle,
            "psi_over_phi_settling": ratio,
            "num_steps": int(traj.num_steps),
            "wall_time_s": t_sim,
            "hinge_U_max_yz_excursion_m": float(
                np.max(np.hypot(hinge[:, 1] - hinge_final[1], hinge[:, 2] - hinge_final[2]))
            ),
        },
    }
    result["shapes"] = shapes
    result["table1_mechanical_part"] = {
        **table1,
        "translation_settling_s": trans_settle,
        "rotation_settling_s": max(metrics[c]["settling_time_s"] for c in CHANNELS[3:]),
    }
    result["figures"] = _plots(
        out, drive_curves, kin, np.asarray(ts), X, final, hinge, hinge_final, drive
    )
    write_json(out / "paper001_stop.json", result, indent=2)  # strict: NaN → null
    headline.write_result("paper001_stop", result, quick)  # the committed numbers
    for name in CHANNELS:
        m = metrics[name]
        ov = "—" if m["overshoot_pct"] is None else f"{m['overshoot_pct']:.0f} %"
        per = "—" if m["period_s"] is None else f"{m['period_s'] * 1e3:.1f} ms"
        _progress(
            f"{name:>5}: final {m['final']:+.3e}, overshoot {ov}, settling "
            f"{m['settling_time_s']:.3f} s{'' if m['settled'] else ' (not settled)'}, "
            f"{m['oscillations']:.1f} oscillations, period {per}",
            t0,
        )
    _progress(f"wrote {out / 'paper001_stop.json'} and {len(result['figures'])} figures", t0)
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short record for smoke tests")
    parser.add_argument("--out-dir", default=None, help="output directory (default out/paper001)")
    args = parser.parse_args()
    main(quick=args.quick, out_dir=args.out_dir)
