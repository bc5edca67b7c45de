"""A linear fit's cost per Levenberg–Marquardt step: an impulse record against a record
whose drive is its own sampled column (`d1`, `d4` and an `[[excitation]] kind =
"sampled"` table, docs/records.md).

Setting: the prototype (6 rods × 4 modes), 0.25 s at 0.5 ms (501 samples), the six
lasers of the shipped records with 0.2 µm noise (seed 0); the impulse record has a
10 µm, 0.5 ms half-sine in rod 1 at 2 ms, the sampled one a 5 µm 40 Hz sine in rod 1
and half of it in rod 4. Both fitted for `C, c_h, xi` (`xi` is held: the pose does not
determine it) from `C` 20 % high, strategy `()`, on the exact path.

Measured, in one process, repeats alternating between the records:

1. **Fit**: `jaxhex.identify` wall time of the first call (compilation included) and
   of a second one (compiled), its LM steps, and the seconds per step of each.
2. **Jacobian**: the compiled forward-mode Jacobian of the pose with respect to
   `(C, c_h)` through `simulate_linear` (one LM step's simulation work): the impulse,
   the sampled drive as the fit runs it (knots on the sample times, not split), and
   the same with `split_knots=True` (every sample split at its knot, the cost before
   the sampled drive was integrated by the samples' own rule), with the difference of
   the last two (max|ΔJ|/max|J|).

Usage: python -m experiments.bench.sampled_drive [--quick] [--out PATH]
Writes JSON atomically (default experiments/bench/out/sampled_drive.json).
"""

from __future__ import annotations

import os
import tempfile
import time
import tomllib
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxhex
from experiments.bench.common import DT_OUT, alternating, module_main

DEFAULT_OUT = Path(__file__).resolve().parent / "out" / "sampled_drive.json"
DATA = Path(__file__).resolve().parents[2] / "data"
IMPULSE = [{"kind": "impulse", "rod": 1, "amplitude": 1e-5, "duration": 5e-4, "start": 2e-3}]


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _drive(ts) -> np.ndarray:
    d = np.zeros((ts.size, 6))
    d[:, 0] = 5e-6 * np.sin(2 * np.pi * 40.0 * ts)
    d[:, 3] = 0.5 * d[:, 0]
    return d


def _excitation(kind: str, ts):
    if kind == "impulse":
        return jaxhex.excitation_from_dicts(IMPULSE)
    return jaxhex.Excitation(jaxhex.Sampled(ts, _drive(ts)))


def _record(folder: Path, kind: str, ts) -> jaxhex.Record:
    """The prototype's record under `kind` (`"impulse"` or `"sampled"`)."""
    model = jaxhex.load_prototype()
    sensors = tomllib.loads((DATA / "records" / "impulse_linear.toml").read_text())["sensor"]
    obs = jaxhex.Observation(
        tuple(s["name"] for s in sensors),
        tuple(
            jaxhex.Sensor(s["name"], s["point"], s["direction"], s["range"], s["noise"])
            for s in sensors
        ),
        jnp.ones(len(sensors)),
    )
    traj = jaxhex.simulate_linear(model, _excitation(kind, ts), jnp.asarray(ts), substeps=2)
    clean = np.asarray(jaxhex.predict_channels(traj.X, obs))
    values = clean + 2e-7 * np.random.default_rng(0).standard_normal(clean.shape)
    channels = dict(zip(obs.channels, values.T))
    table = IMPULSE
    if kind == "sampled":
        d = _drive(ts)
        channels.update(d1=d[:, 0], d4=d[:, 3])
        table = [{"kind": "sampled"}]
    sidecar = {"config": "jaxhex:prototype", "sensor": sensors, "excitation": table}
    path = jaxhex.write_record(folder / f"{kind}.csv", ts, channels, sidecar, fmt="%.16e")
    return jaxhex.load_record(path)


def _fits(records: dict, repeats: int) -> dict:
    model = jaxhex.load_prototype()
    start = {"C": 1.2 * float(np.mean(model.rods.stiffness.C))}
    rows = {}
    for _ in range(repeats):
        for kind, record in records.items():
            t0 = time.perf_counter()
            fit = jaxhex.identify([record], "C,c_h,xi", model=model, start=start, strategy=())
            wall = time.perf_counter() - t0
            row = rows.setdefault(kind, {"walls_s": [], "steps": fit.steps, "path": fit.path})
            row["walls_s"].append(wall)
            row.update(outcome=str(fit.outcome), held=sorted(fit.held))
    for row in rows.values():
        row["first_s"] = row["walls_s"][0]
        row["compiled_s"] = min(row["walls_s"][1:])
        row["first_s_per_step"] = row["first_s"] / row["steps"]
        row["compiled_s_per_step"] = row["compiled_s"] / row["steps"]
    return rows


def _jacobians(ts, repeats: int) -> dict:
    model = jaxhex.load_prototype()
    ts_j = jnp.asarray(ts)
    theta = jnp.array([float(np.mean(model.rods.stiffness.C)), 3.0e6])

    def pose(theta, exc, split_knots):
        m = eqx.tree_at(lambda m: m.rods.stiffness.C, model, jnp.full(6, theta[0]))
        m = eqx.tree_at(lambda m: m.rods.hinge_stiffness, m, jnp.full(6, theta[1]))
        return jaxhex.simulate_linear(m, exc, ts_j, split_knots=split_knots).X

    jac = jax.jit(jax.jacfwd(pose), static_argnums=2)
    impulse, sampled = _excitation("impulse", ts), _excitation("sampled", ts)
    variants = {
        "impulse": lambda: jac(theta, impulse, True),
        "sampled": lambda: jac(theta, sampled, False),
        "sampled, split_knots=True": lambda: jac(theta, sampled, True),
    }
    outs, times = alternating(variants, repeats)
    a, b = np.asarray(outs["sampled"]), np.asarray(outs["sampled, split_knots=True"])
    return {
        "times": times,
        "sampled_vs_split_rel": float(np.max(np.abs(a - b)) / np.max(np.abs(b))),
    }


def run(quick: bool = False) -> dict:
    """Run the benchmark; `quick` fits 0.05 s records, once compiled and once more.

    **Returns:** a JSON-able dict of the measurements (times in s).
    """
    duration, repeats = (0.05, 2) if quick else (0.25, 3)
    ts = np.arange(int(round(duration / DT_OUT)) + 1) * DT_OUT
    result = {"duration_s": duration, "load_average_before": _load()}
    with tempfile.TemporaryDirectory() as folder:
        records = {kind: _record(Path(folder), kind, ts) for kind in ("impulse", "sampled")}
        result["fits"] = _fits(records, repeats)
    result["jacobian"] = _jacobians(ts, 3 if quick else 7)
    result["load_average_after"] = _load()
    return result


def table(result: dict) -> str:
    """The measurements as text."""
    lines = [f"{result['duration_s']} s record at 0.5 ms, prototype, fit of C, c_h, xi"]
    lines.append(f"{'record':<28}{'path':>7}{'steps':>7}{'first s/step':>14}{'compiled':>10}")
    for kind, row in result["fits"].items():
        lines.append(
            f"{kind:<28}{row['path']:>7}{row['steps']:>7}{row['first_s_per_step']:>14.3f}"
            f"{row['compiled_s_per_step']:>10.4f}"
        )
    lines.append("forward-mode Jacobian of the pose w.r.t. (C, c_h), compiled, median:")
    for label, t in result["jacobian"]["times"].items():
        lines.append(
            f"  {label:<28}{1e3 * t['run_s']:>8.1f} ms  (compile + run {t['first_call_s']:.1f} s)"
        )
    lines.append(
        f"  sampled vs split_knots=True: max|ΔJ|/max|J| = "
        f"{result['jacobian']['sampled_vs_split_rel']:.1e}"
    )
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(module_main(__doc__, run, table, DEFAULT_OUT))
