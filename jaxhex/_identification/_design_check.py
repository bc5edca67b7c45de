"""The check of an experiment design, and the report: noisy records of a design fitted
one by one (the realised standard errors against the predicted ones), and the design
found beside a record's design.

A noisy record is the design's prediction at the model's values plus Gaussian noise of
each sensor's σ, rounded to its resolution — the noise model of the shipped synthetic
records. Each is fitted by `identify` from a start offset from the truth, every free
parameter insisted on; the realised relative standard error of a parameter is the
spread (sample standard deviation) of its estimates over the records.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .._physics._model import Hexapod
from .._solution._rig import RobotSetup
from ._design import DesignSpace, ExperimentDesign, fisher, optimise_design
from ._free import FreeParameter
from ._result import FitOptions


def predict_design(model: Hexapod, design: ExperimentDesign) -> jax.Array:
    """The channels `(samples, k)` of `design` predicted by `model` (exact path)."""
    obs, exc = design.observation(), design.excitation()
    outputs = ("state",) if obs.needs_state else ()
    system, traj = RobotSetup().simulate(
        model,
        exc,
        jnp.asarray(design.ts),
        path="exact",
        outputs=outputs,
        rtol=0,
        atol=0,
        max_steps=0,
    )
    return obs.predict_trajectory(system, exc, traj)


def simulate_readings(model, design: ExperimentDesign, rng: np.random.Generator, n: int):
    """`(clean (samples, k), noisy (n, samples, k))`: the predicted channels and `n`
    noisy copies (Gaussian noise of each sensor's σ, rounded to its resolution)."""
    clean = np.asarray(predict_design(model, design))
    sensors = (*design.sensors, *design.rod_sensors)
    sigma = np.array([float(s.noise) for s in sensors])
    res = np.array([float(s.resolution) for s in sensors])
    noisy = clean[None] + sigma * rng.standard_normal((n, *clean.shape))
    step = np.where(res > 0, res, 1.0)
    noisy = np.where(res > 0, np.round(noisy / step) * step, noisy)
    return clean, noisy


def check_design(
    model: Hexapod,
    free: Sequence[FreeParameter],
    design: ExperimentDesign,
    *,
    n: int = 20,
    seed: int = 0,
    start_offset: float = 0.1,
    options: FitOptions | None = None,
    progress: bool = False,
    stream=None,
) -> dict:
    """Fit `n` noisy records of `design` (`simulate_readings`, the model's values as the
    truth) from starts `start_offset` (relative) above the truth; the realised relative
    standard error of each parameter is the spread of its estimates over the fits."""
    from .._data._records import Record
    from ._identify import identify

    stream = sys.stderr if stream is None else stream
    free = tuple(free)
    truth = np.array([p.value_in(model) for p in free])
    rng = np.random.default_rng(seed)
    _, noisy = simulate_readings(model, design, rng, n)
    names = [s.name for s in design.sensors] + [s.name for s in design.rod_sensors]
    estimates, reported, outcomes, covered = [], [], [], []
    start = {p.label: float(v) * (1 + start_offset) for p, v in zip(free, truth)}
    for k in range(n):
        rec = Record.from_arrays(
            design.ts,
            {c: noisy[k][:, j] for j, c in enumerate(names)},
            excitation=design.excitation(),
            sensors={s.name: s for s in design.sensors},
            rod_sensors={s.name: s for s in design.rod_sensors},
            name=f"design#{k + 1}",
        )
        fit = identify(
            [rec],
            free,
            model=model,
            start=start,
            insist=[p.label for p in free],
            options=options,
            progress=False,
        )
        est = np.array([fit.values()[p.label] for p in free])
        se = np.array([fit.standard_error[fit.labels.index(p.label)] for p in free])
        lo, hi = fit.interval[:, 0], fit.interval[:, 1]
        estimates.append(est)
        reported.append(se / truth)
        covered.append((lo <= truth) & (truth <= hi))
        outcomes.append(fit.outcome.value)
        if progress:
            errs = ", ".join(
                f"{p.label} {100 * (e / t - 1):+.3f} %" for p, e, t in zip(free, est, truth)
            )
            print(f"  check {k + 1}/{n}: {fit.outcome.value}; {errs}", file=stream, flush=True)
    estimates = np.array(estimates)
    realised = estimates.std(axis=0, ddof=1) / truth
    return {
        "n": n,
        "truth": truth.tolist(),
        "realised_relative_se": realised.tolist(),
        "mean_reported_relative_se": np.mean(reported, axis=0).tolist(),
        "mean_relative_error": (estimates.mean(axis=0) / truth - 1).tolist(),
        "coverage": np.mean(covered, axis=0).tolist(),
        "outcomes": {o: outcomes.count(o) for o in sorted(set(outcomes))},
    }


def record_errors(model: Hexapod, free: Sequence[FreeParameter], record) -> np.ndarray:
    """The relative standard errors (p,) a record's own design predicts (its excitation,
    sensors, sampling and length as recorded; every channel's noise must be stated)."""
    obs = record.observation()
    if not obs.noise_known:
        raise ValueError(
            f"{record.path}: not every channel states its noise; the Fisher information "
            "needs σ for each ([[sensor]] noise, [[pose]] tables)"
        )
    f, _ = fisher(model, free, np.asarray(record.ts), obs, record.excitation)
    return np.sqrt(np.diag(np.linalg.inv(np.asarray(f))))


@dataclasses.dataclass(frozen=True)
class DesignReport:
    """What `design_experiment` found.

    - `labels`: the free parameters; `baseline`: the record the design is compared with
      (its path) and `baseline_se`: its predicted relative standard errors.
    - `design`: the `ExperimentDesign` found (amplitude set by the sensor ranges) and
      `design_se`: its predicted relative standard errors; `candidates`: one row per
      discrete choice (`optimise_design`).
    - `check`: `check_design`'s result for the design found (or None).
    """

    labels: tuple[str, ...]
    baseline: str | None
    baseline_se: np.ndarray | None
    design: ExperimentDesign
    design_se: np.ndarray
    candidates: list
    check: dict | None
    space: DesignSpace
    wall_time: float

    def to_dict(self) -> dict:
        params = {}
        for j, lab in enumerate(self.labels):
            entry = {"design_relative_se": float(self.design_se[j])}
            if self.baseline_se is not None:
                entry["baseline_relative_se"] = float(self.baseline_se[j])
            if self.check is not None:
                entry["realised_relative_se"] = self.check["realised_relative_se"][j]
                entry["realised_over_predicted"] = self.check["realised_relative_se"][j] / float(
                    self.design_se[j]
                )
                entry["coverage"] = self.check["coverage"][j]
            params[lab] = entry
        return {
            "parameters": params,
            "baseline": self.baseline,
            "design": self.design.tables(),
            "record_length": self.design.length,
            "sampling": self.design.dt,
            "criterion": self.space.criterion,
            "candidates": self.candidates,
            "check": self.check,
            "wall_time_s": self.wall_time,
        }

    def summary(self) -> str:
        exc = self.design.tables()["excitation"][0]
        what = ", ".join(f"{k} {v}" for k, v in exc.items() if k not in ("kind",))
        rods = ", ".join(
            f"{s.kind} of rod {s.rod} at ξ = {float(s.position):.3f}"
            for s in self.design.rod_sensors
        )
        rows = [
            f"design found: {exc['kind']} ({what}); {len(self.design.sensors)} platform "
            f"lasers; rod channels: {rods or 'none'}",
            f"  {'parameter':<10} {'baseline':>12} {'designed':>12}"
            + (f" {'realised':>12} {'coverage':>9}" if self.check else ""),
        ]
        for j, lab in enumerate(self.labels):
            base = "—" if self.baseline_se is None else f"{100 * self.baseline_se[j]:.4g} %"
            line = f"  {lab:<10} {base:>12} {100 * self.design_se[j]:>10.4g} %"
            if self.check:
                real = self.check["realised_relative_se"][j]
                line += f" {100 * real:>10.4g} % {100 * self.check['coverage'][j]:>8.0f}%"
            rows.append(line)
        rows.append(
            "  relative standard errors: baseline = the record's own design as recorded, "
            "designed = predicted (Fisher information), realised = spread of the estimates "
            f"over {self.check['n']} noisy records"
            if self.check
            else "  relative standard errors predicted from the Fisher information"
        )
        return "\n".join(rows)


def design_experiment(
    model: Hexapod,
    free: Sequence[FreeParameter],
    like: ExperimentDesign,
    space: DesignSpace | None = None,
    *,
    baseline=None,
    check: int = 0,
    seed: int = 0,
    max_steps: int = 30,
    options: FitOptions | None = None,
    progress: bool = False,
    stream=None,
) -> DesignReport:
    """Design a platform experiment (`optimise_design` from `like`'s sensors and timing),
    compare it with the record `baseline`'s own design, and (with `check > 0`) fit
    `check` noisy records of it (`check_design`)."""
    stream = sys.stderr if stream is None else stream
    t0 = time.perf_counter()
    space = DesignSpace() if space is None else space
    free = tuple(free)
    base_se = None if baseline is None else record_errors(model, free, baseline)
    design, rows = optimise_design(
        model, free, like, space, max_steps=max_steps, progress=progress, stream=stream
    )
    f, _ = fisher(model, free, design.ts, design.observation(), design.excitation())
    se = np.sqrt(np.diag(np.linalg.inv(np.asarray(f))))  # at the amplitude found
    result = None
    if check:
        if progress:
            print(f"  checking the design on {check} noisy records…", file=stream, flush=True)
        result = check_design(
            model,
            free,
            design,
            n=check,
            seed=seed,
            options=options,
            progress=progress,
            stream=stream,
        )
    return DesignReport(
        labels=tuple(p.label for p in free),
        baseline=None if baseline is None else str(baseline.path),
        baseline_se=base_se,
        design=design,
        design_se=np.asarray(se),
        candidates=rows,
        check=result,
        space=space,
        wall_time=time.perf_counter() - t0,
    )
