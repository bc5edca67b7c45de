"""Rod modes above the band condensed (`jaxhex.BandReduction`) against today's full
modal model: forward cost on fuzzy rods and the bias of a fuzzy fit.

1. **Forward** (one process, repeats alternating with today's path; the default
   `BandReduction()` and `BandReduction(tolerance=3e-3)`): 1 s, 100 µm
   half-sine of 2 ms in rod 1 at 2 ms, outputs every 0.5 ms, `simulate`'s default
   solver and tolerances (Tsit5, rtol 1e-8, atol 1e-12), on
   - `stiff_fuzzy`: data/stiff_rods.toml (N = 12, first rod mode ≥ 2.9 kHz);
   - `prototype_fuzzy`: data/records/prototype_fuzzy.toml (rods ≈ 0.5 kHz: the choice
     keeps every mode, so its path is today's).
   Accepted and rejected steps, run time (median), steps and seconds per simulated
   second, and the reduced model's difference from the full one at the samples,
   max|ΔX|/max|X| over the pose channels.
2. **Fit** (`stiff_fuzzy`): a 0.25 s record of the full model (rtol 1e-9, atol 1e-13) under that
   impulse, the six lasers of the shipped records with 0.2 µm noise; the four-parameter
   fuzzy fit (`C_m, C_a, A_1, A_2`, all rods together) from a start 25 % off, by
   `identify` with its defaults (it reduces the rods itself, `FitOptions.reduction`, and
   checks the reduction at the estimate); its wall time, outcome, estimates and that
   check; then, independently of the fit's own check, the truncation bias at
   the estimate: the full model's prediction there, and the shift of the estimate it
   calls for to first order, `δθ = J⁺ (r_full − r_reduced)`, in the fit's standard
   errors (J by central differences of the reduced model's prediction), for one and
   for two modes kept. The full
   model's own fit is not run here: on this robot it takes tens of minutes.

3. **Sweep** (`stiff_fuzzy`): a vertex sweep of `C_m, C_a, A_1, A_2` (±10 %, α = 0
   and 1: 17 members in one chunk) over 0.25 s under the impulse, with `fuzzy_sweep`'s
   default reduction and with every mode (`FullModel()`): members per second and the
   largest envelope difference relative to each channel's range.

Usage: python -m experiments.bench.band_reduction [--quick] [--out PATH]
"""

from __future__ import annotations

import dataclasses
import functools
import os
import tempfile
import time
import tomllib
from pathlib import Path

import jax.numpy as jnp
import numpy as np

import jaxhex
from experiments.bench.common import alternating, module_main

DEFAULT_OUT = Path(__file__).resolve().parent / "band_reduction.json"
DATA = Path(__file__).resolve().parents[2] / "data"
PULSE = {"rod": 1, "amplitude": 100e-6, "duration": 2e-3, "start": 2e-3}
FREE = "C_m,C_a,A_1,A_2"
MAX_STEPS = 400_000  # the full model takes ≈ 190 000 + 17 000 steps per simulated second
# The reductions measured beside the full model: the default, and one that keeps fewer
# modes (on the stiff-rod robot: 2 and 1 of 12).
REDUCTIONS = {
    "BandReduction()": jaxhex.BandReduction(),
    "BandReduction(tolerance=3e-3)": jaxhex.BandReduction(tolerance=3e-3),
}
OFF = {"C_m": 1.25, "C_a": 0.8, "A_1": 1.25, "A_2": 0.8}  # the fit's start / truth


@dataclasses.dataclass(frozen=True)
class Robot:
    """A benchmark robot: its TOML under `data/`, the record's fuzzy law (one value for
    all rods: what the fit shares; N/m, m) and the sweep's box, ±10 % around it."""

    config: str
    truth: dict

    def model(self):
        config = tomllib.loads((DATA / self.config).read_text())
        config["rods"]["stiffness"].update(self.truth)
        return jaxhex.config_from_dict(config), config

    def sweep_box(self) -> list[tuple]:
        return [(k, 0.9 * v, v, 1.1 * v) for k, v in self.truth.items()]


# The stiff rods' middle values, breakpoints 6 and 40 µm.
STIFF = Robot("stiff_rods.toml", {"C_m": 2.0e7, "C_a": 5.0e7, "A_1": 6.0e-6, "A_2": 40.0e-6})


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _excitation():
    return jaxhex.Excitation(
        drive=jaxhex.impulse(PULSE["rod"], PULSE["amplitude"], PULSE["duration"], PULSE["start"])
    )


def _rel(x, ref) -> float:
    return float(np.max(np.max(np.abs(x - ref), 0) / np.max(np.abs(ref), 0)))


def forward(name: str, model, duration: float, repeats: int) -> dict:
    ts = jnp.asarray(np.arange(int(round(duration / 5e-4)) + 1) * 5e-4)
    exc = _excitation()
    variants = {"full": lambda: jaxhex.simulate(model, exc, ts, max_steps=MAX_STEPS)}
    choices = {}
    for label, reduction in REDUCTIONS.items():
        reduced, choice = reduction.apply(model, ts)
        choices[label] = {"reason": choice.reason, "n_dynamic": choice.n_dynamic}
        if choice.reduced:
            variants[label] = functools.partial(
                jaxhex.simulate, reduced, exc, ts, max_steps=MAX_STEPS
            )
    outs, times = alternating(variants, repeats)
    rows = {}
    for label, traj in outs.items():
        t = times[label]
        rows[label] = {
            "steps": int(traj.num_steps),
            "rejected": int(traj.num_rejected),
            "steps_per_sim_s": int(traj.num_steps) / duration,
            "run_s": t["run_s"],
            "runs_s": t["runs_s"],
            "first_call_s": t["first_call_s"],
            "s_per_sim_s": t["run_s"] / duration,
        }
    full = np.asarray(outs["full"].X)
    for label in set(rows) - {"full"}:
        rows[label]["rel_diff_vs_full"] = _rel(np.asarray(outs[label].X), full)
        rows[label]["speed_up"] = rows["full"]["run_s"] / rows[label]["run_s"]
    return {"case": name, "duration_s": duration, "choices": choices, "rows": rows}


def _record(path: Path, duration: float, robot: Robot = STIFF):
    """A record of `robot`'s full model (six lasers, 0.2 µm noise, seed 0)."""
    model, config = robot.model()
    sensors = tomllib.loads((DATA / "records" / "impulse_linear.toml").read_text())["sensor"]
    obs = [
        jaxhex.Sensor(s["name"], s["point"], s["direction"], s["range"], s["noise"])
        for s in sensors
    ]
    names = tuple(s.name for s in obs)
    ts = np.arange(int(round(duration / 5e-4)) + 1) * 5e-4
    traj = jaxhex.simulate(
        model, _excitation(), jnp.asarray(ts), rtol=1e-9, atol=1e-13, max_steps=10**6
    )
    clean = np.asarray(
        jaxhex.predict_channels(traj.X, jaxhex.Observation(names, tuple(obs), jnp.ones(6)))
    )
    noisy = clean + 2e-7 * np.random.default_rng(0).standard_normal(clean.shape)
    excitation = [{"kind": "impulse"} | PULSE]
    stiffness = {k: v for k, v in config["rods"]["stiffness"].items() if k != "kind"}
    sidecar = {"config": config, "sensor": sensors, "excitation": excitation, "truth": stiffness}
    jaxhex.write_record(path, ts, dict(zip(names, noisy.T)), sidecar, fmt="%.16e")
    return model, jaxhex.load_record(path)


def _bias(record, free, est, se, reduced, full, sigma=2e-7) -> dict:
    """The shift of the estimate `est` (standard errors `se`) from the `reduced` to the
    `full` model, to first order: `δθ = J⁺ (r_full − r_reduced)` with `J` the reduced
    model's prediction differentiated by central differences (relative step 1e-4)."""

    def predict(model, values):
        return jaxhex.predict_records([record], free, values, model=model)[0].ravel() / sigma

    cols = []
    for k in range(est.size):
        step = np.zeros_like(est)
        step[k] = 1e-4 * est[k]
        # per relative change: in physical units the columns differ by 10¹³ (N/m
        # against m) and the least-squares cut-off would drop the stiffnesses
        cols.append((predict(reduced, est + step) - predict(reduced, est - step)) / 2e-4)
    diff = predict(full, est) - predict(reduced, est)
    dtheta = est * np.linalg.lstsq(np.stack(cols, -1), diff, rcond=None)[0]
    return {
        "n_dynamic": int(reduced.variant.n_dynamic),
        "predicted_shift_se": (np.abs(dtheta) / se).tolist(),
        "full_minus_reduced_rms_sigma": float(np.sqrt(np.mean(diff**2))),
    }


def fit(duration: float, robot: Robot = STIFF, options=None, bias: bool = True) -> dict:
    """The four-parameter fuzzy fit of a `duration` record of `robot` from `OFF`, with
    `identify`'s defaults (or `options`), and (`bias`) the independent truncation-bias
    estimate at its estimate for one and two modes kept."""
    with tempfile.TemporaryDirectory() as tmp:  # the record is made here, not kept
        full, record = _record(Path(tmp) / "band_reduction_record.csv", duration, robot)
    law = full.rods.stiffness
    start_law = jaxhex.FuzzyStiffness(
        law.C_m * OFF["C_m"],
        law.C_a * OFF["C_a"],
        law.dC_m,
        law.dC_a,
        law.A_1 * OFF["A_1"],
        law.A_2 * OFF["A_2"],
    )
    import equinox as eqx

    start_model = eqx.tree_at(lambda m: m.rods.stiffness, full, start_law)
    free = jaxhex.parse_free(FREE)
    t0 = time.perf_counter()
    # identify chooses the reduction itself (FitOptions.reduction, BandReduction()) and
    # checks it at the estimate against every mode
    result = jaxhex.identify([record], free, model=start_model, options=options, progress=False)
    wall = time.perf_counter() - t0
    choice = result.reduction
    est = np.asarray(result.estimate, dtype=float)
    se = np.asarray(result.standard_error, dtype=float)
    full_model = eqx.tree_at(lambda m: m.rods.stiffness, full, law)
    t1 = time.perf_counter()
    shifts = {}
    for n_dynamic in (1, 2) if bias else ():
        red = full_model.with_options(variant=jaxhex.BandReducedRodModel(n_dynamic))
        shifts[f"{n_dynamic} kept"] = _bias(record, free, est, se, red, full_model)
    truth = np.array([robot.truth[k] for k in result.labels])
    return {
        "choice": None if choice is None else choice["reason"],
        "reduction_check": None
        if choice is None
        else {k: choice.get(k) for k in ("shift_se", "per_parameter", "refit")},
        "wall_s": wall,
        "outcome": str(result.outcome),
        "message": result.message,
        "labels": list(result.labels),
        "estimate": est.tolist(),
        "standard_error": se.tolist(),
        "truth": truth.tolist(),
        "chi2_per_dof": float(result.chi2 / result.dof),
        "bias_check_s": time.perf_counter() - t1,
        "steps": result.steps,
        "bias": shifts,
    }


def sweep(duration: float, repeats: int, robot: Robot = STIFF) -> dict:
    """The vertex sweep of the fit's four parameters (±10 % around the record's law) at
    α = 0 and 1 (17 members in one chunk) on `robot`, with `fuzzy_sweep`'s default
    reduction and with every mode: members per second (median of `repeats` after a
    compiling call) and the largest envelope difference relative to each channel's
    range."""
    model, _ = robot.model()
    params = [jaxhex.FuzzyParameter(*p) for p in robot.sweep_box()]
    ts = jnp.asarray(np.arange(int(round(duration / 5e-4)) + 1) * 5e-4)
    exc = _excitation()
    kwargs = dict(method="vertex", chunk=17, max_steps=MAX_STEPS)
    variants = {
        "full": functools.partial(
            jaxhex.fuzzy_sweep,
            model,
            exc,
            ts,
            params,
            (0.0, 1.0),
            reduction=jaxhex.FullModel(),
            **kwargs,
        ),
        "BandReduction()": functools.partial(
            jaxhex.fuzzy_sweep, model, exc, ts, params, (0.0, 1.0), **kwargs
        ),
    }
    outs, times = alternating(variants, repeats)
    n = int(outs["full"].members.shape[0])
    full = outs["full"]
    scale = np.max(np.abs(np.asarray(full.upper)), axis=(0, 1))
    rows = {}
    for label, res in outs.items():
        t = times[label]
        diff = max(
            float(np.max(np.max(np.abs(np.asarray(a) - np.asarray(b)), axis=(0, 1)) / scale))
            for a, b in ((res.lower, full.lower), (res.upper, full.upper))
        )
        rows[label] = {
            "rod_modes": res.rod_modes,
            "members": n,
            "run_s": t["run_s"],
            "runs_s": t["runs_s"],
            "first_call_s": t["first_call_s"],
            "members_per_s": n / t["run_s"],
            "envelope_rel_diff_vs_full": diff,
        }
    rows["BandReduction()"]["speed_up"] = rows["full"]["run_s"] / rows["BandReduction()"]["run_s"]
    return {"duration_s": duration, "rows": rows}


def run(quick: bool = False) -> dict:
    result = {
        "load_average_before": _load(),
        "started": time.strftime("%H:%M:%S UTC", time.gmtime()),
    }
    stiff = jaxhex.load_config(DATA / "stiff_rods.toml")
    proto = jaxhex.load_config(DATA / "records" / "prototype_fuzzy.toml")
    duration, repeats = (0.05, 1) if quick else (1.0, 3)
    result["forward"] = [
        forward("stiff_fuzzy", stiff, duration, repeats),
        forward("prototype_fuzzy", proto, duration, repeats),
    ]
    result["load_average_mid"] = _load()
    result["sweep"] = sweep(0.02 if quick else 0.25, 1 if quick else 2)
    result["fit"] = None if quick else fit(0.25)
    result["load_average_after"] = _load()
    return result


def table(result: dict) -> str:
    lines = [
        "| case | path | steps + rejected | steps / sim. s | run (s) | s / sim. s "
        "| first call (s) | vs full |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for case in result["forward"]:
        for label, r in case["rows"].items():
            diff = f"{r['rel_diff_vs_full']:.1e}, {r['speed_up']:.1f}×" if "speed_up" in r else "—"
            lines.append(
                f"| {case['case']} | {label} | {r['steps']} + {r['rejected']} "
                f"| {r['steps_per_sim_s']:.0f} | {r['run_s']:.3f} | {r['s_per_sim_s']:.3f} "
                f"| {r['first_call_s']:.2f} | {diff} |"
            )
        for label, c in case["choices"].items():
            lines.append(f"  {case['case']}, {label}: {c['reason']}")
    sw = result.get("sweep")
    if sw:
        for label, r in sw["rows"].items():
            lines.append(
                f"sweep, {label}: {r['members']} members over {sw['duration_s']:g} s in "
                f"{r['run_s']:.2f} s ({r['members_per_s']:.2f} members/s"
                + (f", {r['speed_up']:.1f}×" if "speed_up" in r else "")
                + f"); envelopes within {r['envelope_rel_diff_vs_full']:.1e} of the full "
                f"model's; {r['rod_modes']}"
            )
    f = result.get("fit")
    if f:
        lines.append(
            f"fit ({f['choice']}): {f['wall_s']:.1f} s, {f['outcome']}, "
            f"χ²/dof {f['chi2_per_dof']:.3f}"
        )
        for k, lab in enumerate(f["labels"]):
            shifts = ", ".join(
                f"{b['predicted_shift_se'][k]:.3f} SE ({label})" for label, b in f["bias"].items()
            )
            lines.append(
                f"  {lab}: {f['estimate'][k]:.6g} ± {f['standard_error'][k]:.2g} "
                f"(truth {f['truth'][k]:.6g}); predicted shift to the full model {shifts}"
            )
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(module_main(__doc__, run, table, DEFAULT_OUT))
