"""Free parameters: what `identify` fits, in which coordinate, and the grammar that
names them.

A free parameter lives in an unconstrained coordinate `z`: positive parameters through
`log` (measured from a reference, the start value), bounded ones (ξ, breakpoints with
bounds) through a logistic map, nuisance parameters (channel offsets, input delays)
linearly in units of their scale. `parse_free` reads the command line's `--free`
grammar, `free_parameters` every way the library accepts.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._base import _validation as check
from .._base._errors import InputError
from .._physics._model import Hexapod
from .._physics._parameters import NUISANCE, PARAMETERS, parameter_value, set_parameter

TRANSFORMS = ("log", "bounded", "none")


def array_namespace(*xs):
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
        xp = array_namespace(z, reference)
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
        xp = array_namespace(z, reference)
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
