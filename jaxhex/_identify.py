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

Uncertainty: the Gauss–Newton covariance `s² (JᵀJ)⁻¹` at the optimum, with
`s² = Σr²/(n − p)`, in the unconstrained space; standard errors by the delta method,
95 % intervals mapped back from the unconstrained space (so positive parameters keep
positive intervals), and the correlation matrix.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Float

from . import _distributed
from ._excitation import AbstractSignal, Excitation
from ._model import Hexapod
from ._parameters import _LEAVES, _set
from ._records import Record, predict_channels
from ._simulate import simulate

TRANSFORMS = ("log", "bounded", "none")
# Parameters scaled by the spectrum start: the rods' and hinges' stiffnesses.
_STIFFNESS_LIKE = {"C", "C_m", "C_a", "E", "c_h"}
# Default σ of a pose channel without a sensor noise (m or rad): only the relative
# weighting matters, the covariance is scaled by the residual variance.
POSE_NOISE = 1e-7


class FreeParameter(eqx.Module):
    """A parameter to identify.

    **Arguments:**

    - `name`: a model parameter (`C`, `E`, `C_m`, `C_a`, `dC_m`, `dC_a`, `A_1`, `A_2`,
      `xi`, `c_h`, `h_h`, `b_r`, `m_j`, `mass`), or a nuisance parameter: `offset`
      (additive offset of one measured channel, m or rad; give `channel`) or `delay`
      (time delay of the record's inputs, s; positive = the measurement lags).
      `E` is the equivalent modulus (Pa), `C = E s_e / l` (paper 000 eq. 4).
    - `rods`: rods (1…6) the parameter applies to; `None` shares it over all rods.
    - `lower`, `upper`: bounds (parameter units); with both, the transform is bounded.
    - `transform`: `"log"` (default for positive parameters), `"bounded"` (default with
      bounds, and for `xi` in (0, 1)), `"none"` (offsets, delays).
    - `channel`: the channel name of an `offset`.
    - `record`: index of the record an `offset`/`delay` belongs to (default 0).
    """

    name: str = eqx.field(static=True)
    rods: tuple[int, ...] | None = eqx.field(static=True)
    lower: float | None = eqx.field(static=True)
    upper: float | None = eqx.field(static=True)
    transform: str = eqx.field(static=True)
    channel: str | None = eqx.field(static=True)
    record: int = eqx.field(static=True)

    def __init__(
        self, name, rods=None, lower=None, upper=None, transform=None, channel=None, record=0
    ):
        if name not in _LEAVES and name not in ("E", "offset", "delay"):
            raise ValueError(
                f"unknown free parameter {name!r}; choose from "
                f"{sorted(set(_LEAVES) - {'spread'}) + ['E', 'offset', 'delay']}"
            )
        if name == "offset" and channel is None:
            raise ValueError("free parameter 'offset' needs a channel")
        if rods is not None:
            rods = tuple(int(r) for r in rods)
            if not rods or any(not 1 <= r <= 6 for r in rods) or len(set(rods)) != len(rods):
                raise ValueError(f"free parameter {name}: rods must be distinct 1…6, got {rods}")
        if name == "xi":
            lower = 0.0 if lower is None else lower
            upper = 1.0 if upper is None else upper
        if transform is None:
            if name in ("offset", "delay"):
                transform = "none"
            elif lower is not None and upper is not None:
                transform = "bounded"
            else:
                transform = "log"
        if transform not in TRANSFORMS:
            raise ValueError(f"transform must be one of {TRANSFORMS}, got {transform!r}")
        if transform == "bounded" and not (
            lower is not None and upper is not None and float(lower) < float(upper)
        ):
            raise ValueError(f"free parameter {name}: bounded needs lower < upper")
        self.name, self.rods, self.transform = name, rods, transform
        self.lower = None if lower is None else float(lower)
        self.upper = None if upper is None else float(upper)
        self.channel, self.record = channel, int(record)

    @property
    def label(self) -> str:
        if self.name == "offset":
            return f"offset:{self.channel}" + (f"#{self.record}" if self.record else "")
        if self.name == "delay":
            return "delay" + (f"#{self.record}" if self.record else "")
        return self.name if self.rods is None else f"{self.name}@{'/'.join(map(str, self.rods))}"

    def to_physical(self, z, reference):
        """Unconstrained `z` → parameter value; `reference` is the start value (scale)."""
        if self.transform == "log":
            return reference * jnp.exp(z)
        if self.transform == "bounded":
            return self.lower + (self.upper - self.lower) * jax.nn.sigmoid(z)
        return reference + _NUISANCE_SCALE[self.name] * z

    def to_unconstrained(self, value, reference):
        value = float(value)
        if self.transform == "log":
            if not value > 0:
                raise ValueError(f"{self.label}: a log-transformed value must be > 0, got {value}")
            return math.log(value / reference)
        if self.transform == "bounded":
            if not self.lower < value < self.upper:
                raise ValueError(
                    f"{self.label}: start {value} outside its bounds ({self.lower}, {self.upper})"
                )
            u = (value - self.lower) / (self.upper - self.lower)
            return math.log(u / (1.0 - u))
        return (value - reference) / _NUISANCE_SCALE[self.name]


_NUISANCE_SCALE = {"offset": 1e-6, "delay": 1e-4}  # m (or rad), s


def parse_free(spec: str) -> list[FreeParameter]:
    """`"E,c_h,xi"`, `"C@1,C@2"`, `"xi[0.001:0.05]"`, `"offset:s1,delay"` → parameters.

    `NAME[@rods][[lower:upper]]`; rods separated by `/`.
    """
    out = []
    for item in filter(None, (s.strip() for s in spec.split(","))):
        lower = upper = None
        if item.endswith("]") and "[" in item:
            item, _, bounds = item[:-1].partition("[")
            lo, colon, hi = bounds.partition(":")
            if not colon:
                raise ValueError(f"free parameter bounds must be [lower:upper], got [{bounds}]")
            lower, upper = float(lo), float(hi)
        if item.startswith("offset:"):
            out.append(FreeParameter("offset", channel=item.split(":", 1)[1]))
            continue
        name, _, rods = item.partition("@")
        rod_list = [int(r) for r in rods.split("/")] if rods else None
        out.append(FreeParameter(name, rods=rod_list, lower=lower, upper=upper))
    if not out:
        raise ValueError("no free parameters given")
    return out


def current_value(model: Hexapod, p: FreeParameter) -> float:
    """The parameter's value in `model` (the mean over its rods)."""
    if p.name == "offset" or p.name == "delay":
        return 0.0
    if p.name == "E":
        c = np.asarray(model.rods.stiffness.C) * np.asarray(model.rod_lengths)
        value = c / np.asarray(model.rods.area)
    else:
        try:
            value = np.asarray(_LEAVES[p.name][0](model))
        except AttributeError:
            law = type(model.rods.stiffness).__name__
            raise ValueError(
                f"{p.label}: the model has no such parameter (its rods' stiffness law is "
                f"{law}; C_m, C_a, A_1, A_2 need a fuzzy law, C a linear one)"
            ) from None
    value = np.atleast_1d(value)
    if value.ndim == 2:  # ξ: (6, N) → per rod
        value = value.mean(axis=1)
    if value.shape == (6,) and p.rods is not None:
        value = value[np.array(p.rods) - 1]
    return float(np.mean(value))


def _apply(model: Hexapod, p: FreeParameter, value) -> Hexapod:
    if p.name == "E":
        c = value * model.rods.area / model.rod_lengths  # C = E s_e / l, per rod
        leaf = model.rods.stiffness.C
        new = c if p.rods is None else leaf.at[np.array(p.rods) - 1].set(c[np.array(p.rods) - 1])
        return eqx.tree_at(lambda m: m.rods.stiffness.C, model, new)
    return _set(model, p.name, p.rods, value)


class Delayed(AbstractSignal):
    """`signal(t − delay)`: an input that reaches the measurement `delay` (s) late."""

    signal: AbstractSignal
    delay: Float[Array, ""]

    def __call__(self, t):
        return self.signal(t - self.delay)

    def breakpoints(self):
        return self.signal.breakpoints() + self.delay


class _Data(eqx.Module):
    """One record, as the residual function needs it (arrays only, no metadata).

    `mask` (n,) selects the samples of the current window; windows change only this
    array, so growing the window does not recompile."""

    ts: Float[Array, " n"]
    values: Float[Array, "n k"]
    sigma: Float[Array, " k"]
    mask: Float[Array, " n"]
    channels: tuple[str, ...] = eqx.field(static=True)
    sensors: tuple
    excitation: Excitation


def _record_data(record: Record, fraction: float = 1.0) -> _Data:
    by_name = {s.name: s for s in record.sensors}
    sigma = np.array(
        [float(by_name[c].noise) if c in by_name else POSE_NOISE for c in record.channels]
    )
    sigma = np.where(sigma > 0, sigma, POSE_NOISE)
    n = record.ts.shape[0]
    keep = max(8, int(round(fraction * n)))
    mask = (np.arange(n) < keep).astype(float)
    return _Data(
        record.ts,
        record.values,
        jnp.asarray(sigma),
        jnp.asarray(mask),
        tuple(record.channels),
        tuple(record.sensors),
        record.excitation,
    )


class _Problem(eqx.Module):
    model: Hexapod
    free: tuple[FreeParameter, ...] = eqx.field(static=True)
    references: Float[Array, " p"]
    data: tuple[_Data, ...]
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)

    def physical(self, z):
        return jnp.stack([p.to_physical(z[j], self.references[j]) for j, p in enumerate(self.free)])

    def predict(self, z, k):
        theta = self.physical(z)
        model = self.model
        delay, offsets = jnp.zeros(()), {}
        for j, p in enumerate(self.free):
            if p.name == "delay" and p.record == k:
                delay = theta[j]
            elif p.name == "offset" and p.record == k:
                offsets[p.channel] = theta[j]
            elif p.name not in ("offset", "delay"):
                model = _apply(model, p, theta[j])
        d = self.data[k]
        exc = d.excitation
        if any(p.name == "delay" and p.record == k for p in self.free):
            exc = Excitation(Delayed(exc.drive, delay), Delayed(exc.base, delay))
        traj = simulate(
            model,
            exc,
            d.ts,
            rtol=self.rtol,
            atol=self.atol,
            adjoint=diffrax.ForwardMode(),
            max_steps=self.max_steps,
        )
        pred = predict_channels(traj.X, d)
        shift = jnp.array([offsets.get(c, 0.0) for c in d.channels])
        return pred + shift

    def residuals(self, z):
        parts = []
        for k, d in enumerate(self.data):
            r = (self.predict(z, k) - d.values) / d.sigma * d.mask[:, None]
            parts.append(r.reshape(-1))
        return jnp.concatenate(parts)


def predict_records(records, free, values, *, model=None) -> list[np.ndarray]:
    """The measured channels of each record predicted with the free parameters set to
    `values` (physical units), e.g. the estimates of an `Identification`."""
    model = records[0].model if model is None else model
    free = tuple(free)
    problem = _Problem(
        model,
        free,
        jnp.ones(len(free)),
        tuple(_record_data(r) for r in records),
        1e-8,
        1e-12,
        100_000,
    )
    # With unit references the unconstrained coordinates of `values` are exact.
    z = jnp.asarray([p.to_unconstrained(v, 1.0) for p, v in zip(free, values)])
    return [np.asarray(problem.predict(z, k)) for k in range(len(records))]


def _lm_fn(z, problem):
    return problem.residuals(z)


# Module-level jitted pieces, so that later stages and calls reuse the compilation
# (window stages change only array data).
_FN = optx._misc.OutAsArray(optx._misc.NoneAux(_lm_fn))


@eqx.filter_jit
def _residuals(z, problem):
    return problem.residuals(z)


@eqx.filter_jit
def _jacobian(z, problem):
    return jax.jacfwd(problem.residuals)(z)


@eqx.filter_jit
def _lm_init(solver, y, problem):
    f_struct, aux_struct = jax.eval_shape(_FN, y, problem)
    return solver.init(_FN, y, problem, {}, f_struct, aux_struct, frozenset())


@eqx.filter_jit
def _lm_step(solver, y, state, problem):
    y, state, _ = solver.step(_FN, y, problem, {}, state, frozenset())
    done, result = solver.terminate(_FN, y, problem, {}, state, frozenset())
    # Jᵀr from the materialised (forward-mode) Jacobian: no transpose through diffrax.
    grad = state.f_info.jac.as_matrix().T @ state.f_info.residual
    cost = 0.5 * jnp.sum(state.f_info.residual**2)
    return y, state, done, result, cost, grad, state.num_accepted_steps


class _Convergence(eqx.Module):
    """Bookkeeping of the statistical stopping rule of one Levenberg–Marquardt run.

    `accepted`: the cost ½χ² after the last four accepted steps (newest last);
    `recent`: the cost after each of the last six iterations; counts of both."""

    accepted: Float[Array, "4"]
    n_accepted: Array
    recent: Float[Array, "6"]
    n_recent: Array

    @classmethod
    def empty(cls) -> _Convergence:
        zero = jnp.zeros((), dtype=int)
        return cls(jnp.full(4, jnp.inf), zero, jnp.full(6, jnp.inf), zero)


def _track(conv: _Convergence, cost, num_accepted, k) -> tuple[_Convergence, Array]:
    """Record iteration `k` (1-based; the first only evaluates the start) and decide.

    Converged in the statistical sense: three accepted steps lowered ½χ² by less than
    1e-3 together. One standard error moves ½χ² by ½, so the parameters are then fixed
    to ≪ 0.1 σ and further steps only cost Jacobians. Or: past the first steps, six
    iterations in a row (rejected trials while the trust region shrinks) left the cost
    where it was."""
    new_acc = num_accepted > conv.n_accepted
    accepted = jnp.where(new_acc, jnp.append(conv.accepted[1:], cost), conv.accepted)
    n_acc = jnp.where(new_acc, num_accepted, conv.n_accepted)
    counted = jnp.asarray(k) > 1
    recent = jnp.where(counted, jnp.append(conv.recent[1:], cost), conv.recent)
    n_recent = conv.n_recent + counted.astype(int)
    drop = accepted[0] - accepted[3]
    converged = (n_acc >= 4) & (drop <= jnp.maximum(1e-3, 1e-12 * accepted[3]))
    flat = (n_acc >= 2) & (n_recent >= 6) & (jnp.max(recent) - jnp.min(recent) <= 1e-3)
    return _Convergence(accepted, n_acc, recent, n_recent), converged | flat


def _lm_run(solver, z0, problem, max_steps):
    """One Levenberg–Marquardt run as a `lax.while_loop` with the statistical stopping
    rule of `_track` (under `vmap` each member stops on its own test). Returns
    `(z, ok, iterations, cost)`."""
    f_struct, aux_struct = jax.eval_shape(_FN, z0, problem)
    state = solver.init(_FN, z0, problem, {}, f_struct, aux_struct, frozenset())
    # The solver state holds non-array parts (closed-over jaxprs of its operators):
    # only the arrays go through the loop, as in optimistix's own iterative solve.
    dyn_state, static_state = eqx.partition(state, eqx.is_array)

    def cond(carry):
        *_, k, stop = carry
        return (k < max_steps) & jnp.logical_not(stop)

    def body(carry):
        y, dyn, conv, k, _ = carry
        state = eqx.combine(dyn, static_state)
        y, state, _ = solver.step(_FN, y, problem, {}, state, frozenset())
        done, result = solver.terminate(_FN, y, problem, {}, state, frozenset())
        cost = 0.5 * jnp.sum(state.f_info.residual**2)
        conv, converged = _track(conv, cost, state.num_accepted_steps, k + 1)
        # optimistix's own test compares with the previous iterate; in the first two
        # steps (start evaluation, first descent) it can fire spuriously.
        stop = converged | (done & (k + 1 > 2) & (result == optx.RESULTS.successful))
        return y, eqx.filter(state, eqx.is_array), conv, k + 1, stop

    zero = jnp.zeros((), dtype=int)
    carry = (z0, dyn_state, _Convergence.empty(), zero, jnp.zeros((), dtype=bool))
    y, _, _, k, stop = jax.lax.while_loop(cond, body, carry)
    cost = 0.5 * jnp.sum(problem.residuals(y) ** 2)
    return y, stop, k, cost


_track_jit = jax.jit(_track)


def _solve_batch(zs, solver, problem, max_steps):
    return jax.vmap(lambda z0: _lm_run(solver, z0, problem, max_steps))(zs)


# The starts split over all devices (and processes); on one device a plain jitted vmap.
_solve_batched = _distributed.batch_map(_solve_batch, partition="jit")


def _solve_all(solver, zs, problem, max_steps):
    return _solve_batched(zs, solver, problem, max_steps)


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


# Sidecar `[truth]` tables use the robot-schema names; identification labels are short.
TRUTH_ALIASES = {
    "c_h": "hinge_stiffness",
    "h_h": "hinge_damping",
    "b_r": "drive_damping",
    "m_j": "joint_mass",
    "xi": "modal_damping",
}


def truth_value(truth: dict, label: str) -> float | None:
    """The true value of a parameter label from a record's `[truth]` table (the mean
    over its rods or modes), or None."""
    name, _, rods = label.partition("@")
    key = name if name in truth else TRUTH_ALIASES.get(name)
    if key is None or key not in truth:
        return None
    try:
        value = np.atleast_1d(np.asarray(truth[key], dtype=float))
    except (TypeError, ValueError):
        return None
    if rods and value.shape == (6,):
        value = value[np.array([int(r) for r in rods.split("/")]) - 1]
    return float(np.mean(value))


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
    f_model = _dominant_frequency(record.ts, predict_channels(pred, record))
    f_meas = _dominant_frequency(record.ts, record.values)
    ratio = (f_meas / f_model) ** 2 if f_model > 0 and f_meas > 0 else 1.0
    ratio = float(np.clip(ratio, 0.25, 4.0))
    new = [v * ratio if p.name in _STIFFNESS_LIKE else v for p, v in zip(free, values)]
    if progress:
        print(
            f"  spectrum start: dominant frequency measured {f_meas:.2f} Hz, model "
            f"{f_model:.2f} Hz → stiffness starts × {ratio:.3f}",
            file=stream,
        )
    return new


def _start_point(free, values) -> tuple[Array, np.ndarray]:
    """References and unconstrained coordinates of the start `values` (physical units).

    Log and nuisance parameters are measured from their start value (the reference),
    bounded ones need none."""
    refs = [
        v if (p.transform == "log" or p.name in ("offset", "delay")) else 1.0
        for p, v in zip(free, values)
    ]
    z0 = np.array([p.to_unconstrained(v, r) for p, v, r in zip(free, values, refs)])
    return jnp.asarray(refs), z0


def identify(
    records: Sequence[Record],
    free: Sequence[FreeParameter],
    *,
    model: Hexapod | None = None,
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

    - `records`: loaded `Record`s (`load_record`); their sidecar model is the starting
      model unless `model` is given.
    - `free`: `FreeParameter`s (see `parse_free`).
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
    model = records[0].model if model is None else model
    if model is None:
        raise ValueError(
            f"{records[0].path}: the record names no robot configuration; pass one (--config)"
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
    values = [float(start.get(p.label, current_value(model, p))) for p in free]
    strategy = tuple(strategy)
    if "spectrum" in strategy:
        start_model = model
        for p, v in zip(free, values):
            if p.name not in ("offset", "delay"):
                start_model = _apply(start_model, p, jnp.asarray(v))
        values = _spectrum_start(start_model, free, records, values, stream, progress)
    references, z0 = _start_point(free, values)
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
                if p.name in ("offset", "delay"):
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
        data = tuple(_record_data(r, frac) for r in records)
        problem = _Problem(model, free, references, data, rtol, atol, sim_max_steps)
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
    data = tuple(_record_data(r) for r in records)
    problem = _Problem(model, free, references, data, rtol, atol, sim_max_steps)
    costs = np.array([0.5 * float(jnp.sum(_residuals(zz, problem) ** 2)) for zz in z])
    finite = np.isfinite(costs)
    if not finite.any():
        raise RuntimeError("identify: every start ended with a non-finite cost")
    best = int(np.nanargmin(np.where(finite, costs, np.inf)))
    best_cost = costs[best]
    at_best = int(np.sum(finite & (costs <= best_cost * (1 + 1e-3) + 1e-12)))
    zb = z[best]
    jac = np.asarray(_jacobian(zb, problem))
    r = np.asarray(_residuals(zb, problem))
    theta, se, interval, corr, sv = _uncertainty(jac, r, zb, problem.physical)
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


def _uncertainty(jac, r, z, physical):
    """Gauss–Newton uncertainty at the optimum `z` (see the module docstring).

    `jac` (n, p) and `r` (n,) are the weighted residuals' Jacobian and values,
    `physical` maps unconstrained coordinates to physical values. Returns
    `(theta, se, interval, corr, sv)`.
    """
    jac, r, z = np.asarray(jac), np.asarray(r), jnp.asarray(z)
    theta = np.asarray(physical(z))
    dof = max(r.size - z.shape[0], 1)
    s2 = float(r @ r) / dof
    sv = np.linalg.svd(jac, compute_uv=False)
    cov_z = s2 * np.linalg.pinv(jac.T @ jac, rcond=1e-14)
    dtheta = np.asarray(jax.jacfwd(physical)(z)).diagonal()
    cov = dtheta[:, None] * cov_z * dtheta[None, :]
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    se_z = np.sqrt(np.maximum(np.diag(cov_z), 0.0))
    lo = np.asarray(physical(z - 1.959964 * se_z))
    hi = np.asarray(physical(z + 1.959964 * se_z))
    interval = np.stack([np.minimum(lo, hi), np.maximum(lo, hi)], axis=1)
    d = np.sqrt(np.maximum(np.diag(cov_z), 1e-300))
    corr = cov_z / d[:, None] / d[None, :]
    return theta, se, interval, corr, sv


def _solve_stage(problem, solver, z, max_steps, history, progress, stream):
    if z.shape[0] > 1:
        values, ok, n, costs = _solve_all(solver, z, problem, max_steps)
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
    state = _lm_init(solver, y, problem)
    status, k = "max_steps", 0
    conv = _Convergence.empty()
    for k in range(1, max_steps + 1):
        y, state, done, result, cost, grad, n_acc = _lm_step(solver, y, state, problem)
        conv, converged = _track_jit(conv, cost, n_acc, k)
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
            c = np.asarray(model.rods.stiffness.nominal())
            m_r = np.asarray(model.rods.density * model.rods.area * model.rod_lengths)
            f_top = model.n_modes * np.sqrt(c / m_r).min() / 2  # f_N = N π √(C/m_r) / (2π)
            if f_top > nyquist:
                out.append(
                    f"{p.label}: the highest rod modes (up to {f_top:.0f} Hz) lie above the "
                    f"Nyquist frequency {nyquist:.0f} Hz; their damping is not observable — "
                    "ξ is shared, so it is set by the lower modes"
                )
    return out


def write_identification_json(path, result: Identification, *, truth=None, extra=None):
    """Write the JSON report atomically."""
    import json

    from ._io import atomic_path

    report = result.to_dict(truth)
    if extra:
        report.update(extra)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(report, indent=1, allow_nan=True), encoding="utf-8")
    return path
