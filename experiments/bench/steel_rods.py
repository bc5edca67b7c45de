"""The steel-rod robot with the rod modes above the band condensed against the full
modal model: forward cost, the four-parameter fuzzy fit and a large fuzzy sweep.

`data/steel_rods.toml`: the stiff-rod robot's geometry, platform and hinges on thinner
steel tubes, rods' first axial mode 5.2–5.5 kHz at `C_m` (8.2–8.7 kHz at `C_a`), five
times the 1 kHz Nyquist rate of 0.5 ms outputs; 12 modes per rod. `BandReduction()`
(the default of `identify` and `fuzzy_sweep`) keeps one mode per rod and condenses the
other eleven; `FullModel()` simulates all twelve, as every fit and sweep did before.

1. **Forward** (repeats alternating): 1 s under the band-reduction benchmark's
   impulse (100 µm half-sine of 2 ms in rod 1), full against reduced.
2. **Fit**: a 0.25 s record of the full model (rtol 1e-9, atol 1e-13; the six lasers of
   the shipped records, 0.2 µm noise), the fit of `C_m, C_a, A_1, A_2` (all rods
   together) from 25 % off by `identify`'s defaults; with `--full-fit` also with every
   mode (`FitOptions(reduction=FullModel())`), and the difference of the two estimates
   in the full fit's standard errors.
3. **Sweep**: the 17-member vertex sweep (±10 % around the record's law, α = 0 and 1)
   with both models in one chunk, members per second and the envelopes' difference;
   then a sweep of about a thousand members with the default reduction (the vertex
   method at 64 α-levels: 1009 members), members per second, against the full model's
   rate on the 17 members.

Usage: python -m experiments.bench.steel_rods [--quick] [--full-fit] [--out PATH]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

import jaxhex
from experiments.bench.band_reduction import Robot, forward, sweep
from experiments.bench.band_reduction import fit as fuzzy_fit
from experiments.bench.band_reduction import table as base_table

DEFAULT_OUT = Path(__file__).resolve().parent / "steel_rods.json"
# The record's fuzzy law: the steel rods' middle values, breakpoints 6 and 40 µm.
STEEL = Robot("steel_rods.toml", {"C_m": 2.6e7, "C_a": 6.5e7, "A_1": 6.0e-6, "A_2": 40.0e-6})
LEVELS = 64  # α-levels of the large sweep: 63 × 16 corners + the peak


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def large_sweep(duration: float, levels: int) -> dict:
    """The vertex sweep of the fit's four parameters at `levels` α-levels with
    `fuzzy_sweep`'s defaults (band reduction, its own chunks): members per second."""
    model, _ = STEEL.model()
    params = [jaxhex.FuzzyParameter(*p) for p in STEEL.sweep_box()]
    ts = jnp.asarray(np.arange(int(round(duration / 5e-4)) + 1) * 5e-4)
    exc = jaxhex.Excitation(drive=jaxhex.impulse(1, 100e-6, 2e-3, 2e-3))
    alphas = tuple(np.linspace(0.0, 1.0, levels))
    t0 = time.perf_counter()
    res = jaxhex.fuzzy_sweep(model, exc, ts, params, alphas, method="vertex")
    wall = time.perf_counter() - t0
    n = int(res.members.shape[0])
    return {
        "duration_s": duration,
        "levels": levels,
        "members": n,
        "wall_s": wall,
        "members_per_s": n / wall,
        "rod_modes": res.rod_modes,
    }


def _agreement(reduced: dict, full: dict) -> dict:
    """The reduced fit's estimates against the full fit's, in the full fit's errors."""
    est, ref = np.asarray(reduced["estimate"]), np.asarray(full["estimate"])
    se = np.asarray(full["standard_error"])
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = np.abs(est - ref) / se
    return {"labels": full["labels"], "shift_in_full_se": shift.tolist()}


def run(quick: bool = False, full_fit: bool = False) -> dict:
    result = {"load_average_before": _load(), "started": time.strftime("%H:%M:%S UTC")}
    model, _ = STEEL.model()
    duration, repeats = (0.02, 1) if quick else (1.0, 3)
    result["forward"] = [forward("steel_fuzzy", model, duration, repeats)]
    result["sweep"] = sweep(0.02 if quick else 0.25, 1 if quick else 2, STEEL)
    result["large_sweep"] = large_sweep(0.02 if quick else 0.25, 3 if quick else LEVELS)
    full_rate = result["sweep"]["rows"]["full"]["members_per_s"]
    result["large_sweep"]["vs_full_17"] = result["large_sweep"]["members_per_s"] / full_rate
    result["load_average_mid"] = _load()
    fit_s = 0.05 if quick else 0.25
    result["fit"] = fuzzy_fit(fit_s, STEEL)
    if full_fit:
        options = jaxhex.FitOptions(reduction=jaxhex.FullModel())
        result["fit_full"] = fuzzy_fit(fit_s, STEEL, options=options, bias=False)
        result["agreement"] = _agreement(result["fit"], result["fit_full"])
    result["load_average_after"] = _load()
    return result


def table(result: dict) -> str:
    # the forward, sweep and default-fit lines as the band-reduction benchmark prints them
    lines = [base_table(result)]
    big = result["large_sweep"]
    lines.append(
        f"large sweep: {big['members']} members in {big['wall_s']:.1f} s "
        f"({big['members_per_s']:.2f} members/s, {big['vs_full_17']:.1f}× the full model's "
        "rate on 17 members)"
    )
    f = result.get("fit_full")
    if f:
        est = ", ".join(
            f"{lab} {e:.5g} ± {s:.2g}"
            for lab, e, s in zip(f["labels"], f["estimate"], f["standard_error"])
        )
        lines.append(
            f"fit with every mode: {f['wall_s']:.1f} s, {f['outcome']}, {f['steps']} LM "
            f"steps, χ²/dof {f['chi2_per_dof']:.3f}; {est}"
        )
    agree = result.get("agreement")
    if agree:
        got = ", ".join(f"{k} {v:.3f}" for k, v in zip(agree["labels"], agree["shift_in_full_se"]))
        lines.append(f"reduced fit against the full fit (full fit's SE): {got}")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="smoke run, numbers mean nothing")
    parser.add_argument("--full-fit", action="store_true", help="also fit with every mode")
    parser.add_argument("--out", default=str(DEFAULT_OUT))
    args = parser.parse_args(argv)
    result = run(quick=args.quick, full_fit=args.full_fit)
    jaxhex.write_json(args.out, result)
    print(table(result))
    print(f"load average before {result['load_average_before']}; wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
