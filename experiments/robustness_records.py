"""The robustness benchmark's records: 30 synthetic records, each on a robot of its own.

Usage: python -m experiments.make_records --robustness [--out data/records/robustness]
       [--only r07,r25] [--list]      (the whole set: a few minutes on 2 cores)

Every record comes from the finite-element reference of `experiments/make_records.py`
(the same independent model as the shipped records) on a robot drawn here and written
first as a robot TOML (`robots/rNN.toml`, valid for `jaxhex.load_config`, every number
commented with how it was drawn), which the generator then reads back like any robot.
Writes, per record, `rNN_<geometry>_<excitation>_<rods>.csv` + sidecar (`[truth]` under
the robot-schema names, `[meta]` with the seeds) and `robots/rNN.toml`; and
`manifest.toml` over the set (`write_manifest`; with `--only` the named records' entries
are replaced or added and the others kept as written). Deterministic: a rerun writes the
same bytes.

The design (`DESIGN`) crosses three geometries (the prototype's layout, a round 6-6 with
its own radii, height, pair gaps, platform mass and full inertia tensor, the regular
octahedron), the four excitation kinds (impulse, packet, harmonic, step) and linear or
fuzzy rods, with the rods' first fixed–fixed mode below or above the 1 kHz Nyquist rate
of the 0.5 ms sampling (fuzzy rods also straddling it: below at `C_m`, above at `C_a`).
Records r01…r24 are that cross; r25…r30 (`_WIDENED`) widen it with robots unlike
them and drives given as sampled `d_k` columns (`[[excitation]] kind = "sampled"`, the
reference driven by the natural cubic spline through exactly the written samples):

- r25, r26: a wide, flat, heavy 6-6 (`wide`: base radius 0.40–0.55 m, platform radius
  0.75–0.95 of it, height 0.12–0.20 m, a thick steel disc and a 20–60 kg payload, so
  140–180 kg with a full inertia tensor), linear rods below Nyquist under a sampled
  harmonic (r25), above it under a sampled chirp through the platform modes (r26);
- r27: a round 6-6 with stiff rods (`C` ≥ 1.5e7 N/m) on hinges ten or more times
  softer (`c_h` in 1e6–2e6 N/m): the series stiffness dominates; an impulse;
- r28: the octahedron, soft rods, a sampled packet of sin² pulses;
- r29: the wide robot with fuzzy rods straddling Nyquist, a sampled packet ("through");
- r30: a round 6-6, soft rods, independent band-limited multisines on all six rods.

Drawn per robot (NumPy `default_rng([SEED, 2000 + i, purpose])`, record i = 1…30):

- rods: steel (7850 kg/m³), section, hinge mass, hinge stiffness `c_h` log-uniform in
  1e6–5e7 N/m (r27: 1e6–2e6), hinge damping 100–2500 N·s/m, drive damping, one ξ for all modes
  log-uniform in 0.001–0.01; `C` (or `C_m` and `C_a = r C_m`, r in 2–3) log-uniform in
  the part of 0.5e6–3e7 N/m that puts every rod's first mode `√(C/m_r)/2` on the
  design's side of Nyquist (≤ 800 Hz, ≥ 1250 Hz; straddling: `C_m` ≤ 900 Hz, `C_a` ≥
  1100 Hz); fuzzy breakpoints `A_1` in 4–6 µm, `A_2` in 30–40 µm;
- platform (round, octahedron): a disc (aluminium or steel) a little larger than the
  platform joint circle plus an offset payload, its mass and full inertia tensor about
  the combined centre of mass (the pole), so the tensor has products of inertia;
- sensors: six laser sensors, three horizontal beams on the disc rim at drawn azimuths
  and beam angles and three near-vertical beams on its top face, redrawn until they
  observe all six platform coordinates (condition number < 100 with rotations counted as
  rim displacements);
- the excitation's details (rod, pulse length, spacing, frequency, rise time, length
  of the record 0.2–0.5 s); a sampled drive's shape (`sampled_shape`, below 250 Hz so
  that the spline through the samples follows it), stated in `[meta] sampled_drive`.
  Its amplitude follows a rule measured on a coarse version of the same FE model
  (`PILOT_ELEMENTS` per rod): linear rods reach a drawn peak reading (15–150 µm);
  fuzzy rods reach a peak elongation set by the record's amplitude plan (`PLANS`)
  relative to its breakpoints, so some records cross `A_1` and `A_2` and others stay
  below `A_1`, unless a reading would pass `READING_CAP` (`choose_amplitude`).

The manifest states per record what it holds, measured on the record's own run: the
rods' first-mode frequencies against Nyquist, the elongation regimes the rods visit
(fractions of the rod-samples below `A_1`, between, above `A_2`), and two free-parameter
sets to test, each with a seeded start drawn log-uniformly within ±50 % of the truth
and the relative standard errors a fit on this record can reach, from the FE model's
own sensitivities (forward differences, step `FD_STEP`, Fisher information of the
noise-free readings with the record's noise).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from experiments import make_records as mr

OUT = mr.REPO / "data" / "records" / "robustness"
NYQUIST = 0.5 / mr.SAMPLE  # Hz
SEED_BASE = 2000  # record i draws from default_rng([mr.SEED, SEED_BASE + i, purpose])
ROBOT, SENSORS, EXCITATION, NOISE, STARTS = 0, 1, 2, 3, 10  # purposes of the seeds

N_ELEMENTS = 96  # bar elements per rod (24 made overtones 1.2 % stiff: check_reference.py)
OMEGA_STEP = 2.0  # h·ω_max of the stiffest FE chain mode (RK4 bound 2.83), sets the step
PILOT_ELEMENTS = 6  # coarse FE rods for the amplitude rule (not shipped)
PILOT_SAMPLES = 1001  # pilot runs cover 0.5 s (one compilation), metrics on the prefix
SENSOR_CANDIDATES = 50  # sensor layouts drawn per robot, the best observing one kept
FD_STEP = 1e-3  # relative step of the sensitivities (forward differences in ln θ)

C_RANGE = (0.5e6, 3.0e7)  # N/m
SIDES = {  # first-mode bounds (Hz) on each side of Nyquist
    "below": 0.8 * NYQUIST,
    "above": 1.25 * NYQUIST,
    "straddles": (0.9 * NYQUIST, 1.1 * NYQUIST),
}
# Fuzzy amplitude plans: the elongation metric the drive must reach, relative to A_1, A_2.
PLANS = {
    "through": ("2.5 A_2", lambda a1, a2: 2.5 * a2),  # large → transition → small
    "transition": ("(A_1 + A_2)/2", lambda a1, a2: 0.5 * (a1 + a2)),
    "small": ("0.7 A_1", lambda a1, a2: 0.7 * a1),  # breakpoints above the amplitudes
    "large": ("2 A_2", lambda a1, a2: 2.0 * a2),  # long spells above A_2
}
READING_TARGET = (15e-6, 150e-6)  # m: linear rods, peak clean reading (log-uniform)
READING_CAP = 600e-6  # m: fuzzy rods, largest peak reading a plan may ask for (range ±1 mm)

# A record's two free sets. "Determined": predicted relative SE ≤ a third of the
# tolerance (so a fit within 3 SE lands within it); ξ has no stated tolerance: 25 %.
TOLERANCE = {"C": 0.01, "c_h": 0.05, "C_m": 0.05, "C_a": 0.05, "A_1": 0.25, "A_2": 0.25}
TOLERANCE["xi"] = 0.25
SCHEMA = {"c_h": "hinge_stiffness", "xi": "modal_damping"}  # CLI name → robot schema


@dataclass(frozen=True)
class Design:
    geometry: str  # "prototype" | "round" | "octahedron" | "wide"
    excitation: str  # "impulse" | "packet" | "harmonic" | "step" | "sampled"
    rods: str  # "linear" | "fuzzy"
    side: str  # rod first mode vs Nyquist: "below" | "above" | "straddles" (fuzzy)
    plan: str | None = None  # fuzzy: a key of PLANS
    shape: str | None = None  # sampled: the drive columns' shape, a key of SHAPES
    hinge: tuple[float, float] | None = None  # c_h range (N/m), default HINGE_RANGE
    c_min: float | None = None  # a floor (N/m) on C's range (with `hinge`: c_h ≪ C)


_KINDS = ("impulse", "packet", "harmonic", "step")
_LINEAR_SIDES = {
    "prototype": ("below", "above", "below", "above"),
    "round": ("above", "below", "above", "below"),
    "octahedron": ("above", "below", "below", "above"),
}
_FUZZY = {  # (side, plan) per excitation kind
    "prototype": (
        ("below", "through"),
        ("straddles", "transition"),
        ("above", "small"),
        ("straddles", "large"),
    ),
    "round": (
        ("above", "transition"),
        ("below", "through"),
        ("straddles", "large"),
        ("above", "small"),
    ),
    "octahedron": (
        ("straddles", "through"),
        ("above", "transition"),
        ("below", "transition"),
        ("below", "large"),
    ),
}
# r25…r30: robots unlike r01…r24 (the wide, flat, heavy 6-6; a round 6-6 whose hinges
# are far softer than its rods) and drives given as sampled d_k columns.
_WIDENED = (
    Design("wide", "sampled", "linear", "below", shape="harmonic"),
    Design("wide", "sampled", "linear", "above", shape="chirp"),
    Design("round", "impulse", "linear", "above", hinge=(1e6, 2e6), c_min=1.5e7),
    Design("octahedron", "sampled", "linear", "below", shape="packet"),
    Design("wide", "sampled", "fuzzy", "straddles", "through", shape="packet"),
    Design("round", "sampled", "linear", "below", shape="noise"),
)
DESIGN = tuple(
    [Design(g, k, "linear", s) for g, sides in _LINEAR_SIDES.items() for k, s in zip(_KINDS, sides)]
    + [Design(g, k, "fuzzy", s, p) for g, row in _FUZZY.items() for k, (s, p) in zip(_KINDS, row)]
    + list(_WIDENED)
)
SHORT = {"prototype": "proto", "round": "round", "octahedron": "octa", "wide": "wide"}
HINGE_RANGE = (1e6, 5e7)  # N/m
SHAPES = {  # sampled drives (unit peak; `sampled_shape`)
    "harmonic": "a harmonic amid the lowest platform modes on one rod or all, raised-cosine onset",
    "chirp": "a linear chirp through the platform modes on one or two rods, tapered, then free",
    "packet": "a packet of raised-cosine (sin²) pulses, one per rod in a drawn order",
    "noise": "independent band-limited multisines on all six rods, raised-cosine onset",
}


def record_name(i: int) -> str:
    d = DESIGN[i - 1]
    return f"r{i:02d}_{SHORT[d.geometry]}_{d.excitation}_{d.rods}"


def seed(i: int, purpose: int) -> list[int]:
    return [mr.SEED, SEED_BASE + i, purpose]


def sig(x: float, digits: int = 3) -> float:
    """`x` rounded to `digits` significant digits."""
    if x == 0.0:
        return 0.0
    return float(f"{x:.{digits - 1}e}")


def log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def span(x: np.ndarray, fmt: str = ".0f") -> str:
    """`min–max` of `x`, or one value if all are equal at this precision."""
    lo, hi = f"{np.min(x):{fmt}}", f"{np.max(x):{fmt}}"
    return lo if lo == hi else f"{lo}–{hi}"


def first_mode(c, rod_mass) -> np.ndarray:
    """Continuum fixed–fixed first mode `√(C/m_r)/2` (Hz) per rod."""
    return 0.5 * np.sqrt(np.asarray(c) / np.asarray(rod_mass))


# --- robots --------------------------------------------------------------------------


def _rows(table: dict, comments: dict) -> list[tuple]:
    return [(k, v, comments[k]) for k, v in table.items()]


# The 6-6 geometries drawn: (description, base radius range (m), platform/base radius
# ratio range, height range (m), a note on the height); the draws in this order.
SIX_SIX = {
    "round": (
        "a round 6-6 with crossing pairs (no base stretch)",
        (0.20, 0.36),
        (0.45, 0.8),
        (0.25, 0.50),
        "",
    ),
    "wide": (
        "a wide, flat 6-6 with crossing pairs (platform almost as wide as the base)",
        (0.40, 0.55),
        (0.75, 0.95),
        (0.12, 0.20),
        " (flat: rods steeply inclined)",
    ),
}


def draw_geometry(design: Design, rng, tag: str) -> tuple[list, list, dict]:
    """`[geometry]` and `[platform]` rows and the disc the sensors look at (centre in
    platform axes, radius, thickness)."""
    proto = tomllib.loads(mr.PROTOTYPE.read_text(encoding="utf-8"))
    if design.geometry == "prototype":
        same = "as data/prototype.toml (the prototype's layout)"
        geometry = [(k, v, same) for k, v in proto["geometry"].items()]
        platform = [
            (k, v, f"kg{'·m²' if k == 'inertia' else ''}: {same}")
            for k, v in proto["platform"].items()
        ]
        disc = {"centre": mr.DISC, "radius": 0.18, "thickness": 0.02}
        return geometry, platform, disc
    if design.geometry in SIX_SIX:
        text, base_r, ratio, height, note = SIX_SIX[design.geometry]
        base = sig(rng.uniform(*base_r))
        g = {
            "kind": "six_six",
            "base_radius": base,
            "platform_radius": sig(base * rng.uniform(*ratio)),
            "height": sig(rng.uniform(*height)),
            "base_gap_deg": sig(rng.uniform(8.0, 30.0)),
            "platform_gap_deg": sig(rng.uniform(8.0, 30.0)),
        }
        geometry = _rows(
            g,
            {
                "kind": text,
                "base_radius": f"m: uniform in [{base_r[0]:.2f}, {base_r[1]:.2f}], {tag}",
                "platform_radius": f"m: base_radius × uniform in [{ratio[0]}, {ratio[1]}], {tag}",
                "height": f"m: uniform in [{height[0]:.2f}, {height[1]:.2f}]{note}, {tag}",
                "base_gap_deg": f"deg: uniform in [8, 30], {tag}",
                "platform_gap_deg": f"deg: uniform in [8, 30], {tag}",
            },
        )
        joint_radius = g["platform_radius"]
    else:
        g = {"kind": "octahedron", "edge": sig(rng.uniform(0.32, 0.55))}
        geometry = _rows(
            g,
            {
                "kind": "the regular octahedron (paper 001 Fig. 5)",
                "edge": f"m: uniform in [0.32, 0.55], {tag}",
            },
        )
        joint_radius = g["edge"] / math.sqrt(3.0)
    # Platform: a disc (radius R, thickness t) with a payload cube (side a) hung below
    # it off-centre; mass and inertia about the combined centre of mass (the pole). The
    # wide robot's is heavy: a thick steel plate and a large payload.
    heavy = design.geometry == "wide"
    radius = joint_radius * rng.uniform(1.1, 1.35)
    thick = rng.uniform(*((0.015, 0.025) if heavy else (0.012, 0.03)))
    material = ("aluminium", 2700.0) if rng.uniform() < 0.5 else ("steel", 7850.0)
    material = ("steel", 7850.0) if heavy else material
    m_d = material[1] * math.pi * radius**2 * thick
    m_p = rng.uniform(*((20.0, 60.0) if heavy else (0.5, 8.0)))
    side = rng.uniform(*((0.15, 0.3) if heavy else (0.05, 0.12)))
    offset = np.array(
        [rng.uniform(-0.4, 0.4) * radius, rng.uniform(-0.4, 0.4) * radius, -rng.uniform(0.04, 0.12)]
    )
    mass = m_d + m_p
    com = m_p * offset / mass  # from the disc centre
    eye = np.eye(3)

    def shift(m, d):
        return m * (d @ d * eye - np.outer(d, d))

    disc_i = m_d * np.diag([(3 * radius**2 + thick**2) / 12] * 2 + [radius**2 / 2])
    inertia = disc_i + shift(m_d, -com) + m_p * side**2 / 6 * eye + shift(m_p, offset - com)
    inertia = [[sig(float(x), 5) for x in row] for row in inertia]
    platform = [
        (
            "mass",
            sig(mass, 4),
            f"kg: {material[0]} disc R = {radius:.4f} m, t = {thick:.4f} m "
            f"({m_d:.3f} kg) + payload {m_p:.3f} kg, {tag}",
        ),
        (
            "inertia",
            inertia,
            f"kg·m²: disc + payload cube (side {side:.3f} m, centre {np.round(offset, 4).tolist()}"
            " m from the disc centre) about their centre of mass (the pole), platform axes",
        ),
    ]
    disc = {"centre": -com, "radius": radius, "thickness": thick}
    return geometry, platform, disc


def _side_interval(side: str, m_lo: float, m_hi: float, ratio: float) -> tuple[float, float]:
    """Interval of `C` (linear) or `C_m` (fuzzy, `C_a = ratio C_m`) for the side."""
    c_of = 4.0  # C = 4 m_r f²
    lo, hi = C_RANGE[0], C_RANGE[1] / ratio
    if side == "below":
        hi = min(hi, c_of * m_lo * SIDES["below"] ** 2 / ratio)
    elif side == "above":
        lo = max(lo, c_of * m_hi * SIDES["above"] ** 2)
    else:
        f_m, f_a = SIDES["straddles"]
        hi = min(hi, c_of * m_lo * f_m**2)
        lo = max(lo, c_of * m_hi * f_a**2 / ratio)
    return lo, hi


def draw_rods(design: Design, rng, lengths: np.ndarray, tag: str) -> tuple[list, list]:
    """`[rods]` and `[rods.stiffness]` rows."""
    density = 7850.0
    for _ in range(100):
        area = sig(log_uniform(rng, 1.5e-4, 4e-4))
        ratio = round(rng.uniform(2.0, 3.0), 2) if design.rods == "fuzzy" else 1.0
        m_r = density * area * lengths
        lo, hi = _side_interval(design.side, m_r.min(), m_r.max(), ratio)
        lo = max(lo, design.c_min or lo)
        if lo < 0.8 * hi:
            break
    else:
        raise RuntimeError(f"{tag}: no section puts the rods {design.side} Nyquist")
    hinge = design.hinge or HINGE_RANGE
    soft = " (hinges far softer than the rods)" if design.hinge else ""
    rods = [
        ("density", density, "kg/m³: steel rods"),
        ("area", area, f"m²: log-uniform in [1.5e-4, 4e-4], {tag}"),
        ("joint_mass", sig(rng.uniform(0.1, 0.5)), f"kg: uniform in [0.1, 0.5], {tag}"),
        (
            "hinge_stiffness",
            sig(log_uniform(rng, *hinge)),
            f"N/m: c_h log-uniform in [{hinge[0]:.0e}, {hinge[1]:.0e}]{soft}, {tag}".replace(
                "e+0", "e"
            ),
        ),
        (
            "hinge_damping",
            sig(rng.uniform(100.0, 2500.0)),
            f"N·s/m: h_h uniform in [100, 2500], {tag}",
        ),
        (
            "drive_damping",
            sig(rng.uniform(200.0, 1500.0)),
            f"N·s/m: b_r uniform in [200, 1500], {tag}",
        ),
        (
            "modal_damping",
            sig(log_uniform(rng, 1e-3, 1e-2), 2),
            f"ξ, all modes: log-uniform in [0.001, 0.01], {tag}",
        ),
    ]
    where = {
        "below": f"every rod's first mode √(C/m_r)/2 ≤ {SIDES['below']:.0f} Hz",
        "above": f"every rod's first mode √(C/m_r)/2 ≥ {SIDES['above']:.0f} Hz",
    }
    c = sig(log_uniform(rng, lo, 0.999 * hi))
    if design.rods == "linear":
        f1 = first_mode(c, m_r)
        stiffness = [
            ("kind", "linear", "rod + drive stiffness, one value for all rods"),
            (
                "C",
                c,
                f"N/m: log-uniform in [{lo:.3g}, {hi:.3g}] ({where[design.side]}: "
                f"{span(f1)} Hz, Nyquist {NYQUIST:.0f} Hz"
                + (f"; C ≥ {design.c_min:.3g}" if design.c_min else "")
                + f"), {tag}",
            ),
        ]
        return rods, stiffness
    c_a = sig(ratio * c)
    f_m, f_a = first_mode(c, m_r), first_mode(c_a, m_r)
    a_1 = round(rng.uniform(4e-6, 6e-6), 7)
    a_2 = round(rng.uniform(30e-6, 40e-6), 7)
    modes = f"first modes {span(f_m)} Hz at C_m, {span(f_a)} Hz at C_a"
    stiffness = [
        ("kind", "fuzzy", "crisp rule of the records: the clipped linear ramp, α = 1"),
        (
            "C_m",
            c,
            f"N/m: log-uniform in [{lo:.3g}, {hi:.3g}] ({modes}; Nyquist {NYQUIST:.0f} Hz), {tag}",
        ),
        ("C_a", c_a, f"N/m: C_m × {ratio} (ratio uniform in [2, 3], paper 000: 2…3), {tag}"),
        ("dC_m", sig(c / 6), "N/m: C_m/6, the prototype's proportion (not in the records: α = 1)"),
        ("dC_a", sig(c_a / 7.5), "N/m: C_a/7.5, the prototype's proportion (not in the records)"),
        ("A_1", a_1, f"m: uniform in [4, 6] µm, {tag}"),
        ("A_2", a_2, f"m: uniform in [30, 40] µm, {tag}"),
    ]
    return rods, stiffness


def _config(sections) -> dict:
    out: dict = {}
    for name, rows in sections:
        table = out
        for part in name.split(".") if name else []:
            table = table.setdefault(part, {})
        table.update({k: v for k, v, _ in rows if k is not None})
    return out


MODEL_ROWS = [
    ("n_modes", 4, "N = 4 modes per rod, the benchmark's stated model order"),
    (
        "kinematics",
        "finite",
        "exact rod kinematics, as the FE reference has (linear kinematics misses this set's "
        "largest readings by up to 0.85 µm: experiments/check_reference.py --robustness)",
    ),
    ("variant", "consistent", "jaxhex's default rod model"),
]


def draw_robot(i: int) -> tuple[str, dict]:
    """Robot TOML text of record i and the disc its sensors look at."""
    import jaxhex  # values only: the layouts give the rod lengths

    design = DESIGN[i - 1]
    rng = np.random.default_rng(seed(i, ROBOT))
    tag = f"seed {seed(i, ROBOT)}"
    geometry, platform, disc = draw_geometry(design, rng, tag)
    provisional = _config([("model", MODEL_ROWS), ("geometry", geometry), ("platform", platform)])
    provisional["rods"] = tomllib.loads(mr.PROTOTYPE.read_text(encoding="utf-8"))["rods"]
    lengths = np.asarray(jaxhex.config_from_dict(provisional).rod_lengths)
    rods, stiffness = draw_rods(design, rng, lengths, tag)
    header = (
        f"jaxhex — robot of the robustness benchmark record {record_name(i)}.\n"
        f"Geometry: {design.geometry}; rods: {design.rods}, first mode {design.side} the "
        f"{NYQUIST:.0f} Hz Nyquist rate\nof the 0.5 ms sampling. Every drawn value was "
        "drawn by experiments/make_records.py\n--robustness (experiments/"
        "robustness_records.py) with numpy default_rng(seed), the seed\nnamed beside it, "
        "and rounded as written (draw order: the script's). The record's FE\nreference "
        "was simulated with exactly these values; its sidecar's [truth] repeats them.\n"
        "Load with jaxhex.load_config. SI units."
    )
    sections = [
        ("model", MODEL_ROWS),
        ("geometry", geometry),
        ("platform", platform),
        ("rods", rods),
        ("rods.stiffness", stiffness),
    ]
    return mr.commented_toml(sections, header), disc


def draw_sensors(i: int, disc: dict) -> tuple[tuple, float]:
    """Six laser sensors on the disc (layout for `mr.sensor_tables`) and the scale (m)
    at which their rotations count as displacements: of `SENSOR_CANDIDATES` drawn
    layouts, the one that observes the six platform coordinates best."""
    rng = np.random.default_rng(seed(i, SENSORS))
    c, r, t = np.asarray(disc["centre"]), disc["radius"], disc["thickness"]
    best, best_cond = None, np.inf
    for _ in range(SENSOR_CANDIDATES):
        layout = []
        az0 = rng.uniform(0.0, 2 * np.pi)
        for j in range(3):  # horizontal beams on the rim at mid-thickness, off-radial
            az = az0 + 2 * np.pi * j / 3 + np.deg2rad(rng.uniform(-25, 25))
            beam = az + rng.choice([-1.0, 1.0]) * np.deg2rad(rng.uniform(25, 65))
            tilt = np.deg2rad(rng.uniform(-5, 5))
            point = c + [r * np.cos(az), r * np.sin(az), 0.0]
            e = [np.cos(tilt) * np.cos(beam), np.cos(tilt) * np.sin(beam), np.sin(tilt)]
            layout.append((point, e))
        az0 = rng.uniform(0.0, 2 * np.pi)
        for j in range(3):  # near-vertical beams on the top face
            az = az0 + 2 * np.pi * j / 3 + np.deg2rad(rng.uniform(-20, 20))
            rho = r * rng.uniform(0.55, 0.9)
            tilt, tilt_az = np.deg2rad(rng.uniform(0, 8)), rng.uniform(0, 2 * np.pi)
            point = c + [rho * np.cos(az), rho * np.sin(az), t / 2]
            e = [np.sin(tilt) * np.cos(tilt_az), np.sin(tilt) * np.sin(tilt_az), np.cos(tilt)]
            layout.append((point, e))
        layout = tuple(
            (f"s{k + 1}", [round(float(x), 4) for x in p], [round(float(x), 4) for x in e])
            for k, (p, e) in enumerate(layout)
        )
        cond = mr.sensor_condition(mr.sensor_tables(layout, r, np.inf), r)
        if cond < best_cond:
            best, best_cond = layout, cond
    if not best_cond < 200.0:
        raise RuntimeError(f"record {i}: no sensor layout observes all six coordinates")
    return best, r


# --- excitation ----------------------------------------------------------------------


def platform_modes(robot: mr.Robot, stiffness: np.ndarray) -> np.ndarray:
    """Platform natural frequencies (Hz) on massless rods, rod and hinge in series
    (linearised about the nominal pose)."""
    rod = robot.pole + robot.top - robot.base
    n = rod / np.linalg.norm(rod, axis=1)[:, None]
    alpha = np.hstack([n, np.cross(robot.top, n)])
    k_s = stiffness * robot.hinge_stiffness / (stiffness + robot.hinge_stiffness)
    k = alpha.T @ (k_s[:, None] * alpha)
    m = np.zeros((6, 6))
    m[:3, :3], m[3:, 3:] = robot.mass * np.eye(3), robot.inertia
    lam = np.linalg.eigvals(np.linalg.solve(m, k)).real
    return np.sqrt(np.sort(lam)) / (2 * np.pi)


def excitation_shape(i: int, robot: mr.Robot, law) -> tuple[dict, float]:
    """The excitation table with unit amplitude, and the record's length (s)."""
    design = DESIGN[i - 1]
    rng = np.random.default_rng(seed(i, EXCITATION))
    ms = 1e-3
    pulse = float(rng.choice([0.5, 1.0] if design.rods == "linear" else [2.0, 3.0])) * ms
    if design.excitation == "impulse":
        start = float(rng.choice([2.0, 3.0, 5.0])) * ms
        rod = int(rng.integers(1, 7))
        table = dict(kind="impulse", rod=rod, amplitude=1.0, duration=pulse, start=start)
        return table, float(rng.choice([0.3, 0.4]))
    if design.excitation == "packet":
        rods = [int(r) + 1 for r in rng.permutation(6)[: int(rng.integers(3, 7))]]
        spacing = float(rng.choice([15.0, 20.0, 25.0, 30.0])) * ms
        start = 2 * ms
        duration = min(0.5, math.ceil((start + len(rods) * spacing + 0.15) * 10) / 10)
        table = dict(
            kind="packet", amplitude=1.0, duration=pulse, spacing=spacing, start=start, rods=rods
        )
        return table, duration
    if design.excitation == "harmonic":
        c0 = law.secant(np.zeros(6))
        f_low = platform_modes(robot, c0)[0]
        frequency = round(float(f_low * rng.uniform(0.35, 0.85)), 1)
        rod = int(rng.integers(0, 7))
        table = dict(kind="harmonic", rod=rod, amplitude=1.0, frequency=frequency, phase=0.0)
        return table, float(rng.choice([0.3, 0.4, 0.5]))
    start = float(rng.choice([2.0, 5.0, 10.0])) * ms
    rise = float(rng.choice([2.0, 3.0, 5.0])) * ms
    table = dict(
        kind="step", rod=int(rng.integers(1, 7)), amplitude=1.0, start=start, rise_time=rise
    )
    return table, float(rng.choice([0.2, 0.3]))


def _onset(t: np.ndarray, length: float) -> np.ndarray:
    """Raised-cosine onset over `length` (s): 0 with zero slope at t = 0, then 1."""
    return 0.5 * (1.0 - np.cos(np.pi * np.clip(t / length, 0.0, 1.0)))


def sampled_shape(i: int, robot: mr.Robot, law) -> tuple[dict, float, np.ndarray, dict]:
    """A sampled drive of unit peak: the `[[excitation]]` table, the record's length (s),
    the unit drive `(n, 6)` at the samples (`d(0) = 0`, at rest) and its description
    for `[meta]`. Every shape stays below 250 Hz (8 samples a period), where the spline
    through the samples follows the drawn signal."""
    design = DESIGN[i - 1]
    rng = np.random.default_rng(seed(i, EXCITATION))
    ms = 1e-3
    duration = float(rng.choice([0.3, 0.4, 0.5]))
    n = int(round(duration / mr.SAMPLE)) + 1
    t = np.arange(n) * mr.SAMPLE
    unit = np.zeros((n, 6))
    modes = platform_modes(robot, law.secant(np.zeros(6)))
    f_low, f_high = float(modes[0]), float(modes[-1])
    info: dict = {"shape": design.shape, "what": SHAPES[design.shape]}
    if design.shape == "harmonic":
        frequency = round(f_low * rng.uniform(0.6, 1.5), 1)  # amid the lowest modes
        rod = int(rng.integers(0, 7))
        onset = float(rng.choice([10.0, 20.0, 30.0])) * ms
        wave = _onset(t, onset) * np.sin(2 * np.pi * frequency * t)
        unit[:, [rod - 1] if rod else slice(None)] = wave[:, None]
        info |= {"rods": [rod] if rod else [1, 2, 3, 4, 5, 6], "frequency": frequency}
        info["onset"] = onset
    elif design.shape == "chirp":
        f0 = round(0.3 * f_low, 1)
        f1 = round(min(1.3 * f_high, 250.0), 1)
        rods = sorted(int(r) + 1 for r in rng.permutation(6)[: int(rng.integers(1, 3))])
        sweep = round(duration * rng.uniform(0.55, 0.75), 3)
        taper = 10 * ms
        phase = 2 * np.pi * (f0 * t + 0.5 * (f1 - f0) * t**2 / sweep)
        window = _onset(t, taper) * _onset(sweep - t, taper)
        unit[:, [r - 1 for r in rods]] = (window * np.sin(phase))[:, None]
        info |= {"rods": rods, "f_start": f0, "f_end": f1, "sweep": sweep, "taper": taper}
    elif design.shape == "packet":
        rods = [int(r) + 1 for r in rng.permutation(6)[: int(rng.integers(3, 7))]]
        width = float(rng.choice([3.0, 4.0, 5.0] if design.rods == "linear" else [5.0, 6.0, 8.0]))
        spacing = float(rng.choice([15.0, 20.0, 25.0, 30.0])) * ms
        start, width = 2 * ms, width * ms
        for j, rod in enumerate(rods):
            x = (t - start - j * spacing) / width
            unit[:, rod - 1] += np.where((x >= 0) & (x <= 1), np.sin(np.pi * x) ** 2, 0.0)
        info |= {"rods": rods, "start": start, "spacing": spacing, "width": width}
    else:  # noise: a multisine per rod, frequencies and phases drawn
        f_lo, f_hi = round(0.2 * f_low, 1), round(min(1.2 * f_high, 200.0), 1)
        count, onset = 40, 20 * ms
        for k in range(6):
            freq = rng.uniform(f_lo, f_hi, count)
            phase = rng.uniform(0.0, 2 * np.pi, count)
            unit[:, k] = np.sin(2 * np.pi * freq[None] * t[:, None] + phase[None]).sum(axis=1)
        unit *= _onset(t, onset)[:, None]
        info |= {"rods": [1, 2, 3, 4, 5, 6], "band": [f_lo, f_hi], "lines_per_rod": count}
        info["onset"] = onset
    unit[0] = 0.0
    unit /= np.max(np.abs(unit))
    info["platform_modes"] = [round(f_low, 1), round(f_high, 1)]
    return {"kind": "sampled", "target": "drive"}, duration, unit, info


def sampled_values(unit: np.ndarray, amplitude: float) -> np.ndarray:
    """The drive columns: `amplitude · unit` as the CSV writes them (7 digits), so the
    reference is driven by exactly the values a reader gets."""
    flat = [float(f"{x:.6e}") for x in (amplitude * unit).ravel()]
    return np.array(flat).reshape(unit.shape) + 0.0


def substeps_for(robot: mr.Robot, law, n_e: int) -> int:
    """RK4 steps per sample so that the stiffest chain mode (at the largest stiffness of
    the law, hinge spring on the top node) has `h·ω ≤ OMEGA_STEP`."""
    c_max = np.max(np.maximum(law.params()["C_m"], law.params()["C_a"]))
    w_max = 0.0
    for k in range(6):
        mass, stiff = mr.bar_chain(robot.rod_mass[k], robot.joint_mass[k], n_e)
        stiff = c_max * stiff
        stiff[-1, -1] += robot.hinge_stiffness[k]
        w_max = max(
            w_max, float(np.sqrt(np.max(np.linalg.eigvals(np.linalg.solve(mass, stiff)).real)))
        )
    return int(math.ceil(mr.SAMPLE * w_max / OMEGA_STEP))


def scaled(table: dict, amplitude: float) -> dict:
    return {**table, "amplitude": amplitude}


def choose_amplitude(i: int, robot, law, table, duration, sensors, unit=None) -> tuple[float, str]:
    """The drive amplitude (m, 2 significant digits) by the record's rule, measured on
    the coarse pilot model; and the rule in words.

    Linear rods: a drawn peak reading. Fuzzy rods: the plan's peak rod elongation
    `max |δ|` over the record (all rods), unless that would take a reading past
    `READING_CAP`. A 6-6 hexapod is statically determinate, so a drive held still
    (after a step, below a slow harmonic) moves the platform without stretching the
    rods: their elongation comes from the platform's inertia, and some plans would need
    millimetres of drive; those records are capped by the sensors' range instead."""
    design = DESIGN[i - 1]
    n = int(round(duration / mr.SAMPLE)) + 1
    pilot = mr.Reference(robot, law, PILOT_ELEMENTS, substeps_for(robot, law, PILOT_ELEMENTS))
    if design.rods == "linear":
        rng = np.random.default_rng(seed(i, EXCITATION) + [1])
        target = log_uniform(rng, *READING_TARGET)
        rule = f"peak clean reading {target * 1e6:.1f} µm (log-uniform in 15–150 µm)"
    else:
        a_1, a_2 = float(law.A_1[0]), float(law.A_2[0])
        words, fn = PLANS[design.plan]
        target = fn(a_1, a_2)
        rule = f"plan '{design.plan}': peak |elongation| {words} = {target * 1e6:.2f} µm"
    amplitude, capped = 10e-6, False
    for _ in range(8):
        if unit is None:
            drive = mr.drive_from_tables([scaled(table, amplitude)])
        else:  # (the pilot runs on past the record with the last value held)
            drive = mr.drive_from_tables([table], sampled_values(unit, amplitude))
        sim = pilot.simulate(drive, PILOT_SAMPLES)
        clean = mr.sensor_readings(sensors, sim["pos"][:n], mr.rotations(sim["quat"][:n]))
        peak = float(np.max(np.abs(clean)))
        if design.rods == "linear":
            factor = target / peak
        else:
            factor = target / float(np.max(np.abs(sim["elongation"][:n])))
            capped = factor > READING_CAP / peak
            factor = min(factor, READING_CAP / peak)
        amplitude *= factor
        if abs(factor - 1.0) < 0.01:
            break
    if capped:
        rule += f", capped by a peak reading of {READING_CAP * 1e6:.0f} µm (the sensors' range)"
    return sig(amplitude, 2), rule + f"; on the coarse pilot ({PILOT_ELEMENTS} elements per rod)"


# --- sensitivities, regimes, starts -----------------------------------------------------


def perturbed(par: dict, name: str, factor: float, n_e: int) -> dict:
    """`par` with parameter `name` multiplied by `factor`."""
    out = dict(par)
    if name == "C":
        out["C_m"], out["C_a"] = par["C_m"] * factor, par["C_a"] * factor
    elif name in ("C_m", "C_a", "A_1", "A_2"):
        out[name] = par[name] * factor
    elif name == "c_h":
        out["c_h"] = par["c_h"] * factor
    elif name == "xi":  # the damping block is proportional to ξ (one ξ for all modes)
        op = par["rod_operator"]
        out["rod_operator"] = jnp.concatenate([op[:, :, :n_e], factor * op[:, :, n_e:]], axis=2)
    else:
        raise ValueError(name)
    return out


def sensitivities(ref, drive, n, sensors, clean, names) -> dict[str, np.ndarray]:
    """`∂s/∂ln θ` of the noise-free readings (forward differences)."""
    par = ref.drive_params(drive)
    out = {}
    for name in names:
        sim = ref.simulate(drive, n, perturbed(par, name, 1.0 + FD_STEP, ref.n_e))
        s = mr.sensor_readings(sensors, sim["pos"], mr.rotations(sim["quat"]))
        out[name] = ((s - clean) / math.log1p(FD_STEP)).ravel()
    return out


def relative_se(columns: dict[str, np.ndarray], names: Sequence[str], sigma: float) -> dict:
    """Predicted relative standard errors of `names` fitted together (Fisher information
    of the readings, noise σ); a parameter without any effect on them gets None.

    The columns are scaled to unit norm first and the information's eigenvalues are
    floored at 1e-15 of the largest, so a direction the record cannot see gets a huge
    variance (never the zero variance a pseudo-inverse would give it)."""
    scale = max(float(np.linalg.norm(columns[k])) for k in names)
    live = [k for k in names if np.linalg.norm(columns[k]) > 1e-12 * scale]
    out = {k: None for k in names}
    if live:
        jac = np.stack([columns[k] for k in live], axis=1) / sigma
        norm = np.linalg.norm(jac, axis=0)
        lam, vec = np.linalg.eigh((jac / norm).T @ (jac / norm))
        lam = np.maximum(lam, 1e-15 * lam.max())
        cov = (vec / lam) @ vec.T / np.outer(norm, norm)
        out.update({k: float(np.sqrt(cov[j, j])) for j, k in enumerate(live)})
    return out


def regimes(delta: np.ndarray, a_1: float, a_2: float) -> dict:
    """Fractions of the rod-samples (all six rods, every sample) per regime."""
    a = np.abs(delta)
    total = a.size
    return {
        "small": float(np.sum(a < a_1)) / total,
        "transition": float(np.sum((a >= a_1) & (a <= a_2))) / total,
        "large": float(np.sum(a > a_2)) / total,
    }


def draw_start(i: int, j: int, truth: dict) -> tuple[dict, list[int], int]:
    """Start of free set j: each parameter log-uniform in [0.5, 1.5] × truth, redrawn
    (whole set) until A_1 < A_2 holds; the seed and the number of draws."""
    s = seed(i, STARTS + j)
    rng = np.random.default_rng(s)
    for draws in range(1, 101):
        start = {k: sig(v * log_uniform(rng, 0.5, 1.5), 4) for k, v in truth.items()}
        start = {k: min(max(x, 0.5 * truth[k]), 1.5 * truth[k]) for k, x in start.items()}
        if start.get("A_1", 0.0) < start.get("A_2", 1.0) and start.get("xi", 0.0) < 1.0:
            return start, s, draws
    raise RuntimeError(f"record {i}: no admissible start")


# --- one record ----------------------------------------------------------------------


def build(i: int, out: Path) -> tuple[mr.RecordSpec, mr.Robot]:
    """Draw record i's robot (writes its TOML), sensors and excitation."""
    design = DESIGN[i - 1]
    text, disc = draw_robot(i)
    robot_path = out / "robots" / f"r{i:02d}.toml"
    mr.write_text(robot_path, text)
    robot, law = mr.load_robot(robot_path), mr.load_law(robot_path)
    layout, scale = draw_sensors(i, disc)
    sensors = mr.sensor_tables(layout, scale)
    unit, samples, extra = None, None, {}
    if design.excitation == "sampled":
        table, duration, unit, info = sampled_shape(i, robot, law)
        extra = {"sampled_drive": info}
    else:
        table, duration = excitation_shape(i, robot, law)
    amplitude, rule = choose_amplitude(i, robot, law, table, duration, sensors, unit)
    if unit is None:
        table = scaled(table, amplitude)
    else:
        samples = sampled_values(unit, amplitude)
        extra["sampled_drive"] |= {"peak": amplitude, "columns": "d_k of the driven rods"}
    kind = {"impulse": "half-sine drive impulse", "packet": "packet of half-sine drive impulses"}
    kind |= {"harmonic": "harmonic drive", "step": "raised-cosine drive step"}
    kind |= {"sampled": f"sampled drive columns, {design.shape}"}
    desc = (
        f"robustness benchmark {record_name(i)}: {design.geometry} geometry, {design.rods} "
        f"rods (first mode {design.side} Nyquist), {kind[design.excitation]} "
        f"({amplitude * 1e6:.3g} µm); synthetic, FE reference model"
    )
    meta = {
        "benchmark": "robustness",
        "design": {k: v for k, v in vars(design).items() if v is not None},
        "robot_seed": seed(i, ROBOT),
        "sensor_seed": seed(i, SENSORS),
        "excitation_seed": seed(i, EXCITATION),
        "amplitude_rule": rule,
        **extra,
    }
    spec = mr.RecordSpec(
        record_name(i),
        desc,
        duration,
        [table],
        law,
        design.rods == "fuzzy",
        seed(i, NOISE),
        meta,
        config=robot_path,
        sensors=layout,
        sensor_scale=scale,
        samples=samples,
    )
    return spec, robot


def free_sets(design: Design) -> list[tuple[str, list[str]]]:
    if design.rods == "linear":
        return [("default", ["C", "c_h", "xi"]), ("held_xi", ["C", "c_h"])]
    return [
        ("fuzzy", ["C_m", "C_a", "A_1", "A_2"]),
        ("fuzzy_ch", ["C_m", "C_a", "A_1", "A_2", "c_h"]),
    ]


def generate(i: int, out: Path) -> dict:
    """Write record i (robot, CSV, sidecar); its manifest entry."""
    design = DESIGN[i - 1]
    t0 = time.perf_counter()
    spec, robot = build(i, out)
    substeps = substeps_for(robot, spec.law, N_ELEMENTS)
    res = mr.write_record(spec, robot, out, N_ELEMENTS, substeps)
    truth_all = mr.truth_table(robot, spec.law)
    names = sorted({p for _, ps in free_sets(design) for p in ps})
    ref = mr.Reference(robot, spec.law, N_ELEMENTS, substeps)
    n = res["ts"].size
    cols = sensitivities(ref, res["drive"], n, res["sensors"], res["clean"], names)
    sigma = math.sqrt(mr.NOISE**2 + mr.RESOLUTION**2 / 12)
    wall = time.perf_counter() - t0
    m_r = robot.rod_mass
    entry = {
        "name": spec.name,
        "csv": f"{spec.name}.csv",
        "sidecar": f"{spec.name}.toml",
        "robot": f"robots/r{i:02d}.toml",
        "geometry": design.geometry,
        "excitation": design.excitation,
        **({"drive_shape": design.shape} if design.shape else {}),
        "rods": design.rods,
        "duration": spec.duration,
        "n_elements": N_ELEMENTS,
        "substeps": substeps,
    }
    if design.rods == "linear":
        f1 = first_mode(spec.law.C, m_r)
        entry["rod_first_mode"] = [round(float(f1.min()), 1), round(float(f1.max()), 1)]
        side = "below" if f1.max() < NYQUIST else "above" if f1.min() > NYQUIST else "straddles"
    else:
        f_m, f_a = first_mode(spec.law.C_m, m_r), first_mode(spec.law.C_a, m_r)
        entry["rod_first_mode_small"] = [round(float(f_m.min()), 1), round(float(f_m.max()), 1)]
        entry["rod_first_mode_large"] = [round(float(f_a.min()), 1), round(float(f_a.max()), 1)]
        side = "below" if f_a.max() < NYQUIST else "above" if f_m.min() > NYQUIST else "straddles"
    if side != design.side:
        raise AssertionError(f"{spec.name}: rods are {side} Nyquist, designed {design.side}")
    entry["rod_first_mode_vs_nyquist"] = side
    entry["peak_reading"] = sig(float(np.max(np.abs(res["clean"]))))
    entry["max_abs_elongation"] = sig(float(np.max(np.abs(res["elongation"]))))
    if design.rods == "fuzzy":
        frac = regimes(res["elongation"], float(spec.law.A_1[0]), float(spec.law.A_2[0]))
        entry["amplitude_plan"] = design.plan
        entry["regimes_visited"] = [k for k, v in frac.items() if v > 0.0]
        entry["regime_fraction"] = {k: sig(v, 3) for k, v in frac.items()}
    entry["free"] = []
    for j, (label, params) in enumerate(free_sets(design)):
        se = relative_se(cols, params, sigma)
        if label == "fuzzy_ch" and not _determined("c_h", se["c_h"]):
            label, params = "fuzzy_cm_ca", ["C_m", "C_a"]
            se = relative_se(cols, params, sigma)
        truth = {p: _truth(truth_all, p) for p in params}
        start, start_seed, draws = draw_start(i, j, truth)
        entry["free"].append(
            {
                "set": label,
                "parameters": params,
                "determined": [p for p in params if _determined(p, se[p])],
                "start_seed": start_seed,
                "start_draws": draws,
                "truth": truth,
                "start": start,
                "predicted_relative_se": {
                    p: (sig(v, 3) if v is not None else "no effect") for p, v in se.items()
                },
            }
        )
    return {"entry": entry, "res": res, "wall": wall, "spec": spec}


def _truth(truth: dict, name: str) -> float:
    value = truth[SCHEMA.get(name, name)]
    return float(np.mean(value))


def _determined(name: str, se: float | None) -> bool:
    return se is not None and se <= TOLERANCE[name] / 3.0


# --- manifest and command line -------------------------------------------------------

MANIFEST_HEADER = """\
Robustness benchmark records: one entry per record (experiments/robustness_records.py).
Written by experiments/make_records.py --robustness; every value measured on the
record's own FE run. For each record: its robot TOML, design (geometry, excitation,
rods), the rods' continuum first fixed-fixed mode sqrt(C/m_r)/2 (Hz, min and max over
the rods; fuzzy rods at C_m and at C_a) against the Nyquist rate, the peak noise-free
reading and |elongation| (m), for fuzzy rods the fractions of the rod-samples below A_1
(small), between (transition) and above A_2 (large) and the regimes with any sample,
and two free-parameter sets. Per set: the truth (CLI names), a start drawn
log-uniformly in [0.5, 1.5] x truth (numpy default_rng(start_seed), one draw per
parameter in order, 4 significant digits, the whole set redrawn until A_1 < A_2), the
relative standard errors a fit of that set on this record can reach (Fisher
information of the FE model's noise-free readings, forward differences of relative
step fd_step, noise sqrt(noise^2 + resolution^2/12)), and the parameters it
determines: predicted relative SE <= tolerance/3. A fuzzy record's second set adds c_h
where the record determines it, and is C_m, C_a otherwise."""


def write_manifest(entries: list[dict], out: Path) -> None:
    data = {
        "generator": "experiments/make_records.py --robustness",
        "nyquist": NYQUIST,
        "sampling": mr.SAMPLE,
        "noise": mr.NOISE,
        "resolution": mr.RESOLUTION,
        "fd_step": FD_STEP,
        "tolerance": dict(TOLERANCE),
        "record": entries,
    }
    mr.write_text(out / "manifest.toml", mr.to_toml(data, MANIFEST_HEADER))


def select_many(names: Sequence[str]) -> list[int]:
    """Record numbers of names (`r07` or the full name)."""
    out = []
    for name in names:
        hits = [i for i in range(1, len(DESIGN) + 1) if name in (record_name(i), f"r{i:02d}")]
        if not hits:
            raise SystemExit(f"no record {name!r} (see --list)")
        out += hits
    return out


def select(only: str | None) -> list[int]:
    return select_many(only.split(",")) if only else list(range(1, len(DESIGN) + 1))


def markdown_table(out: Path = OUT) -> str:
    """The set as a Markdown table, from `manifest.toml` and the robot files."""
    manifest = tomllib.loads((out / "manifest.toml").read_text(encoding="utf-8"))
    rows = [
        "| record | geometry | excitation | rods: C (N/m) | c_h (N/m) | h_h | ξ | rod f₁ (Hz) "
        "vs 1 kHz | peak reading | regimes | determined (set 1 / set 2) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in manifest["record"]:
        robot = tomllib.loads((out / e["robot"]).read_text(encoding="utf-8"))["rods"]
        law = robot["stiffness"]
        if law["kind"] == "linear":
            rods = f"linear {law['C']:.3g}"
            f1 = e["rod_first_mode"]
        else:
            rods = f"fuzzy {law['C_m']:.3g} / {law['C_a']:.3g}"
            f1 = [e["rod_first_mode_small"][0], e["rod_first_mode_large"][1]]
        modes = f"{f1[0]:.0f}" if f1[0] == f1[1] else f"{f1[0]:.0f}–{f1[1]:.0f}"
        regimes = ", ".join(
            f"{k} {100 * v:.0f} %" for k, v in e.get("regime_fraction", {}).items() if v > 0
        )
        determined = " / ".join(",".join(s["determined"]) or "—" for s in e["free"])
        rows.append(
            f"| `{e['name']}` | {e['geometry']} | {e['excitation']} | {rods} | "
            f"{robot['hinge_stiffness']:.3g} | {robot['hinge_damping']:.0f} | "
            f"{robot['modal_damping']:g} | {modes} {e['rod_first_mode_vs_nyquist']} | "
            f"{e['peak_reading'] * 1e6:.1f} µm | {regimes or '—'} | {determined} |"
        )
    return "\n".join(rows)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="The robustness benchmark's records.")
    parser.add_argument("--out", type=Path, default=OUT, help="output directory")
    parser.add_argument(
        "--only",
        help="records (r07 or full names, comma separated); their manifest entries are "
        "replaced or added, the others kept as written",
    )
    parser.add_argument("--list", action="store_true", help="list the records and exit")
    parser.add_argument(
        "--table", action="store_true", help="print the shipped set as a Markdown table and exit"
    )
    args = parser.parse_args(argv)
    if args.table:
        print(markdown_table(args.out.resolve()))
        return 0
    if args.list:
        print("\n".join(record_name(i) for i in range(1, len(DESIGN) + 1)))
        return 0
    out = args.out.resolve()
    print(f"reference: {N_ELEMENTS} elements/rod, h·ω_max ≤ {OMEGA_STEP}; writing to {out}")
    total = time.perf_counter()
    entries = []
    for i in select(args.only):
        g = generate(i, out)
        e = g["entry"]
        mode = e.get("rod_first_mode") or e["rod_first_mode_small"] + e["rod_first_mode_large"]
        regime = " ".join(e.get("regimes_visited", []))
        print(
            f"{e['name']:<28} {g['wall']:5.1f} s  substeps {e['substeps']:3d}  f1 "
            f"{min(mode):5.0f}–{max(mode):5.0f} Hz  peak |s| {e['peak_reading'] * 1e6:6.1f} µm  "
            f"max|δ| {e['max_abs_elongation'] * 1e6:6.1f} µm  {regime}",
            flush=True,
        )
        entries.append(e)
    if args.only and (out / "manifest.toml").is_file():  # merge into the shipped manifest
        kept = tomllib.loads((out / "manifest.toml").read_text(encoding="utf-8"))["record"]
        new = {e["name"] for e in entries}
        entries = sorted(
            [e for e in kept if e["name"] not in new] + entries, key=lambda e: e["name"]
        )
    write_manifest(entries, out)
    print(f"total {time.perf_counter() - total:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
