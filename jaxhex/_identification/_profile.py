"""Profile likelihood of one parameter: the cost with the parameter fixed on a grid and
every other free parameter re-fitted.

Where the Gauss–Newton interval is meaningless (a parameter the record barely
determines, a cost far from quadratic), the profile gives the honest one: the values
whose re-fitted `χ²` exceeds the minimum by at most `3.84 s²` (the 95 % quantile of χ²
with one degree of freedom, `s² = max(1, χ²/dof)` with a stated noise), read off the
curve; an end of the interval the curve does not reach inside the grid is open (None).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._base._errors import InputError
from .._base._validation import shorten
from .._data._records import Record
from .._physics._model import Hexapod
from .._solution._discrete import choose_path
from ._free import FreeParameter, free_parameters
from ._least_squares import LevenbergMarquardt, profile_threshold, solve_members
from ._problem import make_problem
from ._result import FitOptions, Identification
from ._starts import prior_arrays, start_point


class Profile(eqx.Module):
    """A profile-likelihood curve (NumPy arrays).

    - `label`: the profiled parameter; `values` (g,): the grid (physical units).
    - `cost` (g,): `½χ²` re-fitted at each grid value; `delta_chi2` (g,): `2 (cost −
      min cost)`; `threshold`: the 95 % level of `delta_chi2`.
    - `interval`: `(lower, upper)`, each None where the curve stays below the threshold
      to the grid's end (the record does not bound the parameter there).
    - `fitted` (g, p−1): the other parameters at each grid value; `others`: their labels.
    """

    label: str
    values: np.ndarray
    cost: np.ndarray
    delta_chi2: np.ndarray
    threshold: float
    interval: tuple[float | None, float | None]
    fitted: np.ndarray
    others: tuple[str, ...]

    def to_dict(self) -> dict:
        return {
            "label": self.label,
            "values": self.values.tolist(),
            "cost": self.cost.tolist(),
            "delta_chi2": self.delta_chi2.tolist(),
            "threshold": self.threshold,
            "interval_95": list(self.interval),
            "others": list(self.others),
            "fitted": self.fitted.tolist(),
        }


def _crossing(x, d, threshold, k0, step) -> float | None:
    """Walk from the minimum `k0` by `step` (±1) to where `d` first exceeds `threshold`;
    interpolate linearly. None if it never does."""
    k = k0
    while 0 <= k + step < len(d):
        if d[k + step] > threshold:
            a, b = d[k], d[k + step]
            w = (threshold - a) / (b - a) if b != a else 0.0
            return float(x[k] + w * (x[k + step] - x[k]))
        k += step
    return None


def profile(
    records: Sequence[Record],
    free: Sequence[FreeParameter],
    label: str,
    *,
    model: Hexapod,
    result: Identification,
    priors: Mapping[str, tuple[float, float]] | None = None,
    points: int = 15,
    span: float | None = None,
    options: FitOptions | None = None,
) -> Profile:
    """The profile likelihood of `label` around the fit `result` (module docstring).

    **Arguments:** `records`, `free`, `model`, `priors` as given to `identify`; `result`:
    its `Identification` (the grid is centred on its value of `label`, estimated or
    held, and the other parameters start at their estimates); `points`: grid size;
    `span`: half-width of the grid in the parameter's unconstrained coordinate
    (default `max(4 standard errors, ln 10)` — a decade each way for a positive
    parameter); `options` as for `identify`.
    """
    options = FitOptions() if options is None else options
    free, _ = free_parameters(free)  # FreeParameters, labels, or a `--free` string
    if not isinstance(result, Identification):
        raise InputError(f"profile: result = {shorten(result)}: give the fit's Identification")
    labels = [p.label for p in free]
    if label not in labels:
        raise ValueError(f"profile: {label!r} is not a free parameter ({labels})")
    target = free[labels.index(label)]
    if target.is_nuisance:
        raise ValueError(f"profile: {label} is a nuisance parameter; profile a model parameter")
    values = result.values()
    centre = values[label]
    others = tuple(p for p in free if p.label != label)
    if not others:
        raise ValueError("profile: need at least one other free parameter to re-fit")
    ref_t, z_t = start_point((target,), [centre])
    se = None
    if label in result.labels:
        j = result.labels.index(label)
        se_phys, est = float(result.standard_error[j]), float(result.estimate[j])
        if np.isfinite(se_phys) and est != 0 and target.transform == "log":
            se = se_phys / abs(est)
    width = span if span is not None else max(4.0 * (se or 0.0), math.log(10.0))
    grid_z = z_t[0] + np.linspace(-width, width, int(points))
    grid = np.asarray(target.to_physical(grid_z, float(ref_t[0])), dtype=float)
    start_values = [values[p.label] for p in others]
    refs, z0 = start_point(others, start_values)
    path = choose_path(options.path, model)
    problems = []
    for v in grid:
        m = target.apply(model, jnp.asarray(v))
        problems.append(
            make_problem(
                m,
                others,
                refs,
                records,
                priors=prior_arrays(others, refs, dict(priors or {})),
                path=path,
                rtol=options.rtol,
                atol=options.atol,
                max_steps=options.sim_max_steps,
            )
        )
    dyns = [eqx.partition(p, eqx.is_array)[0] for p in problems]
    static = eqx.partition(problems[0], eqx.is_array)[1]
    dyn = jax.tree.map(lambda *xs: jnp.stack(xs), *dyns)
    zs = jnp.tile(jnp.asarray(z0), (len(grid), 1))
    solver = LevenbergMarquardt(options.gain_tol, options.patience)
    state = solve_members(solver, zs, dyn, static, int(options.max_steps))
    cost = np.asarray(state.cost)
    fitted = np.stack(
        [
            np.asarray(eqx.combine(jax.tree.map(lambda x: x[k], dyn), static).physical(state.z[k]))
            for k in range(len(grid))
        ]
    )
    finite = np.isfinite(cost)
    if not finite.any():
        raise ValueError(f"profile {label}: no grid point could be simulated")
    best = float(np.min(cost[finite]))
    delta = np.where(finite, 2.0 * (cost - best), np.inf)
    threshold = profile_threshold(result.chi2, result.dof, result.error_basis == "nominal")
    k0 = int(np.argmin(delta))
    lower = _crossing(grid, delta, threshold, k0, -1)
    upper = _crossing(grid, delta, threshold, k0, +1)
    return Profile(
        label=label,
        values=grid,
        cost=cost,
        delta_chi2=delta,
        threshold=float(threshold),
        interval=(lower, upper),
        fitted=fitted,
        others=tuple(p.label for p in others),
    )
