"""Paper 001's inertial dampers on the prototype; one damper tuned by gradient descent.

Usage: python -m experiments.paper001_dampers [--quick] [--out-dir out/modelext]
(full: ≈ 3–4 min on 2 cores; --quick: 0.1 s records and 2 gradient steps, ≈ 1 min of
CPU; the reverse-mode compile dominates both)

Model: data/prototype.toml (N = 4, linear kinematics) with `jaxhex.DampedHexapod`.
Excitation: a 10 µm, 0.5 ms half-sine drive pulse in rod 1 (the CLI's default impulse).

1. Paper 001's four recommendations against no damper. The paper gives no masses or
   tuning, so: total damper mass 5 % of the platform's (0.75 kg), split equally; every
   damper isotropic and tuned by Den Hartog to the dominant mode — the least damped
   platform mode (20.4 Hz, 2.5 % of critical, it sets the settling time) — with the
   configuration's modal mass ratio `μ = Σ_k m_k |S_k φ|²` (φ mass-normalised, `S_k φ` the
   mode's displacement at the damper). Placements (platform axes, from the pole):
   `D_xyz` at the centre of mass; `D_ψθφ` on an arm of 0.25 m along ±z (the sign where
   the dominant mode moves more); three on the platform-joint circle (r = 0.15 m) at 0°,
   120°, 240°; six at the six platform joints. Measures: peak |Δp| (µm) and |rotation|
   (µrad); settling time = last time the norm exceeds 5 % of the no-damper peak.
2. Gradient tuning: the stiffness k and damping c of the single damper with the larger
   μ (of D_xyz and D_ψθφ), minimising `J = ∫ η(t)² dt`, η the dominant mode's coordinate
   read from the platform pose (mass-weighted projection) over 0.6 s (≈ 2 decay times
   of the undamped mode), by 30 Adam steps through `jaxhex.simulate` (reverse mode),
   from 20 % soft and twice Den Hartog's damping.
   Compared, as `f = √(k/m)/ω_1` and `ξ = c/(2 m ω_1)`, with Den Hartog's H∞ formulas
   (undamped primary, harmonic force) and with the H2 optimum of the same criterion
   (impulse, ∫x²) for the two-mass reduction of the dominant mode, primary damping
   included (Lyapunov equation, Nelder–Mead): the like-with-like reference.

Writes `paper001_dampers.json` and `paper001_dampers.png`.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import scipy.linalg as sl
from scipy.optimize import minimize

import jaxhex
from experiments import headline
from jaxhex import write_json

ROOT = Path(__file__).resolve().parents[1]
MASS_RATIO = 0.05  # total damper mass / platform mass
ARM = 0.25  # m, length of D_ψθφ's arm
SETTLE = 0.05  # settling band, fraction of the no-damper peak
NULL_MASS = 1e-6  # kg: padding dampers with k = c = 0 feel no force (one compile for all)
DT = 0.5e-3  # s, output sampling (the sensor's)


def dominant_mode(model):
    """The least damped platform mode: (ω_1 undamped rad/s, ζ_1, φ mass-normalised)."""
    system = jaxhex.assemble_linear(model)
    m, k = np.asarray(system.M), np.asarray(system.K)
    lam = np.linalg.eigvals(np.asarray(system.state_matrix()))
    lam = lam[lam.imag > 0]
    lam = lam[np.argsort(lam.imag)][:6]  # the six platform modes
    slowest = lam[np.argmin(-lam.real / np.abs(lam))]
    w2, vecs = sl.eigh(k, m)
    j = int(np.argmin(np.abs(np.sqrt(w2) - abs(slowest))))
    return float(np.sqrt(w2[j])), float(-slowest.real / abs(slowest)), vecs[:, j], m


def configurations(model, phi_x):
    """Damper positions of paper 001's four recommendations (platform axes, m)."""
    up, down = np.array([0, 0, ARM]), np.array([0, 0, -ARM])
    motion = [
        np.linalg.norm(np.asarray(jaxhex.attachment_matrix(jnp.asarray(r))) @ phi_x)
        for r in (up, down)
    ]
    angles = np.deg2rad([0.0, 120.0, 240.0])
    radius = float(np.max(np.linalg.norm(np.asarray(model.geometry.platform_joints), axis=1)))
    return {
        "D_xyz (centre of mass)": [np.zeros(3)],
        "D_psi_theta_phi (arm)": [up if motion[0] >= motion[1] else down],
        "three on the perimeter": [radius * np.array([np.cos(a), np.sin(a), 0.0]) for a in angles],
        "six near the hinges": list(np.asarray(model.geometry.platform_joints)),
    }


def modal_mass_ratio(positions, masses, phi_x):
    return float(
        sum(
            m * np.sum((np.asarray(jaxhex.attachment_matrix(jnp.asarray(r))) @ phi_x) ** 2)
            for r, m in zip(positions, masses)
        )
    )


def padded(model, positions, masses, k, c, size=6):
    dampers = [jaxhex.InertialDamper(m, r, kk, cc) for r, m, kk, cc in zip(positions, masses, k, c)]
    dampers += [jaxhex.InertialDamper(NULL_MASS, np.zeros(3), 0.0, 0.0)] * (size - len(dampers))
    return jaxhex.DampedHexapod(model, dampers)


def measures(ts, x, peak_ref):
    trans = np.linalg.norm(x[:, :3], axis=1)
    rot = np.linalg.norm(x[:, 3:], axis=1)

    def settle(s, ref):
        above = np.nonzero(s > SETTLE * ref)[0]
        return float(ts[above[-1]]) if above.size else 0.0

    return {
        "peak_translation_um": float(trans.max() * 1e6),
        "peak_rotation_urad": float(rot.max() * 1e6),
        "settling_translation_s": settle(trans, peak_ref[0]),
        "settling_rotation_s": settle(rot, peak_ref[1]),
    }


def h2_two_mass(mu, zeta1, f, xi):
    """∫ x_1² dt after a unit impulse on a primary (ω_1 = 1, ζ_1) with a damper (μ, f, ξ)."""
    m = np.diag([1.0, mu])
    k = np.array([[1 + mu * f**2, -mu * f**2], [-mu * f**2, mu * f**2]])
    c = np.array([[2 * zeta1 + 2 * xi * mu, -2 * xi * mu], [-2 * xi * mu, 2 * xi * mu]])
    mi = np.linalg.inv(m)
    a = np.block([[np.zeros((2, 2)), np.eye(2)], [-mi @ k, -mi @ c]])
    b = np.concatenate([np.zeros(2), mi @ [1.0, 0.0]])[:, None]
    gram = sl.solve_continuous_lyapunov(a, -b @ b.T)
    return float(gram[0, 0])


_LEGEND = {
    "no damper": "no damper",
    "D_xyz (centre of mass)": "one damper at the centre of mass",
    "D_psi_theta_phi (arm)": "one damper on an arm",
    "three on the perimeter": "three dampers on the perimeter",
    "six near the hinges": "six dampers near the hinges",
}
_OPTIMA = (
    ("den_hartog", "r*", "Den Hartog's H∞ tuning"),
    ("h2_two_mass", "bs", "H₂ optimum of the two-mass model"),
    ("gradient_optimum", "go", "optimum of the gradient search"),
)


def plot(result, curves, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10.5, 3.8), dpi=90)
    for name, (ts, x) in curves.items():
        ax.plot(ts, np.linalg.norm(x[:, :3], axis=1) * 1e6, lw=0.8, label=_LEGEND.get(name, name))
    ax.set_xlabel("t (s)")
    ax.set_ylabel("pole displacement |Δp| (µm)")
    ax.set_title("impulse response with inertial dampers (µm)", fontsize=9)
    ax.legend(fontsize=7)
    hist = result["gradient"]["history"]
    bx.plot(
        [h["f"] for h in hist],
        [h["xi"] for h in hist],
        "k.-",
        lw=0.8,
        label="gradient search (Adam)",
    )
    for key, mark, label in _OPTIMA:
        p = result["gradient"][key]
        bx.plot(p["f"], p["xi"], mark, ms=8, label=label)
    bx.set_xlabel("frequency ratio f = √(k/m)/ω_1 (1)")
    bx.set_ylabel("damping ratio ξ = c/(2 m ω_1) (1)")
    bx.set_title("damper tuning on the least damped platform mode", fontsize=9)
    bx.legend(fontsize=7)
    fig.tight_layout()
    jaxhex.save_figure(fig, path)


def main(quick: bool = False, out_dir=None) -> dict:
    """Run both studies; write JSON and PNG into `out_dir` (default out/modelext)."""
    out_dir = Path(out_dir) if out_dir is not None else ROOT / "out" / "modelext"
    t_end, t_tune, steps = (0.1, 0.05, 2) if quick else (1.5, 0.6, 30)
    model = jaxhex.load_prototype()
    exc = jaxhex.Excitation(jaxhex.impulse(1, 10e-6, 0.5e-3))
    ts = jnp.arange(int(round(t_end / DT)) + 1) * DT
    omega1, zeta1, phi, mass_matrix = dominant_mode(model)
    phi_x = phi[:6]
    m_x = mass_matrix[:6, :6]  # the platform's mass matrix
    m_total = MASS_RATIO * float(model.platform.mass)
    print(f"dominant mode {omega1 / 2 / np.pi:.2f} Hz, ζ = {zeta1:.4f}, X = {np.round(phi_x, 3)}")

    # --- 1. the four recommendations --------------------------------------------------
    rows, curves = {}, {}
    start = time.perf_counter()
    none = padded(model, [], [], [], [])
    traj = jaxhex.simulate(none, exc, ts)
    x0 = np.asarray(traj.X)
    peak_ref = (np.linalg.norm(x0[:, :3], axis=1).max(), np.linalg.norm(x0[:, 3:], axis=1).max())
    rows["no damper"] = measures(np.asarray(ts), x0, peak_ref) | {"mu": 0.0}
    print(f"{'no damper':>24}: {rows['no damper']}")
    curves["no damper"] = (np.asarray(ts), x0)
    for name, positions in configurations(model, phi_x).items():
        masses = [m_total / len(positions)] * len(positions)
        mu = modal_mass_ratio(positions, masses, phi_x)
        f, xi = (float(v) for v in jaxhex.den_hartog(mu))
        k = [m * (f * omega1) ** 2 for m in masses]
        c = [2 * xi * m * omega1 for m in masses]
        traj = jaxhex.simulate(padded(model, positions, masses, k, c), exc, ts)
        x = np.asarray(traj.X)
        rows[name] = measures(np.asarray(ts), x, peak_ref) | {
            "mu": mu,
            "f": f,
            "xi": xi,
            "positions_m": [list(map(float, r)) for r in positions],
            "mass_each_kg": masses[0],
            "stiffness_each_N_per_m": k[0],
            "damping_each_Ns_per_m": c[0],
        }
        curves[name] = (np.asarray(ts), x)
        print(f"{name:>24}: μ = {mu:.4f}, {rows[name]}")
    configs_wall = time.perf_counter() - start

    # --- 2. gradient tuning of one damper ---------------------------------------------
    single = {n: rows[n] for n in ("D_xyz (centre of mass)", "D_psi_theta_phi (arm)")}
    name = max(single, key=lambda n: single[n]["mu"])
    position = np.asarray(single[name]["positions_m"][0])
    mu = single[name]["mu"]
    f_dh, xi_dh = (float(v) for v in jaxhex.den_hartog(mu))
    # η = φ_Xᵀ M_X X / (φ_Xᵀ M_X φ_X): the mode's coordinate from the pose, by the
    # platform's share of mass-orthogonality (≈ 99 % of the mode's mass is the platform's).
    weight = m_x @ phi_x / (phi_x @ m_x @ phi_x)
    ts_tune = jnp.arange(int(round(t_tune / DT)) + 1) * DT
    base = jaxhex.DampedHexapod(model, [jaxhex.InertialDamper(m_total, position, 1.0, 1.0)])

    def loss(log_kc):
        k, c = jnp.exp(log_kc)
        damped = eqx.tree_at(
            lambda d: (d.stiffness, d.damping), base, (jnp.full((1, 3), k), jnp.full((1, 3), c))
        )
        x = jaxhex.simulate(damped, exc, ts_tune).X
        return jnp.log(jnp.sum((x @ weight) ** 2) * DT)

    value_and_grad = eqx.filter_jit(jax.value_and_grad(loss))

    def to_fxi(p):
        return np.sqrt(np.exp(p[0]) / m_total) / omega1, np.exp(p[1]) / (2 * m_total * omega1)

    # Start well off Den Hartog: 20 % soft, twice the damping.
    p = jnp.log(jnp.array([m_total * (0.8 * f_dh * omega1) ** 2, 2 * 2 * xi_dh * m_total * omega1]))
    opt = optax.adam(optax.exponential_decay(0.08, steps, 0.25))
    state = opt.init(p)
    history = []
    start = time.perf_counter()
    for it in range(steps):
        value, grad = value_and_grad(p)
        f, xi = to_fxi(np.asarray(p))
        history.append({"iteration": it, "log_J": float(value), "f": float(f), "xi": float(xi)})
        print(f"  step {it:2d}: log J = {float(value):.5f}, f = {f:.4f}, ξ = {xi:.4f}")
        update, state = opt.update(grad, state, p)
        p = optax.apply_updates(p, update)
    tune_wall = time.perf_counter() - start
    f_g, xi_g = to_fxi(np.asarray(p))
    res = minimize(
        lambda v: np.log(h2_two_mass(mu, zeta1, *np.abs(v))),
        [f_dh, xi_dh],
        method="Nelder-Mead",
        options={"xatol": 1e-7, "fatol": 1e-12},
    )
    f_h2, xi_h2 = np.abs(res.x)

    # The full-model criterion at the three tunings (same window).
    def criterion(f, xi):
        return float(
            loss(jnp.log(jnp.array([m_total * (f * omega1) ** 2, 2 * xi * m_total * omega1])))
        )

    result = {
        "quick": quick,
        "t_end_s": float(ts[-1]),
        "excitation": {"rod": 1, "amplitude_m": 10e-6, "duration_s": 0.5e-3},
        "mass_ratio_total": MASS_RATIO,
        "damper_mass_total_kg": m_total,
        "dominant_mode": {
            "frequency_hz": omega1 / (2 * np.pi),
            "zeta": zeta1,
            "shape_X": list(map(float, phi_x)),
        },
        "settling_band": SETTLE,
        "configurations": rows,
        "configurations_wall_s": configs_wall,
        "gradient": {
            "damper": name,
            "position_m": list(map(float, position)),
            "mu": mu,
            "window_s": float(ts_tune[-1]),
            "criterion": "J = ∫ η² dt over the window, η the dominant mode's coordinate",
            "steps": steps,
            "history": history,
            "wall_s": tune_wall,
            "gradient_optimum": {"f": float(f_g), "xi": float(xi_g), "log_J": criterion(f_g, xi_g)},
            "den_hartog": {"f": f_dh, "xi": xi_dh, "log_J": criterion(f_dh, xi_dh)},
            "h2_two_mass": {"f": float(f_h2), "xi": float(xi_h2), "log_J": criterion(f_h2, xi_h2)},
        },
    }
    print(json.dumps(result["gradient"] | {"history": "…"}, indent=1))
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "paper001_dampers.json", result, indent=2)  # strict: NaN → null
    headline.write_result("paper001_dampers", result, quick)  # the committed numbers
    plot(result, curves, out_dir / "paper001_dampers.png")
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="0.1 s records, 2 gradient steps")
    parser.add_argument("--out-dir", default=None)
    args = parser.parse_args()
    main(quick=args.quick, out_dir=args.out_dir)
