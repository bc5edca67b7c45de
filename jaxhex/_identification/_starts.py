"""Where an identification starts: the spectrum start, random starts, priors."""

from __future__ import annotations

import math
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np

from .._base._compile import jit
from .._physics._parameters import PARAMETERS
from .._physics._stiffness import FuzzyStiffness


def _dominant_frequency(ts, values) -> float:
    v = np.asarray(values) - np.asarray(values).mean(axis=0)
    if v.shape[0] < 8 or not np.all(np.isfinite(v)):
        return 0.0
    dt = float(ts[1] - ts[0])
    n = 1 << (int(len(ts)) * 4 - 1).bit_length()  # zero-padded for a finer peak
    with np.errstate(over="ignore", invalid="ignore"):  # data near the float range
        spec = np.abs(np.fft.rfft(v * np.hanning(len(ts))[:, None], n=n, axis=0)) ** 2
        power = (spec / np.maximum(spec.max(axis=0, keepdims=True), 1e-300)).sum(axis=1)
    power = np.nan_to_num(power, nan=0.0, posinf=0.0)
    freqs = np.fft.rfftfreq(n, dt)
    # Below two periods per record a "peak" is the leakage of a drift or a decay.
    power[freqs < 2.0 / (dt * len(ts))] = 0.0
    return float(freqs[np.argmax(power)])


@jit
def _inputs(exc, ts):
    """Drive length changes plus base motion (m) at the times `ts`, shape `(n, 6)`."""
    return jax.vmap(lambda t: exc.drive(t) + exc.base(t))(ts)


def _excitation_frequency(record) -> float:
    """The dominant frequency (Hz) of the record's inputs (drive length changes and base
    motion) over its samples: a packet's repetition or a harmonic drive's frequency."""
    ts = np.asarray(record.ts)
    return _dominant_frequency(ts, np.asarray(_inputs(record.excitation, jnp.asarray(ts))))


def _ratio(f_meas: float, f_model: float) -> float:
    if not (f_model > 0 and f_meas > 0):
        return 1.0
    return float(np.clip((f_meas / f_model) ** 2, 0.25, 4.0))


def spectrum_start(predict, model, free, record, values, stream, progress):
    """Scale stiffness-like starts by `(f_measured / f_model)²`; with both fuzzy peaks
    free, `C_m` (and the other stiffnesses) by the late and `C_a` by the early window's
    ratio, one after the other and three times over (the hinge in series makes one
    correction approximate). `predict(values)` returns the
    record's channels for the free parameters at `values`. The dominant frequency may be
    the excitation's (a packet, a harmonic drive) rather than the robot's, and `C_a` may
    not act in the early window at the start's breakpoints, so each scaling is kept only
    if it fits the record better than the start it came from."""
    ts, meas = np.asarray(record.ts), np.asarray(record.values)
    labels = [p.name for p in free]
    fuzzy = isinstance(model.rods.stiffness, FuzzyStiffness) and {"C_m", "C_a"} <= set(labels)
    n = ts.shape[0]
    early, late = slice(0, max(16, n // 6)), slice(n // 2, n)
    with np.errstate(over="ignore"):  # data near the float range: an infinite energy
        scale = np.sum(meas**2, axis=0) + 1e-300

    def misfit(pred):  # scale-free: each channel relative to its own energy
        with np.errstate(over="ignore", invalid="ignore"):
            return float(np.sum(np.sum((pred - meas) ** 2, axis=0) / scale))

    values = list(values)
    f_drive = _excitation_frequency(record)
    f_meas = _dominant_frequency(ts, meas)
    bin_width = 2.0 / (ts[-1] - ts[0])
    if f_drive > 0 and abs(f_meas - f_drive) <= max(bin_width, 0.05 * f_drive):
        if progress:
            print(
                f"  spectrum start: none — the record's dominant frequency {f_meas:.2f} Hz is "
                f"the excitation's ({f_drive:.2f} Hz), not the robot's",
                file=stream,
                flush=True,
            )
        return values
    pred = predict(values)
    if not np.all(np.isfinite(pred)):
        return values
    best = (misfit(pred), list(values))
    for _ in range(3 if fuzzy else 1):
        if fuzzy:
            r_e = _ratio(
                _dominant_frequency(ts[early], meas[early]),
                _dominant_frequency(ts[early], pred[early]),
            )
            r_l = _ratio(
                _dominant_frequency(ts[late], meas[late]), _dominant_frequency(ts[late], pred[late])
            )
            # One at a time, each kept only if it fits better: where the start's
            # breakpoints put the early window in the small regime, C_a does not act
            # there, and its factor would compound unchecked.
            steps = [
                ("C_m", r_l, f"late × {r_l:.3f} (C_m)"),
                ("C_a", r_e, f"early × {r_e:.3f} (C_a)"),
            ]
        else:
            f_meas, f_model = _dominant_frequency(ts, meas), _dominant_frequency(ts, pred)
            r = _ratio(f_meas, f_model)
            steps = [(None, r, f"measured {f_meas:.2f} Hz, model {f_model:.2f} Hz → × {r:.3f}")]
        for name, factor, what in steps:
            trial = list(values)
            for j, p in enumerate(free):
                if p.is_nuisance or not PARAMETERS[p.name].stiffness_like:
                    continue
                # the late factor also scales the other stiffnesses (a hinge in series)
                if name is None or p.name == name or (name == "C_m" and p.name != "C_a"):
                    trial[j] *= factor
            trial_pred = predict(trial)
            if not np.all(np.isfinite(trial_pred)):
                continue
            m = misfit(trial_pred)
            if progress:
                kept = "kept" if m < best[0] else "not kept: the start fits better"
                print(f"  spectrum start: {what}; {kept}", file=stream, flush=True)
            if m < best[0]:
                best, values, pred = (m, list(trial)), trial, trial_pred
    return best[1]


def start_point(free, values) -> tuple[np.ndarray, np.ndarray]:
    """References and unconstrained coordinates of the start `values` (physical units).

    Log and nuisance parameters are measured from their start value (the reference),
    bounded ones need none."""
    refs = np.array(
        [v if (p.transform == "log" or p.is_nuisance) else 1.0 for p, v in zip(free, values)]
    )
    z0 = np.array([p.to_unconstrained(v, r) for p, v, r in zip(free, values, refs)])
    return refs, z0


def window_box(free, refs, given: Mapping[str, float], factor: float):
    """`(lower, upper)` in the unconstrained coordinates of `refs`: the plausible box of
    the leading windows' search, a `factor` each way of both the given start
    (`given[label]`, physical units) and the stage's start (`z = 0`), for the
    log-transformed stiffnesses (`C`, `E`, `C_m`, `C_a`, `c_h`: a short window that does
    not separate two of them walks one to a rigid element); none (±inf) for the others
    (breakpoints start from a grid over the rods' amplitudes, bounded parameters are
    bounded by their transform)."""
    lower, upper = np.full(len(free), -np.inf), np.full(len(free), np.inf)
    for j, p in enumerate(free):
        info = PARAMETERS.get(p.name)
        stiffness = info is not None and info.stiffness_like and not p.is_nuisance
        if stiffness and p.transform == "log" and p.label in given:
            z_given = float(p.to_unconstrained(float(given[p.label]), float(refs[j])))
            lower[j] = min(z_given, 0.0) - math.log(factor)
            upper[j] = max(z_given, 0.0) + math.log(factor)
    return lower, upper


def random_starts(free, values, refs, count, spread, rng) -> np.ndarray:
    """`count` starts drawn log-uniformly within ±`spread` of `values` (bounded
    parameters clipped inside their bounds, nuisances at their start)."""
    rows = []
    for _ in range(count):
        row = []
        for p, v, r in zip(free, values, refs):
            if p.is_nuisance:
                row.append(p.to_unconstrained(v, float(r)))
                continue
            target = v * math.exp(rng.uniform(math.log(1 - spread), math.log(1 + spread)))
            if p.transform == "bounded":
                width = p.upper - p.lower
                target = float(np.clip(target, p.lower + 1e-6 * width, p.upper - 1e-6 * width))
            row.append(p.to_unconstrained(target, float(r)))
        rows.append(row)
    return np.array(rows)


def prior_arrays(free, refs, priors: Mapping[str, tuple[float, float]]):
    """`(mean, weight)` in the unconstrained space from physical `(mean, sd)` priors."""
    mean, weight = np.zeros(len(free)), np.zeros(len(free))
    for j, p in enumerate(free):
        if p.label not in priors:
            continue
        mu, sd = (float(v) for v in priors[p.label])
        if not (math.isfinite(mu) and math.isfinite(sd) and sd > 0):
            raise ValueError(f"prior {p.label}: need a finite mean and sd > 0, got {mu}±{sd}")
        z = p.to_unconstrained(mu, float(refs[j]))
        dtheta_dz = float(p.physical_slope(np.float64(z), float(refs[j])))
        mean[j], weight[j] = z, abs(dtheta_dz) / sd
    return mean, weight


def breakpoint_starts(free, z_best, refs, elongation, count: int = 5) -> np.ndarray:
    """Starts for a fuzzy fit whose breakpoints are free: every pair `A_1 < A_2` of
    `count` amplitudes log-spaced over the rods' elongation range in the record (from
    the envelope at its end to its peak; `elongation` (n, 6) of a simulation), the
    other parameters at `z_best`. A wrong breakpoint is a local minimum that random
    starts around it seldom leave; the grid covers every regime the record visits."""
    env = np.max(np.abs(np.asarray(elongation)), axis=1)
    n = env.shape[0]
    lo = float(np.max(env[-max(n // 10, 1) :]))
    hi = float(np.max(env))
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        return np.zeros((0, len(free)))
    grid = np.geomspace(lo, hi, count)
    labels = [p.name for p in free]
    j1 = labels.index("A_1") if "A_1" in labels else None
    j2 = labels.index("A_2") if "A_2" in labels else None
    rows = []
    for a in range(count):
        for b in range(a + 1, count):
            z = np.array(z_best, dtype=float)
            for j, value in ((j1, grid[a]), (j2, grid[b])):
                if j is None:
                    continue
                p = free[j]
                if p.transform == "bounded":
                    width = p.upper - p.lower
                    value = float(np.clip(value, p.lower + 1e-6 * width, p.upper - 1e-6 * width))
                z[j] = p.to_unconstrained(value, float(refs[j]))
            rows.append(z)
    return np.unique(np.array(rows), axis=0)
