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

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._excitation import AbstractSignal, Excitation
from ._model import Hexapod
from ._observation import Observation
from ._parameters import NUISANCE, PARAMETERS, parameter_value, set_parameter
from ._records import Record
from ._simulate import simulate

TRANSFORMS = ("log", "bounded", "none")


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
        names = [n for n, info in PARAMETERS.items() if info.identifiable] + list(NUISANCE)
        if name not in names:
            raise ValueError(f"unknown free parameter {name!r}; choose from {names}")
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
        return reference + NUISANCE[self.name][1] * z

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


class Delayed(AbstractSignal):
    """`signal(t − delay)`: an input that reaches the measurement `delay` (s) late."""

    signal: AbstractSignal
    delay: Float[Array, ""]

    def __call__(self, t):
        return self.signal(t - self.delay)

    def breakpoints(self):
        return self.signal.breakpoints() + self.delay


class RecordData(eqx.Module):
    """One record, as the residual function needs it (arrays only, no metadata).

    `mask` (n,) selects the samples of the current window; windows change only this
    array, so growing the window does not recompile."""

    ts: Float[Array, " n"]
    values: Float[Array, "n k"]
    observation: Observation
    mask: Float[Array, " n"]
    excitation: Excitation


def record_data(record: Record, fraction: float = 1.0) -> RecordData:
    obs = record.observation()
    n = record.ts.shape[0]
    keep = max(8, int(round(fraction * n)))
    mask = (np.arange(n) < keep).astype(float)
    return RecordData(record.ts, record.values, obs, jnp.asarray(mask), record.excitation)


class Problem(eqx.Module):
    model: Hexapod
    free: tuple[FreeParameter, ...] = eqx.field(static=True)
    references: Float[Array, " p"]
    data: tuple[RecordData, ...]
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
            elif not p.is_nuisance:
                model = p.apply(model, theta[j])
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
        pred = d.observation.predict(traj.X)
        shift = jnp.array([offsets.get(c, 0.0) for c in d.observation.channels])
        return pred + shift

    def residuals(self, z):
        parts = []
        for k, d in enumerate(self.data):
            r = (self.predict(z, k) - d.values) / d.observation.sigma * d.mask[:, None]
            parts.append(r.reshape(-1))
        return jnp.concatenate(parts)


def predict_records(records, free, values, *, model: Hexapod) -> list[np.ndarray]:
    """The measured channels of each record predicted by `model` with the free parameters
    set to `values` (physical units), e.g. the estimates of an `Identification`."""
    free = tuple(free)
    problem = Problem(
        model,
        free,
        jnp.ones(len(free)),
        tuple(record_data(r) for r in records),
        1e-8,
        1e-12,
        100_000,
    )
    # With unit references the unconstrained coordinates of `values` are exact.
    z = jnp.asarray([p.to_unconstrained(v, 1.0) for p, v in zip(free, values)])
    return [np.asarray(problem.predict(z, k)) for k in range(len(records))]
