"""Paper 001's cross-angular oscillations: what inertia they need, and the nearest robot.

    python -m experiments.paper001_rotations [--quick] [--out-dir out/paper001]

Paper 001 reports ψ making about 2.5 oscillations in a transient of about 1 s with
about 60 % overshoot, φ with about 25 % overshoot and 1.2 oscillations in a transient
3…4 times shorter, and the rotation an order slower than the translation (which settles
in about 0.1 s). On the octahedron of `data/octahedron.toml` the rotations are *faster*
than the translation. `docs/rotations.md` derives why (the closed-form modes of the
regular octahedron on identical load paths) and what the paper's numbers need; this
script

1. checks the closed forms against the model: the platform eigenvalues of the
   massless-rod 6-DOF model (`paper001_timescales.load_path_matrices`) and the six
   platform modes of the full linear model (`jaxhex.assemble_linear`), for a range of
   the dimensionless inertia `ι = I/(M r²)`;
2. evaluates the bound: the period ratio of the rotation- and translation-dominated
   modes against `ι`, the `ι` (and radius of gyration) that the paper's periods need,
   and the consequences of damping that sits in the legs and hinges (`D = β K`):
   `ζ_j = β ω_j/2`, so the modal damping ratios and settling times of ψ and φ are tied
   to their frequencies;
3. finds by constrained optimisation (bounded variables, Levenberg–Marquardt through
   the closed forms, `optimistix`) the nearest robot to the paper's claims within
   plausible bounds — RMS spread of the platform's mass along each axis ≤ `SPREAD_MAX`
   (`S = m diag(k²)`, `I = tr(S) 1 − S`), rod stiffness, drive and
   hinge damping (the damping located in the legs and hinges) — and, for comparison,
   the same with the inertia and the rod stiffness unbounded (what the paper's numbers
   need);
4. runs both found robots through the coupled model of `paper001_stop` (the stop of
   `data/paper001_stop.toml`, impact twist, full rods) and measures every claim with
   `paper001_stop.transient_metrics`.

`main(quick=False, out_dir=None) -> dict` writes `paper001_rotations.json` and
`paper001_rotations.png` atomically. `--quick`: short coupled records.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

import jaxhex
from experiments import headline
from experiments import paper000_common as pc
from experiments import paper001_stop as stop
from experiments import paper001_timescales as timescales

BAND = math.log(1.0 / stop.BAND)  # settling time ≈ ln(1/band)/(ζω) for one mode
SPREAD_MAX = 0.5  # m: RMS spread of the mass along an axis, ≈ twice the joint radius
# (0.254 m): a platform carrying an arm, as paper 001's damper arm Kr
# What paper 001 reports (the rotation claims), for the residuals and the table.
CLAIMS = {
    "psi_period_s": 1.0 / 2.5,  # ≈ 2.5 oscillations in ≈ 1 s
    "psi_overshoot_pct": 60.0,
    "phi_overshoot_pct": 25.0,
    "psi_over_phi_transient": 3.5,  # 3…4
    "translation_settling_s": 0.1,
}


def overshoot_damping(pct: float) -> float:
    """Damping ratio of one mode whose step response overshoots by `pct` %."""
    r = math.log(pct / 100.0) / math.pi
    return math.sqrt(r * r / (1.0 + r * r))


# --- closed forms (docs/rotations.md) ---------------------------------------------------


def closed_form(k, mass, inertia_diag, r, beta):
    """Modes of the regular octahedron with six identical load paths of stiffness `k`
    (N/m) and damping `β k` (N·s/m), platform `mass` (kg), principal inertia
    `(I_x, I_y, I_z)` (kg·m²) along the octahedron's axes, joint radius `r` (m).

    Returns a dict of `ω` (rad/s) and `ζ` per mode: `z` (4k/M), `phi` (3kr²/(2I_z)),
    and for each tilt pair (x–θ with `I_y`, y–ψ with `I_x`) the translation- and
    rotation-dominated roots of `ι λ² − (2 + ι) λ + 3/2 = 0`, `λ = ω² M/k`,
    `ι = I/(M r²)`. The rotation-dominated root is the one whose mode shape carries
    more kinetic energy in rotation.
    """
    out = {"z": jnp.sqrt(4.0 * k / mass), "phi": jnp.sqrt(1.5 * k * r**2 / inertia_diag[2])}
    for name, inertia in (("psi", inertia_diag[0]), ("theta", inertia_diag[1])):
        iota = inertia / (mass * r**2)
        disc = jnp.sqrt((2.0 + iota) ** 2 - 6.0 * iota)
        lam_hi, lam_lo = (2.0 + iota + disc) / (2 * iota), (2.0 + iota - disc) / (2 * iota)

        # Mode shape (translation u, rotation·r v) of root λ: (1 − λ) u = v/√2.
        def rot_share(lam, iota=iota):
            v = jnp.sqrt(2.0) * (1.0 - lam)
            return iota * v**2 / (1.0 + iota * v**2)

        hi_is_rot = rot_share(lam_hi) > rot_share(lam_lo)
        lam_rot = jnp.where(hi_is_rot, lam_hi, lam_lo)
        lam_tr = jnp.where(hi_is_rot, lam_lo, lam_hi)
        out[name] = jnp.sqrt(lam_rot * k / mass)
        out[f"{name}_translation"] = jnp.sqrt(lam_tr * k / mass)
    return {key: {"omega": w, "zeta": 0.5 * beta * w} for key, w in out.items()}


def octahedron_numbers(model):
    """`(k, β, r, M)` of a regular-octahedron model: series load-path stiffness, its
    damping per stiffness (`b/k` of `load_path_matrices`), joint radius, mass."""
    _, _, _, _, k, b = timescales.load_path_matrices(model)
    r = jnp.linalg.norm(model.geometry.platform_joints[0])
    return k[0], b[0] / k[0], r, model.platform.mass


def check_closed_form(model, iotas) -> list[dict]:
    """Closed-form frequencies against the massless 6-DOF model and, for each, the nearest
    mode of the full linear model (rods with mass), for diagonal inertia `ι M r² 1`."""
    k, beta, r, mass = octahedron_numbers(model)
    rows = []
    for iota in iotas:
        inertia = jnp.eye(3) * iota * mass * r**2
        m = eqx.tree_at(lambda h: h.platform.inertia, model, inertia)
        M6, _, K, *_ = timescales.load_path_matrices(m)
        lam = np.linalg.eigvals(np.linalg.solve(np.asarray(M6), np.asarray(K)))
        massless = np.sort(np.sqrt(np.abs(lam.real)))
        cf = closed_form(k, mass, jnp.full(3, iota * mass * r**2), r, beta)
        closed = np.sort([float(v["omega"]) for v in cf.values()])
        every = np.array([2 * np.pi * x["f"] for x in pc.linear_modes(m)])
        full = np.array([every[np.argmin(np.abs(every - w))] for w in closed])  # nearest mode
        rows.append(
            {
                "iota": float(iota),
                "closed_form_hz": (closed / (2 * np.pi)).tolist(),
                "massless_hz": (massless / (2 * np.pi)).tolist(),
                "full_model_hz": (full / (2 * np.pi)).tolist(),
                "closed_vs_massless_max_rel": float(np.max(np.abs(closed - massless) / massless)),
                "closed_vs_full_max_rel": float(np.max(np.abs(closed - full) / full)),
            }
        )
    return rows


def period_ratio(iota):
    """`T_rot/T_trans` of a tilt pair (y–ψ or x–θ) against `ι = I/(M r²)`."""
    cf = closed_form(1.0, 1.0, jnp.full(3, iota), 1.0, 0.0)
    return cf["psi_translation"]["omega"] / cf["psi"]["omega"]


def iota_for_ratio(target: float) -> float:
    """Smallest `ι` with `T_rot/T_trans = target` (geometric bisection; the ratio grows
    monotonically once the rotation is the slower mode)."""
    lo, hi = 1.0, 1e6
    for _ in range(80):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if float(period_ratio(mid)) < target else (lo, mid)
    return math.sqrt(lo * hi)


# --- the constrained fit -----------------------------------------------------------------

_BOUNDS = {
    # name: (lo, hi) — physical; mapped to ℝ through a sigmoid of the log
    "extent_x": (0.04, SPREAD_MAX),
    "extent_y": (0.04, SPREAD_MAX),
    "extent_z": (0.04, SPREAD_MAX),
    "C": (0.3e6, 3.0e6),
    "drive_damping": (50.0, 2.0e4),
    "hinge_damping": (10.0, 2.0e4),
}
_NAMES = tuple(_BOUNDS)


def _physical(z, bounds):
    lo = jnp.log(jnp.array([bounds[n][0] for n in _NAMES]))
    hi = jnp.log(jnp.array([bounds[n][1] for n in _NAMES]))
    return dict(zip(_NAMES, jnp.exp(lo + (hi - lo) * jax.nn.sigmoid(z))))


def _modes_of(p, model):
    c_h = model.rods.hinge_stiffness[0]
    k = p["C"] * c_h / (p["C"] + c_h)
    beta = k * (p["drive_damping"] / p["C"] ** 2 + p["hinge_damping"] / c_h**2)
    mass = model.platform.mass
    r = jnp.linalg.norm(model.geometry.platform_joints[0])
    s = mass * jnp.stack([p["extent_x"], p["extent_y"], p["extent_z"]]) ** 2
    return closed_form(k, mass, jnp.sum(s) - s, r, beta)  # principal moments of S


def residuals(z, args):
    """Misses of the paper's rotation claims in the modal picture, each in units of a
    tolerance: ψ period (log, 10 %), ψ and φ damping from their overshoots (0.02),
    ψ/φ settling ratio (log, 10 %), translation settling 0.1 s (log, 10 %)."""
    model, bounds = args
    m = _modes_of(_physical(z, bounds), model)
    settle = {key: BAND / (v["zeta"] * v["omega"]) for key, v in m.items()}
    trans = jnp.maximum(settle["psi_translation"], settle["theta_translation"])
    return jnp.stack(
        [
            jnp.log(2 * jnp.pi / m["psi"]["omega"] / CLAIMS["psi_period_s"]) / 0.1,
            (m["psi"]["zeta"] - overshoot_damping(CLAIMS["psi_overshoot_pct"])) / 0.02,
            (m["phi"]["zeta"] - overshoot_damping(CLAIMS["phi_overshoot_pct"])) / 0.02,
            jnp.log(settle["psi"] / settle["phi"] / CLAIMS["psi_over_phi_transient"]) / 0.1,
            jnp.log(trans / CLAIMS["translation_settling_s"]) / 0.1,
        ]
    )


def fit(model, bounds) -> dict:
    """Levenberg–Marquardt on `residuals` within `bounds`; from the middle of the box."""
    solver = optx.LevenbergMarquardt(rtol=1e-10, atol=1e-10)
    sol = optx.least_squares(
        residuals, solver, jnp.zeros(len(_NAMES)), args=(model, bounds), max_steps=2000, throw=False
    )
    p = {k: float(v) for k, v in _physical(sol.value, bounds).items()}
    res = np.asarray(residuals(sol.value, (model, bounds)))
    m = _modes_of(_physical(sol.value, bounds), model)
    at_bound = [n for n in _NAMES if min(abs(math.log(p[n] / b)) for b in bounds[n]) < 1e-3]
    return {
        "parameters": p,
        "residuals": res.tolist(),
        "cost": float(0.5 * res @ res),
        "steps": int(sol.stats["num_steps"]),
        "converged": bool(sol.result == optx.RESULTS.successful),
        "at_bound": at_bound,
        "modes": {
            key: {"f_hz": float(v["omega"]) / (2 * math.pi), "zeta": float(v["zeta"])}
            for key, v in m.items()
        },
    }


def robot(model, p) -> jaxhex.Hexapod:
    """The octahedron with the fitted inertia (principal, along the octahedron's axes),
    rod stiffness and damping (every rod alike)."""
    mass = model.platform.mass
    s = mass * np.array([p["extent_x"], p["extent_y"], p["extent_z"]]) ** 2
    inertia = jnp.asarray(np.sum(s) * np.eye(3) - np.diag(s))
    return eqx.tree_at(
        lambda h: (
            h.platform.inertia,
            h.rods.stiffness,
            h.rods.drive_damping,
            h.rods.hinge_damping,
        ),
        model,
        (
            inertia,
            jaxhex.LinearStiffness(p["C"]),
            jnp.full(6, p["drive_damping"]),
            jnp.full(6, p["hinge_damping"]),
        ),
    )


def _rotation_metrics(ts, X, final) -> dict:
    return {c: stop.transient_metrics(ts, X[:, i], final[i]) for i, c in enumerate(stop.CHANNELS)}


def best_impact_speed(model, drive, ts, speeds) -> tuple[float, np.ndarray]:
    """The impact speed `V_0` (m/s, from `speeds`) whose ψ and φ overshoots come nearest
    to the paper's 60 % and 25 % (sum of squared misses). The model is linear and both
    the impact twist and the stop's `δ(t)` are affine in `V_0`, so two coupled runs give
    every `V_0`: `X(V) = X(0) + V/V_ref (X(V_ref) − X(0))`."""
    final = stop.static_pose(model, float(drive.gain))["eq5"]
    ref = float(drive.V_0)
    still = jaxhex.StopDrive(drive.m1, drive.m2, drive.b_e, drive.c_e, drive.F_c, 0.0)
    X1 = np.asarray(stop.coupled_run(model, drive, ts).X)
    X0 = np.asarray(stop.coupled_run(model, still, ts).X)
    t = np.asarray(ts)

    def miss(v):
        m = _rotation_metrics(t, X0 + v / ref * (X1 - X0), final)
        a, b = m["psi"]["overshoot_pct"], m["phi"]["overshoot_pct"]
        if a is None or b is None:
            return float("inf")
        return (a - CLAIMS["psi_overshoot_pct"]) ** 2 + (b - CLAIMS["phi_overshoot_pct"]) ** 2

    v = min(speeds, key=miss)
    return float(v), X0 + v / ref * (X1 - X0)


def claims_met(model, drive, duration, dt=5e-4) -> dict:
    """Every rotation claim of paper 001 measured on the coupled model (`paper001_stop`
    definitions: 5 % band settling, crossings counted in each channel's own transient),
    at the impact speed that best matches the two overshoots (`best_impact_speed`,
    0.01…10 mm/s; the paper gives no impact speed)."""
    ts = jnp.linspace(0.0, duration, int(round(duration / dt)) + 1)
    v0, X = best_impact_speed(model, drive, ts, np.geomspace(1e-5, 1e-2, 61))
    final = stop.static_pose(model, float(drive.gain))["eq5"]
    m = _rotation_metrics(np.asarray(ts), X, final)
    psi, phi = m["psi"], m["phi"]
    trans = max(m[c]["settling_time_s"] for c in ("x", "y", "z"))
    ratio = psi["settling_time_s"] / phi["settling_time_s"]

    def within(value, lo, hi):
        return bool(value is not None and lo <= value <= hi)

    checks = {
        "psi_2.5_oscillations": within(psi["oscillations"], 2.0, 3.0),
        "psi_transient_1s": within(psi["settling_time_s"], 0.75, 1.25),
        "psi_overshoot_60pct": within(psi["overshoot_pct"], 50.0, 70.0),
        "phi_overshoot_25pct": within(phi["overshoot_pct"], 15.0, 35.0),
        "phi_1.2_oscillations": within(phi["oscillations"], 0.5, 2.0),
        "phi_3_to_4_times_shorter": within(ratio, 3.0, 4.0),
        "translation_0.1s": within(trans, 0.075, 0.125),
        "rotation_order_slower_than_translation": bool(psi["settling_time_s"] >= 5.0 * trans),
    }
    return {
        "impact_speed_m_per_s": v0,
        "metrics": {c: m[c] for c in ("x", "y", "z", "psi", "phi")},
        "translation_settling_s": trans,
        "psi_over_phi_settling": ratio,
        "checks": checks,
        "met": sorted(k for k, v in checks.items() if v),
        "missed": sorted(k for k, v in checks.items() if not v),
        "ts": np.asarray(ts),
        "X": X,
        "final": final,
    }


def _plot(path, iota_grid, ratios, runs, iota_needed):
    plt = pc.matplotlib_pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True)
    ax = axes[0]
    ax.loglog(iota_grid, ratios, lw=1.5, label="rotation / translation period, closed form")
    ax.axhline(1.0, color="grey", lw=0.8)
    ax.axvline(
        iota_needed,
        color="tab:red",
        ls="--",
        lw=1,
        label=f"needed for a ratio 4: ι = {iota_needed:.0f}",
    )
    ax.axvspan(
        1e-2, 1.0, color="tab:green", alpha=0.15, label="compact platform, radius of gyration ≤ r"
    )
    ax.set(xlabel="dimensionless inertia ι = I/(M r²)", ylabel="period ratio (dimensionless)")
    ax.legend(fontsize=7)
    words = {
        "shipped octahedron": "shipped octahedron",
        "bounded": "nearest robot within plausible bounds",
        "inertia_and_stiffness_free": "inertia and rod stiffness free",
    }
    for ax, key, scale, unit, label in (
        (axes[1], 3, 1e3, "mrad", "ψ"),
        (axes[2], 5, 1e3, "mrad", "φ"),
    ):
        for name, run in runs.items():
            ax.plot(run["ts"], run["X"][:, key] * scale, lw=0.8, label=words[name])
        ax.set(xlabel="time after impact (s)", ylabel=f"{label} ({unit})")
        ax.set_title(f"{label} on the coupled model", fontsize=9)
        ax.legend(fontsize=7)
    pc.save_figure(fig, path, dpi=90)


def main(quick: bool = False, out_dir=None) -> dict:
    """Run the four parts; write `paper001_rotations.json` and `.png`; return the dict."""
    t0 = time.perf_counter()
    out = Path("out/paper001" if out_dir is None else out_dir)

    def log(msg):
        print(f"[paper001_rotations {time.perf_counter() - t0:6.1f} s] {msg}", flush=True)

    model = jaxhex.load_config(stop.OCTAHEDRON)
    drive = stop.load_stop(stop.STOP)
    k, beta, r, mass = (float(v) for v in octahedron_numbers(model))
    checks = check_closed_form(
        model, (0.1, 1.0, 10.0) if quick else (0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 100.0)
    )
    log(
        "closed form vs massless model: max rel. "
        f"{max(c['closed_vs_massless_max_rel'] for c in checks):.1e}; vs full model "
        f"{max(c['closed_vs_full_max_rel'] for c in checks):.1e}"
    )
    iota_grid = np.geomspace(1e-2, 1e3, 200)
    ratios = np.array([float(period_ratio(i)) for i in iota_grid])
    iota4 = iota_for_ratio(4.0)
    # The tilt pairs y–ψ and x–θ turn about x and y: their ι takes I_xx and I_yy (I_zz
    # belongs to the twist φ alone).
    inertia_diag = np.diag(np.asarray(model.platform.inertia))
    iota_tilt = {
        "psi (I_xx)": float(inertia_diag[0]) / (mass * r**2),
        "theta (I_yy)": float(inertia_diag[1]) / (mass * r**2),
    }
    iota_shipped = max(iota_tilt.values())
    zeta_psi = overshoot_damping(CLAIMS["psi_overshoot_pct"])
    zeta_phi = overshoot_damping(CLAIMS["phi_overshoot_pct"])
    # With D = βK: ζ_φ/ζ_ψ = ω_φ/ω_ψ and t_ψ/t_φ = (ω_φ/ω_ψ)².
    bound = {
        "k_N_per_m": k,
        "beta_s": beta,
        "joint_radius_m": r,
        "mass_kg": mass,
        "inertia_diagonal_kg_m2": inertia_diag.tolist(),
        "iota_tilt": iota_tilt,
        "period_ratio_tilt": {n: float(period_ratio(i)) for n, i in iota_tilt.items()},
        "iota_with_I_zz_not_a_tilt": float(inertia_diag[2]) / (mass * r**2),
        "iota_shipped": iota_shipped,
        "period_ratio_shipped": float(period_ratio(iota_shipped)),
        "iota_for_period_ratio_4": iota4,
        "gyration_radius_for_period_ratio_4_m": math.sqrt(iota4) * r,
        "inertia_for_period_ratio_4_kg_m2": iota4 * mass * r**2,
        "period_ratio_at_iota_1": float(period_ratio(1.0)),
        "zeta_psi_for_60pct": zeta_psi,
        "zeta_phi_for_25pct": zeta_phi,
        "transient_ratio_implied_by_the_overshoots": (zeta_phi / zeta_psi) ** 2,
        "phi_overshoot_implied_by_ratio_3_to_4_pct": [
            100 * math.exp(-math.pi * z / math.sqrt(1 - z * z))
            for z in (zeta_psi * math.sqrt(3.0), zeta_psi * 2.0)
        ],
    }
    log(
        f"ι shipped {iota_shipped:.3f} (period ratio {bound['period_ratio_shipped']:.2f}); a ratio "
        f"4 needs ι ≥ {iota4:.1f}, i.e. a gyration radius "
        f"{bound['gyration_radius_for_period_ratio_4_m']:.2f} m"
    )
    free = {n: ((b[0], 1e3) if n.startswith("extent") else b) for n, b in _BOUNDS.items()}
    free["C"] = (1e3, 3e6)
    fits = {"bounded": fit(model, _BOUNDS), "inertia_and_stiffness_free": fit(model, free)}
    for name, f in fits.items():
        log(
            f"fit {name}: cost {f['cost']:.3g}, at bounds {f['at_bound']}, parameters "
            + ", ".join(f"{k} {v:.4g}" for k, v in f["parameters"].items())
        )
    duration = 0.5 if quick else 2.5
    runs = {}
    results = {}
    for name, f in (("shipped octahedron", None), *fits.items()):
        m = model if f is None else robot(model, f["parameters"])
        res = claims_met(m, drive, duration)
        runs[name] = res
        results[name] = {k: v for k, v in res.items() if k not in ("ts", "X", "final")}
        log(f"{name}: claims met {res['met']}; missed {res['missed']}")
    result = {
        "quick": quick,
        "claims": CLAIMS,
        "closed_form_check": checks,
        "bound": bound,
        "fits": fits,
        "coupled": results,
    }
    _plot(out / "paper001_rotations.png", iota_grid, ratios, runs, iota4)
    result["wall_time_s"] = time.perf_counter() - t0
    jaxhex.write_json(out / "paper001_rotations.json", pc.to_jsonable(result))
    headline.write_result("paper001_rotations", result, quick)  # the committed numbers
    log(f"wrote {out / 'paper001_rotations.json'}")
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short coupled records")
    parser.add_argument("--out-dir", default=None, help="output directory (default out/paper001)")
    args = parser.parse_args()
    main(quick=args.quick, out_dir=args.out_dir)
