"""The residual problem of identification: free parameters, records, residuals.

A free parameter lives in an unconstrained coordinate `z`: positive parameters through
`log` (measured from a reference, the start value), bounded ones (ξ, breakpoints with
bounds) through a logistic map, nuisance parameters (channel offsets, input delays)
linearly in units of their scale. The residuals of a record are
`(prediction − measurement)/σ` per sample and channel (the observation model's σ),
masked to the samples of the current window.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._base import _validation as check
from .._base._compile import jit
from .._base._errors import InputError
from .._data._records import Record
from .._physics._excitation import Delayed, Excitation
from .._physics._model import Hexapod
from .._physics._observation import Observation
from .._physics._parameters import NUISANCE, PARAMETERS, parameter_value, set_parameter
from .._solution._discrete import PATHS, split_decision
from .._solution._rig import AbstractSetup, RobotSetup

TRANSFORMS = ("log", "bounded", "none")
# The wall of a search box, in units of the noise per unit of z: 0.01 outside costs
# ½χ² = 5e3, more than a window's data gain along a direction it does not resolve.
WALL = 1e4


def _namespace(*xs):
    """`jax.numpy` when any of `xs` is traced, else NumPy: host-side bookkeeping on
    concrete values (starts, uncertainty, reports) should not compile one XLA program
    per elementary operation."""
    return jnp if any(isinstance(x, jax.core.Tracer) for x in xs) else np


class FreeParameter(eqx.Module):
    """A parameter to identify.

    **Arguments:**

    - `name`: a model parameter (`C`, `E`, `C_m`, `C_a`, `dC_m`, `dC_a`, `A_1`, `A_2`,
      `xi` (all modes), `xi_1`, `xi_2`, … (one mode), `c_h`, `h_h`, `b_r`, `m_j`,
      `mass`), or a nuisance parameter: `offset`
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
        names = [n for n, info in PARAMETERS.items() if info.identifiable] + list(NUISANCE)
        if name not in names:
            listed = [n for n in names if not n.startswith("xi_")]
            raise ValueError(
                f"unknown free parameter {name!r}; choose from {listed} or xi_1, xi_2, … "
                "(the damping of one mode)"
            )
        if name == "offset" and not (isinstance(channel, str) and channel):
            raise ValueError("free parameter 'offset' needs a channel (its name, e.g. 's1')")
        if rods is not None:
            rods = check.rods(rods, f"free parameter {name}: rods")
        for key, bound in (("lower", lower), ("upper", upper)):
            if bound is not None:
                check.real(bound, f"free parameter {name}: {key} bound")
        check.integer(record, f"free parameter {name}: record", 0)
        if PARAMETERS.get(name) is not None and PARAMETERS[name].schema == "modal_damping":
            lower = 0.0 if lower is None else lower
            upper = 1.0 if upper is None else upper
        if transform is None:
            if name in NUISANCE:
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
        if name in PARAMETERS:
            check.bounds_in_domain(lower, upper, PARAMETERS[name].domain, f"free parameter {name}")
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
        """Unconstrained `z` → parameter value; `reference` is the start value (scale).

        NumPy in, NumPy out (host-side bookkeeping compiles nothing); JAX arrays and
        tracers go through `jax.numpy`."""
        xp = _namespace(z, reference)
        if self.transform == "log":
            # Beyond the float range the value is inf (an interval's open end), as in
            # jax.numpy: NumPy's overflow warning would only alarm the reader.
            with np.errstate(over="ignore"):
                return reference * xp.exp(z)
        if self.transform == "bounded":  # the logistic map, as tanh: stable for any z
            return self.lower + (self.upper - self.lower) * 0.5 * (1.0 + xp.tanh(0.5 * z))
        return reference + NUISANCE[self.name][1] * z

    def physical_slope(self, z, reference):
        """`d value / d z` of `to_physical` at `z` (same namespaces)."""
        xp = _namespace(z, reference)
        if self.transform == "log":  # d(ref·e^z)/dz is the value itself
            return self.to_physical(z, reference)
        if self.transform == "bounded":
            return (self.upper - self.lower) * 0.25 / xp.cosh(0.5 * z) ** 2  # no cancellation
        return NUISANCE[self.name][1] + 0.0 * z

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
        return (value - reference) / NUISANCE[self.name][1]

    @property
    def is_nuisance(self) -> bool:
        """An offset or a delay: a parameter of the record, not of the robot."""
        return self.name in NUISANCE

    def value_in(self, model: Hexapod) -> float:
        """The parameter's value in `model` (the mean over its rods; 0 for nuisances)."""
        if self.is_nuisance:
            return 0.0
        return parameter_value(model, self.name, self.rods)

    def apply(self, model: Hexapod, value) -> Hexapod:
        """`model` with this parameter set to `value` (not for nuisances)."""
        return set_parameter(model, self.name, self.rods, value)


_BOUNDS = re.compile(r"\[([^\[\]:]*):([^\[\]:]*)\]")


def parse_free(spec: str, where: str = "free parameter") -> list[FreeParameter]:
    """`"E,c_h,xi"`, `"C@1,C@2"`, `"xi[0.001:0.05]"`, `"offset:s1,delay"` → parameters.

    The grammar of `--free` and of a string `free`: `NAME[@rods][[lower:upper]]`,
    `offset:CHANNEL`, `delay`, comma-separated; rods separated by `/`. Every piece is
    checked, and an `InputError` names it (`where`: how the caller calls the string,
    e.g. `"--free"`).
    """
    out = []
    for item in filter(None, (s.strip() for s in spec.split(","))):
        at = f"{where} {check.shorten(item)}"
        body, lower, upper = item, None, None
        if "[" in item or "]" in item:
            i = item.find("[")
            m = _BOUNDS.fullmatch(item[i:]) if i >= 0 else None
            if m is None:
                raise InputError(
                    f"{at}: bounds must be written [lower:upper] at the end, e.g. xi[0.0001:0.1]"
                )
            body = item[:i]
            lower, upper = (_bound(at, k, t) for k, t in zip(("lower", "upper"), m.groups()))
            if not lower < upper:
                raise InputError(f"{at}: need lower < upper, got [{lower}:{upper}]")
        if body.startswith("offset:"):
            channel = body[len("offset:") :].strip()
            if not channel:
                raise InputError(f"{at}: an offset names its channel, e.g. offset:s1")
            out.append(FreeParameter("offset", channel=channel))
            continue
        name, has_rods, rods = body.partition("@")
        rod_list = None
        if has_rods:
            try:
                rod_list = [int(r) for r in rods.split("/")]
            except ValueError:
                raise InputError(
                    f"{at}: rods = {check.shorten(rods)}: must be rod numbers 1…6 separated "
                    "by '/', e.g. C@1/2"
                ) from None
            check.rods(rod_list, f"{at}: rods")
        try:
            out.append(FreeParameter(name, rods=rod_list, lower=lower, upper=upper))
        except ValueError as e:  # InputError too: the piece is named before the message
            raise InputError(f"{at}: {e}") from None
    if not out:
        raise InputError(f"{where}: no free parameters given")
    return out


def _bound(at: str, which: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputError(
            f"{at}: {which} bound {check.shorten(text)} must be a number; give both, "
            "e.g. C[1e5:1e7]"
        ) from None
    return check.real(value, f"{at}: {which} bound")


def free_parameters(free) -> tuple[tuple[FreeParameter, ...], dict[str, float]]:
    """The free parameters however they are named, and the starts named with them.

    `free` may be `FreeParameter`s; labels (`"C"`, `"C@1/2"`, `"xi[0.001:0.05]"`,
    `"offset:s1"`), alone or mixed with `FreeParameter`s, one parameter per entry; a
    mapping label → start value (`{"C": 1.3e6, "c_h": None}`, None: the model's value);
    or one string in the command line's grammar (`"C,c_h"`, `parse_free`).
    **Returns** `(parameters, starts)`. Raises `InputError` naming the entry.
    """
    if isinstance(free, FreeParameter):
        free = [free]
    if isinstance(free, str):
        return tuple(parse_free(free, where="identify: free")), {}
    if not isinstance(free, Mapping | Sequence):
        raise InputError(
            f"identify: free = {check.shorten(free)}: give FreeParameter objects or labels "
            "(a list, a mapping label → start, or a string such as 'C,c_h,xi')"
        )
    starts: dict[str, float] = {}
    items = free.items() if isinstance(free, Mapping) else ((p, None) for p in free)
    out = []
    for i, (key, value) in enumerate(items):
        where = f"identify: free[{i}] = {check.shorten(key)}"
        if isinstance(key, str):
            parsed = parse_free(key, where=f"identify: free[{i}]")
            if len(parsed) != 1:
                raise InputError(f"{where}: name one parameter per entry")
            key = parsed[0]
        if not isinstance(key, FreeParameter):
            raise InputError(
                f"{where}: not a parameter; free parameters are FreeParameter objects or "
                "labels such as 'C'"
            )
        out.append(key)
        if value is not None:
            starts[key.label] = check.real(value, f"identify: start of {key.label}")
    return tuple(out), starts


class RecordData(eqx.Module):
    """One record, as the residual function needs it (arrays only, no metadata).

    `mask` (n,) selects the samples of the current window; windows change only this
    array, so growing the window does not recompile. `setup` says what the record
    measured (the robot, or its rods on the test rig): the prediction simulates
    `setup.build(model)`, so records of both kinds share the robot's parameters.
    `split_knots` (static): the exact path's `simulate_linear(split_knots=…)` for this
    record's own excitation and times (`record_data` decides it; None: at run time)."""

    ts: Float[Array, " n"]
    values: Float[Array, "n k"]
    observation: Observation
    mask: Float[Array, " n"]
    excitation: Excitation
    setup: AbstractSetup = RobotSetup()
    split_knots: bool | None = eqx.field(static=True, default=None)


def record_data(record: Record, window: tuple[float, float] = (0.0, 1.0)) -> RecordData:
    """A record's arrays with the samples of `window` (fractions of the record, from its
    start) selected (at least 8 samples)."""
    obs = record.observation()
    n = record.ts.shape[0]
    first = min(int(round(window[0] * n)), n - 8)
    last = max(first + 8, int(round(window[1] * n)))
    index = np.arange(n)
    mask = ((index >= first) & (index < last)).astype(float)
    # Decided once here, on the concrete record: under the residuals' trace it could only
    # be decided at run time, with both variants of the exact path compiled.
    split = split_decision(record.excitation, np.asarray(record.ts, dtype=float))
    return RecordData(
        record.ts, record.values, obs, jnp.asarray(mask), record.excitation, record.setup, split
    )


def _as_float(x) -> Array:
    return jnp.asarray(x, dtype=float)


class Problem(eqx.Module):
    """The weighted least-squares problem of one identification.

    - `model`: the starting model; the free parameters are set on it.
    - `free` (static): the `FreeParameter`s, `references`: their scales (the start
      value of log and nuisance parameters, 1 otherwise), so `z = 0` is the start.
    - `data`: the records (`RecordData`).
    - `prior_mean`, `prior_weight` (p,): a Gaussian prior in the unconstrained space,
      `(z − mean)·weight` appended to the residuals (weight 0: no prior).
    - `box_lower`, `box_upper` (p,): a box in the unconstrained space whose walls the
      same rows carry, `WALL · (max(z − upper, 0) − max(lower − z, 0))` (±inf: no
      wall). Exactly zero inside, a steep quadratic cost outside: the leading windows'
      search stays in the plausible box (`window_box`), where a short window would
      otherwise walk along a direction it does not resolve (a hinge stiffness to
      1e12 N/m) into simulations too stiff to finish.
    - `path` (static): `"exact"` — the linear model's exact sample-rate discretisation
      (`simulate_linear`) — or `"adaptive"` (`simulate`, diffrax, forward mode).
    - `rtol`, `atol`: the adaptive solve's tolerances (arrays: a new value does not
      recompile); `max_steps` (static): its step limit.

    The residuals of a failed simulation (step limit, non-finite state) are `inf`: a
    trial step there is rejected, a start there is a failed start — never an exception.
    """

    model: Hexapod
    free: tuple[FreeParameter, ...] = eqx.field(static=True)
    references: Float[Array, " p"]
    data: tuple[RecordData, ...]
    prior_mean: Float[Array, " p"]
    prior_weight: Float[Array, " p"]
    box_lower: Float[Array, " p"]
    box_upper: Float[Array, " p"]
    path: str = eqx.field(static=True, default="adaptive")
    rtol: Float[Array, ""] = eqx.field(default=1e-8, converter=_as_float)
    atol: Float[Array, ""] = eqx.field(default=1e-12, converter=_as_float)
    max_steps: int = eqx.field(static=True, default=100_000)

    def __check_init__(self):
        if self.path not in PATHS:
            raise ValueError(f"path must be one of {PATHS}, got {self.path!r}")

    def physical(self, z: Float[Array, " p"]) -> Float[Array, " p"]:
        """Unconstrained coordinates → parameter values (physical units); NumPy for a
        NumPy `z` (no compilation), else `jax.numpy`."""
        xp = _namespace(z)
        refs = self.references if xp is jnp else np.asarray(self.references)
        return xp.stack([p.to_physical(z[j], refs[j]) for j, p in enumerate(self.free)])

    def physical_slopes(self, z: Float[Array, " p"]) -> Float[Array, " p"]:
        """`d physical_j / d z_j` (the map is diagonal), in `physical`'s namespaces."""
        xp = _namespace(z)
        refs = self.references if xp is jnp else np.asarray(self.references)
        return xp.stack([p.physical_slope(z[j], refs[j]) for j, p in enumerate(self.free)])

    def _simulate(self, theta, k: int, elongation: bool):
        """Record `k`'s prediction at `theta` (physical units; `inf` where the
        simulation failed) and, if asked, the rods' elongations `δ` (m, (n, 6)) from the
        same solve of its setup (else None)."""
        model = self.model
        delay, offsets = jnp.zeros(()), {}
        for j, p in enumerate(self.free):
            if p.name == "delay" and p.record == k:
                delay = theta[j]
            elif p.name == "offset" and p.record == k:
                offsets[p.channel] = theta[j]
            elif not p.is_nuisance:
                model = p.apply(model, theta[j])
        d = self.data[k]
        exc = d.excitation
        split = d.split_knots
        if any(p.name == "delay" and p.record == k for p in self.free):
            exc = Excitation(Delayed(exc.drive, delay), Delayed(exc.base, delay))
            split = None  # the delay moves the knots: decided at run time
        ts = d.ts
        if self.path == "adaptive":
            # The adaptive solve ends at the window's last sample: the outputs after it
            # are masked, so they repeat the state there instead of costing steps (a
            # quarter-record window costs a quarter of a solve). `ts` stays data, so a
            # new window does not recompile.
            ts = jnp.minimum(ts, jnp.max(jnp.where(d.mask > 0, ts, ts[0])))
        outputs = ("state",) if d.observation.needs_state else ()
        system, traj = d.setup.simulate(
            model,
            exc,
            ts,
            path=self.path,
            outputs=outputs + (("elongation",) if elongation else ()),
            rtol=self.rtol,
            atol=self.atol,
            max_steps=self.max_steps,
            split_knots=split,
        )
        pred = d.observation.predict_trajectory(system, exc, traj)
        shift = jnp.array([offsets.get(c, 0.0) for c in d.observation.channels])
        pred = jnp.where(traj.ok, pred + shift, jnp.inf)
        if not elongation:
            return pred, None
        return pred, jnp.where(traj.ok, traj.elongation, jnp.nan)

    def predict_values(self, theta: Float[Array, " p"], k: int) -> Float[Array, "n c"]:
        """The channels of record `k` with the free parameters at `theta` (physical
        units); `inf` where the simulation failed."""
        return self._simulate(theta, k, elongation=False)[0]

    def predict(self, z: Float[Array, " p"], k: int) -> Float[Array, "n c"]:
        """The channels of record `k` at the unconstrained coordinates `z`."""
        return self.predict_values(self.physical(z), k)

    def _data(self, z, elongation: bool):
        theta = self.physical(z)
        parts, elongations = [], []
        for k, d in enumerate(self.data):
            pred, elong = self._simulate(theta, k, elongation)
            r = (pred - d.values) / d.observation.sigma * d.mask[:, None]
            parts.append(r.reshape(-1))
            elongations.append(elong)
        return jnp.concatenate(parts), tuple(elongations)

    def _with_prior(self, z, data):
        outside = jnp.maximum(z - self.box_upper, 0.0) - jnp.maximum(self.box_lower - z, 0.0)
        prior = (z - self.prior_mean) * self.prior_weight + WALL * outside
        return jnp.concatenate([data, prior])

    def data_residuals(self, z: Float[Array, " p"]) -> Float[Array, " m"]:
        """`(prediction − measurement)/σ` of every record, window-masked, flattened."""
        return self._data(z, elongation=False)[0]

    def residuals(self, z: Float[Array, " p"]) -> Float[Array, " m"]:
        """The data residuals, then one prior residual per parameter."""
        return self._with_prior(z, self.data_residuals(z))

    def residuals_and_elongations(self, z: Float[Array, " p"]):
        """`residuals(z)` and, from the same solves, each record's rod elongations `δ`
        (m, (n, 6) per record, NaN where its simulation failed; over the window's
        samples on the adaptive path, the state at its end after it)."""
        data, elongations = self._data(z, elongation=True)
        return self._with_prior(z, data), elongations

    def n_data(self) -> Array:
        """Number of data residuals in the current windows (a NumPy integer outside a
        trace, so host code compiles nothing for it)."""
        xp = _namespace(*(d.mask for d in self.data))
        return sum(xp.sum(xp.asarray(d.mask)) * d.values.shape[1] for d in self.data)

    @property
    def noise_known(self) -> bool:
        """Every channel's σ is a stated sensor noise (not a placeholder weight)."""
        return all(d.observation.noise_known for d in self.data)


def make_problem(
    model: Hexapod,
    free,
    references,
    records,
    *,
    window=(0.0, 1.0),
    priors=None,
    box=None,
    path: str = "adaptive",
    rtol: float = 1e-8,
    atol: float = 1e-12,
    max_steps: int = 100_000,
) -> Problem:
    """A `Problem` from records; `priors`: `(mean, weight)` arrays in the unconstrained
    space (default none); `box`: `(lower, upper)` arrays there (default none)."""
    free = tuple(free)
    p = len(free)
    mean, weight = (np.zeros(p), np.zeros(p)) if priors is None else priors
    lower, upper = (np.full(p, -np.inf), np.full(p, np.inf)) if box is None else box
    return Problem(
        model,
        free,
        jnp.asarray(references, dtype=float),
        tuple(record_data(r, window) for r in records),
        jnp.asarray(mean, dtype=float),
        jnp.asarray(weight, dtype=float),
        jnp.asarray(lower, dtype=float),
        jnp.asarray(upper, dtype=float),
        path=path,
        rtol=rtol,
        atol=atol,
        max_steps=max_steps,
    )


def predict_records(records, free, values, *, model: Hexapod, path: str = "adaptive"):
    """The measured channels of each record predicted by `model` with the free parameters
    set to `values` (physical units), e.g. the estimates of an `Identification`; `inf`
    where the simulation fails."""
    problem = make_problem(model, free, np.ones(len(tuple(free))), records, path=path)
    theta = jnp.asarray(values, dtype=float)
    return [np.asarray(_predict(problem, theta, k)) for k in range(len(records))]


@jit
def _predict(problem, theta, k):
    return problem.predict_values(theta, k)
