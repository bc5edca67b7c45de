"""Synthetic rod-test records, and platform records with rod channels, from independent
finite-element models.

Usage: python -m experiments.make_rod_records [--out data/records/rods] [--only NAME]
       [--list]

Writes the records of `data/records/rods/` (CSV + TOML sidecar, `docs/records.md`),
their truth in the sidecars; deterministic (a rerun writes the same bytes). Like
`experiments/make_records.py` (whose platform reference and helpers it uses) it shares
only the robot's parameter *values* with jaxhex (read through `jaxhex.load_config`):

- **The rod on the test rig.** Rod k is a chain of `n_e` two-node bar elements
  (default 600) with consistent element mass `(m_r/n_e)/6 [[2, 1], [1, 2]]` and element
  stiffness `n_e C(A)`; node 0 (the base end) follows the rig's base motion `u_0(t)`,
  node `n_e` (the top end) is clamped at the static stretch `s`. The interior nodes
  move relative to the line between the end nodes, `u_j = L_j + w_j`,
  `L_j = u_0 (1 − j/n_e) + s j/n_e`: `M_II ẅ + √C D̂ ẇ + C K̂_II w = −ü_0 r`,
  `r_i = Σ_j M_ij (1 − j/n_e)` (a linear field loads no interior node). The damping is
  the chain's own fixed–fixed modes' `ξ_i` (as in make_records.py: the configured values
  for the first modes, the last for all higher), so the chain's mass-normalised modes
  `Φ` (`K̂_II Φ = M_II Φ Ω̂²`, computed numerically) decouple it exactly, whatever
  `C(t)`: `η̈_r + 2 ξ_r ω̂_r √C η̇_r + C ω̂_r² η_r = −(Φᵀ r)_r ü_0`. `C(A)` is the rod
  law at `A = |δ|`, `δ = s − u_0` (linear, or the crisp fuzzy ramp of make_records.py).
  Modes above `RIG_CUTOFF` (50 kHz) are dropped (their share of the readings is
  measured: `cutoff_check` in `[meta]`). Integrated by the generator's own classical
  RK4 at a fixed step (20 per sample), JAX float64.
- **The base tap.** `u_0 = A sin⁴(π (t − t_0)/τ)` on `[t_0, t_0 + τ]` (the sidecar's
  `kind = "tap"`, `target = "base"`), with its exact second derivative.
- **Rig sensors.** Lasers on targets clamped to the rod at `ξ = x/l` = 0.5 (the
  midsection) and 0.2, reading the node displacement there (σ = 0.2 µm, quantised to
  0.05 µm, ±1 mm), sampled at 20 kHz.
- **Platform records with rod channels** (`joint_*`): make_records.py's reference
  (FE rods, free rigid platform, exact kinematics, RK4), with more elements per rod
  (`JOINT_ELEMENTS`) because a rod channel sees the rod's own modes, plus lasers on
  rod targets reading the FE node displacement at `ξ` (linear interpolation between
  nodes; the positions used fall on nodes).

Records (`--list`): `tap_linear` (the linear rods of `robot.toml`, rod 1, stretch 0),
`tap_small` and `tap_large` (the fuzzy rods of `robot_fuzzy.toml`, rod 1, stretch 0 and
30 µm: the small- and the large-amplitude regime), `joint_impulse` (the robot of
`robot.toml`, half-sine drive pulse in rod 1, six platform lasers and two rod lasers).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import tomllib
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from scipy.linalg import eigh

from experiments import make_records as mr

jax.config.update("jax_enable_x64", True)

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUT = REPO / "data" / "records" / "rods"
ROBOT = "robot.toml"
ROBOT_FUZZY = "robot_fuzzy.toml"
# The truth robot of these records: the prototype with mode-by-mode damping inside the
# papers' ξ_i = 0.01…0.001 (paper 000), so that a rod test must tell the modes apart.
MODAL_DAMPING = [0.008, 0.005, 0.003, 0.002]

RIG_ELEMENTS = 600  # bar elements of the rig's rod (frequency error of mode 4 ≈ 2e-5)
RIG_SAMPLE = 0.05e-3  # s: 20 kHz
RIG_SUBSTEPS = 20  # RK4 steps per sample
RIG_CUTOFF = 2 * np.pi * 50e3  # rad/s: chain modes kept
RIG_DURATION = 0.2  # s
TAP_START = 1e-3  # s
TAP = 1.2e-3  # s: τ of the sin⁴ tap (its spectrum falls off above ≈ 3/τ, mode 5's 2.4 kHz)
RIG_SENSORS = (("r1", 0.5), ("r2", 0.2))  # name, ξ = x/l
JOINT_ELEMENTS = 192  # elements per rod of the joint records' platform reference
JOINT_SUBSTEPS = 400  # RK4 steps per 0.5 ms sample (h = 1.25 µs)
JOINT_ROD_SENSORS = (("r1", 1, 0.5), ("r2", 1, 0.25))  # name, rod, ξ


@dataclass(frozen=True)
class RigSpec:
    name: str
    description: str
    config: str  # file name in the output directory
    rod: int
    stretch: float  # m
    amplitude: float  # m, of the tap
    seed: list


RIG_SPECS = (
    RigSpec(
        "tap_linear",
        "rod 1 on the test rig, top end held, sin⁴ base tap (1.5 µm, 1.2 ms, at 1 ms), "
        "linear rods; synthetic, FE rod model",
        ROBOT,
        1,
        0.0,
        1.5e-6,
        [mr.SEED, 500],
    ),
    RigSpec(
        "tap_small",
        "rod 1 on the test rig, top end held at no stretch, sin⁴ base tap (1.5 µm, 1.2 ms, "
        "at 1 ms): the small-amplitude regime (|δ| ≤ 1.5 µm < A_1) of the fuzzy rods; "
        "synthetic, FE rod model",
        ROBOT_FUZZY,
        1,
        0.0,
        1.5e-6,
        [mr.SEED, 501],
    ),
    RigSpec(
        "tap_large",
        "rod 1 on the test rig, top end held at a 30 µm stretch, sin⁴ base tap (3 µm, 1.2 "
        "ms, at 1 ms): the large-amplitude regime (|δ| ≥ 27 µm > A_2) of the fuzzy rods; "
        "synthetic, FE rod model",
        ROBOT_FUZZY,
        1,
        30e-6,
        3e-6,
        [mr.SEED, 502],
    ),
)


# --- robots --------------------------------------------------------------------------


def robot_text(fuzzy: bool) -> str:
    """`robot.toml` / `robot_fuzzy.toml`: the prototype with `MODAL_DAMPING` (and the
    nominal fuzzy stiffness of make_records.py for the fuzzy one)."""
    data = tomllib.loads(mr.PROTOTYPE.read_text(encoding="utf-8"))
    data["rods"]["modal_damping"] = list(MODAL_DAMPING)
    if fuzzy:
        data["rods"]["stiffness"] = {"kind": "fuzzy", **mr.FUZZY}
    header = (
        "jaxhex — the truth robot of the records in this directory.\n"
        "Written by experiments/make_rod_records.py from data/prototype.toml: every value\n"
        "as there except [rods] modal_damping, one ξ_i per mode inside paper 000's\n"
        "0.01…0.001"
        + (", and [rods.stiffness]: the prototype's fuzzy alternative." if fuzzy else ".")
    )
    return mr.to_toml(data, header)


def rod_law(config: Path):
    """The rod law of a configuration (values through jaxhex's loader)."""
    import jaxhex  # values only

    s = jaxhex.load_config(config).rods.stiffness
    if isinstance(s, jaxhex.FuzzyStiffness):
        return mr.FuzzyLaw(
            *(np.asarray(getattr(s, k), float) for k in ("C_m", "C_a", "A_1", "A_2"))
        )
    return mr.LinearLaw(np.asarray(s.C, float))


# --- the rod on the rig ----------------------------------------------------------------


def rig_chain(rod_mass: float, xi: np.ndarray, n_e: int, c_max: float, cutoff: float):
    """The rig chain's modes: `(ω̂, Φ, f, ξ_r)` — unit-stiffness (C = 1 N/m) frequencies
    (rad/s), mass-normalised interior modes `(n_e − 1, n)`, base-acceleration loads
    `f = −Φᵀ r` and damping ratios, for the modes below `cutoff` (rad/s) at the
    stiffness `c_max` (N/m)."""
    mass, stiff = mr.bar_chain(rod_mass, 0.0, n_e)  # nodes 1…n_e; node 0 clamped
    full_m = np.zeros((n_e + 1, n_e + 1))
    full_m[1:, 1:] = mass
    m_e = rod_mass / n_e
    full_m[0, 0] += m_e / 3.0
    full_m[0, 1] += m_e / 6.0
    full_m[1, 0] += m_e / 6.0
    m_w, k_w = mass[:-1, :-1], stiff[:-1, :-1]  # interior nodes 1…n_e − 1
    lam, phi = eigh(k_w, m_w)
    omega = np.sqrt(lam)
    keep = omega * math.sqrt(c_max) < cutoff
    line = 1.0 - np.arange(n_e + 1) / n_e  # L_j per unit u_0 (top end fixed)
    r = full_m[1:-1] @ line
    xi_all = np.concatenate([xi, np.full(max(n_e - 1 - xi.size, 0), xi[-1])])[: n_e - 1]
    return omega[keep], phi[:, keep], -(phi[:, keep].T @ r), xi_all[keep]


def tap(t, amplitude, start, duration):
    """`(u_0, ü_0)` of the sin⁴ tap."""
    th = np.pi * (t - start) / duration
    inside = (t >= start) & (t <= start + duration)
    s, c = jnp.sin(th), jnp.cos(th)
    u = jnp.where(inside, amplitude * s**4, 0.0)
    acc = amplitude * (np.pi / duration) ** 2 * (12 * s**2 * c**2 - 4 * s**4)
    return u, jnp.where(inside, acc, 0.0)


@partial(jax.jit, static_argnames=("n_samples", "substeps"))
def _integrate_rig(par, *, n_samples: int, substeps: int):
    """RK4 over the chain's modal coordinates; returns `(η, η̇, η̈, u_0, ü_0)` at the
    samples."""
    h = par["h"]

    def law(t):
        u0, acc = tap(t, par["amplitude"], par["start"], par["duration"])
        amp = jnp.abs(par["stretch"] - u0)
        w = jnp.clip((par["A_2"] - amp) / (par["A_2"] - par["A_1"]), 0.0, 1.0)
        return par["C_a"] + w * (par["C_m"] - par["C_a"]), u0, acc

    def rates(t, eta, rate):
        c, _, acc = law(t)
        accel = (
            par["load"] * acc
            - 2.0 * par["xi"] * par["omega"] * jnp.sqrt(c) * rate
            - c * par["omega"] ** 2 * eta
        )
        return rate, accel

    def step(n, y):
        eta, rate = y
        t = n * h
        k1 = rates(t, eta, rate)
        k2 = rates(t + h / 2, eta + h / 2 * k1[0], rate + h / 2 * k1[1])
        k3 = rates(t + h / 2, eta + h / 2 * k2[0], rate + h / 2 * k2[1])
        k4 = rates(t + h, eta + h * k3[0], rate + h * k3[1])
        return (
            eta + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
            rate + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
        )

    def sample(y, i):
        y = jax.lax.fori_loop(i * substeps, (i + 1) * substeps, step, y)
        return y, y

    zero = jnp.zeros_like(par["omega"])
    _, (eta, rate) = jax.lax.scan(sample, (zero, zero), jnp.arange(n_samples - 1))
    eta = jnp.concatenate([zero[None], eta])
    rate = jnp.concatenate([zero[None], rate])
    ts = jnp.arange(n_samples) * par["sample"]
    accel = jax.vmap(lambda t, e, r: rates(t, e, r)[1])(ts, eta, rate)
    _, u0, acc0 = jax.vmap(law)(ts)
    return eta, rate, accel, u0, acc0


def simulate_rig(
    spec: RigSpec, config: Path, n_e: int = RIG_ELEMENTS, cutoff: float = RIG_CUTOFF
) -> dict:
    """The clean readings of a rig record (node displacements at the sensors), and the
    elongation."""
    robot = mr.load_robot(config)
    law = rod_law(config).params()
    k = spec.rod - 1
    c_max = max(float(np.asarray(law["C_m"])[k]), float(np.asarray(law["C_a"])[k]))
    omega, phi, load, xi = rig_chain(robot.rod_mass[k], robot.modal_damping, n_e, c_max, cutoff)
    n_samples = int(round(RIG_DURATION / RIG_SAMPLE)) + 1
    par = {
        "h": RIG_SAMPLE / RIG_SUBSTEPS,
        "sample": RIG_SAMPLE,
        "amplitude": spec.amplitude,
        "start": TAP_START,
        "duration": TAP,
        "stretch": spec.stretch,
        "omega": omega,
        "load": load,
        "xi": xi,
        **{name: float(np.asarray(v)[k]) for name, v in law.items()},
    }
    start = time.perf_counter()
    eta, _, _, u0, _ = (
        np.asarray(a)
        for a in _integrate_rig(
            {key: jnp.asarray(v) for key, v in par.items()},
            n_samples=n_samples,
            substeps=RIG_SUBSTEPS,
        )
    )
    wall = time.perf_counter() - start
    read = []
    for _, pos in RIG_SENSORS:
        j = int(round(pos * n_e))
        if abs(j - pos * n_e) > 1e-9:
            raise ValueError(f"sensor at ξ = {pos} is not on a node of {n_e} elements")
        line = u0 * (1 - j / n_e) + spec.stretch * j / n_e
        read.append(line + eta @ phi[j - 1])
    ts = np.arange(n_samples) * RIG_SAMPLE
    return {
        "ts": ts,
        "clean": np.stack(read, 1),
        "elongation": spec.stretch - u0,
        "wall": wall,
        "modes": int(omega.size),
        "omega": omega,
    }


def rig_sensor_tables(rod: int) -> list[dict]:
    return [
        {
            "name": name,
            "rod": rod,
            "kind": "displacement",
            "position": pos,
            "range": mr.RANGE,
            "noise": mr.NOISE,
            "resolution": mr.RESOLUTION,
        }
        for name, pos in RIG_SENSORS
    ]


def csv_text(ts, readings, names) -> str:
    rows = [",".join(["t", *names])]
    for t, row in zip(ts, readings):
        rows.append(",".join([f"{t:.6f}", *(f"{x:.6e}" for x in row)]))
    return "\n".join(rows) + "\n"


def truth(config: Path, rod: int) -> dict:
    import jaxhex  # values only

    m = jaxhex.load_config(config)
    s = m.rods.stiffness
    length, area = np.asarray(m.rod_lengths), np.asarray(m.rods.area)
    out = {"rod_lengths": [float(x) for x in length], "density": float(m.rods.density[0])}
    out["area"] = float(area[0])
    if isinstance(s, jaxhex.FuzzyStiffness):
        for key in ("C_m", "C_a", "A_1", "A_2"):
            out[key] = float(np.asarray(getattr(s, key))[0])
        out["E_m"] = [float(x) for x in np.asarray(s.C_m) * length / area]
        out["E_a"] = [float(x) for x in np.asarray(s.C_a) * length / area]
    else:
        out["C"] = float(np.asarray(s.C)[0])
        out["E"] = [float(x) for x in np.asarray(s.C) * length / area]
    out["modal_damping"] = [float(x) for x in np.asarray(m.rods.modal_damping)[0]]
    out["modal_damping_note"] = (
        "xi_i of the FE chain's own fixed-fixed modes (the first listed, the last for all "
        "higher modes)"
    )
    return out


def robot_truth(config: Path) -> dict:
    """The robot's other identifiable values (platform records determine them)."""
    rods = tomllib.loads(config.read_text(encoding="utf-8"))["rods"]
    keys = ("joint_mass", "hinge_stiffness", "hinge_damping", "drive_damping")
    return {k: float(rods[k]) for k in keys}


def rig_truth(spec: RigSpec, config: Path) -> dict:
    out = truth(config, spec.rod)
    k = spec.rod - 1
    law = rod_law(config)
    amp = np.array([spec.stretch])
    c = float(law.secant(np.full(6, amp[0]))[k])
    out["C"] = c
    out["E"] = c * out["rod_lengths"][k] / out["area"]
    out["E_note"] = f"E = C(A) l/s_e of rod {spec.rod} at the rig's stretch A = {spec.stretch} m"
    return out


def write_rig(spec: RigSpec, out: Path) -> dict:
    config = out / spec.config
    res = simulate_rig(spec, config)
    sensors = rig_sensor_tables(spec.rod)
    read = mr.measure(res["clean"], sensors, np.random.default_rng(spec.seed))
    check = simulate_rig(spec, config, cutoff=RIG_CUTOFF / 2)
    cutoff_change = float(np.max(np.abs(check["clean"] - res["clean"])))
    meta = {
        "generator": "experiments/make_rod_records.py",
        "reference_model": (
            f"rod {spec.rod} as {RIG_ELEMENTS} two-node bar elements (consistent mass), "
            "ends prescribed (base tap, top clamped at the stretch), solved in the chain's "
            f"own fixed-fixed modes below {RIG_CUTOFF / 2 / np.pi / 1e3:.0f} kHz "
            f"({res['modes']} modes), classical RK4 with {RIG_SUBSTEPS} steps per sample"
        ),
        "cutoff_check": (
            f"max change of the clean readings with the cutoff halved: {cutoff_change:.3g} m"
        ),
        "sampling": RIG_SAMPLE,
        "seed": spec.seed,
        "noise_model": "as in make_records.py: Gaussian noise, then rounded to the resolution",
        "max_abs_elongation": float(np.max(np.abs(res["elongation"]))),
        "min_abs_elongation": float(np.min(np.abs(res["elongation"]))),
    }
    sidecar = {
        "config": spec.config,
        "description": spec.description,
        "meta": meta,
        "rig": {"stretch": spec.stretch},
        "rod_sensor": sensors,
        "excitation": [
            {
                "kind": "tap",
                "target": "base",
                "rod": spec.rod,
                "amplitude": spec.amplitude,
                "duration": TAP,
                "start": TAP_START,
            }
        ],
        "truth": rig_truth(spec, config),
    }
    names = [s["name"] for s in sensors]
    mr.write_text(out / f"{spec.name}.csv", csv_text(res["ts"], read, names))
    mr.write_text(out / f"{spec.name}.toml", mr.to_toml(sidecar))
    return {**res, "read": read, "cutoff_change": cutoff_change}


# --- platform records with rod channels --------------------------------------------------

JOINT_DURATION = 0.15  # s
JOINT_PULSE = 400e-6  # m: half-sine drive pulse, 0.5 ms, rod 1, at 2 ms (as impulse_linear)


def joint_spec(robot_config: Path) -> mr.RecordSpec:
    return mr.RecordSpec(
        "joint_impulse",
        f"half-sine drive impulse in rod 1 ({JOINT_PULSE * 1e6:.0f} µm, 0.5 ms, at 2 ms), "
        "linear rods; six platform lasers and two lasers on rod 1 (midsection, quarter); "
        "synthetic, FE reference model",
        JOINT_DURATION,
        [mr.impulse(1, JOINT_PULSE)],
        mr.LinearLaw(rod_law(robot_config).C),
        False,
        [mr.SEED, 510],
    )


def rod_node_readings(nodes: np.ndarray, drive: np.ndarray, n_e: int) -> np.ndarray:
    """Displacements at the rod sensors from the FE node displacements `(n, 6, n_e)`
    (nodes 1…n_e; node 0, the base end, is fixed)."""
    out = []
    for _, rod, pos in JOINT_ROD_SENSORS:
        j = pos * n_e
        if abs(j - round(j)) > 1e-9:
            raise ValueError(f"rod sensor at ξ = {pos} is not on a node of {n_e} elements")
        j = int(round(j))
        out.append(nodes[:, rod - 1, j - 1] if j > 0 else np.zeros(nodes.shape[0]))
    return np.stack(out, 1)


def write_joint(out: Path) -> dict:
    config = out / ROBOT
    robot = mr.load_robot(config)
    spec = joint_spec(config)
    res = mr.run_record(spec, robot, JOINT_ELEMENTS, JOINT_SUBSTEPS)
    rod_tables = [
        {
            "name": name,
            "rod": rod,
            "kind": "displacement",
            "position": pos,
            "range": mr.RANGE,
            "noise": mr.NOISE,
            "resolution": mr.RESOLUTION,
        }
        for name, rod, pos in JOINT_ROD_SENSORS
    ]
    clean_rods = rod_node_readings(res["nodes"], res["drive"](res["ts"]), JOINT_ELEMENTS)
    read_rods = mr.measure(clean_rods, rod_tables, np.random.default_rng([mr.SEED, 511]))
    names = [s["name"] for s in res["sensors"]] + [t["name"] for t in rod_tables]
    readings = np.concatenate([res["read"], read_rods], axis=1)
    meta = {
        "generator": "experiments/make_rod_records.py (platform: experiments/make_records.py)",
        "reference_model": (
            f"make_records.py's reference with {JOINT_ELEMENTS} bar elements per rod and "
            f"{JOINT_SUBSTEPS} RK4 steps per sample; rod lasers read the FE node displacement"
        ),
        "seed": spec.seed,
        "rod_sensor_seed": [mr.SEED, 511],
        "sampling": mr.SAMPLE,
    }
    sidecar = {
        "config": ROBOT,
        "description": spec.description,
        "meta": meta,
        "sensor": res["sensors"],
        "rod_sensor": rod_tables,
        "excitation": spec.excitation,
        "truth": {**truth(config, 1), **robot_truth(config)},
    }
    text = mr.csv_text(res["ts"], readings, names)
    mr.write_text(out / "joint_impulse.csv", text)
    mr.write_text(out / "joint_impulse.toml", mr.to_toml(sidecar))
    return {**res, "clean_rods": clean_rods}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--only", help="a record name")
    parser.add_argument("--list", action="store_true")
    args = parser.parse_args(argv)
    names = [s.name for s in RIG_SPECS] + ["joint_impulse"]
    if args.list:
        print("\n".join(names))
        return 0
    out = args.out.resolve()
    mr.write_text(out / ROBOT, robot_text(False))
    mr.write_text(out / ROBOT_FUZZY, robot_text(True))
    for spec in RIG_SPECS:
        if args.only and args.only != spec.name:
            continue
        res = write_rig(spec, out)
        print(
            f"{spec.name:<12} {res['wall']:5.1f} s  {res['modes']} chain modes, peak |r| "
            f"{np.max(np.abs(res['clean']), 0) * 1e6} µm, cutoff check "
            f"{res['cutoff_change']:.2e} m",
            flush=True,
        )
    if args.only in (None, "joint_impulse"):
        res = write_joint(out)
        print(
            f"joint_impulse {res['wall']:5.1f} s  peak |r| "
            f"{np.max(np.abs(res['clean_rods']), 0) * 1e6} µm",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
