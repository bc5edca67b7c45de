"""Fuzzy-parameter sweeps: α-cuts of fuzzy parameters propagated through the model.

Three propagation methods (Hanss, *Applied Fuzzy Arithmetic*, 2005):

- `"vertex"` — the reduced transformation / vertex method: at each α-level all `2^m`
  corners of the α-cut box. Exact when the output is monotonic in each parameter.
- `"transformation"` — the general transformation method: at α-level `α_j` every
  parameter takes the cut ends of all levels `α_k ≥ α_j` and its peak, and the full
  grid of these points is evaluated; the envelopes are nested by construction.
- `alpha_level_optimisation` — for non-monotonic outputs: at chosen times the bound of
  the α-cut is found by projected gradient ascent/descent through the simulation,
  started from the best points of a transformation-method sweep.

Members are simulated with `jax.vmap` in chunks of fixed size (one compile, bounded
memory), each chunk split over all devices of all processes (`_distributed`,
docs/cluster.md). With a `workdir` every finished chunk is saved, and an interrupted
sweep resumes without recomputing or losing finished chunks.
"""

from __future__ import annotations

import itertools
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._base import _validation as check
from .._base._compile import jit
from .._base._errors import InputError
from .._base._frames import channel_dataset
from .._data._io import save_npz
from .._physics._excitation import Excitation
from .._physics._model import Hexapod
from .._physics._parameters import apply_parameters
from .._solution._reduction import AbstractModalReduction, BandReduction
from .._solution._simulate import simulate
from ._members import FuzzyParameter, evaluate_members
from ._rod_modes import sweep_rod_modes


def _cut_points(params, alphas, method) -> list[np.ndarray]:
    """Per α-level, the member parameter sets (rows)."""
    alphas = np.asarray(alphas, dtype=float)
    out = []
    for a in alphas:
        axes = []
        for p in params:
            if method == "vertex":
                lo, hi = (float(v) for v in p.alpha_cut(a))
                pts = [lo, hi] if hi > lo else [lo]
            else:
                pts = {float(p.number.peak)}
                for b in alphas[alphas >= a]:
                    pts.update(float(v) for v in p.alpha_cut(b))
                pts = sorted(pts)
            axes.append(pts)
        out.append(np.array(list(itertools.product(*axes)), dtype=float))
    return out


# More sweep members than this is a typo or a combinatorial explosion (m parameters at
# L α-levels give (2L − 1)^m members with the transformation method): beyond it a run
# takes days whatever the memory.
MAX_MEMBERS = 10_000_000


def member_count(params, alphas, method: str) -> tuple[int, int]:
    """`(members, rows)`: the distinct parameter sets a sweep simulates and the rows of
    its per-level tables, counted from the α-cuts alone (nothing is built). With the
    transformation method the lowest level's grid holds every other level's points, so
    the members are the product over parameters of that level's point counts."""
    alphas = sorted(float(a) for a in alphas)
    per_level, corners = [], []
    for a in alphas:
        grid = corner = 1
        for p in params:
            lo, hi = (float(v) for v in p.alpha_cut(a))
            k = 2 if hi > lo else 1
            if method != "vertex":
                pts = {float(p.number.peak)}
                for b in alphas:
                    if b >= a:
                        pts.update(float(v) for v in p.alpha_cut(b))
                k_grid = len(pts)
            else:
                k_grid = k
            grid *= k_grid
            corner *= k
        per_level.append(grid)
        corners.append(corner)
    members = per_level[0] if method != "vertex" else sum(corners)
    return members, sum(per_level) + sum(corners)


def check_sweep_size(params, alphas, method, n_outputs: int, names=("params", "alphas")):
    """Refuse, before anything is built, a sweep with more than `MAX_MEMBERS` members or
    one whose envelopes would not fit in memory (`n_outputs` values per member: samples
    × channels). `names` are the arguments (or flags) the message names."""
    members, rows = member_count(params, alphas, method)
    what = (
        f"{names[0]} × {names[1]}: {len(params)} fuzzy parameter(s) at {len(alphas)} "
        f"α-level(s) give {members:,} sweep members (method {method})"
    )
    fix = "use fewer α-levels or fewer fuzzy parameters" + (
        ", or the vertex method (2^m corners per level)" if method != "vertex" else ""
    )
    if members > MAX_MEMBERS:
        raise InputError(f"{what}, more than {MAX_MEMBERS:,}; {fix}")
    need = 3 * 8 * members * n_outputs + 8 * rows * len(params)
    check.check_memory(need, what, fix)
    return members


class SweepResult(eqx.Module):
    """Envelopes of a fuzzy sweep.

    - `alphas` (L,), `ts` (n,), `channels`: output names.
    - `lower`, `upper` (L, n, k): response envelope per α-level, time and channel.
    - `influence` (L, m, k): Hanss-style influence shares of each parameter: the mean
      |change of the output| when the parameter goes from the lower to the upper end of
      its α-cut with the others at corners, summed over time, normalised to sum to 1
      over parameters. Where the output does not spread at all (at α = 1 every cut is
      its peak) there is nothing to share and every share is 0.
    - `members` (M, m): the distinct parameter sets simulated; `n_evaluated`: members
      computed in this call (the rest were loaded from saved chunks).
    - `rod_modes`: on the adaptive path, which rod modes were simulated and why (the
      sweep's `reduction`); None on the exact path.
    """

    alphas: np.ndarray
    ts: np.ndarray
    channels: tuple[str, ...]
    labels: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    influence: np.ndarray
    members: np.ndarray
    n_evaluated: int
    wall_time: float
    rod_modes: str | None = None

    def summary(self) -> str:
        """What was swept and, per α-level, the widest envelope of each channel (µm,
        µrad) and each parameter's influence share (%)."""
        t = np.asarray(self.ts)
        rows = [
            f"  fuzzy sweep of {', '.join(self.labels)}: {len(self.alphas)} α-levels, "
            f"{t.size} times over {t[-1] - t[0]:.4g} s, {self.members.shape[0]} members "
            f"({self.n_evaluated} computed now) in {self.wall_time:.1f} s",
            f"  {'α':>5}  {'channel':<7} {'max width':>12}  influence (%)",
        ]
        if self.rod_modes is not None:
            rows.insert(1, f"  rod modes: {self.rod_modes}")
        width = np.max(np.asarray(self.upper) - np.asarray(self.lower), axis=1)  # (L, k)
        for j, a in enumerate(np.asarray(self.alphas)):
            for k, ch in enumerate(self.channels):
                unit = "µrad" if ch in ("psi", "theta", "phi") else "µm"
                shares = ", ".join(
                    f"{lab} {100 * self.influence[j, m, k]:.0f}"
                    for m, lab in enumerate(self.labels)
                )
                rows.append(f"  {a:>5g}  {ch:<7} {1e6 * width[j, k]:>7.4g} {unit:<4}  {shares}")
        return "\n".join(rows)

    def __repr__(self) -> str:
        return f"SweepResult(\n{self.summary()}\n)"

    def to_xarray(self):
        """The sweep as an `xarray.Dataset` (the `frames` extra): `lower`, `upper` over
        `(alpha, t, channel)` (each channel's SI unit in the `unit` coordinate),
        `influence` over `(alpha, parameter, channel)` (1), `members` over
        `(member, parameter)`; `t` in s. Large sweeps go to netCDF with
        `ds.to_netcdf(path)`; `SweepResult.from_xarray` reads it back."""
        units = ["rad" if c in ("psi", "theta", "phi") else "m" for c in self.channels]
        ds = channel_dataset(
            {
                "alpha": self.alphas,
                "t": self.ts,
                "channel": list(self.channels),
                "parameter": list(self.labels),
            },
            {
                "lower": (("alpha", "t", "channel"), self.lower),
                "upper": (("alpha", "t", "channel"), self.upper),
                "influence": (("alpha", "parameter", "channel"), self.influence),
                "members": (("member", "parameter"), self.members),
            },
            units,
            variable_units={"lower": "see unit", "upper": "see unit", "influence": "1"},
            n_evaluated=int(self.n_evaluated),
            wall_time=float(self.wall_time),
        )
        ds["t"].attrs["units"] = "s"
        ds["alpha"].attrs["units"] = "1"
        return ds

    @classmethod
    def from_xarray(cls, ds) -> SweepResult:
        """The inverse of `to_xarray`."""

        def array(name, *dims):
            return np.asarray(ds[name].transpose(*dims))

        return cls(
            alphas=np.asarray(ds["alpha"], dtype=float),
            ts=np.asarray(ds["t"], dtype=float),
            channels=tuple(str(c) for c in ds["channel"].values),
            labels=tuple(str(c) for c in ds["parameter"].values),
            lower=array("lower", "alpha", "t", "channel"),
            upper=array("upper", "alpha", "t", "channel"),
            influence=array("influence", "alpha", "parameter", "channel"),
            members=array("members", "member", "parameter"),
            n_evaluated=int(ds.attrs.get("n_evaluated", 0)),
            wall_time=float(ds.attrs.get("wall_time", 0.0)),
        )

    def save(self, path) -> Path:
        """Write the result to `.npz` (deterministic bytes; no pickle)."""
        return save_npz(
            path,
            alphas=self.alphas,
            ts=self.ts,
            channels=np.array(self.channels),
            labels=np.array(self.labels),
            lower=self.lower,
            upper=self.upper,
            influence=self.influence,
            members=self.members,
        )


def check_members(model: Hexapod, params: Sequence[FuzzyParameter], corners) -> None:
    """Every corner of the parameter box (rows of `corners`) gives a physically valid
    model (`_validation.check_model`: ΔC < C, A_1 < A_2, a positive stiffness, …);
    the constraints are linear in each parameter, so the corners stand for the box.
    Raises `InputError` naming the corner and the broken rule."""
    labels = [p.label for p in params]
    for row in np.asarray(corners, dtype=float):
        try:
            check.check_model(apply_parameters(model, params, jnp.asarray(row)), "model")
        except InputError as e:
            values = ", ".join(f"{lab} = {v:.6g}" for lab, v in zip(labels, row))
            raise InputError(
                f"the sweep's parameter ranges reach an invalid model at ({values}): {e}; "
                "narrow the ranges"
            ) from None


def fuzzy_sweep(
    model: Hexapod,
    excitation: Excitation,
    ts,
    params: Sequence[FuzzyParameter],
    alphas: Sequence[float] = (0.0, 0.5, 1.0),
    *,
    method: str = "transformation",
    channels: Sequence[str] = ("x", "y", "z", "psi", "theta", "phi"),
    output: Callable | None = None,
    reduction: AbstractModalReduction | None = None,
    **kwargs,
) -> SweepResult:
    """Propagate fuzzy parameters through the simulation (see module docstring).

    **Arguments:** `params`: `FuzzyParameter`s; `alphas`: membership levels in [0, 1];
    `method`: `"vertex"` or `"transformation"`; `output`/`channels`: a function of the
    `Trajectory` returning (n, k) and its channel names (default the pose `X`);
    `reduction`: on the adaptive path, which rod modes are simulated — default
    `BandReduction()`, the modes far above the band of `ts` condensed, chosen once for
    every member at the α = 0 box's corners (`SweepResult.rod_modes` says what and
    why); `FullModel()` keeps every mode. Other keyword arguments go to
    `evaluate_members` (`chunk`, `workdir`, `rtol`, `atol`, `path`, `progress`).
    """
    if method not in ("vertex", "transformation"):
        raise ValueError(f"method must be 'vertex' or 'transformation', got {method!r}")
    if isinstance(alphas, str):
        raise InputError(f"fuzzy_sweep: alphas = {alphas!r}: give levels such as (0, 0.5, 1)")
    alphas = np.asarray(sorted(check.array(alphas, "fuzzy_sweep: alphas").reshape(-1)))
    if alphas.size == 0 or alphas[0] < 0 or alphas[-1] > 1:
        raise ValueError(f"alpha levels must lie in [0, 1], got {alphas.tolist()}")
    if not params:
        raise ValueError("fuzzy_sweep: no fuzzy parameters given")
    n_out = np.asarray(ts).shape[0] * len(channels)
    check_sweep_size(params, alphas, method, n_out)
    start = time.perf_counter()
    per_level = _cut_points(params, alphas, method)
    corners = _cut_points(params, alphas, "vertex")
    check_members(model, params, corners[0])
    reduction = BandReduction() if reduction is None else reduction
    if not isinstance(reduction, AbstractModalReduction):
        raise InputError(
            f"fuzzy_sweep: reduction = {reduction!r}: give jaxhex.BandReduction() or "
            "jaxhex.FullModel()"
        )
    model, choice = sweep_rod_modes(
        model, params, corners[0], ts, reduction, kwargs.get("path", "auto")
    )
    if choice is not None and kwargs.get("progress"):
        print(f"rod modes: {choice.reason}", file=kwargs.get("stream") or sys.stderr, flush=True)
    members, inverse = np.unique(np.concatenate(per_level + corners), axis=0, return_inverse=True)
    outputs, computed = evaluate_members(
        model, excitation, ts, params, members, output=output, **kwargs
    )
    sizes = [len(p) for p in per_level + corners]
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    index = [inverse.reshape(-1)[offsets[i] : offsets[i + 1]] for i in range(len(sizes))]
    levels = len(alphas)
    lower = np.stack([outputs[index[j]].min(axis=0) for j in range(levels)])
    upper = np.stack([outputs[index[j]].max(axis=0) for j in range(levels)])
    influence = np.stack(
        [_influence(outputs[index[levels + j]], corners[j], len(params)) for j in range(levels)]
    )
    return SweepResult(
        alphas=alphas,
        ts=np.asarray(ts),
        channels=tuple(channels),
        labels=tuple(p.label for p in params),
        lower=lower,
        upper=upper,
        influence=influence,
        members=members,
        n_evaluated=computed,
        wall_time=time.perf_counter() - start,
        rod_modes=None if choice is None else choice.reason,
    )


def _influence(outputs, corners, m):
    # outputs (2^m', n, k) on the corner grid of one α-level (itertools.product order).
    shares = np.zeros((m, outputs.shape[-1]))
    if corners.shape[0] == 1:
        return shares
    for j in range(m):
        col = corners[:, j]
        lo, hi = col.min(), col.max()
        if hi == lo:
            continue
        low_rows = np.where(col == lo)[0]
        diffs = []
        for r in low_rows:
            target = corners[r].copy()
            target[j] = hi
            partner = np.where(np.all(corners == target, axis=1))[0][0]
            diffs.append(np.abs(outputs[partner] - outputs[r]))
        shares[j] = np.mean(diffs, axis=0).sum(axis=0)
    total = shares.sum(axis=0, keepdims=True)
    return np.where(total > 0, shares / np.where(total > 0, total, 1.0), 0.0)


@jit(quick=False)
@eqx.debug.assert_max_traces(max_traces=None)  # counts traces (tests read the count)
def _bound_values_and_grads(
    u, t_idx, sign, model, excitation, ts, params, lo, width, channel, rtol, atol
):
    """Signed output `±X[t, channel]` at the box point `lo + width·u` and its gradient in
    `u`, for each row of `u` (forward mode: few parameters, and no checkpointed reverse
    pass through the solver)."""

    def value(v, t_index, s):
        traj = simulate(
            apply_parameters(model, params, lo + width * v),
            excitation,
            ts,
            rtol=rtol,
            atol=atol,
            adjoint=diffrax.ForwardMode(),
        )
        return s * traj.X[t_index, channel]

    def value_and_grad(v, t_index, s):
        f, jvp = jax.linearize(lambda w: value(w, t_index, s), v)
        return f, jax.vmap(jvp)(jnp.eye(v.shape[0]))

    return jax.vmap(value_and_grad)(u, t_idx, sign)


def alpha_level_optimisation(
    model: Hexapod,
    excitation: Excitation,
    ts,
    params: Sequence[FuzzyParameter],
    alpha: float,
    times: Sequence[int],
    channel: int,
    *,
    starts=None,
    steps: int = 40,
    learning_rate: float = 0.05,
    rtol: float = 1e-8,
    atol: float = 1e-12,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The true bounds of one output over the α-cut box, by gradient.

    For each output time index in `times`, minimise and maximise `X[t, channel]` (or
    the sweep output) over the box with projected Adam in normalised coordinates,
    from each row of `starts` (parameter sets, default the cut's corners and centre);
    the best value ever visited is kept, so the result is never worse than the starts.

    Returns `(lower (T,), upper (T,), argmin (T, m), argmax (T, m))`.
    """
    los, his = zip(*(p.alpha_cut(alpha) for p in params))
    lo, hi = jnp.array([float(v) for v in los]), jnp.array([float(v) for v in his])
    width = jnp.where(hi > lo, hi - lo, 1.0)
    if starts is None:
        corners = _cut_points(params, [alpha], "vertex")[0]
        starts = np.concatenate([corners, 0.5 * (np.asarray(lo) + np.asarray(hi))[None]])
    u0 = (jnp.asarray(starts, dtype=float) - lo) / width
    ts = jnp.asarray(ts, dtype=float)
    times = np.asarray(times, dtype=int)

    def grad(u, t_idx, sign):
        return _bound_values_and_grads(
            u,
            t_idx,
            sign,
            model,
            excitation,
            ts,
            tuple(params),
            lo,
            width,
            jnp.asarray(channel),
            jnp.asarray(rtol, dtype=float),
            jnp.asarray(atol, dtype=float),
        )

    opt = optax.adam(learning_rate)
    n_s = u0.shape[0]
    # One batch: every (time, direction, start) combination.
    t_idx = jnp.asarray(np.repeat(times, 2 * n_s))
    sign = jnp.asarray(np.tile(np.repeat([-1.0, 1.0], n_s), times.size))  # −: minimise
    u = jnp.tile(u0, (2 * times.size, 1))
    state = opt.init(u)
    best = jnp.full(u.shape[0], -jnp.inf)
    best_u = u
    for _ in range(steps + 1):
        f, g = grad(u, t_idx, sign)
        better = f > best
        best = jnp.where(better, f, best)
        best_u = jnp.where(better[:, None], u, best_u)
        updates, state = opt.update(-g, state, u)  # Adam: invariant to the scale of g
        u = jnp.clip(optax.apply_updates(u, updates), 0.0, 1.0)
    best = np.asarray(best).reshape(times.size, 2, n_s)
    best_u = np.asarray(best_u).reshape(times.size, 2, n_s, -1)
    k_min, k_max = best[:, 0].argmax(axis=1), best[:, 1].argmax(axis=1)
    rows = np.arange(times.size)
    lower = -best[rows, 0, k_min]
    upper = best[rows, 1, k_max]
    to_x = np.asarray(lo) + np.asarray(width) * best_u
    return lower, upper, to_x[rows, 0, k_min], to_x[rows, 1, k_max]
