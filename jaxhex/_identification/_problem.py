"""The residual problem of identification: the records as arrays, the residuals at the
free parameters' unconstrained coordinates `z` (`_free.py`). The residuals of a record are
`(prediction − measurement)/σ` per sample and channel (the observation model's σ),
masked to the samples of the current window.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._base._compile import jit
from .._data._records import Record
from .._physics._excitation import Delayed, Excitation
from .._physics._model import Hexapod
from .._physics._observation import Observation
from .._solution._discrete import PATHS, split_decision
from .._solution._rig import AbstractSetup, RobotSetup
from ._free import FreeParameter, array_namespace

# The wall of a search box, in units of the noise per unit of z: 0.01 outside costs
# ½χ² = 5e3, more than a window's data gain along a direction it does not resolve.
WALL = 1e4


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
        xp = array_namespace(z)
        refs = self.references if xp is jnp else np.asarray(self.references)
        return xp.stack([p.to_physical(z[j], refs[j]) for j, p in enumerate(self.free)])

    def physical_slopes(self, z: Float[Array, " p"]) -> Float[Array, " p"]:
        """`d physical_j / d z_j` (the map is diagonal), in `physical`'s namespaces."""
        xp = array_namespace(z)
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
        xp = array_namespace(*(d.mask for d in self.data))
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
