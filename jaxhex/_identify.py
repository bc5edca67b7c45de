"""Identification of physical parameters from measured displacement records.

Weighted least squares `½ Σ ((prediction − measurement)/σ)²` over one or several
records, solved by optimistix's Levenberg–Marquardt with forward-mode Jacobians through
diffrax (`diffrax.ForwardMode`). Parameters live in an unconstrained space: positive
ones through `log`, bounded ones (ξ, breakpoints with bounds) through a logistic map.

Oscillatory records make the cost non-convex in the stiffnesses (a wrong frequency
puts the model out of phase). The default strategy uses the two known remedies:

1. **spectrum start** — the dominant frequency of the measured channels is compared
   with that of the starting model, and every stiffness-like free parameter is scaled
   by the squared frequency ratio;
2. **window continuation** — the fit is first made on a short leading window of the
   record (where phase errors are small), then on longer ones, each starting from the
   last solution, ending on the whole record.

The residual problem is `_problem.py`, the Levenberg–Marquardt runs and the
Gauss–Newton uncertainty `_least_squares.py`.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array

from ._io import atomic_path
from ._least_squares import (
    Convergence,
    jacobian,
    lm_init,
    lm_step,
    residuals,
    solve_all,
    track_jit,
    uncertainty,
)
from ._model import Hexapod
from ._parameters import PARAMETERS, parameter_unit, truth_value
from ._problem import FreeParameter, Problem, record_data
from ._records import Record
from ._simulate import simulate


class Identification(eqx.Module):
    """Result of `identify` (NumPy arrays; see `to_dict` for the JSON report)."""

    labels: tuple[str, ...]
    estimate: np.ndarray
    start: np.ndarray
    standard_error: np.ndarray
    interval: np.ndarray
    correlation: np.ndarray
    cost: float
    cost_history: tuple[float, ...]
    residual_rms: np.ndarray
    n_residuals: int
    status: str
    steps: int
    starts: int
    starts_converged: int
    starts_at_best: int
    strategy: tuple[str, ...]
    warnings: tuple[str, ...]
    wall_time: float
    jacobian_singular_values: np.ndarray

    def summary(self, truth: dict | None = None) -> str:
        """A table of the estimates with standard errors, 95 % intervals and units (and,
        with `truth`, a record's `[truth]` table, the true values and relative errors),
        then the fit's cost, residuals, steps, status and warnings."""
        head = f"  {'parameter':<12} {'estimate':>13} {'± std. error':>12} {'95 % interval':>29}"
        head += f" {'unit':<6}" + (f" {'truth':>13} {'error':>8}" if truth else "")
        rows = [head]
        for j, lab in enumerate(self.labels):
            lo, hi = self.interval[j]
            row = (
                f"  {lab:<12} {self.estimate[j]:>13.6g} {self.standard_error[j]:>12.3g} "
                f"[{lo:>12.6g}, {hi:>12.6g}] {parameter_unit(lab):<6}"
            )
            t = truth_value(truth, lab) if truth else None
            if truth:
                err = f"{100 * (self.estimate[j] - t) / t:+.2f} %" if t else ""
                row += f" {t:>13.6g} {err:>8}" if t is not None else f" {'—':>13}"
            rows.append(row)
        rows.append(
            f"  cost ½χ² {self.cost:.6g} ({self.n_residuals} residuals), residual RMS/σ per "
            f"channel {np.round(self.residual_rms, 3).tolist()}, {self.steps} LM steps, "
            f"{self.wall_time:.1f} s; status {self.status}"
        )
        rows += [f"  warning: {w}" for w in self.warnings]
        return "\n".join(rows)

    def __repr__(self) -> str:
        return f"Identification(\n{self.summary()}\n)"

    def to_dict(self, truth: dict | None = None) -> dict:
        out = {
            "parameters": {
                lab: {
                    "estimate": float(self.estimate[j]),
                    "start": float(self.start[j]),
                    "standard_error": float(self.standard_error[j]),
                    "interval_95": [float(self.interval[j, 0]), float(self.interval[j, 1])],
                }
                for j, lab in enumerate(self.labels)
            },
            "correlation": self.correlation.tolist(),
            "cost": self.cost,
            "cost_history": list(self.cost_history),
            "residual_rms_per_sigma": self.residual_rms.tolist(),
            "n_residuals": self.n_residuals,
            "status": self.status,
            "steps": self.steps,
            "starts": self.starts,
            "starts_converged": self.starts_converged,
            "starts_at_best": self.starts_at_best,
            "strategy": list(self.strategy),
            "warnings": list(self.warnings),
            "wall_time_s": self.wall_time,
            "jacobian_singular_values": self.jacobian_singular_values.tolist(),
        }
        if truth:
            for lab, entry in out["parameters"].items():
                t = truth_value(truth, lab)
                if t is not None:
                    entry["truth"] = t
                    entry["relative_error"] = (entry["estimate"] - t) / t if t else None
                    lo, hi = entry["interval_95"]
                    entry["truth_in_interval"] = bool(lo <= t <= hi)
        return out


def _dominant_frequency(ts, values) -> float:
    v = np.asarray(values) - np.asarray(values).mean(axis=0)
    dt = float(ts[1] - ts[0])
    n = 1 << (int(len(ts)) * 4 - 1).bit_length()  # zero-padded for a finer peak
    spec = np.abs(np.fft.rfft(v * np.hanning(len(ts))[:, None], n=n, axis=0)) ** 2
    power = (spec / np.maximum(spec.max(axis=0, keepdims=True), 1e-300)).sum(axis=1)
    freqs = np.fft.rfftfreq(n, dt)
    power[0] = 0.0
    return float(freqs[np.argmax(power)])


def _spectrum_start(model, free, records, values, stream, progress):
    """Scale stiffness-like starts by (f_measured / f_model)² (see module docstring)."""
    record = records[0]
    pred = simulate(model, record.excitation, record.ts).X
    f_model = _dominant_frequency(record.ts, record.observation().predict(pred))
    f_meas = _dominant_frequency(record.ts, record.values)
    ratio = (f_meas / f_model) ** 2 if f_model > 0 and f_meas > 0 else 1.0
    ratio = float(np.clip(ratio, 0.25, 4.0))
    new = [v * ratio if _stiffness_like(p) else v for p, v in zip(free, values)]
    if progress:
        print(
            f"  spectrum start: dominant frequency measured {f_meas:.2f} Hz, model "
            f"{f_model:.2f} Hz → stiffness starts × {ratio:.3f}",
            file=stream,
        )
    return new


def _stiffness_like(p: FreeParameter) -> bool:
    return not p.is_nuisance and PARAMETERS[p.name].stiffness_like


def start_point(free, values) -> tuple[Array, np.ndarray]:
    """References and unconstrained coordinates of the start `values` (physical units).

    Log and nuisance parameters are measured from their start value (the reference),
    bounded ones need none."""
    refs = [v if (p.transform == "log" or p.is_nuisance) else 1.0 for p, v in zip(free, values)]
    z0 = np.array([p.to_unconstrained(v, r) for p, v, r in zip(free, values, refs)])
    return jnp.asarray(refs), z0


def identify(
    records: Sequence[Record],
    free: Sequence[FreeParameter],
    *,
    model: Hexapod,
    start: dict[str, float] | None = None,
    starts: int = 1,
    start_spread: float = 0.5,
    seed: int = 0,
    strategy: Sequence[str] = ("spectrum", "window"),
    windows: Sequence[float] = (0.25, 0.5, 1.0),
    max_steps: int = 60,
    solver_rtol: float = 1e-6,
    solver_atol: float = 1e-8,
    rtol: float = 1e-8,
    atol: float = 1e-12,
    sim_max_steps: int = 100_000,
    progress: bool = True,
    stream=None,
) -> Identification:
    """Identify `free` parameters from `records` (jointly, parameters shared).

    **Arguments:**

    - `records`: loaded `Record`s (`load_record`).
    - `free`: `FreeParameter`s (see `parse_free`).
    - `model`: the starting model (e.g. `jaxhex.record_model(records[0])`, or a robot
      configuration); the free parameters are set on it.
    - `start`: starting values by label (default: the model's values).
    - `starts`: number of starting points; with more than one, the starts are drawn
      log-uniformly within ±`start_spread` (relative) of the start (seeded), solved
      together with `jax.vmap`, and the best kept.
    - `strategy`: any of `"spectrum"` (spectrum start), `"window"` (window continuation
      over the fractions `windows` of the record); `()` fits the whole record at once.
    - `max_steps`, `solver_rtol`, `solver_atol`: Levenberg–Marquardt settings (per
      stage); `rtol`, `atol`, `sim_max_steps`: the simulation's.
    - `progress`: print one line per iteration (cost, step size, ‖grad‖) to `stream`.

    **Returns:** an `Identification`.
    """
    stream = sys.stderr if stream is None else stream  # resolved now: it may be redirected
    t_start = time.perf_counter()
    records = list(records)
    free = tuple(free)
    if not records:
        raise ValueError("identify: no records")
    if model is None:
        raise ValueError(
            "identify: no model; pass the robot (e.g. jaxhex.record_model(record) or "
            "jaxhex.load_config(path))"
        )
    labels = tuple(p.label for p in free)
    if len(set(labels)) != len(labels):
        raise ValueError(f"identify: duplicate free parameters {labels}")
    for p in free:
        if p.record >= len(records):
            raise ValueError(f"{p.label}: record index {p.record} but only {len(records)} records")
        if p.name == "offset" and p.channel not in records[p.record].channels:
            raise ValueError(f"{p.label}: record has no channel {p.channel!r}")
    start = dict(start or {})
    values = [float(start.get(p.label, p.value_in(model))) for p in free]
    strategy = tuple(strategy)
    if "spectrum" in strategy:
        start_model = model
        for p, v in zip(free, values):
            if not p.is_nuisance:
                start_model = p.apply(start_model, jnp.asarray(v))
        values = _spectrum_start(start_model, free, records, values, stream, progress)
    references, z0 = start_point(free, values)
    if starts > 1:
        rng = np.random.default_rng(seed)
        factors = np.exp(
            rng.uniform(
                np.log(1 - start_spread), np.log(1 + start_spread), size=(starts - 1, len(free))
            )
        )
        extra = []
        for f in factors:
            row = []
            for p, v, r, fj in zip(free, values, references, f):
                if p.is_nuisance:
                    row.append(p.to_unconstrained(v, float(r)))
                    continue
                target = v * fj
                if p.transform == "bounded":
                    target = float(
                        np.clip(
                            target,
                            p.lower + 1e-9 * (p.upper - p.lower),
                            p.upper - 1e-9 * (p.upper - p.lower),
                        )
                    )
                row.append(p.to_unconstrained(target, float(r)))
            extra.append(row)
        z0 = np.vstack([z0[None], np.array(extra)])
    else:
        z0 = z0[None]

    fractions = tuple(windows) if "window" in strategy else (1.0,)
    history: list[float] = []
    solver = optx.LevenbergMarquardt(rtol=solver_rtol, atol=solver_atol)
    z = jnp.asarray(z0)
    status, steps = "successful", 0
    for frac in fractions:
        data = tuple(record_data(r, frac) for r in records)
        problem = Problem(model, free, references, data, rtol, atol, sim_max_steps)
        if progress:
            n = int(sum(float(jnp.sum(d.mask)) * d.values.shape[1] for d in data))
            print(
                f"  stage: {frac:.0%} of the record ({n} samples × channels), "
                f"{z.shape[0]} start(s)",
                file=stream,
            )
        z, stage_status, stage_steps = _solve_stage(
            problem, solver, z, max_steps, history, progress, stream
        )
        steps += stage_steps
        status = stage_status

    # Final evaluation on the full record: best start, Jacobian, covariance.
    data = tuple(record_data(r) for r in records)
    problem = Problem(model, free, references, data, rtol, atol, sim_max_steps)
    costs = np.array([0.5 * float(jnp.sum(residuals(zz, problem) ** 2)) for zz in z])
    finite = np.isfinite(costs)
    if not finite.any():
        raise RuntimeError("identify: every start ended with a non-finite cost")
    best = int(np.nanargmin(np.where(finite, costs, np.inf)))
    best_cost = costs[best]
    at_best = int(np.sum(finite & (costs <= best_cost * (1 + 1e-3) + 1e-12)))
    zb = z[best]
    jac = np.asarray(jacobian(zb, problem))
    r = np.asarray(residuals(zb, problem))
    theta, se, interval, corr, sv = uncertainty(jac, r, zb, problem.physical)
    n_res = r.size
    warns = _warnings(free, theta, se, corr, sv, model, records)
    rms = []
    offset = 0
    for dd in data:
        k = dd.values.size
        rms.append(float(np.sqrt(np.mean(r[offset : offset + k] ** 2))))
        offset += k
    start_theta = np.asarray(problem.physical(jnp.asarray(z0[0])))
    return Identification(
        labels=labels,
        estimate=theta,
        start=start_theta,
        standard_error=se,
        interval=interval,
        correlation=corr,
        cost=float(best_cost),
        cost_history=tuple(history),
        residual_rms=np.array(rms),
        n_residuals=n_res,
        status=status,
        steps=steps,
        starts=int(z0.shape[0]),
        starts_converged=int(finite.sum()),
        starts_at_best=at_best,
        strategy=tuple(f"{s}" for s in strategy) or ("whole record",),
        warnings=tuple(warns),
        wall_time=time.perf_counter() - t_start,
        jacobian_singular_values=sv,
    )


def _solve_stage(problem, solver, z, max_steps, history, progress, stream):
    if z.shape[0] > 1:
        values, ok, n, costs = solve_all(solver, z, problem, max_steps)
        ok, costs = np.asarray(ok), np.asarray(costs)
        history.append(float(np.nanmin(costs)))
        if progress:
            print(
                f"    {int(ok.sum())}/{z.shape[0]} starts converged; best cost "
                f"{np.nanmin(costs):.6g}, median {np.nanmedian(costs):.6g}",
                file=stream,
            )
        status = "successful" if bool(ok.any()) else "max_steps"
        return values, status, int(np.max(np.asarray(n)))
    return _solve_verbose(problem, solver, z, max_steps, history, progress, stream)


def _solve_verbose(problem, solver, z, max_steps, history, progress, stream):
    """One start, one jitted Levenberg–Marquardt step at a time, reporting each."""
    y = z[0]
    state = lm_init(solver, y, problem)
    status, k = "max_steps", 0
    conv = Convergence.empty()
    for k in range(1, max_steps + 1):
        y, state, done, result, cost, grad, n_acc = lm_step(solver, y, state, problem)
        conv, converged = track_jit(conv, cost, n_acc, k)
        if k > 1:  # the first step only evaluates the start
            history.append(float(cost))
            if progress:
                print(
                    f"    iter {k - 1:3d}: cost {float(cost):.6e}  ‖grad‖ "
                    f"{float(jnp.linalg.norm(grad)):.3e}  step "
                    f"{float(jnp.linalg.norm(y - z[0])):.3e}",
                    file=stream,
                    flush=True,
                )
        # optimistix's termination test can fire spuriously in a stage's first two steps.
        if bool(done) and k > 2:
            status = "successful" if result == optx.RESULTS.successful else str(result)
            break
        if bool(converged):
            status = "successful"
            break
    return y[None], status, k


def _warnings(free, theta, se, corr, sv, model, records):
    out = []
    for j, p in enumerate(free):
        if not np.isfinite(se[j]):
            out.append(f"{p.label}: the data cannot determine it (singular Jacobian)")
        elif theta[j] != 0 and se[j] > 0.5 * abs(theta[j]):
            out.append(
                f"{p.label}: poorly determined (standard error "
                f"{100 * se[j] / abs(theta[j]):.0f} % of the estimate)"
            )
    m = len(free)
    for a in range(m):
        for b in range(a + 1, m):
            if abs(corr[a, b]) > 0.95:
                out.append(
                    f"{free[a].label} and {free[b].label} are strongly correlated "
                    f"(ρ = {corr[a, b]:+.3f}): the data determine mainly a combination "
                    "(e.g. rod and hinge stiffness act in series below the rods' first mode)"
                )
    if sv.size and sv[-1] <= 1e-10 * sv[0]:
        out.append(
            f"the Jacobian is numerically rank deficient (σ_min/σ_max = {sv[-1] / sv[0]:.1e})"
        )
    nyquist = 0.5 / min(float(r.dt) for r in records)
    for p in free:
        if p.name == "xi":
            f_top = float(np.min(np.asarray(model.rod_frequencies())[:, -1])) / (2 * np.pi)
            if f_top > nyquist:
                out.append(
                    f"{p.label}: the highest rod modes (up to {f_top:.0f} Hz) lie above the "
                    f"Nyquist frequency {nyquist:.0f} Hz; their damping is not observable — "
                    "ξ is shared, so it is set by the lower modes"
                )
    return out


def write_identification_json(path, result: Identification, *, truth=None, extra=None):
    """Write the JSON report atomically."""
    report = result.to_dict(truth)
    if extra:
        report.update(extra)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(report, indent=1, allow_nan=True), encoding="utf-8")
    return path
