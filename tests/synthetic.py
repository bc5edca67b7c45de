"""Synthetic records for tests: a robot configuration edited from the prototype, a
response from jaxhex's own linear fast path (or adaptive solver), the shipped records'
six laser sensors, 0.2 µm noise and 0.05 µm quantisation.

These are for testing how identification *handles* a record (what it holds, how it
reports a misfit or a stall); recovery of the truth from data no model of jaxhex made is
tested on the finite-element records (experiments/make_records.py).
"""

import copy
import tomllib
from pathlib import Path

import jax.numpy as jnp
import numpy as np

import jaxhex

ROOT = Path(__file__).resolve().parents[1]
SENSORS = tomllib.loads((ROOT / "data" / "records" / "impulse_linear.toml").read_text())["sensor"]
IMPULSE = [{"kind": "impulse", "rod": 1, "amplitude": 4e-4, "duration": 5e-4, "start": 2e-3}]


def prototype_config(**edits) -> dict:
    """The prototype's configuration with `edits` (`"rods.stiffness.C": 2e7`, …)."""
    with open(jaxhex.prototype_path(), "rb") as f:
        config = tomllib.load(f)
    config = copy.deepcopy(config)
    for dotted, value in edits.items():
        keys = dotted.split(".")
        table = config
        for k in keys[:-1]:
            table = table[k]
        table[keys[-1]] = value
    return config


def make_record(
    path, config, excitation=IMPULSE, *, duration=0.3, seed=0, truth=None, exact=True
) -> jaxhex.Record:
    """Write and load a record of `config` under `excitation` (inline config)."""
    model = jaxhex.config_from_dict(config)
    sensors = [
        jaxhex.Sensor(
            s["name"], s["point"], s["direction"], s["range"], s["noise"], s["resolution"]
        )
        for s in SENSORS
    ]
    exc = jaxhex.excitation_from_dicts(excitation)
    ts = np.arange(int(round(duration / 5e-4)) + 1) * 5e-4
    if exact:
        traj = jaxhex.simulate_linear(model, exc, jnp.asarray(ts), substeps=2)
    else:
        traj = jaxhex.simulate(model, exc, jnp.asarray(ts), rtol=1e-11, atol=1e-16)
    names = tuple(s.name for s in sensors)
    clean = np.asarray(
        jaxhex.predict_channels(traj.X, jaxhex.Observation(names, tuple(sensors), jnp.ones(6)))
    )
    rng = np.random.default_rng(seed)
    values = np.round((clean + 2e-7 * rng.standard_normal(clean.shape)) / 5e-8) * 5e-8
    rods = config["rods"]
    if truth is None:
        truth = {
            "hinge_stiffness": rods["hinge_stiffness"],
            "modal_damping": rods["modal_damping"],
        }
        truth.update({k: v for k, v in rods["stiffness"].items() if k != "kind"})
    sidecar = {"config": config, "sensor": SENSORS, "excitation": excitation, "truth": truth}
    jaxhex.write_record(path, ts, dict(zip(names, values.T)), sidecar, fmt="%.16e")
    return jaxhex.load_record(path)
