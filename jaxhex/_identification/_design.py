"""Experiment design: the excitation and the sensors that determine the parameters best.

For a linear robot and a set of free parameters `θ`, a candidate experiment (an
`ExperimentDesign`: excitation kind, rod, pulse length or frequency or packet spacing,
laser points and beams, rod channels and their positions) predicts the record's
channels `y(t; θ)`; with the sensors' noise σ its Fisher information in the
log-parameters is `F = Jᵀ J`, `J = ∂(y/σ)/∂ log θ` (forward mode through the exact
path), and `√diag(F⁻¹)` are the relative standard errors a fit of such a record will
report. The response is linear in the drive amplitude `A`, so `A` is not searched: it is
the largest that keeps every reading inside `margin` of its sensor's half range (and
inside the stated amplitude bounds), and `F` scales with `A²`.

The design minimises the A-criterion `log Σ_j w_j (F⁻¹)_jj` (the weighted sum of
relative variances) or the D-criterion `log det F⁻¹ / p`, over the continuous variables
within their bounds (a logistic map to unconstrained coordinates, optimistix BFGS with
the gradient through the Fisher information), for every discrete choice listed
(kind × excited rod). `_design_check.check_design` simulates noisy records of a design
and fits each: the spread of the estimates is the realised standard error, to compare
with the predicted one.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._base._compile import jit
from .._physics._excitation import Excitation, HalfSine, Harmonic, Tap
from .._physics._model import Hexapod
from .._physics._observation import Observation, RodSensor, Sensor
from .._solution._rig import RobotSetup
from ._free import FreeParameter
from ._problem import Problem, RecordData

KINDS = ("impulse", "tap", "harmonic", "packet")
_VARIABLES = {"impulse": ("duration",), "tap": ("duration",), "harmonic": ("frequency",)}
_VARIABLES["packet"] = ("duration", "spacing")


class ExperimentDesign(eqx.Module):
    """One platform experiment on a robot.

    - `kind` (static): `"impulse"` (half-sine drive pulse), `"tap"` (sin⁴ drive pulse),
      `"harmonic"` (drive harmonic from rest) or `"packet"` (half-sine pulses in rods
      1…6, `spacing` apart); `rod` (static): the driven rod (1…6; packets: the first).
    - `amplitude` (m), `duration` (s), `frequency` (Hz), `spacing` (s).
    - `sensors`: laser `Sensor`s on the platform; `rod_sensors`: `RodSensor`s.
    - `start` (s, pulse start), `length` (s, record length), `dt` (s, sampling) static.
    """

    kind: str = eqx.field(static=True)
    rod: int = eqx.field(static=True)
    amplitude: jax.Array
    duration: jax.Array
    frequency: jax.Array
    spacing: jax.Array
    sensors: tuple[Sensor, ...]
    rod_sensors: tuple[RodSensor, ...]
    start: float = eqx.field(static=True, default=2e-3)
    length: float = eqx.field(static=True, default=0.3)
    dt: float = eqx.field(static=True, default=5e-4)

    def __check_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"design kind must be one of {KINDS}, got {self.kind!r}")

    @property
    def ts(self) -> np.ndarray:
        n = int(round(self.length / self.dt)) + 1
        return np.arange(n) * self.dt

    def excitation(self) -> Excitation:
        """The drive of this experiment."""
        mask = np.eye(6)[self.rod - 1]
        if self.kind == "impulse":
            return Excitation(drive=HalfSine(mask * self.amplitude, self.start, self.duration))
        if self.kind == "tap":
            return Excitation(drive=Tap(mask * self.amplitude, self.start, self.duration))
        if self.kind == "harmonic":
            return Excitation(drive=Harmonic(mask * self.amplitude, 2 * np.pi * self.frequency))
        order = (np.arange(6) - (self.rod - 1)) % 6  # rods from `rod` on, in turn
        starts = self.start + self.spacing * jnp.asarray(order, dtype=float)
        return Excitation(drive=HalfSine(self.amplitude * jnp.ones(6), starts, self.duration))

    def observation(self) -> Observation:
        """Lasers then rod channels, σ their stated noise (traceable)."""
        sensors = (*self.sensors, *self.rod_sensors)
        sigma = jnp.stack([s.noise for s in sensors])
        return Observation(
            tuple(s.name for s in sensors), self.sensors, sigma, True, self.rod_sensors
        )

    def ranges(self) -> jax.Array:
        return jnp.stack([s.range for s in (*self.sensors, *self.rod_sensors)])

    def tables(self) -> dict:
        """The sidecar tables of this experiment (`[[excitation]]`, `[[sensor]]`,
        `[[rod_sensor]]`), plain numbers."""
        f = float
        exc = {"kind": self.kind, "amplitude": f(self.amplitude)}
        if self.kind in ("impulse", "tap"):
            exc |= {"rod": self.rod, "duration": f(self.duration), "start": self.start}
        elif self.kind == "harmonic":
            exc |= {"rod": self.rod, "frequency": f(self.frequency), "phase": 0.0}
        else:
            rods = [int(r) for r in (np.arange(6) + self.rod - 1) % 6 + 1]
            exc |= {"duration": f(self.duration), "spacing": f(self.spacing)}
            exc |= {"start": self.start, "rods": rods}
        lasers = [
            {
                "name": s.name,
                "point": [f(x) for x in s.point],
                "direction": [f(x) for x in s.direction],
                "range": f(s.range),
                "noise": f(s.noise),
                "resolution": f(s.resolution),
            }
            for s in self.sensors
        ]
        rods = [
            {
                "name": s.name,
                "rod": s.rod,
                "kind": s.kind,
                "position": f(s.position),
                "range": f(s.range),
                "noise": f(s.noise),
                "resolution": f(s.resolution),
            }
            for s in self.rod_sensors
        ]
        return {"excitation": [exc], "sensor": lasers, "rod_sensor": rods}


@dataclasses.dataclass(frozen=True)
class DesignSpace:
    """The choices and bounds of a design search.

    - `kinds`, `rods`: the discrete choices (every pair is a candidate).
    - `amplitude`, `duration`, `frequency` (Hz), `spacing`: `(lower, upper)` bounds.
    - `positions`: bounds of every rod channel's `ξ = x/l`.
    - `move_lasers`: also move the lasers' points (within `point_box` m of their start,
      per axis) and turn their beams.
    - `margin`: the fraction of each sensor's half range the largest reading may use.
    - `criterion`: `"A"` or `"D"`; `weights`: per free parameter, for `"A"`.
    """

    kinds: tuple[str, ...] = ("impulse", "tap", "harmonic")
    rods: tuple[int, ...] = (1,)
    amplitude: tuple[float, float] = (1e-6, 1e-3)
    duration: tuple[float, float] = (0.2e-3, 5e-3)
    frequency: tuple[float, float] = (5.0, 900.0)
    spacing: tuple[float, float] = (2e-3, 40e-3)
    positions: tuple[float, float] = (0.05, 0.95)
    move_lasers: bool = False
    point_box: float = 0.02
    margin: float = 0.9
    criterion: str = "A"
    weights: tuple[float, ...] | None = None

    def __post_init__(self):
        if self.criterion not in ("A", "D"):
            raise ValueError(f"criterion must be 'A' or 'D', got {self.criterion!r}")
        for name in ("amplitude", "duration", "frequency", "spacing", "positions"):
            lo, hi = getattr(self, name)
            if not 0 < lo < hi:
                raise ValueError(f"design bounds {name}: need 0 < lower < upper, got {lo}, {hi}")
        if not 0 < self.margin <= 1:
            raise ValueError(f"margin must be in (0, 1], got {self.margin}")
        bad = sorted(set(self.kinds) - set(KINDS))
        if bad or not self.kinds:
            raise ValueError(f"design kinds must be among {KINDS}, got {list(self.kinds)}")


# --------------------------------------------------------------------------------------
# The Fisher information of an experiment
# --------------------------------------------------------------------------------------


def _log_free(free: Sequence[FreeParameter]) -> tuple[FreeParameter, ...]:
    out = []
    for p in free:
        if p.is_nuisance:
            raise ValueError(f"design: {p.label} is a nuisance parameter; design for model ones")
        out.append(FreeParameter(p.name, rods=p.rods, transform="log"))
    return tuple(out)


def reference_values(model: Hexapod, free) -> np.ndarray:
    """The free parameters' values in `model` (the truth the design predicts for)."""
    return np.array([p.value_in(model) for p in free])


def _problem(model: Hexapod, free, ts, obs: Observation, excitation, refs) -> Problem:
    free = _log_free(free)
    refs = jnp.asarray(reference_values(model, free) if refs is None else refs)
    n = ts.shape[0]
    data = RecordData(
        jnp.asarray(ts),
        jnp.zeros((n, len(obs.channels))),
        obs,
        jnp.ones(n),
        excitation,
        RobotSetup(),
    )
    zero, inf = jnp.zeros(len(free)), jnp.full(len(free), jnp.inf)
    return Problem(model, free, refs, (data,), zero, zero, -inf, inf, path="exact")


def fisher(model: Hexapod, free, ts, obs: Observation, excitation, refs=None):
    """`(F, y)`: the Fisher information in the log-parameters (p, p) and the predicted
    channels `(n, k)` at the parameter values `refs` (default: the model's; pass them
    under `jit`). Differentiable in everything array-valued."""
    problem = _problem(model, free, ts, obs, excitation, refs)

    def scaled(z):
        r = problem.data_residuals(z)
        return r, r

    jac, r = jax.jacfwd(scaled, has_aux=True)(jnp.zeros(len(free)))
    y = r.reshape(ts.shape[0], -1) * obs.sigma
    return jac.T @ jac, y


def _range_scale(design: ExperimentDesign, y, space: DesignSpace):
    """The factor on the design's amplitude that puts the largest reading at `margin`
    of its half range, within the amplitude bounds."""
    use = jnp.max(jnp.abs(y) / (0.5 * design.ranges()))
    scale = space.margin / use
    lo, hi = space.amplitude
    return jnp.clip(scale, lo / design.amplitude, hi / design.amplitude)


def design_errors(model, free, design: ExperimentDesign, space: DesignSpace, refs=None):
    """`(relative SE (p,), amplitude, covariance)` of `design` with its amplitude set by
    the sensor ranges (module docstring)."""
    obs, exc = design.observation(), design.excitation()
    f, y = fisher(model, free, design.ts, obs, exc, refs)
    s = _range_scale(design, y, space)
    cov = jnp.linalg.inv(f) / s**2
    return jnp.sqrt(jnp.diag(cov)), design.amplitude * s, cov


def _criterion(cov, space: DesignSpace):
    if space.criterion == "D":
        return jnp.linalg.slogdet(cov)[1] / cov.shape[0]
    w = jnp.ones(cov.shape[0]) if space.weights is None else jnp.asarray(space.weights)
    return jnp.log(jnp.sum(w * jnp.diag(cov)))


# --------------------------------------------------------------------------------------
# The search
# --------------------------------------------------------------------------------------


def _logistic(u, lo, hi):
    return lo + (hi - lo) * jax.nn.sigmoid(u)


def _logit(x, lo, hi):
    v = (x - lo) / (hi - lo)
    v = min(max(v, 1e-6), 1 - 1e-6)
    return math.log(v / (1 - v))


class _Search(eqx.Module):
    """Unconstrained coordinates `u` ↔ a design of one discrete choice."""

    base: ExperimentDesign
    space: DesignSpace = eqx.field(static=True)

    def names(self) -> list[str]:
        out = list(_VARIABLES[self.base.kind])
        out += [f"position:{s.name}" for s in self.base.rod_sensors]
        if self.space.move_lasers:
            out += [
                f"{k}:{s.name}:{i}"
                for s in self.base.sensors
                for k in ("point", "beam")
                for i in range(3)
            ]
        return out

    def bounds(self, name):
        kind = name.partition(":")[0]
        if kind == "position":
            return self.space.positions
        return getattr(self.space, kind)

    def to_u(self, design: ExperimentDesign) -> np.ndarray:
        u = []
        for name in self.names():
            if name.startswith(("point:", "beam:")):
                u.append(0.0)  # the design's own point and beam
                continue
            if name.startswith("position:"):
                value = float(next(s.position for s in design.rod_sensors if s.name == name[9:]))
            else:
                value = float(getattr(design, name))
            u.append(_logit(value, *self.bounds(name)))
        return np.asarray(u)

    def design(self, u) -> ExperimentDesign:
        d = self.base
        names = self.names()
        for j, name in enumerate(names):
            if name in ("duration", "frequency", "spacing"):
                d = eqx.tree_at(
                    lambda x, n=name: getattr(x, n), d, _logistic(u[j], *self.bounds(name))
                )
        rods = []
        for s in d.rod_sensors:
            j = names.index(f"position:{s.name}")
            rods.append(
                eqx.tree_at(lambda r: r.position, s, _logistic(u[j], *self.space.positions))
            )
        lasers = []
        for s in d.sensors:
            if self.space.move_lasers:
                j = names.index(f"point:{s.name}:0")
                box = self.space.point_box
                point = s.point + box * jnp.tanh(u[j : j + 3])
                beam = s.direction + u[j + 3 : j + 6]
                s = eqx.tree_at(
                    lambda x: (x.point, x.direction), s, (point, beam / jnp.linalg.norm(beam))
                )
            lasers.append(s)
        return eqx.tree_at(lambda x: (x.rod_sensors, x.sensors), d, (tuple(rods), tuple(lasers)))


def _objective(u, args):
    search, model, free, refs = args
    _, _, cov = design_errors(model, free, search.design(u), search.space, refs)
    return _criterion(cov, search.space)


@jit
def design_value_and_grad(u, search, model, free, refs):
    """The criterion at the unconstrained coordinates `u` of a search, and its gradient."""
    return jax.value_and_grad(_objective)(u, (search, model, free, refs))


@jit
def _minimise(u0, search, model, free, refs, max_steps):
    solver = optx.BFGS(rtol=1e-4, atol=1e-4)
    args = (search, model, free, refs)
    sol = optx.minimise(_objective, solver, u0, args, max_steps=max_steps, throw=False)
    return sol.value, sol.stats["num_steps"]


def candidate(kind: str, rod: int, like: ExperimentDesign, space: DesignSpace) -> ExperimentDesign:
    """A starting design of one discrete choice: `like`'s sensors and timing, the
    continuous variables at the geometric middle of their bounds."""

    def mid(b):
        return math.sqrt(b[0] * b[1])

    return ExperimentDesign(
        kind,
        rod,
        jnp.asarray(mid(space.amplitude)),
        jnp.asarray(mid(space.duration)),
        jnp.asarray(mid(space.frequency)),
        jnp.asarray(mid(space.spacing)),
        like.sensors,
        like.rod_sensors,
        start=like.start,
        length=like.length,
        dt=like.dt,
    )


def optimise_design(
    model: Hexapod,
    free: Sequence[FreeParameter],
    like: ExperimentDesign,
    space: DesignSpace | None = None,
    *,
    max_steps: int = 30,
    progress: bool = False,
    stream=None,
):
    """Search every (kind, rod) of `space` from `candidate(kind, rod, like, space)` and
    return `(best design, table)`; the table has one row per candidate: its criterion,
    relative standard errors, amplitude and BFGS steps."""
    import sys

    from .._solution._discrete import check_linear

    check_linear(model, "design")
    stream = sys.stderr if stream is None else stream
    space = DesignSpace() if space is None else space
    free = tuple(free)
    refs = jnp.asarray(reference_values(model, free))
    rows, best = [], None
    for kind in space.kinds:
        for rod in space.rods:
            t0 = time.perf_counter()
            search = _Search(candidate(kind, rod, like, space), space)
            u0 = jnp.asarray(search.to_u(search.base))
            u, steps = _minimise(u0, search, model, free, refs, max_steps)
            design = search.design(u)
            se, amp, cov = design_errors(model, free, design, space)
            design = eqx.tree_at(lambda d: d.amplitude, design, amp)
            value = float(_criterion(cov, space))
            row = {
                "kind": kind,
                "rod": rod,
                "criterion": value,
                "relative_se": [float(x) for x in se],
                "amplitude": float(amp),
                "variables": {n: float(v) for n, v in zip(search.names(), _values(search, u))},
                "steps": int(steps),
                "wall_s": time.perf_counter() - t0,
            }
            rows.append(row)
            if progress:
                ses = ", ".join(f"{p.label} {100 * x:.3g} %" for p, x in zip(free, se))
                print(
                    f"  {kind} in rod {rod}: criterion {value:.4g}; relative SE {ses}; "
                    f"amplitude {float(amp) * 1e6:.4g} µm ({row['wall_s']:.0f} s)",
                    file=stream,
                    flush=True,
                )
            if best is None or value < best[0]:
                best = (value, design)
    return best[1], rows


def _values(search: _Search, u):
    d = search.design(jnp.asarray(u))
    out = []
    for name in search.names():
        if name.startswith("position:"):
            out.append(next(s.position for s in d.rod_sensors if s.name == name[9:]))
        elif name.startswith(("point:", "beam:")):
            kind, sname, i = name.split(":")
            s = next(x for x in d.sensors if x.name == sname)
            out.append((s.point if kind == "point" else s.direction)[int(i)])
        else:
            out.append(getattr(d, name))
    return [float(x) for x in out]
