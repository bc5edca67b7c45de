"""Paper 000, Figs. 10–11: a robot on which they hold, designed with the gradient.

    python -m experiments.paper000_design [--quick] [--out-dir DIR]

Paper 000 reports ratios, not parameters: one drive impulse leaves a spiral inside an
ellipse of axis ratio 1.4…1.7 whose axes are the principal stiffness axes, the motion
along the soft axis, the velocity along the stiff axis 0.6…0.7 of that along the soft
one (Fig. 10, conclusion 4); a packet of impulses in rods 1…6 keeps the pole in a
near-circular region and then leaves a fading elliptic spiral (Fig. 11). The shipped
prototype meets only some of these (experiments/paper000.md). This script uses the
differentiable model as a design tool: it searches a physically bounded family of
robots for one that meets all of Fig. 10 at once, by gradient descent (Adam) through
the exact discretisation of the linear model (`jaxhex.simulate_linear`), and then
picks the packet spacing for Fig. 11.

**The family** (`PARAMETERS`, each with its bounds and why): a 6-6 layout with base
pairs at `120°·j ± γ_b/2` and platform pairs at `60° + 120°·j ± γ_p/2` (as
`jaxhex.six_six_layout`), its base joints stretched by `(s_1, s_2)` along axes turned by
`β` about the vertical (a frame that is not three-fold symmetric, paper 000 Fig. 2); a
platform of the prototype's 15 kg whose inertia comes from the RMS spread of its mass
along the platform axes, `S = m diag(k_x², k_y², k_z²)` (`S = ∫ r rᵀ dm`),
`I = tr(S) 1 − S` (a real body: the triangle inequality of the principal moments holds
by construction); one rod stiffness `C` for all rods.
Hinges, drive and modal damping, rod density and section are the prototype's.

**Measures** (exact, as `paper000_impulse.measure` and `paper000_common`): the
minimum-area enclosing ellipse of the pole's x–y path (ratio, major axis against the
soft principal stiffness axis), the ratio of peak velocities along the stiff and soft
axes, and the fading spiral (`spiral_measures`: median openness of the loops ≥ 0.2,
decay to < 10 % within the record). The minimum-area ellipse is not smooth in the
design (its active points jump), so the descent works on smooth surrogates of the same
things — the ellipse fitted to the path's support function (p-norm extents in 16
directions), p-norm peak velocities, the radius-weighted mean openness — and a defect
correction ties them to the exact measures: after each round the surrogate targets are
moved by the ratio target/exact, and the next round descends again.

**Fig. 11** needs a packet spacing, which the paper does not give: the spacings of
`SPACINGS` are run on the robot found for Fig. 10, the most nearly circular packet
phase starts the last rounds, in which the spacing is a variable of the descent too
and the loss adds Fig. 11's surrogates (packet phase near-circular, the phase after it
elliptic and open).

Writes `paper000_design.json`, `paper000_design.png` (convergence), `paper000_fig10.png`,
`paper000_fig11.png` and `paper000.toml` (the robot, every number with its source) to
the output directory (default `out/paper000`). `--quick`: a short record and few steps
(a smoke test; the robot it writes is not the shipped one).
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

import jaxhex
from experiments import headline, paper000_impulse
from experiments import paper000_common as pc

MASS = 15.0  # kg: the prototype's platform + gripper
AMPLITUDE, PULSE = 10e-6, 0.5e-3  # m, s: jaxhex's default drive impulse, rod 1
TARGETS = {"ratio": (1.4, 1.7), "velocity_ratio": (0.6, 0.7), "angle_deg": 10.0}
OPEN_TARGET = 0.3  # surrogate openness aimed at, above the 0.2 of the exact criterion
MIN_CHORD = 0.04  # m: two ball hinges of a pair need ≈ 40 mm between centres
ROD_LENGTH = (0.3, 0.7)  # m: bench-size rods
SPACINGS = (20e-3, 30e-3, 40e-3, 50e-3, 60e-3, 70e-3, 80e-3)  # s, packet spacings tried


@dataclass(frozen=True)
class Parameter:
    name: str
    lo: float
    hi: float
    start: float
    unit: str
    why: str
    log: bool = False


PARAMETERS = (
    Parameter("base_radius", 0.15, 0.40, 0.25, "m", "bench-size base joint circle"),
    Parameter("platform_radius", 0.08, 0.25, 0.15, "m", "platform joint circle"),
    Parameter("height", 0.25, 0.55, 0.40, "m", "pole above the base joint plane"),
    Parameter("base_gap_deg", 8.0, 60.0, 20.0, "deg", "angle within a base pair"),
    Parameter("platform_gap_deg", 8.0, 60.0, 20.0, "deg", "angle within a platform pair"),
    Parameter("stretch_1", 0.8, 1.25, 1.12, "", "base stretch along the first frame axis"),
    Parameter("stretch_2", 0.8, 1.25, 0.90, "", "base stretch along the second frame axis"),
    Parameter("stretch_angle_deg", -90.0, 90.0, 0.0, "deg", "first frame axis from x"),
    Parameter("extent_x", 0.04, 0.25, 0.0845, "m", "RMS spread of the mass along x"),
    Parameter("extent_y", 0.04, 0.25, 0.0828, "m", "RMS spread of the mass along y"),
    Parameter("extent_z", 0.04, 0.25, 0.0416, "m", "RMS spread of the mass along z"),
    Parameter("C", 0.3e6, 3.0e6, 1.0e6, "N/m", "rod + drive stiffness, ≤ c_h", log=True),
)
NAMES = tuple(p.name for p in PARAMETERS)
_LO = np.array([p.lo for p in PARAMETERS])
_HI = np.array([p.hi for p in PARAMETERS])
_LOG = np.array([p.log for p in PARAMETERS])
# Bounds mapped to the unit interval (log scale where `log`), then by a sigmoid to ℝ.
_A = np.where(_LOG, np.log(np.where(_LOG, _LO, 1.0)), _LO)
_B = np.where(_LOG, np.log(np.where(_LOG, _HI, 2.0)), _HI)


def to_physical(z):
    """Unconstrained design vector → the parameters of `PARAMETERS` (inside bounds)."""
    v = _A + (_B - _A) * jax.nn.sigmoid(z)
    return jnp.where(_LOG, jnp.exp(jnp.where(_LOG, v, 0.0)), v)


def to_unconstrained(p):
    p = np.asarray(p, dtype=float)
    s = (np.where(_LOG, np.log(np.where(_LOG, p, 1.0)), p) - _A) / (_B - _A)
    return jnp.asarray(np.log(s) - np.log1p(-s))


def geometry(p) -> jaxhex.Geometry:
    """The layout of the family (module notes) from the physical parameters `p`; the
    round layout is `jaxhex.six_six_layout` (tested)."""
    d = dict(zip(NAMES, p))
    base, top = [], []
    for j in range(3):
        for sign in (-1.0, 1.0):
            ang_a = np.deg2rad(120.0 * j) + sign * jnp.deg2rad(d["base_gap_deg"]) / 2
            base.append(d["base_radius"] * jnp.stack([jnp.cos(ang_a), jnp.sin(ang_a)]))
            pair = j - 1 if sign < 0 else j
            ang_b = np.deg2rad(60.0 + 120.0 * pair) - sign * jnp.deg2rad(d["platform_gap_deg"]) / 2
            top.append(d["platform_radius"] * jnp.stack([jnp.cos(ang_b), jnp.sin(ang_b)]))
    c, s = (
        jnp.cos(jnp.deg2rad(d["stretch_angle_deg"])),
        jnp.sin(jnp.deg2rad(d["stretch_angle_deg"])),
    )
    rot = jnp.array([[c, -s], [s, c]])
    stretch = rot @ jnp.diag(jnp.stack([d["stretch_1"], d["stretch_2"]])) @ rot.T
    base = jnp.stack(base) @ stretch.T
    zeros = jnp.zeros((6, 1))
    return jaxhex.Geometry(
        jnp.concatenate([base, zeros], 1),
        jnp.concatenate([jnp.stack(top), zeros], 1),
        jnp.stack([0.0, 0.0, d["height"]]),
    )


def inertia(p):
    """`I = tr(S) 1 − S`, `S = m diag(k²)` (kg·m²), platform axes."""
    d = dict(zip(NAMES, p))
    s = jnp.diag(MASS * jnp.stack([d["extent_x"], d["extent_y"], d["extent_z"]]) ** 2)
    return jnp.trace(s) * jnp.eye(3) - s


def build(p, prototype: jaxhex.Hexapod) -> jaxhex.Hexapod:
    """The robot of the physical parameters `p`, every other number the prototype's."""
    rods = eqx.tree_at(
        lambda r: r.stiffness, prototype.rods, jaxhex.LinearStiffness(dict(zip(NAMES, p))["C"])
    )
    return jaxhex.Hexapod(geometry(p), jaxhex.RigidPlatform(MASS, inertia(p)), rods)


# --- smooth surrogates -----------------------------------------------------------------


def pnorm(x, p: float = 32.0, weights=None):
    """A smooth maximum of `|x|`: `(mean |x|^p)^{1/p}` (scaled for range), optionally
    weighted (a smooth time window)."""
    w = jnp.ones_like(x) if weights is None else weights
    s = jax.lax.stop_gradient(jnp.max(jnp.abs(x) * (w > 0.5)) + 1e-30)
    return s * (jnp.sum(w * (jnp.abs(x) / s) ** p) / jnp.sum(w)) ** (1.0 / p)


def soft_axis(model):
    """Soft principal stiffness axis in x–y (unit 2-vector, differentiable): the
    in-plane stiffness with z and the rotations condensed out, as `inplane_stiffness`."""
    k = jaxhex.stiffness_matrix(model.geometry, model.series_stiffness())
    cond = k[:2, :2] - k[:2, 2:] @ jnp.linalg.solve(k[2:, 2:], k[2:, :2])
    _, u = jnp.linalg.eigh(0.5 * (cond + cond.T))
    return u[:, 0]


def support_ellipse(xy, axis, n: int = 16, weights=None):
    """Ellipse fitted to the support function of the path: `h(φ)² = α + β cos 2φ +
    γ sin 2φ` by least squares on p-norm extents in `n` directions, `φ` from `axis`.
    Exact for a path that fills an ellipse. Returns (axis ratio, major-axis angle from
    `axis` (rad))."""
    other = jnp.array([-axis[1], axis[0]])
    w = jnp.ones(xy.shape[0]) if weights is None else weights
    d = xy - jnp.sum(w[:, None] * xy, 0) / jnp.sum(w)
    phi = jnp.arange(n) * jnp.pi / n
    u = jnp.cos(phi)[:, None] * axis + jnp.sin(phi)[:, None] * other
    h = jax.vmap(lambda e: pnorm(d @ e, weights=w))(u)
    basis = jnp.stack([jnp.ones(n), jnp.cos(2 * phi), jnp.sin(2 * phi)], 1)
    a, b, c = jnp.linalg.lstsq(basis, h**2)[0]
    r = jnp.sqrt(b**2 + c**2)
    return jnp.sqrt((a + r) / (a - r)), 0.5 * jnp.arctan2(c, b)


def openness(xy, window: int, window_weights=None):
    """Radius-weighted mean openness (minor/major of each window's covariance ellipse)
    over windows of `window` samples, windows below 10 % of the largest radius
    weighted out smoothly (the smooth companion of `spiral_measures`)."""
    n = (xy.shape[0] // window) * window
    w = xy[:n].reshape(-1, window, 2)
    w = w - jnp.mean(w, 1, keepdims=True)
    cov = jnp.einsum("kni,knj->kij", w, w) / window
    lam = jnp.linalg.eigvalsh(cov)
    rho = jnp.sqrt(jnp.maximum(lam[:, 0], 0.0) / lam[:, 1])
    r = jnp.sqrt(lam[:, 1])
    weight = jax.nn.sigmoid((r / jnp.max(r) - 0.1) / 0.02)
    if window_weights is not None:
        weight = weight * window_weights[: weight.shape[0]]
    return jnp.sum(weight * rho) / jnp.sum(weight)


class Case(eqx.Module):
    """What a design step needs: the prototype (its rods), the excitation, the times."""

    prototype: jaxhex.Hexapod
    excitation: jaxhex.Excitation
    ts: jax.Array
    window: int = eqx.field(static=True)


def surrogates(z, case: Case):
    model = build(to_physical(z), case.prototype)
    traj = jaxhex.simulate_linear(model, case.excitation, case.ts, outputs=("state",))
    xy, v = traj.X[:, :2], traj.state.platform.velocity[:, :2]
    soft = soft_axis(model)
    stiff = jnp.array([-soft[1], soft[0]])
    ratio, angle = support_ellipse(xy, soft)
    vel = pnorm(v @ stiff) / pnorm(v @ soft)
    return {
        "ratio": ratio,
        "angle": angle,
        "velocity_ratio": vel,
        "openness": openness(xy, case.window),
    }


def packet_surrogates(z, spacing_z, case: Case):
    """Fig. 11's smooth measures: the packet phase's and the later phase's support
    ellipses (ratio) and the later phase's openness; the phases split by a smooth
    time window at `6·spacing + τ`, the spacing (s) from its own bounded variable."""
    model = build(to_physical(z), case.prototype)
    spacing = spacing_of(spacing_z)
    drive = jaxhex.HalfSine(jnp.full(6, AMPLITUDE), spacing * jnp.arange(6.0), PULSE)
    X = jaxhex.simulate_linear(model, jaxhex.Excitation(drive=drive), case.ts).X[:, :2]
    soft = soft_axis(model)
    split = 6.0 * spacing + PULSE
    during = jax.nn.sigmoid((split - case.ts) / 2e-3)
    r_during, _ = support_ellipse(X, soft, weights=during)
    r_after, _ = support_ellipse(X, soft, weights=1.0 - during)
    dt = case.ts[1] - case.ts[0]
    mids = (jnp.arange(case.ts.shape[0] // case.window) + 0.5) * case.window * dt
    late = jax.nn.sigmoid((mids - split) / 5e-3)
    return {
        "packet_ratio": r_during,
        "fading_ratio": r_after,
        "fading_openness": openness(X, case.window, late),
    }


SPACING = (20e-3, 100e-3)  # s: bounds of the packet spacing (an excitation choice)


def spacing_of(spacing_z):
    return SPACING[0] + (SPACING[1] - SPACING[0]) * jax.nn.sigmoid(spacing_z)


def spacing_z_of(spacing):
    u = (spacing - SPACING[0]) / (SPACING[1] - SPACING[0])
    u = min(max(u, 1e-3), 1.0 - 1e-3)  # a scanned spacing may sit on a bound
    return jnp.asarray(math.log(u) - math.log1p(-u))


def combined_loss(zs, case: Case, aims):
    """Fig. 10's loss plus Fig. 11's: the packet phase at most `aims[3]` (near-circular),
    the later phase at least `aims[4]` (elliptic) and open (`aims[5]`)."""
    z, spacing_z = zs[:-1], zs[-1]
    value, s = loss(z, case, aims)
    q = packet_surrogates(z, spacing_z, case)
    r_circle = jax.nn.relu(jnp.log(q["packet_ratio"]) - jnp.log(aims[3])) / math.log(1.25 / 1.1)
    r_ellipse = jax.nn.relu(jnp.log(aims[4]) - jnp.log(q["fading_ratio"])) / math.log(1.45 / 1.25)
    r_open = jax.nn.relu(aims[5] - q["fading_openness"]) / 0.05
    return value + r_circle**2 + r_ellipse**2 + r_open**2, {**s, **q}


_combined_value_and_grad = eqx.filter_jit(jax.value_and_grad(combined_loss, has_aux=True))


def penalties(p):
    """Plausibility: hinge spacing within a pair ≥ `MIN_CHORD`, rods inside
    `ROD_LENGTH` (quadratic beyond, in units of 1 cm)."""
    d = dict(zip(NAMES, p))
    squeeze = jnp.minimum(d["stretch_1"], d["stretch_2"])
    chord_b = 2 * d["base_radius"] * squeeze * jnp.sin(jnp.deg2rad(d["base_gap_deg"]) / 2)
    chord_p = 2 * d["platform_radius"] * jnp.sin(jnp.deg2rad(d["platform_gap_deg"]) / 2)
    lengths = geometry(p).lengths
    pen = jax.nn.relu(MIN_CHORD - chord_b) ** 2 + jax.nn.relu(MIN_CHORD - chord_p) ** 2
    pen += jnp.sum(
        jax.nn.relu(ROD_LENGTH[0] - lengths) ** 2 + jax.nn.relu(lengths - ROD_LENGTH[1]) ** 2
    )
    return 100.0 * pen / 0.01**2


def loss(z, case: Case, aims):
    """Sum of squared misses, each scaled so that the edge of the paper's range is 1."""
    s = surrogates(z, case)
    r_ratio = (jnp.log(s["ratio"]) - jnp.log(aims[0])) / math.log(1.7 / 1.55)
    r_vel = (jnp.log(s["velocity_ratio"]) - jnp.log(aims[1])) / math.log(0.7 / 0.65)
    r_angle = jnp.sin(s["angle"]) / math.sin(math.radians(10.0))
    r_open = jax.nn.relu(aims[2] - s["openness"]) / 0.05
    total = r_ratio**2 + r_vel**2 + r_angle**2 + r_open**2 + penalties(to_physical(z))
    return total, s


_value_and_grad = eqx.filter_jit(jax.value_and_grad(loss, has_aux=True))


# --- exact measures --------------------------------------------------------------------


def exact_measures(model, duration: float, dt: float = 5e-5) -> dict:
    """Fig. 10's measures of `model` under the rod-1 impulse, exactly as the paper 000
    studies define them (`paper000_impulse.measure`, `spiral_measures`)."""
    ts = jnp.linspace(0.0, duration, int(round(duration / dt)) + 1)
    exc = jaxhex.Excitation(drive=jaxhex.impulse(rod=1, amplitude=AMPLITUDE, duration=PULSE))
    traj = jaxhex.simulate_linear(model, exc, ts, outputs=("state",))
    X, V = np.asarray(traj.X), np.asarray(traj.state.platform.velocity)
    t = np.asarray(ts)
    axes = pc.inplane_stiffness(model)
    m = paper000_impulse.measure(t, X, V, axes)
    box = pc.enclosing_ellipse(X[:, :2])
    spiral = pc.spiral_measures(t, X[:, :2], box["centre"], 1.0 / m["loop"]["f"])
    e = m["enclosing_ellipse"]
    return {
        "ratio": e["ratio"],
        "angle_deg": e["major_angle_to_soft_axis_deg"],
        "velocity_ratio": m["velocity_ratio_stiff_over_soft"],
        "spiral": spiral,
        "loop_hz": m["loop"]["f"],
        "stiffness_ratio": axes["k_stiff"] / axes["k_soft"],
        "soft_direction_deg": pc.direction_deg(axes["soft"]),
        "ts": t,
        "X": X,
        "axes": axes,
    }


def fig10_holds(m: dict) -> dict:
    lo, hi = TARGETS["ratio"]
    vlo, vhi = TARGETS["velocity_ratio"]
    checks = {
        "axis_ratio_1.4_1.7": lo <= m["ratio"] <= hi,
        "velocity_ratio_0.6_0.7": vlo <= m["velocity_ratio"] <= vhi,
        "major_axis_within_10deg_of_soft_axis": m["angle_deg"] <= TARGETS["angle_deg"],
        "fading_spiral": m["spiral"]["fading_spiral"],
    }
    return {**checks, "all": all(checks.values())}


def packet_measures(model, spacing, duration, loop_hz, axes, dt=1e-4) -> dict:
    """Fig. 11 on `model`: the packet phase `[0, t_6 + τ + spacing]` (near-circular
    region: enclosing ratio ≤ 1.25) and the phase after it (elliptic: ratio ≥ 1.25, and
    a fading spiral)."""
    ts = jnp.linspace(0.0, duration, int(round(duration / dt)) + 1)
    exc = jaxhex.Excitation(drive=jaxhex.packet(AMPLITUDE, PULSE, spacing))
    X = np.asarray(jaxhex.simulate_linear(model, exc, ts).X)
    t = np.asarray(ts)
    split = 5 * spacing + PULSE + spacing
    during, after = t <= split, t > split
    box_d, box_a = pc.enclosing_ellipse(X[during, :2]), pc.enclosing_ellipse(X[after, :2])
    spiral = pc.spiral_measures(t[after], X[after, :2], box_a["centre"], 1.0 / loop_hz)
    out = {
        "spacing_s": spacing,
        "packet_phase_end_s": split,
        "packet_ratio": box_d["ratio"],
        "fading_ratio": box_a["ratio"],
        "fading_angle_to_soft_deg": pc.line_angle(box_a["major"], axes["soft"]),
        "fading_spiral": spiral,
    }
    out["holds"] = bool(
        out["packet_ratio"] <= 1.25 and out["fading_ratio"] >= 1.25 and spiral["fading_spiral"]
    )
    return out, t, X


def exact_distance(m: dict) -> float:
    """How far the exact measures are from the middle of the paper's ranges, each in
    units of its half-range (the angle in units of 10°)."""
    return float(
        ((m["ratio"] - 1.55) / 0.15) ** 2
        + ((m["velocity_ratio"] - 0.65) / 0.05) ** 2
        + (m["angle_deg"] / 10.0) ** 2
        + (max(0.0, 0.2 - m["spiral"]["median_openness"]) / 0.05) ** 2
    )


# --- the design loop -------------------------------------------------------------------


def _adam(grad_fn, zs, case, aims, steps, history, round_index):
    optimiser = optax.adam(optax.cosine_decay_schedule(0.05, steps, alpha=0.2))
    state = optimiser.init(zs)
    for _ in range(steps):
        (value, s), g = grad_fn(zs, case, jnp.asarray(aims))
        history.append(
            {
                "step": len(history),
                "round": round_index,
                "loss": float(value),
                **{key: float(v) for key, v in s.items()},
            }
        )
        updates, state = optimiser.update(g, state)
        zs = optax.apply_updates(zs, updates)
    return zs


def design(prototype, *, rounds, packet_rounds, steps, duration, dt, exact_duration, log):
    """Adam on the surrogate loss: `rounds` rounds of `steps` on Fig. 10 alone, then
    `packet_rounds` on Figs. 10 and 11 together (the packet spacing a variable too,
    started at the best of a scan), with the defect correction of the surrogate aims
    between rounds. Returns the best design (by the exact criteria, then by the exact
    distance from the middle of the ranges), its spacing and the history."""
    ts = jnp.linspace(0.0, duration, int(round(duration / dt)) + 1)
    exc = jaxhex.Excitation(drive=jaxhex.impulse(rod=1, amplitude=AMPLITUDE, duration=PULSE))
    p0 = np.array([p.start for p in PARAMETERS])
    z = to_unconstrained(p0)
    # Openness windows: one period of the start's lowest lateral mode (static length).
    loop0 = pc.lateral_modes(pc.linear_modes(build(jnp.asarray(p0), prototype)))[0]["f"]
    case = Case(prototype, exc, ts, max(8, int(round(1.0 / (loop0 * dt)))))
    aims = np.array([1.55, 0.65, OPEN_TARGET, 1.1, 1.45, OPEN_TARGET])
    history, rounds_out, best = [], [], None
    spacing = None
    for k in range(rounds + packet_rounds):
        if k < rounds:
            z = _adam(_value_and_grad, z, case, aims, steps, history, k)
        else:
            if spacing is None:  # start the spacing at the best of a scan
                model = build(to_physical(z), prototype)
                ex = exact_measures(model, exact_duration)
                trial = [
                    packet_measures(model, sp, exact_duration, ex["loop_hz"], ex["axes"])[0]
                    for sp in (SPACINGS[:2] if len(history) < 20 else SPACINGS)
                ]
                spacing = min(trial, key=lambda m: m["packet_ratio"])["spacing_s"]
                log(f"packet spacing starts at {spacing * 1e3:.0f} ms (scan)")
            zs = jnp.concatenate([z, spacing_z_of(spacing)[None]])
            zs = _adam(_combined_value_and_grad, zs, case, aims, steps, history, k)
            z, spacing = zs[:-1], float(spacing_of(zs[-1]))
        p = np.asarray(to_physical(z))
        model = build(jnp.asarray(p), prototype)
        ex = exact_measures(model, exact_duration)
        checks = fig10_holds(ex)
        packet = None
        if spacing is not None:
            packet = packet_measures(model, spacing, exact_duration, ex["loop_hz"], ex["axes"])[0]
        last = history[-1]
        rounds_out.append(
            {
                "round": k,
                "step": len(history) - 1,
                "aims": aims.tolist(),
                "parameters": dict(zip(NAMES, p.tolist())),
                "spacing_s": spacing,
                "exact": {key: ex[key] for key in ("ratio", "angle_deg", "velocity_ratio")},
                "exact_openness": ex["spiral"]["median_openness"],
                "exact_fade": ex["spiral"]["final_over_peak"],
                "exact_packet": None
                if packet is None
                else {
                    "packet_ratio": packet["packet_ratio"],
                    "fading_ratio": packet["fading_ratio"],
                    "fading_openness": packet["fading_spiral"]["median_openness"],
                    "holds": packet["holds"],
                },
                "holds": checks,
            }
        )
        msg = (
            f"round {k}: loss {last['loss']:.4f}; exact ratio {ex['ratio']:.3f}, angle "
            f"{ex['angle_deg']:.2f}°, velocity ratio {ex['velocity_ratio']:.3f}, openness "
            f"{ex['spiral']['median_openness']:.3f}; Fig. 10 holds: {checks['all']}"
        )
        if packet is not None:
            msg += (
                f"; packet {spacing * 1e3:.1f} ms: {packet['packet_ratio']:.2f} during, "
                f"{packet['fading_ratio']:.2f} after; Fig. 11 holds: {packet['holds']}"
            )
        log(msg)
        both = checks["all"] and packet is not None and packet["holds"]
        score = (both, checks["all"], -exact_distance(ex))
        if best is None or score > best[0]:
            best = (score, p, spacing)
        # Defect correction: move each surrogate aim by the miss of the exact measure.
        aims = aims * np.array(
            [
                1.55 / ex["ratio"],
                0.65 / ex["velocity_ratio"],
                max(1.0, 0.25 / max(ex["spiral"]["median_openness"], 1e-3)),
                1.0 if packet is None else min(1.0, 1.15 / packet["packet_ratio"]),
                1.0 if packet is None else max(1.0, 1.4 / packet["fading_ratio"]),
                1.0
                if packet is None
                else max(1.0, 0.25 / max(packet["fading_spiral"]["median_openness"], 1e-3)),
            ]
        )
    return best[1], best[2], history, rounds_out


# --- the shipped configuration ---------------------------------------------------------


def _row(v, digits=6):
    return "[" + ", ".join(f"{x:.{digits}f}" for x in v) + "]"


def config_text(p, model, spacing=None) -> str:
    """`paper000.toml`: the found robot, every number with its source."""
    d = dict(zip(NAMES, p))
    g, inert = model.geometry, np.asarray(model.platform.inertia)
    proto = "the shipped prototype's value (data/prototype.toml)"
    found = "found by experiments/paper000_design.py"
    lines = [
        "# jaxhex — a robot on which paper 000's Figs. 10 and 11 hold together.",
        "#",
        "# Paper 000 reports ratios of its robot's response, not the robot. This robot was",
        f"# {found} (python -m experiments.paper000_design):",
        "# gradient descent through the exact discretisation of the linear model over a",
        "# bounded family of 6-6 layouts, platform inertias and rod stiffnesses, every other",
        "# number being the prototype's. The found layout parameters (within their bounds):",
    ]
    for q in PARAMETERS:
        unit = f" {q.unit}" if q.unit else ""
        lines.append(
            f"#   {q.name} = {d[q.name]:.6g}{unit}  ({q.why}; bounds {q.lo:g}…{q.hi:g}{unit})"
        )
    lines += [
        "# The joints below are that layout (base pairs at 120°·j ± γ_b/2 stretched by",
        "# (stretch_1, stretch_2) along axes turned by stretch_angle; platform pairs at",
        "# 60° + 120°·j ± γ_p/2), rounded to 1 µm. SI units.",
        *(
            []
            if spacing is None
            else [
                "# Fig. 11 holds with the packet pulses (10 µm, 0.5 ms, rods 1…6) "
                f"{spacing * 1e3:.1f} ms apart,",
                "# a spacing found by the same script (the paper gives none).",
            ]
        ),
        "",
        "[model]",
        "n_modes = 4             # as the prototype",
        'kinematics = "linear"   # as the prototype: µm-scale motion',
        'variant = "consistent"  # the consistent modal rod model, as the prototype',
        "",
        "[geometry]",
        f'kind = "joints"         # {found}',
        "base_joints = [",
        *[f"    {_row(r)}," for r in np.asarray(g.base_joints)],
        "]",
        "platform_joints = [",
        *[f"    {_row(r)}," for r in np.asarray(g.platform_joints)],
        "]",
        f"pole = {_row(np.asarray(g.pole))}  # m: pole above the base joint plane, {found}",
        "",
        "[platform]",
        f"mass = {MASS}             # kg: {proto}",
        "# kg·m²: I = tr(S) 1 − S, S = m diag(k²), k the RMS spread of the mass along",
        "# x, y, z " + found,
        "inertia = [",
        *[f"    {_row(r, 7)}," for r in inert],
        "]",
        "",
        "[rods]                  # all but the stiffness: " + proto,
    ]
    rods = model.rods
    for key in (
        "density",
        "area",
        "joint_mass",
        "hinge_stiffness",
        "hinge_damping",
        "drive_damping",
    ):
        lines.append(f"{key} = {float(np.asarray(getattr(rods, key))[0])!r}")
    lines += [
        f"modal_damping = {float(np.asarray(rods.modal_damping)[0, 0])!r}",
        "",
        "[rods.stiffness]",
        'kind = "linear"',
        f"C = {float(d['C']):.1f}  # N/m: {found} (bounds 0.3e6…3e6, below the hinge's c_h)",
        "",
    ]
    return "\n".join(lines)


# --- figures ----------------------------------------------------------------------------


def _plot_convergence(path, history, rounds_out):
    plt = pc.matplotlib_pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), constrained_layout=True)
    step = np.array([h["step"] for h in history])
    axes[0, 0].semilogy(step, [h["loss"] for h in history], lw=1)
    axes[0, 0].set(xlabel="gradient step", ylabel="surrogate loss (dimensionless)")
    axes[0, 0].set_title("loss (targets moved between rounds)", fontsize=9)
    ends = [r["step"] for r in rounds_out]
    panels = (
        (axes[0, 1], "ratio", "ellipse axis ratio", TARGETS["ratio"]),
        (axes[1, 0], "velocity_ratio", "velocity ratio stiff / soft", TARGETS["velocity_ratio"]),
    )
    for ax, key, label, band in panels:
        ax.plot(step, [h[key] for h in history], lw=1, label="smooth surrogate")
        ax.plot(ends, [r["exact"][key] for r in rounds_out], "ks", label="exact, end of round")
        ax.axhspan(*band, color="tab:green", alpha=0.15, label="paper 000's range")
        ax.set(xlabel="gradient step", ylabel=f"{label} (dimensionless)")
        ax.legend(fontsize=7)
    ax = axes[1, 1]
    ax.plot(step, [abs(math.degrees(h["angle"])) for h in history], lw=1, label="surrogate")
    ax.plot(ends, [r["exact"]["angle_deg"] for r in rounds_out], "ks", label="exact, end of round")
    ax.axhspan(0, 10, color="tab:green", alpha=0.15, label="within 10° (paper: along the axis)")
    ax.set(xlabel="gradient step", ylabel="major axis from soft stiffness axis (deg)")
    ax2 = ax.twinx()
    ax2.plot(step, [h["openness"] for h in history], color="tab:purple", lw=0.8, ls="--")
    ax2.set_ylabel("mean loop openness, dashed (dimensionless)")
    ax.legend(fontsize=7, loc="upper right")
    pc.save_figure(fig, path, dpi=90)


def _plot_fig10(path, ex):
    plt = pc.matplotlib_pyplot()
    um = 1e6
    X, t = ex["X"], ex["ts"]
    fig, (ax, ax_r) = plt.subplots(1, 2, figsize=(10, 4.6), constrained_layout=True)
    ax.plot(X[:, 0] * um, X[:, 1] * um, lw=0.3, color="tab:blue", label="pole path")
    box = pc.enclosing_ellipse(X[:, :2])
    e = pc.ellipse_points(box["centre"], box["semi_axes"], box["major"]) * um
    ax.plot(e[:, 0], e[:, 1], color="tab:red", lw=1.2, label="minimum-area enclosing ellipse")
    r = np.max(np.abs(X[:, :2])) * um * 1.1
    for key, style in (("soft", "--"), ("stiff", "-.")):
        v = ex["axes"][key]
        ax.plot(
            [-r * v[0], r * v[0]],
            [-r * v[1], r * v[1]],
            style,
            color="k",
            lw=0.8,
            label=f"{key} principal stiffness axis",
        )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set(xlabel="x (µm)", ylabel="y (µm)")
    ax.set_title(
        f"impulse in rod 1: ratio {ex['ratio']:.2f}, {ex['angle_deg']:.1f}° from the soft axis, "
        f"velocity ratio {ex['velocity_ratio']:.2f}",
        fontsize=9,
    )
    ax.legend(fontsize=7, loc="lower right")
    sp = ex["spiral"]
    ax_r.semilogy(t, np.linalg.norm(X[:, :2], axis=1) * um, lw=0.3, color="grey", label="radius")
    ax_r.semilogy(sp["t_s"], np.asarray(sp["peak_radius_m"]) * um, "o", ms=2, label="peak per loop")
    ax_r.set(xlabel="time (s)", ylabel="distance of the pole from rest (µm)")
    ax_o = ax_r.twinx()
    ax_o.plot(sp["t_s"], sp["openness"], color="tab:purple", lw=0.8, label="loop openness")
    ax_o.set_ylabel("loop openness, minor/major (dimensionless)")
    ax_o.set_ylim(0, 1)
    ax_r.legend(fontsize=7, loc="upper right")
    ax_o.legend(fontsize=7, loc="lower left")
    pc.save_figure(fig, path, dpi=90)


def _plot_fig11(path, t, X, chosen, axes):
    plt = pc.matplotlib_pyplot()
    um = 1e6
    fig, ax = plt.subplots(figsize=(5.5, 5), constrained_layout=True)
    during = t <= chosen["packet_phase_end_s"]
    ax.plot(
        X[during, 0] * um,
        X[during, 1] * um,
        lw=0.6,
        color="tab:orange",
        label="packet phase (pulses in rods 1…6)",
    )
    ax.plot(
        X[~during, 0] * um,
        X[~during, 1] * um,
        lw=0.3,
        color="tab:blue",
        label="after the packet (point 7 on)",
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
        label="soft principal stiffness axis",
    )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set(xlabel="x (µm)", ylabel="y (µm)")
    ax.set_title(
        f"packet, {chosen['spacing_s'] * 1e3:.1f} ms apart: ratio {chosen['packet_ratio']:.2f} "
        f"during, {chosen['fading_ratio']:.2f} after",
        fontsize=9,
    )
    ax.legend(fontsize=7, loc="lower right")
    pc.save_figure(fig, path, dpi=90)


def _clean(m: dict) -> dict:
    return {k: v for k, v in m.items() if k not in ("ts", "X", "axes")}


def main(quick: bool = False, out_dir=None) -> dict:
    """Design the robot; write the JSON, the PNGs and `paper000.toml`; return the dict."""
    start = time.perf_counter()
    out = Path(out_dir) if out_dir is not None else pc.DEFAULT_OUT

    def log(msg):
        print(f"[paper000_design {time.perf_counter() - start:6.1f} s] {msg}", flush=True)

    prototype = jaxhex.load_prototype()
    if quick:
        setup = dict(rounds=1, packet_rounds=1, steps=3, duration=0.6, dt=4e-4, exact_duration=0.8)
    else:
        setup = dict(rounds=3, packet_rounds=2, steps=60, duration=3.0, dt=2e-4, exact_duration=6.0)
    p, spacing, history, rounds_out = design(prototype, log=log, **setup)
    spacing = round(spacing, 4)  # the packet spacing found, to 0.1 ms
    model = build(jnp.asarray(p), prototype)
    out.mkdir(parents=True, exist_ok=True)
    toml_path = out / "paper000.toml"
    with jaxhex.atomic_path(toml_path) as tmp:
        tmp.write_text(config_text(p, model, spacing), encoding="utf-8")
    shipped = jaxhex.load_config(toml_path)  # the rounded numbers, as a user loads them
    final = exact_measures(shipped, setup["exact_duration"])
    holds = fig10_holds(final)
    log(
        f"written robot: ratio {final['ratio']:.3f}, angle {final['angle_deg']:.2f}°, velocity "
        f"ratio {final['velocity_ratio']:.3f}, openness {final['spiral']['median_openness']:.3f},"
        f" fades to {final['spiral']['final_over_peak']:.3f}; Fig. 10 holds: {holds['all']}"
    )
    # The packet spacing found, beside the scan's fixed spacings.
    scan, runs = [], {}
    for sp in sorted({*(SPACINGS[:2] if quick else SPACINGS), spacing}):
        m, t, X = packet_measures(
            shipped, sp, setup["exact_duration"], final["loop_hz"], final["axes"]
        )
        scan.append(m)
        runs[sp] = (t, X)
        log(
            f"packet {sp * 1e3:.1f} ms: ratio {m['packet_ratio']:.2f} during, "
            f"{m['fading_ratio']:.2f} after (openness "
            f"{m['fading_spiral']['median_openness']:.2f}); Fig. 11 holds: {m['holds']}"
        )
    chosen = next(m for m in scan if m["spacing_s"] == spacing)
    lengths = np.asarray(shipped.rod_lengths)
    modes = pc.lateral_modes(pc.linear_modes(shipped))
    result = {
        "study": "paper 000 Figs. 10-11: a robot on which they hold, found with the gradient",
        "quick": quick,
        "setup": setup,
        "parameters": {
            q.name: {"value": float(v), "bounds": [q.lo, q.hi], "unit": q.unit, "why": q.why}
            for q, v in zip(PARAMETERS, p)
        },
        "rod_lengths_m": lengths.tolist(),
        "lateral_modes": [{"f_hz": m["f"], "zeta": m["zeta"]} for m in modes],
        "fig10": {**_clean(final), "holds": holds},
        "fig11": {"found_spacing_s": spacing, "holds": chosen["holds"], "scan": scan},
        "rounds": rounds_out,
        "history": history,
        "config": str(toml_path),
    }
    _plot_convergence(out / "paper000_design.png", history, rounds_out)
    _plot_fig10(out / "paper000_fig10.png", final)
    _plot_fig11(out / "paper000_fig11.png", *runs[chosen["spacing_s"]], chosen, final["axes"])
    result["wall_time_s"] = time.perf_counter() - start
    jaxhex.write_json(out / "paper000_design.json", pc.to_jsonable(result))
    headline.write_result("paper000_design", result, quick)  # the committed numbers
    log(f"wrote {out / 'paper000_design.json'} and {toml_path}")
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few steps, short records")
    parser.add_argument("--out-dir", default=None, help="default experiments/out/paper000")
    args = parser.parse_args()
    main(quick=args.quick, out_dir=args.out_dir)
