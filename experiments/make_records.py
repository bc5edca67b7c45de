"""Synthetic measurement records from an independent high-fidelity reference model.

Usage: python -m experiments.make_records [--out data/records] [--only NAME] [--list]
       python -m experiments.make_records --robustness [...]   (experiments/robustness_records.py)

Writes the records of `docs/records.md` (CSV + TOML sidecar) with their truth in the
sidecar. `--only` takes a record name (`impulse_linear`, `ensemble/e07`) or a group
(`ensemble`). The output is deterministic: a rerun writes the same bytes.

Any robot: a `RecordSpec` names the robot's TOML (`config`, read through
`jaxhex.load_config` for its values; default the prototype), its sensor layout and its
`[[excitation]]` tables, which may be of kind `impulse`, `packet`, `harmonic` (from rest,
`phase = 0`) or `step` (raised-cosine ramp, `rise_time > 0`), as `jaxhex.signal_from_dict`
reads them (`Drive`). `commented_toml` writes a robot TOML with a comment on every value.
`--robustness` hands over to `experiments/robustness_records.py`, the robustness
benchmark's 30 records, each on a robot of its own. A `sampled` table (`target =
"drive"`) with the spec's `samples` drives the rods by the natural cubic spline through
those samples (docs/records.md), written as the CSV's `d_k` columns of the driven rods.

"Data that no one can tune to": jaxhex identifies its parameters from these records, so
they must not come from jaxhex's own model (an inverse crime). The generator shares
only the robot's parameter *values* (read through `jaxhex.load_config`) and the atomic
file writer with jaxhex;
the model, the integrator, the kinematics and the rotation code are its own:

- **Rods: finite elements, not modes.** Rod k is a chain of `n_e` two-node bar
  elements (default 48) with consistent element mass `(m_r/n_e)/6 [[2, 1], [1, 2]]`,
  `m_r = ρ s_e l`, and element stiffness `n_e C(A)` (so the chain's static stiffness
  is `C`). Node 0 is the base end (`u_0 = 0`: no base motion in these records); the top
  node carries the hinge mass `m_j`. The drive's length change `d(t)` is a uniform
  eigenstrain `d/l`: element force `n_e C (Δu_e − d/n_e)`. `C(A)` is the rod law at
  the rod's total elongation `A = |δ|`, `δ = u_top − u_0 − d`: linear (`C` constant)
  or the crisp fuzzy rule (docs/model.md) `w_m = clip((A_2 − A)/(A_2 − A_1), 0, 1)`,
  `C = w_m C_m + (1 − w_m) C_a`. Drive damping `−b_r (u̇_top − ḋ)` and the hinge
  reaction `−T` act on the top node, `T = c_h (u_top − η) + h_h (u̇_top − η̇)`.
- **Modal damping, defined as in the modal model.** The chain's interior motion
  relative to the quasi-static line between its end nodes, `w_j = u_j − (j/n_e) u_top`
  (j = 1…n_e−1), is expanded in the chain's own fixed–fixed modes, computed
  numerically from its interior mass and stiffness matrices (`K φ = ω² M φ`,
  `φᵀ M φ = 1`). Mode i gets the modal force `−2 ξ_i ω_i q̇_i` (`ξ_i` as configured
  for the first modes, the last given `ξ` for all higher ones), i.e. the dissipation
  function `½ ẇᵀ D_w ẇ` with `D_w = M Φ diag(2 ξ ω) Φᵀ M`, whose generalised force
  acts on the interior nodes and, through `w`, on the top node. The quasi-static
  stretch of the rod (end nodes moving, interior on the line) is undamped by it, as in
  the modal model, where `ξ_i` damps only the `q_i`. With a fuzzy rod the whole chain
  stiffness scales with `C(A)`, so the mode shapes stay and `ω_i ∝ √C(A)`: the
  damping matrix is `√(C(A)/1 N/m) D_w(C = 1 N/m)`, the FE counterpart of
  `2 ξ_i p_i(A)` in the modal model.
- **Platform: a free rigid body.** Pole position and velocity in base axes, a unit
  quaternion for the attitude (platform → base), the body angular velocity `ω` with
  Euler's equations `I ω̇ + ω × I ω = Σ b_k × (Rᵀ n_k) T_k` and the full inertia
  tensor, `q̇ = ½ q ⊗ (0, ω)`. Exact rod kinematics: `r_k = p0 + Δp + R b_k − a_k`,
  `η_k = |r_k| − l_k`, the force `T_k` along the current axis `n_k = r_k/|r_k|`,
  `η̇_k = n_k · (ṗ + (R ω) × (R b_k))`. No gravity: the records are motions about the
  static equilibrium, which is the nominal pose.
- **Integrator.** Its own: classical fourth-order Runge–Kutta with a fixed step of
  5 µs (100 steps per sample; the highest FE chain mode sits at h·ω ≈ 1.1, inside
  RK4's stability bound 2.8), every pulse start and end (and step-ramp start and end)
  on a step boundary, the piece of the drive decided at the step's start so no step
  straddles a kink; JAX float64, `lax.scan`. Other robots set their own element count
  and step (`Reference(robot, law, n_e, substeps)`).
  Convergence in `n_e` and in the step is measured by `experiments/check_reference.py`.
  jaxhex uses diffrax's adaptive Tsit5 on its modal ODE.
- **Sensors.** Laser triangulation: `s = e · (Δp + (R − I) b)` for a platform point `b`
  (platform axes, origin at the pole) and a unit beam direction `e` (base axes),
  sampled every 0.5 ms, plus Gaussian noise (σ = 0.2 µm, NumPy `default_rng` seeded
  per record, seed in `[meta]`), then quantised to the resolution (rounded to the
  nearest multiple of 0.05 µm). A reading outside the ±1 mm range is an error (the
  generator stops rather than clip).

The fuzzy records reference `prototype_fuzzy.toml`, written beside them: the prototype
with `[rods.stiffness] kind = "fuzzy"` and the nominal fuzzy numbers. The ensemble
records each draw their own `C_m`, `C_a` (the same for all six rods of one record) from
the triangular distributions `tri(C_m ∓ ΔC_m)`, `tri(C_a ∓ ΔC_a)` (NumPy
`Generator.triangular`, seed in `[meta]`); their `[truth]` holds the drawn values.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from scipy.interpolate import CubicSpline
from scipy.linalg import eigh

from jaxhex import atomic_path  # file writing only, no model code

jax.config.update("jax_enable_x64", True)

REPO = Path(__file__).resolve().parent.parent
PROTOTYPE = REPO / "data" / "prototype.toml"
DEFAULT_OUT = REPO / "data" / "records"
FUZZY_CONFIG = "prototype_fuzzy.toml"

N_ELEMENTS = 48  # bar elements per rod (≥ 40; convergence: see `check_reference.py`)
SUBSTEPS = 100  # fixed RK4 steps per sample: h = 5 µs (convergence: check_reference.py)

SAMPLE = 0.5e-3  # s: sensor sampling interval (paper 001)
NOISE = 0.2e-6  # m: σ of the reading noise (RF603 accuracy, paper 001)
RESOLUTION = 0.05e-6  # m: quantisation step of a reading
RANGE = 2.0e-3  # m: full measuring range, readings in ±RANGE/2
SEED = 20260401  # base of all seeds: record i's noise uses default_rng([SEED, i])
START = 2e-3  # s: pulse start (a 2 ms quiet pre-trigger stretch in every record)
PULSE = 0.5e-3  # s: half-sine pulse length
# Half-sine amplitudes (m) of the three long records. A 0.5 ms pulse is short against
# the platform periods (11–50 ms), so the platform takes only ≈ 3–8 % of the drive
# amplitude: 400 µm gives 10–30 µm peak readings (50–150 σ of the noise).
IMPULSE_LINEAR = 400e-6
PACKET_LINEAR = 250e-6
# Fuzzy records use 2 ms pulses. A 0.5 ms pulse makes the driven rod ring in its own
# modes 1…10 (0.5–5 kHz, δ up to ≈ 100 µm); the rule C(|δ|) on the instantaneous
# elongation rectifies that ringing into the platform force, so the platform response
# then depends on the phases of high rod modes that no discretisation keeps for long
# (FE 48 → 96 → 192 elements: 2–3 % RMS change, not converging). With 2 ms the
# reference is converged to 2e-5 (check_reference.py).
FUZZY_PULSE = 2e-3
DECAY_FUZZY = 100e-6

# Nominal fuzzy stiffness (docs/model.md, Rod stiffness, prototype.toml's commented alternative).
FUZZY = {"C_m": 0.6e6, "C_a": 1.5e6, "dC_m": 0.1e6, "dC_a": 0.2e6, "A_1": 2.0e-6, "A_2": 8.0e-6}

# Ensemble: (rod, amplitude in m) of the 12 records' 2 ms half-sine pulses, two per
# rod, from 15 µm (after the pulse the rods stay in the small-amplitude and transition
# range) to 260 µm (they start far in the large-amplitude branch and decay into the
# transition range within 0.15 s).
ENSEMBLE = (
    (1, 15e-6),
    (2, 180e-6),
    (3, 35e-6),
    (4, 100e-6),
    (5, 260e-6),
    (6, 25e-6),
    (1, 150e-6),
    (2, 65e-6),
    (3, 220e-6),
    (4, 50e-6),
    (5, 80e-6),
    (6, 120e-6),
)
ENSEMBLE_SEED = [SEED, 999]  # stiffness draws: default_rng(ENSEMBLE_SEED), 12 × (C_m, C_a)
ENSEMBLE_DURATION = 0.15  # s
ENVELOPE_WINDOW = 0.02  # s: windows of the elongation envelope in [meta]

# Laser sensors: points on target faces of the platform. The aluminium disc
# (R = 0.18 m, 20 mm thick) has its centre at DISC from the pole (the pole is the
# centre of mass of disc + offset gripper, prototype.toml [platform]); the horizontal
# beams hit the rim at mid-thickness, the vertical ones the top face. Off-pole heights
# couple rotations into the horizontal beams: the sensor model is exercised in full.
DISC = np.array([-0.012, 0.008, 0.020])
SENSORS = (
    # name, point (platform axes, m), beam direction (base axes)
    # linearised reading s ≈ e·Δp + (b × e)·(ψ, θ, φ):
    ("s1", DISC + [0.180, 0.0, 0.0], (1.0, 0.0, 0.0)),  # x + 0.02 θ − 0.008 φ
    ("s2", DISC + [0.0, 0.180, 0.0], (0.0, 1.0, 0.0)),  # y − 0.02 ψ − 0.012 φ
    ("s3", DISC + [0.0, -0.180, 0.0], (1.0, 0.0, 0.0)),  # x + 0.02 θ + 0.172 φ (yaw)
    ("s4", DISC + [0.160, 0.0, 0.010], (0.0, 0.0, 1.0)),  # z + 0.008 ψ − 0.148 θ
    ("s5", DISC + [-0.080, 0.138564, 0.010], (0.0, 0.0, 1.0)),  # z + 0.147 ψ + 0.092 θ
    ("s6", DISC + [-0.080, -0.138564, 0.010], (0.0, 0.0, 1.0)),  # z − 0.131 ψ + 0.092 θ
)  # condition number 91 with the rotations scaled by 0.15 m: all six observed


# --- the robot's values --------------------------------------------------------------


@dataclass(frozen=True)
class Robot:
    """Parameter values of the robot (NumPy arrays, SI units; per-rod arrays (6,))."""

    base: np.ndarray  # a_k (6, 3), base frame
    top: np.ndarray  # b_k (6, 3), platform frame
    pole: np.ndarray  # p0 (3,)
    mass: float
    inertia: np.ndarray  # (3, 3) about the pole, platform axes
    density: np.ndarray
    area: np.ndarray
    joint_mass: np.ndarray
    hinge_stiffness: np.ndarray
    hinge_damping: np.ndarray
    drive_damping: np.ndarray
    modal_damping: np.ndarray  # ξ_i (n_given,), the last one for all higher modes

    @property
    def lengths(self) -> np.ndarray:
        return np.linalg.norm(self.pole + self.top - self.base, axis=1)

    @property
    def rod_mass(self) -> np.ndarray:
        return self.density * self.area * self.lengths


def load_robot(path: Path = PROTOTYPE) -> Robot:
    """The robot's values from a configuration file, through jaxhex's validated loader
    (used for the values only: the six_six layout gives the joints)."""
    import jaxhex  # values only: nothing of jaxhex's model is used

    return robot_values(jaxhex.load_config(path))


def robot_values(m) -> Robot:
    """The values of a loaded configuration (`jaxhex.load_config`'s result)."""
    g, r, p = m.geometry, m.rods, m.platform
    xi = np.asarray(r.modal_damping)
    if not np.all(xi == xi[:1]):
        raise ValueError("per-rod modal damping is not supported by this generator")

    def arr(x):
        return np.array(x, dtype=float)

    return Robot(
        base=arr(g.base_joints),
        top=arr(g.platform_joints),
        pole=arr(g.pole),
        mass=float(p.mass),
        inertia=arr(p.inertia),
        density=arr(r.density),
        area=arr(r.area),
        joint_mass=arr(r.joint_mass),
        hinge_stiffness=arr(r.hinge_stiffness),
        hinge_damping=arr(r.hinge_damping),
        drive_damping=arr(r.drive_damping),
        modal_damping=arr(xi[0]),
    )


# --- rod laws ------------------------------------------------------------------------


@dataclass(frozen=True)
class LinearLaw:
    """Constant rod stiffness `C` (N/m), per rod."""

    C: np.ndarray

    def secant(self, amplitude: np.ndarray) -> np.ndarray:
        return self.C + 0.0 * amplitude

    def params(self) -> dict:
        # The fuzzy rule with C_m = C_a = C is exactly C (see `_vector_field`).
        return {"C_m": self.C, "C_a": self.C, "A_1": np.zeros(6), "A_2": np.ones(6)}

    def truth(self) -> dict:
        return {"stiffness_law": "linear", "C": _compact(self.C)}


@dataclass(frozen=True)
class FuzzyLaw:
    """Crisp (α = 1) fuzzy rod law of docs/model.md, Rod stiffness with the clipped linear ramp."""

    C_m: np.ndarray
    C_a: np.ndarray
    A_1: np.ndarray
    A_2: np.ndarray

    def secant(self, amplitude: np.ndarray) -> np.ndarray:
        w = np.clip((self.A_2 - amplitude) / (self.A_2 - self.A_1), 0.0, 1.0)
        return w * self.C_m + (1.0 - w) * self.C_a

    def params(self) -> dict:
        return {"C_m": self.C_m, "C_a": self.C_a, "A_1": self.A_1, "A_2": self.A_2}

    def truth(self) -> dict:
        return {
            "stiffness_law": "fuzzy, crisp (alpha = 1), clipped linear ramp",
            "C_m": _compact(self.C_m),
            "C_a": _compact(self.C_a),
            "A_1": _compact(self.A_1),
            "A_2": _compact(self.A_2),
        }


def _compact(x: np.ndarray):
    """A scalar if all six rods share the value, else a list of six floats."""
    x = np.asarray(x, dtype=float)
    return float(x[0]) if np.all(x == x[0]) else [float(v) for v in x]


# --- the finite-element rod ----------------------------------------------------------


def bar_chain(rod_mass: float, joint_mass: float, n_e: int) -> tuple[np.ndarray, np.ndarray]:
    """Mass `M` (kg) and unit stiffness `K` (for C = 1 N/m) over the free nodes 1…n_e of
    a clamped–free chain of `n_e` bar elements; the last node carries `joint_mass`."""
    n = n_e + 1
    mass, stiff = np.zeros((n, n)), np.zeros((n, n))
    m_e = rod_mass / n_e
    for e in range(n_e):
        i = np.ix_([e, e + 1], [e, e + 1])
        mass[i] += m_e / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])
        stiff[i] += n_e * np.array([[1.0, -1.0], [-1.0, 1.0]])
    mass[-1, -1] += joint_mass
    return mass[1:, 1:], stiff[1:, 1:]


def chain_modal_damping(
    mass: np.ndarray, stiff: np.ndarray, xi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Modal damping matrix over the free nodes 1…n_e (for C = 1 N/m) and the chain's
    unit-stiffness fixed–fixed frequencies ω̂_i (rad/s at C = 1 N/m; ω_i = √C ω̂_i).

    Interior relative motion `w = S u`, `S = [I, −x/l]`; `D = Sᵀ M_w Φ diag(2 ξ ω̂) Φᵀ
    M_w S`, with `Φ` the mass-normalised modes of the interior (fixed–fixed) matrices.
    """
    n_e = mass.shape[0]
    m_w, k_w = mass[:-1, :-1], stiff[:-1, :-1]  # interior nodes; m_j is on the top node
    lam, phi = eigh(k_w, m_w)
    omega = np.sqrt(lam)
    xi_all = np.concatenate([xi, np.full(max(n_e - 1 - xi.size, 0), xi[-1])])[: n_e - 1]
    d_w = (m_w @ phi) @ np.diag(2.0 * xi_all * omega) @ (m_w @ phi).T
    s = np.hstack([np.eye(n_e - 1), -(np.arange(1, n_e) / n_e)[:, None]])
    return s.T @ d_w @ s, omega


# --- rotations (own code: Hamilton quaternions (w, x, y, z), platform → base) ---------


def quat_product(a, b):
    """Hamilton product `a ⊗ b`."""
    aw, av = a[0], a[1:]
    bw, bv = b[0], b[1:]
    return jnp.concatenate([(aw * bw - av @ bv)[None], aw * bv + bw * av + jnp.cross(av, bv)])


def quat_matrix(q):
    """Rotation matrix of a quaternion (normalised here)."""
    w, x, y, z = q / jnp.sqrt(q @ q)
    return jnp.array(
        [
            [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
        ]
    )


def rotvec_matrix(v: np.ndarray) -> np.ndarray:
    """`exp([v]×)` by Rodrigues' formula (NumPy)."""
    v = np.asarray(v, dtype=float)
    angle = float(np.sqrt(v @ v))
    k = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    if angle < 1e-8:
        return np.eye(3) + k + 0.5 * k @ k
    return np.eye(3) + math.sin(angle) / angle * k + (1 - math.cos(angle)) / angle**2 * k @ k


# --- drives --------------------------------------------------------------------------


@dataclass(frozen=True)
class Drive:
    """The drive length changes `d_k(t)` (m) of the `[[excitation]]` tables, per rod a sum
    of at most one of each:

    - half-sine pulse `A sin(π (t − t_0)/τ)` on `[t_0, t_0 + τ]` (kinds `impulse`,
      `packet`);
    - harmonic `A sin(ω t + ψ)` from t = 0 (kind `harmonic`, `ω = 2π frequency`);
    - raised-cosine step `A (1 − cos(π (t − t_0)/τ_r))/2` on `[t_0, t_0 + τ_r]`, then
      `A` (kind `step`, `τ_r = rise_time`);
    - sampled `d_k` (kind `sampled`, the CSV's `d1…d6` columns): `samples[i]` at
      `t = i·SAMPLE`, joined by the natural cubic spline through every sample (as
      docs/records.md states), the end values held outside.

    Per-rod arrays `(6,)`; a rod without a term has amplitude 0 in it.
    """

    amplitude: np.ndarray  # half-sine pulses
    start: np.ndarray
    duration: np.ndarray
    harmonic_amplitude: np.ndarray = field(default_factory=lambda: np.zeros(6))
    harmonic_omega: np.ndarray = field(default_factory=lambda: np.zeros(6))  # rad/s
    harmonic_phase: np.ndarray = field(default_factory=lambda: np.zeros(6))
    step_amplitude: np.ndarray = field(default_factory=lambda: np.zeros(6))
    step_start: np.ndarray = field(default_factory=lambda: np.zeros(6))
    step_rise: np.ndarray = field(default_factory=lambda: np.ones(6))
    samples: np.ndarray | None = None  # (n, 6) sampled drive at t = i·SAMPLE (kind sampled)

    @classmethod
    def zero(cls) -> Drive:
        return cls(np.zeros(6), np.zeros(6), np.ones(6))

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """`d(t)` (m), shape `t.shape + (6,)`."""
        t = np.asarray(t, dtype=float)[..., None]
        phase = (t - self.start) / self.duration
        inside = (phase >= 0.0) & (phase <= 1.0)
        pulse = np.where(inside, self.amplitude * np.sin(np.pi * phase), 0.0)
        harmonic = self.harmonic_amplitude * np.sin(self.harmonic_omega * t + self.harmonic_phase)
        ramp = np.clip((t - self.step_start) / self.step_rise, 0.0, 1.0)
        step = self.step_amplitude * 0.5 * (1.0 - np.cos(np.pi * ramp))
        out = pulse + harmonic + step
        if self.samples is not None:
            out = out + self.spline()(np.clip(t[..., 0], 0.0, self.sampled_end()))
        return out

    def spline(self) -> CubicSpline:
        """The natural cubic spline through the samples (scipy's, not jaxhex's)."""
        ts = np.arange(self.samples.shape[0]) * SAMPLE
        return CubicSpline(ts, self.samples, axis=0, bc_type="natural")

    def sampled_end(self) -> float:
        return (self.samples.shape[0] - 1) * SAMPLE

    def spline_pieces(self) -> np.ndarray:
        """Per sample interval the cubic's coefficients `(c_3, c_2, c_1, c_0)` in the
        time since the interval's start, shape `(n, 4, 6)`; the last piece is the end
        value held (`(0, 0, 0, d_n)`)."""
        coef = np.moveaxis(self.spline().c, 0, 1)  # (n − 1, 4, 6)
        hold = np.zeros((1, 4, 6))
        hold[0, 3] = self.samples[-1]
        return np.concatenate([coef, hold])

    @property
    def harmonic(self) -> bool:
        return bool(np.any(self.harmonic_amplitude != 0.0))

    def end(self) -> float | None:
        """End (s) of the last pulse or step ramp; None for a drive with a harmonic (it
        never ends), a sampled drive or without any term."""
        ends = [(self.start + self.duration)[self.amplitude != 0.0]]
        ends.append((self.step_start + self.step_rise)[self.step_amplitude != 0.0])
        ends = np.concatenate(ends)
        if self.harmonic or self.samples is not None or ends.size == 0:
            return None
        return float(np.max(ends))

    def step_windows(self, h: float) -> dict[str, np.ndarray]:
        """First and one-past-last integration step of each rod's pulse (`pulse_on`,
        `pulse_off`) and step ramp (`ramp_on`, `ramp_off`), for steps of `h`; −1 for a
        rod without one. Each kink must fall on a step boundary, so no step straddles one
        and the piece of each term is decided at the step's start."""

        def window(amp, t0, length, what):
            on, off = np.full(6, -1), np.full(6, -1)
            for k in np.flatnonzero(amp):
                for name, t in (("start", t0[k]), ("end", t0[k] + length[k])):
                    n = round(t / h)
                    if abs(n * h - t) > 1e-9 * h:
                        raise ValueError(
                            f"{what} {name} {t} s of rod {k + 1} is off the {h} s grid"
                        )
                on[k], off[k] = round(t0[k] / h), round((t0[k] + length[k]) / h)
            return on, off

        pulse = window(self.amplitude, self.start, self.duration, "pulse")
        ramp = window(self.step_amplitude, self.step_start, self.step_rise, "step ramp")
        return {
            "pulse_on": pulse[0],
            "pulse_off": pulse[1],
            "ramp_on": ramp[0],
            "ramp_off": ramp[1],
        }

    def params(self) -> dict:
        """The drive's arrays for the vector field (`spline`: only for a sampled drive)."""
        extra = {} if self.samples is None else {"spline": self.spline_pieces()}
        return extra | {
            "amplitude": self.amplitude,
            "start": self.start,
            "duration": self.duration,
            "harmonic_amplitude": self.harmonic_amplitude,
            "harmonic_omega": self.harmonic_omega,
            "harmonic_phase": self.harmonic_phase,
            "step_amplitude": self.step_amplitude,
            "step_start": self.step_start,
            "step_rise": self.step_rise,
        }


_EXCITATION_KEYS = {
    "impulse": {"kind", "rod", "amplitude", "duration", "start"},
    "packet": {"kind", "amplitude", "duration", "spacing", "start", "rods"},
    "harmonic": {"kind", "rod", "amplitude", "frequency", "phase"},
    "step": {"kind", "rod", "amplitude", "start", "rise_time"},
    "sampled": {"kind", "target"},
}


def drive_from_tables(tables: Sequence[Mapping], samples: np.ndarray | None = None) -> Drive:
    """The drive of `[[excitation]]` tables (docs/records.md; every key given, drive
    target only). A rod gets at most one term of each kind; a harmonic must start at
    rest (`phase = 0`: the reference starts from rest with `d(0) = 0`) and a step needs a
    ramp (`rise_time > 0`: an ideal step would ring in every FE mode, which no element
    count resolves). A `sampled` table (`target = "drive"`) takes `samples`, the
    `d1…d6` columns `(n, 6)` at the record's samples, starting at rest (`d(0) = 0`)."""
    arr = {k: v.copy() for k, v in Drive.zero().params().items()}
    sampled = [t for t in tables if t.get("kind") == "sampled"]
    if len(sampled) > 1 or (samples is not None) != bool(sampled):
        raise ValueError("a sampled drive needs exactly one sampled table and its samples")
    if sampled:
        if sampled[0].get("target") != "drive":
            raise ValueError("the reference has no base motion: sampled target must be 'drive'")
        samples = np.asarray(samples, dtype=float)
        if samples.ndim != 2 or samples.shape[1] != 6 or np.any(samples[0] != 0.0):
            raise ValueError("sampled drive: shape (n, 6), starting at d(0) = 0")
        tables = [t for t in tables if t.get("kind") != "sampled"]
    used = {"pulse": set(), "harmonic": set(), "step": set()}

    def claim(term, rod):
        if not (isinstance(rod, int) and 1 <= rod <= 6):
            raise ValueError(f"rod {rod!r} must be an integer 1…6")
        if rod in used[term]:
            raise ValueError(f"rod {rod} gets two {term} terms")
        used[term].add(rod)
        return rod - 1

    for tab in tables:
        kind = tab.get("kind")
        if kind not in _EXCITATION_KEYS:
            raise ValueError(f"unsupported excitation kind {kind!r}")
        if set(tab) != _EXCITATION_KEYS[kind]:
            raise ValueError(f"excitation {kind!r} needs exactly {sorted(_EXCITATION_KEYS[kind])}")
        if kind in ("impulse", "packet"):
            rods = (
                [(tab["rod"], tab["start"])]
                if kind == "impulse"
                else [(r, tab["start"] + j * tab["spacing"]) for j, r in enumerate(tab["rods"])]
            )
            for rod, t0 in rods:
                k = claim("pulse", rod)
                arr["amplitude"][k], arr["start"][k] = tab["amplitude"], t0
                arr["duration"][k] = tab["duration"]
        elif kind == "harmonic":
            if tab["phase"] != 0.0:
                raise ValueError("a harmonic drive must start from rest: phase = 0")
            for rod in range(1, 7) if tab["rod"] == 0 else [tab["rod"]]:
                k = claim("harmonic", rod)
                arr["harmonic_amplitude"][k] = tab["amplitude"]
                arr["harmonic_omega"][k] = 2.0 * np.pi * tab["frequency"]
        else:
            if not tab["rise_time"] > 0.0:
                raise ValueError("a step drive needs a ramp: rise_time > 0")
            k = claim("step", tab["rod"])
            arr["step_amplitude"][k], arr["step_start"][k] = tab["amplitude"], tab["start"]
            arr["step_rise"][k] = tab["rise_time"]
    return Drive(**arr, samples=samples)


# --- the reference model -------------------------------------------------------------


class State(NamedTuple):
    """Reference-model state: node displacements `u` and velocities `v` (6, n_e) (m,
    m/s; column n_e − 1 is the top node), pole displacement `pos` and velocity `vel`
    (base axes), attitude quaternion `quat` (platform → base), body angular velocity
    `omega` (rad/s)."""

    u: Any
    v: Any
    pos: Any
    vel: Any
    quat: Any
    omega: Any


def _vector_field(t, s: State, pieces, par) -> State:
    """`ds/dt` at time `t`; `pieces` are three (6,) masks decided at the step's start:
    the rod's half-sine pulse covers this step, its step ramp covers it, the ramp is over;
    with a sampled drive (`par["spline"]`) a fourth entry, the step's sample interval."""
    on, ramp, after = pieces[:3]
    phase = (t - par["start"]) / par["duration"]
    d = jnp.where(on, par["amplitude"] * jnp.sin(jnp.pi * phase), 0.0)
    d_rate = jnp.where(
        on, par["amplitude"] * jnp.pi / par["duration"] * jnp.cos(jnp.pi * phase), 0.0
    )
    # The harmonic and step terms add exact zeros for a rod without them.
    wave = par["harmonic_omega"] * t + par["harmonic_phase"]
    d = d + par["harmonic_amplitude"] * jnp.sin(wave)
    d_rate = d_rate + par["harmonic_amplitude"] * par["harmonic_omega"] * jnp.cos(wave)
    a, rise = par["step_amplitude"], par["step_rise"]
    rs = jnp.pi * (t - par["step_start"]) / rise
    d = d + jnp.where(ramp, 0.5 * a * (1.0 - jnp.cos(rs)), jnp.where(after, a, 0.0))
    d_rate = d_rate + jnp.where(ramp, 0.5 * a * jnp.pi / rise * jnp.sin(rs), 0.0)
    if "spline" in par:  # traced only for a sampled drive: the other graphs are unchanged
        c3, c2, c1, c0 = (par["spline"][pieces[3], j] for j in range(4))
        tau = t - pieces[3] * SAMPLE
        d = d + ((c3 * tau + c2) * tau + c1) * tau + c0
        d_rate = d_rate + (3.0 * c3 * tau + 2.0 * c2) * tau + c1
    u_top, v_top = s.u[:, -1], s.v[:, -1]
    w = jnp.clip((par["A_2"] - jnp.abs(u_top - d)) / (par["A_2"] - par["A_1"]), 0.0, 1.0)
    c = par["C_a"] + w * (par["C_m"] - par["C_a"])  # exactly C when C_m = C_a
    # Exact kinematics of the platform joints along the current rod axes.
    rot = quat_matrix(s.quat)
    arm = par["top"] @ rot.T  # R b_k
    rod = par["pole"] + s.pos + arm - par["base"]
    length = jnp.sqrt(jnp.sum(rod * rod, axis=1))
    axis = rod / length[:, None]
    joint_vel = s.vel + jnp.cross(rot @ s.omega, arm)
    eta = length - par["length"]
    eta_rate = jnp.sum(axis * joint_vel, axis=1)
    hinge = par["c_h"] * (u_top - eta) + par["h_h"] * (v_top - eta_rate)
    # Rods: −C K u − √C D v, plus the top-node loads (eigenstrain C d, drive damping,
    # hinge reaction).
    top_load = c * d - par["b_r"] * (v_top - d_rate) - hinge
    z = jnp.concatenate([-c[:, None] * s.u, -jnp.sqrt(c)[:, None] * s.v], axis=1)
    acc = jnp.einsum("kij,kj->ki", par["rod_operator"], z) + par["top_column"] * top_load[:, None]
    # Platform: Newton and Euler (body axes, full inertia).
    force = hinge @ axis
    moment = jnp.sum(jnp.cross(par["top"], axis @ rot) * hinge[:, None], axis=0)
    inertia = par["inertia"]
    omega_rate = par["inertia_inv"] @ (moment - jnp.cross(s.omega, inertia @ s.omega))
    quat_rate = 0.5 * quat_product(s.quat, jnp.concatenate([jnp.zeros(1), s.omega]))
    return State(s.v, acc, s.vel, force / par["mass"], quat_rate, omega_rate)


@partial(jax.jit, static_argnames=("n_samples",))
def _integrate(par, y0: State, windows, h, substeps, *, n_samples: int):
    """Classical RK4 with fixed step `h`, `substeps` steps per sample; returns the state
    at each of the `n_samples` samples (the first is `y0`). `windows`: the drive's step
    windows (`Drive.step_windows`). `h` and `substeps` are traced: one compilation per
    state shape and record length."""

    def axpy(a, x, y):
        return jax.tree_util.tree_map(lambda xi, yi: yi + a * xi, x, y)

    def step(n, s):
        t = n * h
        on = (n >= windows["pulse_on"]) & (n < windows["pulse_off"])
        ramp = (n >= windows["ramp_on"]) & (n < windows["ramp_off"])
        pieces = (on, ramp, n >= windows["ramp_off"])
        if "spline" in par:  # the sample interval; knots fall on step boundaries
            pieces += (jnp.minimum(n // substeps, par["spline"].shape[0] - 1),)
        k1 = _vector_field(t, s, pieces, par)
        k2 = _vector_field(t + 0.5 * h, axpy(0.5 * h, k1, s), pieces, par)
        k3 = _vector_field(t + 0.5 * h, axpy(0.5 * h, k2, s), pieces, par)
        k4 = _vector_field(t + h, axpy(h, k3, s), pieces, par)
        incr = jax.tree_util.tree_map(
            lambda a, b, c, d: (a + 2 * b + 2 * c + d) / 6, k1, k2, k3, k4
        )
        return axpy(h, incr, s)

    def sample(s, i):
        s = jax.lax.fori_loop(i * substeps, (i + 1) * substeps, step, s)
        return s, s

    _, ys = jax.lax.scan(sample, y0, jnp.arange(n_samples - 1))
    return jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b]), y0, ys)


class Reference:
    """FE rods + rigid platform with exact kinematics (see the module docstring).

    **Arguments:** `robot` (values), `law` (rod law), `n_e` bar elements per rod,
    `substeps` RK4 steps per 0.5 ms sample.
    """

    def __init__(self, robot: Robot, law, n_e: int = N_ELEMENTS, substeps: int = SUBSTEPS):
        self.robot, self.law, self.n_e, self.substeps = robot, law, n_e, substeps
        ops, cols = [], []
        for k in range(6):
            mass, stiff = bar_chain(robot.rod_mass[k], robot.joint_mass[k], n_e)
            damp, _ = chain_modal_damping(mass, stiff, robot.modal_damping)
            inv = np.linalg.inv(mass)
            ops.append(np.hstack([inv @ stiff, inv @ damp]))
            cols.append(inv[:, -1])
        self.params = {
            "rod_operator": np.array(ops),  # (6, n_e, 2 n_e): [M⁻¹K, M⁻¹D] at C = 1 N/m
            "top_column": np.array(cols),  # (6, n_e): M⁻¹ e_top
            "base": robot.base,
            "top": robot.top,
            "pole": robot.pole,
            "length": robot.lengths,
            "mass": np.float64(robot.mass),
            "inertia": robot.inertia,
            "inertia_inv": np.linalg.inv(robot.inertia),
            "c_h": robot.hinge_stiffness,
            "h_h": robot.hinge_damping,
            "b_r": robot.drive_damping,
            **law.params(),
        }

    def step_size(self) -> float:
        return SAMPLE / self.substeps

    def drive_params(self, drive: Drive) -> dict:
        """The vector field's parameters (JAX arrays) for this robot under `drive`; a
        caller may change entries (e.g. `c_h`) before passing them to `simulate`."""
        return {k: jnp.asarray(v) for k, v in {**self.params, **drive.params()}.items()}

    def simulate(self, drive: Drive, n_samples: int, par: dict | None = None) -> dict:
        """Integrate from rest over `n_samples` samples (0.5 ms apart, from t = 0); `par`
        defaults to `drive_params(drive)`.

        Returns NumPy arrays at the samples: `ts`, `pos` (n, 3), `quat` (n, 4), `top`
        (n, 6) top-node displacements, `elongation` δ (n, 6), `nodes` (n, 6, n_e) all
        node displacements (nodes 1…n_e), and the wall time (s).
        """
        h = self.step_size()
        windows = {k: jnp.asarray(v) for k, v in drive.step_windows(h).items()}
        par = self.drive_params(drive) if par is None else par
        y0 = State(
            jnp.zeros((6, self.n_e)),
            jnp.zeros((6, self.n_e)),
            jnp.zeros(3),
            jnp.zeros(3),
            jnp.array([1.0, 0.0, 0.0, 0.0]),
            jnp.zeros(3),
        )
        start = time.perf_counter()
        ys = _integrate(
            par,
            y0,
            windows,
            jnp.float64(h),
            jnp.asarray(self.substeps),
            n_samples=n_samples,
        )
        ys = jax.tree_util.tree_map(np.asarray, ys)
        wall = time.perf_counter() - start
        ts = np.arange(n_samples) * SAMPLE
        top = ys.u[:, :, -1]
        if not all(np.all(np.isfinite(x)) for x in ys):
            raise RuntimeError("reference solve produced non-finite values")
        return {
            "ts": ts,
            "pos": ys.pos,
            "quat": ys.quat,
            "top": top,
            "elongation": top - drive(ts),
            "nodes": ys.u,
            "wall": wall,
        }


def rotations(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of quaternions (n, 4)."""
    return np.asarray(jax.vmap(quat_matrix)(jnp.asarray(quat)))


def sensor_readings(sensors, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Noise-free readings `e · (Δp + (R − I) b)` (m), shape `(n, n_sensors)`, for pole
    displacements `pos` (n, 3) and rotations `rot` (n, 3, 3)."""
    points = np.array([s["point"] for s in sensors])
    dirs = np.array([s["direction"] for s in sensors])
    moved = np.einsum("nij,sj->nsi", rot, points) - points[None]
    return np.einsum("si,nsi->ns", dirs, pos[:, None, :] + moved)


def measure(clean: np.ndarray, sensors, rng: np.random.Generator) -> np.ndarray:
    """Add Gaussian noise, quantise; raise if a reading leaves the range."""
    noise = np.array([s["noise"] for s in sensors])
    res = np.array([s["resolution"] for s in sensors])
    half = 0.5 * np.array([s["range"] for s in sensors])
    noisy = clean + noise * rng.standard_normal(clean.shape)
    read = np.where(res > 0, np.round(noisy / np.where(res > 0, res, 1.0)) * res, noisy)
    read = read + 0.0  # no negative zeros in the CSV
    bad = np.abs(read) > half
    if np.any(bad):
        i, j = np.argwhere(bad)[0]
        raise ValueError(
            f"sensor {sensors[j]['name']} leaves its range at sample {i}: {read[i, j]:.4g} m"
        )
    return read


# --- records -------------------------------------------------------------------------


@dataclass
class RecordSpec:
    name: str  # path stem below the output directory, e.g. "ensemble/e01"
    description: str
    duration: float  # s
    excitation: list[dict]
    law: LinearLaw | FuzzyLaw
    fuzzy: bool  # references prototype_fuzzy.toml (unless `config` is given)
    seed: list[int]  # noise: default_rng(seed)
    meta: dict = field(default_factory=dict)
    config: Path | None = None  # the robot's TOML (default: the prototype's)
    sensors: Sequence = SENSORS  # (name, point in platform axes, beam direction)
    sensor_scale: float = 0.15  # m: rotations as displacements in the observability check
    samples: np.ndarray | None = None  # (n, 6) sampled drive (with a `sampled` table)


def sensor_matrix(sensors) -> np.ndarray:
    """Linearised readings per platform coordinate: `s = S X`, rows `[e, b × e]`."""
    return np.array([[*s["direction"], *np.cross(s["point"], s["direction"])] for s in sensors])


def sensor_condition(sensors, scale: float) -> float:
    """Condition number of the linearised readings with the rotations as displacements
    at `scale` m (rim displacements): small means all six coordinates are observed."""
    return float(np.linalg.cond(sensor_matrix(sensors) @ np.diag([1, 1, 1, scale, scale, scale])))


def sensor_tables(
    layout: Sequence = SENSORS, scale: float = 0.15, max_condition: float = 1e3
) -> list[dict]:
    """The `[[sensor]]` tables of a layout `(name, point, direction)`; checks that they
    observe all six coordinates (`sensor_condition` at `scale` m below `max_condition`)."""
    out = []
    for name, point, direction in layout:
        e = np.asarray(direction, dtype=float)
        out.append(
            {
                "name": name,
                "point": [round(float(x), 9) for x in point],
                "direction": [float(x) for x in e / np.linalg.norm(e)],
                "range": RANGE,
                "noise": NOISE,
                "resolution": RESOLUTION,
            }
        )
    if not sensor_condition(out, scale) <= max_condition:
        raise AssertionError("the sensors do not observe all six platform coordinates")
    return out


def fuzzy_law(c_m: float, c_a: float) -> FuzzyLaw:
    return FuzzyLaw(
        np.full(6, c_m), np.full(6, c_a), np.full(6, FUZZY["A_1"]), np.full(6, FUZZY["A_2"])
    )


def impulse(rod: int, amplitude: float, start: float = START, duration: float = PULSE) -> dict:
    return {
        "kind": "impulse",
        "rod": rod,
        "amplitude": amplitude,
        "duration": duration,
        "start": start,
    }


def ensemble_draws() -> list[tuple[float, float]]:
    """`(C_m, C_a)` of each ensemble record (N/m), drawn in record order."""
    rng = np.random.default_rng(ENSEMBLE_SEED)
    out = []
    for _ in ENSEMBLE:
        c_m = rng.triangular(
            FUZZY["C_m"] - FUZZY["dC_m"], FUZZY["C_m"], FUZZY["C_m"] + FUZZY["dC_m"]
        )
        c_a = rng.triangular(
            FUZZY["C_a"] - FUZZY["dC_a"], FUZZY["C_a"], FUZZY["C_a"] + FUZZY["dC_a"]
        )
        out.append((round(float(c_m), 1), round(float(c_a), 1)))
    return out


def record_specs(c_linear: np.ndarray) -> list[RecordSpec]:
    """The records, in order; `c_linear` is the configured linear rod stiffness."""
    linear = LinearLaw(c_linear)
    amp = IMPULSE_LINEAR, PACKET_LINEAR, DECAY_FUZZY
    specs = [
        RecordSpec(
            "impulse_linear",
            f"half-sine drive impulse in rod 1 ({amp[0] * 1e6:.0f} µm, 0.5 ms, at 2 ms), "
            "linear rods; synthetic, FE reference model",
            0.3,
            [impulse(1, amp[0])],
            linear,
            False,
            [SEED, 0],
        ),
        RecordSpec(
            "packet_linear",
            f"sequential packet of half-sine drive impulses over rods 1…6 ({amp[1] * 1e6:.0f} "
            "µm, 0.5 ms, every 20 ms from 2 ms; paper 000 Fig. 11), linear rods; synthetic, "
            "FE reference model",
            0.3,
            [
                {
                    "kind": "packet",
                    "amplitude": amp[1],
                    "duration": PULSE,
                    "spacing": 20e-3,
                    "start": START,
                    "rods": [1, 2, 3, 4, 5, 6],
                }
            ],
            linear,
            False,
            [SEED, 1],
        ),
        RecordSpec(
            "decay_fuzzy",
            f"half-sine drive impulse in rod 1 ({amp[2] * 1e6:.0f} µm, 2 ms, at 2 ms), fuzzy "
            "rods at their crisp stiffness: the elongations decay from the large- through "
            "the small-amplitude regime; synthetic, FE reference model",
            0.3,
            [impulse(1, amp[2], duration=FUZZY_PULSE)],
            fuzzy_law(FUZZY["C_m"], FUZZY["C_a"]),
            True,
            [SEED, 2],
        ),
    ]
    for j, ((rod, a), (c_m, c_a)) in enumerate(zip(ENSEMBLE, ensemble_draws())):
        specs.append(
            RecordSpec(
                f"ensemble/e{j + 1:02d}",
                f"ensemble member {j + 1} of {len(ENSEMBLE)}: half-sine drive impulse in rod "
                f"{rod} ({a * 1e6:.0f} µm, 2 ms, at 2 ms), fuzzy rods with this record's "
                "own C_m, C_a drawn from the fuzzy numbers; synthetic, FE reference model",
                ENSEMBLE_DURATION,
                [impulse(rod, a, duration=FUZZY_PULSE)],
                fuzzy_law(c_m, c_a),
                True,
                [SEED, 3 + j],
                {
                    "stiffness_draw": (
                        "C_m ~ triangular(C_m - dC_m, C_m, C_m + dC_m), C_a ~ triangular("
                        "C_a - dC_a, C_a, C_a + dC_a) with the nominal values below; numpy "
                        "default_rng(draw_seed).triangular, C_m then C_a for each record in "
                        "order, rounded to 0.1 N/m; the same C_m, C_a for all six rods"
                    ),
                    "draw_seed": ENSEMBLE_SEED,
                    "draw_index": j,
                    "nominal": dict(FUZZY),
                },
            )
        )
    return specs


# --- TOML writing (tomllib reads only) -----------------------------------------------


def _toml_key(key: str) -> str:
    if key and all(ch.isascii() and (ch.isalnum() or ch in "_-") for ch in key):
        return key
    return _toml_string(key)


def _toml_string(s: str) -> str:
    out = ['"']
    for ch in s:
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _toml_value(v) -> str:
    if isinstance(v, bool | np.bool_):
        return "true" if v else "false"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        x = float(v)
        if not math.isfinite(x):
            raise ValueError(f"TOML writer: non-finite number {x}")
        text = repr(x)  # shortest round-trip form; valid TOML (1e-06, 0.005, 1000000.0)
        return text if ("." in text or "e" in text) else text + ".0"
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, list | tuple | np.ndarray):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"TOML writer: unsupported value {v!r}")


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)


def to_toml(data: Mapping, header: str = "") -> str:
    """Serialise nested dicts (tables), lists of dicts (arrays of tables) and scalars,
    strings and (nested) lists. Checked by a round trip through `tomllib`."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    if lines:
        lines.append("")

    def emit(table: Mapping, path: list[str], array: bool):
        if path:
            name = ".".join(_toml_key(p) for p in path)
            if lines and lines[-1] != "":
                lines.append("")
            lines.append(f"[[{name}]]" if array else f"[{name}]")
        for k, v in table.items():
            if not isinstance(v, Mapping) and not _is_table_array(v):
                lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        for k, v in table.items():
            if isinstance(v, Mapping):
                emit(v, [*path, k], False)
            elif _is_table_array(v):
                for item in v:
                    emit(item, [*path, k], True)

    emit(data, [], False)
    text = "\n".join(lines) + "\n"
    if tomllib.loads(text) != _plain(data):
        raise AssertionError("TOML writer: the round trip through tomllib differs")
    return text


def _plain(v):
    if isinstance(v, Mapping):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple | np.ndarray):
        return [_plain(x) for x in v]
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.floating):
        return float(v)
    if isinstance(v, np.integer):
        return int(v)
    return v


def _short_number(v) -> str:
    """The shortest decimal that reads back as `v` (`1.37e+07`, `0.000222`, `7850.0`)."""
    if isinstance(v, bool) or not isinstance(v, float):
        return _toml_value(v)
    text = next(t for p in range(1, 18) if float(t := f"{v:.{p}g}") == v)
    text = text if ("." in text or "e" in text) else text + ".0"
    return min(repr(v), text, key=len)  # 7850.0 rather than 7.85e+03


def _commented_value(value) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_commented_value(x) for x in value) + "]"
    return _short_number(value)


def commented_toml(sections: Sequence[tuple[str, Sequence[tuple]]], header: str = "") -> str:
    """A TOML file whose every value carries a comment: `sections` are `(table, rows)`,
    a row `(key, value, comment)` or `(None, None, comment)` for a comment line; table
    "" is the top level. A matrix (list of lists) is written one row a line. Checked by
    a round trip through `tomllib`."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    expected: dict = {}
    for name, rows in sections:
        table = expected
        if name:
            lines += ["", f"[{name}]"]
            for part in name.split("."):
                table = table.setdefault(part, {})
        for key, value, comment in rows:
            if key is None:
                lines.append(f"# {comment}")
                continue
            table[key] = value
            matrix = isinstance(value, list) and value and isinstance(value[0], list)
            entry = f"{_toml_key(key)} = " + ("[" if matrix else _commented_value(value))
            lines.append(f"{entry:<24} # {comment}" if comment else entry)
            if matrix:
                lines += [f"    {_commented_value(row)}," for row in value] + ["]"]
    text = "\n".join(lines).lstrip("\n") + "\n"
    if tomllib.loads(text) != _plain(expected):
        raise AssertionError("TOML writer: the round trip through tomllib differs")
    return text


# --- output --------------------------------------------------------------------------


def write_text(path: Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def csv_text(ts: np.ndarray, readings: np.ndarray, names: Sequence[str]) -> str:
    rows = [",".join(["t", *names])]
    for t, row in zip(ts, readings):
        rows.append(",".join([f"{t:.4f}", *(f"{x:.6e}" for x in row)]))
    return "\n".join(rows) + "\n"


def check_csv(text: str, names: Sequence[str], readings: np.ndarray) -> None:
    """The rules of docs/records.md, on the text about to be written; and the text
    holds the quantised readings exactly (to a tenth of the resolution)."""
    lines = text.strip("\n").split("\n")
    if lines[0].split(",") != ["t", *names]:
        raise AssertionError("CSV header")
    data = np.array([[float(c) for c in line.split(",")] for line in lines[1:]])
    dt = np.diff(data[:, 0])
    med = np.median(dt)
    if not (np.all(dt > 0) and np.all(np.abs(dt - med) <= 1e-6 * med)):
        raise AssertionError("CSV time column is not uniformly sampled")
    if not np.all(np.isfinite(data)):
        raise AssertionError("CSV has non-finite values")
    if not np.all(np.abs(data[:, 1:] - readings) <= 0.1 * RESOLUTION):
        raise AssertionError("CSV formatting loses reading digits")


def elongation_envelope(ts: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """Max over the rods of `|δ|` (m) in consecutive windows of `ENVELOPE_WINDOW`."""
    index = np.floor(ts / ENVELOPE_WINDOW + 1e-9).astype(int)
    peak = np.max(np.abs(delta), axis=1)
    return np.array([peak[index == i].max() for i in range(index.max() + 1)])


def truth_table(robot: Robot, law) -> dict:
    c0 = law.secant(np.zeros(6))
    return {
        **law.truth(),
        "E": [float(x) for x in c0 * robot.lengths / robot.area],
        "E_note": "E = C(A = 0) l / s_e (Pa), per rod (paper 000 eq. 4)",
        "density": _compact(robot.density),
        "area": _compact(robot.area),
        "joint_mass": _compact(robot.joint_mass),
        "hinge_stiffness": _compact(robot.hinge_stiffness),
        "hinge_damping": _compact(robot.hinge_damping),
        "drive_damping": _compact(robot.drive_damping),
        "modal_damping": [float(x) for x in robot.modal_damping],
        "modal_damping_note": (
            "xi_i of each FE chain's own fixed-fixed modes, acting on the interior motion "
            "relative to the line between the end nodes: the listed values for the first "
            "modes, the last one for all higher modes"
        ),
        "mass": robot.mass,
        "inertia": [[float(x) for x in row] for row in robot.inertia],
        "base_joints": [[float(x) for x in row] for row in robot.base],
        "platform_joints": [[float(x) for x in row] for row in robot.top],
        "pole": [float(x) for x in robot.pole],
        "rod_lengths": [float(x) for x in robot.lengths],
        "base_motion": "none (u_0 = 0)",
        "initial_state": "rest in the nominal pose",
    }


def fuzzy_config_text(prototype: Path = PROTOTYPE) -> str:
    """`prototype_fuzzy.toml`: the prototype with the nominal fuzzy stiffness."""
    data = tomllib.loads(prototype.read_text(encoding="utf-8"))
    data["rods"]["stiffness"] = {"kind": "fuzzy", **FUZZY}
    header = (
        "jaxhex — the laboratory prototype with fuzzy rod stiffness (docs/model.md).\n"
        "Written by experiments/make_records.py from data/prototype.toml: every value as\n"
        "there except [rods.stiffness], the prototype's commented fuzzy alternative\n"
        "(C_a/C_m = 2.5, an assumption inside paper 000's 2…3, conclusion 2 and Fig. 7).\n"
        "The fuzzy records in this directory use it."
    )
    return to_toml(data, header)


def run_record(spec: RecordSpec, robot: Robot, n_e: int, substeps: int) -> dict:
    """Simulate and measure one record (nothing written)."""
    sensors = sensor_tables(spec.sensors, spec.sensor_scale)
    drive = drive_from_tables(spec.excitation, spec.samples)
    n_samples = int(round(spec.duration / SAMPLE)) + 1
    sim = Reference(robot, spec.law, n_e, substeps).simulate(drive, n_samples)
    clean = sensor_readings(sensors, sim["pos"], rotations(sim["quat"]))
    read = measure(clean, sensors, np.random.default_rng(spec.seed))
    return {**sim, "sensors": sensors, "drive": drive, "clean": clean, "read": read}


def write_record(spec: RecordSpec, robot: Robot, out: Path, n_e: int, substeps: int) -> dict:
    """Simulate, measure and write one record. Returns the run's results."""
    res = run_record(spec, robot, n_e, substeps)
    sensors, ts, delta = res["sensors"], res["ts"], res["elongation"]
    names = [s["name"] for s in sensors]
    csv_path, toml_path = out / f"{spec.name}.csv", out / f"{spec.name}.toml"
    config_file = spec.config or ((out / FUZZY_CONFIG) if spec.fuzzy else PROTOTYPE)
    config = Path(os.path.relpath(config_file, toml_path.parent)).as_posix()
    end = res["drive"].end()
    free = ts >= (end if end is not None else np.inf)
    kinks = "pulse and ramp kinks" if np.any(res["drive"].step_amplitude) else "pulse kinks"
    if spec.samples is not None:
        kinks = "the sampled drive's spline knots (every sample)"
    meta = {
        "generator": "experiments/make_records.py",
        "reference_model": (
            f"finite-element rods ({n_e} two-node bar elements each, consistent mass, "
            "uniform-eigenstrain drive), modal damping of each chain's own fixed-fixed "
            "modes on the motion relative to the end-node line, 6-DOF rigid platform "
            "(quaternion, Euler's equations, full inertia tensor), exact rod kinematics, "
            "no gravity, no base motion"
        ),
        "n_elements": n_e,
        "solver": (
            f"classical fourth-order Runge-Kutta, fixed step, {substeps} steps per sample, "
            f"{kinks} on step boundaries (JAX, float64)"
        ),
        "step": SAMPLE / substeps,
        "sampling": SAMPLE,
        "noise_model": (
            "reading = round((clean + noise * standard_normal) / resolution) * resolution, "
            "standard_normal from numpy default_rng(seed).standard_normal((n_samples, "
            "n_sensors))"
        ),
        "seed": spec.seed,
        "numpy": np.__version__,
        "jax": jax.__version__,
        "peak_clean_reading": [float(f"{x:.6g}") for x in np.max(np.abs(res["clean"]), 0)],
        **(
            {
                "max_abs_elongation_after_drive": [
                    float(f"{x:.6g}") for x in np.max(np.abs(delta[free]), axis=0)
                ]
            }
            if np.any(free)
            else {}
        ),
        "elongation_envelope_window": ENVELOPE_WINDOW,
        "elongation_envelope": [float(f"{x:.4g}") for x in elongation_envelope(ts, delta)],
        "elongation_envelope_note": (
            "max over the six rods of |delta| (m) in consecutive windows from t = 0, at the samples"
        ),
        **spec.meta,
    }
    sidecar = {
        "config": config,
        "description": spec.description,
        "meta": meta,
        "sensor": sensors,
        "excitation": spec.excitation,
        "truth": truth_table(robot, spec.law),
    }
    columns = res["read"]
    if spec.samples is not None:  # the drive columns d_k of the driven rods
        driven = [k for k in range(6) if np.any(spec.samples[:, k] != 0.0)]
        names = names + [f"d{k + 1}" for k in driven]
        columns = np.hstack([columns, spec.samples[:, driven]])
        if spec.samples.shape[0] != ts.size:
            raise AssertionError("the sampled drive has not one value per sample")
    text = csv_text(ts, columns, names)
    check_csv(text, names, columns)
    size = len(text.encode())
    if size > 200_000:
        raise AssertionError(f"{csv_path}: CSV is {size} bytes (> 200 kB)")
    write_text(csv_path, text)
    write_text(toml_path, to_toml(sidecar))
    return {**res, "bytes": size, "free": free}


def load_law(path: Path) -> LinearLaw | FuzzyLaw:
    """The rod law a configuration states, at its crisp (α = 1) stiffness."""
    import jaxhex  # values only

    s = jaxhex.load_config(path).rods.stiffness
    if isinstance(s, jaxhex.LinearStiffness):
        return LinearLaw(np.array(s.C, dtype=float))
    if s.smooth:
        raise ValueError(f"{path}: the generator has only the clipped linear ramp (smooth = false)")
    return FuzzyLaw(*(np.array(x, dtype=float) for x in (s.C_m, s.C_a, s.A_1, s.A_2)))


def load_linear_c(path: Path = PROTOTYPE) -> np.ndarray:
    """The configured linear rod stiffness `C` (N/m)."""
    import jaxhex

    return np.array(jaxhex.load_config(path).rods.stiffness.C, dtype=float)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--robustness" in argv:
        from experiments import robustness_records  # the benchmark's design, on this model

        argv.remove("--robustness")
        return robustness_records.main(argv)
    parser = argparse.ArgumentParser(
        description="Synthetic records from the FE reference model (see the module docstring)."
    )
    parser.add_argument(
        "--robustness",
        action="store_true",
        help="the robustness benchmark's records instead (experiments/robustness_records.py; "
        "takes its own --out, --only, --list)",
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output directory")
    parser.add_argument("--only", help="a record (decay_fuzzy, ensemble/e03) or a group (ensemble)")
    parser.add_argument("--list", action="store_true", help="list the records and exit")
    args = parser.parse_args(argv)

    robot = load_robot()
    specs = record_specs(load_linear_c())
    if args.list:
        print("\n".join(s.name for s in specs))
        return 0
    if args.only:
        specs = [s for s in specs if args.only in (s.name, s.name.split("/")[0])]
        if not specs:
            parser.error(f"no record or group named {args.only!r} (see --list)")
    out = args.out.resolve()
    if any(s.fuzzy for s in specs):
        write_text(out / FUZZY_CONFIG, fuzzy_config_text())
    print(
        f"reference: {N_ELEMENTS} elements/rod, RK4 h = {SAMPLE / SUBSTEPS * 1e6:g} µs; "
        f"writing to {out}",
        flush=True,
    )
    total = time.perf_counter()
    for s in specs:
        res = write_record(s, robot, out, N_ELEMENTS, SUBSTEPS)
        peak = " ".join(f"{x * 1e6:5.1f}" for x in np.max(np.abs(res["clean"]), axis=0))
        dmax = np.max(np.abs(res["elongation"][res["free"]]))
        print(
            f"{s.name:<15} {res['wall']:5.1f} s   peak |s| µm: {peak}   "
            f"max|δ| after the drive {dmax * 1e6:5.2f} µm   {res['bytes'] / 1000:.0f} kB",
            flush=True,
        )
    print(f"total {time.perf_counter() - total:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
