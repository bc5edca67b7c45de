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

import hashlib
import itertools
import json
import os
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
from jaxtyping import Array

from . import _distributed
from . import _validation as check
from ._discrete import choose_path, simulate_linear
from ._errors import InputError
from ._excitation import Excitation
from ._fuzzy import TriangularFuzzyNumber
from ._io import atomic_path, load_npz, save_npz
from ._model import Hexapod
from ._parameters import PARAMETER_NAMES, PARAMETERS, apply_parameters
from ._simulate import SimulationError, simulate


class FuzzyParameter(eqx.Module):
    """A model parameter that is a triangular fuzzy number.

    **Arguments:**

    - `name`: one of `PARAMETER_NAMES` (`C`, `C_m`, `C_a`, `dC_m`, `dC_a`, `A_1`, `A_2`,
      `spread`, `xi`, `c_h`, `h_h`, `b_r`, `m_j`, `mass`).
    - `left`, `peak`, `right`: the triangle `tri(left, peak, right)`, in the parameter's
      units (`left < right`).
    - `rods`: rods it applies to (1…6); `None` (default) shares it over all rods.
    """

    name: str = eqx.field(static=True)
    number: TriangularFuzzyNumber
    rods: tuple[int, ...] | None = eqx.field(static=True, default=None)

    def __init__(self, name, left, peak, right, rods=None):
        if name not in PARAMETERS:
            raise ValueError(f"unknown fuzzy parameter {name!r}; choose from {PARAMETER_NAMES}")
        for key, value in (("left", left), ("peak", peak), ("right", right)):
            check.real(value, f"fuzzy parameter {name}: {key}")
        if not float(left) < float(right):
            raise ValueError(f"fuzzy parameter {name}: need left < right, got ({left}, {right})")
        # the whole support lies in the parameter's domain (C > 0, ξ in [0, 1), …)
        check.parameter(name, left, f"fuzzy parameter {name}: left")
        check.parameter(name, right, f"fuzzy parameter {name}: right")
        if rods is not None:
            rods = tuple(int(r) for r in rods)
            if not rods or any(not 1 <= r <= 6 for r in rods) or len(set(rods)) != len(rods):
                raise ValueError(f"fuzzy parameter {name}: rods must be distinct 1…6, got {rods}")
        self.name = name
        self.number = TriangularFuzzyNumber(left, peak, right)  # checks left ≤ peak ≤ right
        self.rods = rods

    @property
    def label(self) -> str:
        return self.name if self.rods is None else f"{self.name}@{'/'.join(map(str, self.rods))}"

    def alpha_cut(self, alpha) -> tuple[Array, Array]:
        """The α-cut `[lo, hi]` of the parameter."""
        return self.number.alpha_cut(alpha)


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


class SweepResult(eqx.Module):
    """Envelopes of a fuzzy sweep.

    - `alphas` (L,), `ts` (n,), `channels`: output names.
    - `lower`, `upper` (L, n, k): response envelope per α-level, time and channel.
    - `influence` (L, m, k): Hanss-style influence shares of each parameter (sum to 1
      over parameters): the mean |change of the output| when the parameter goes from
      the lower to the upper end of its α-cut with the others at corners, summed over
      time, normalised.
    - `members` (M, m): the distinct parameter sets simulated; `n_evaluated`: members
      computed in this call (the rest were loaded from saved chunks).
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


def _spec_hash(model, excitation, ts, params, members, chunk, rtol, atol, output_name):
    h = hashlib.sha256()
    for tree in (model, excitation):
        leaves, treedef = jax.tree_util.tree_flatten(eqx.filter(tree, eqx.is_array))
        h.update(str(treedef).encode())
        for leaf in leaves:
            h.update(np.asarray(leaf).tobytes())
    for p in params:
        n = p.number
        h.update(f"{p.label}:{float(n.left)!r}:{float(n.peak)!r}:{float(n.right)!r}".encode())
    for arr in (np.asarray(ts), members):
        h.update(np.ascontiguousarray(arr).tobytes())
    h.update(f"{chunk}:{float(rtol)!r}:{float(atol)!r}:{output_name}".encode())
    return h.hexdigest()


def _progress(i, n, members, seconds, remaining, times, stream):
    """One line per finished chunk: the chunk's members, time and rate, and the time
    left for the `remaining` chunks still to compute, estimated from the chunks after
    the first (which includes the compilation) once there are any."""
    width = 24
    done = int(width * (i + 1) / n)
    bar = "#" * done + "-" * (width - done)
    rate = members / seconds if seconds > 0 else float("inf")
    if not remaining:
        eta = "done"
    elif len(times) > 1:
        eta = f"ETA {remaining * float(np.mean(times[1:])):.0f} s"
    else:
        eta = f"ETA ≤ {remaining * times[0]:.0f} s (this chunk included compiling)"
    print(
        f"  chunk {i + 1}/{n} [{bar}] {members} members in {seconds:.2f} s "
        f"({rate:.1f} members/s); {eta}",
        file=stream,
        flush=True,
    )


def _uniform(ts) -> bool:
    steps = np.diff(np.asarray(ts))
    return steps.size > 0 and float(np.max(np.abs(steps - steps.mean()))) <= 1e-9 * steps.mean()


def _pose(trajectory):
    """The default sweep output: the platform pose `X` (n, 6)."""
    return trajectory.X


@eqx.debug.assert_max_traces(max_traces=None)  # counts traces (tests read the count)
def _member_outputs(values, model, excitation, ts, params, output, rtol, atol, max_steps, path):
    def one(v):
        member = apply_parameters(model, params, v)
        if path == "exact":  # the linear model's exact sample-rate discretisation
            traj = simulate_linear(member, excitation, ts, throw=False)
        else:
            traj = simulate(
                member, excitation, ts, rtol=rtol, atol=atol, max_steps=max_steps, throw=False
            )
        return output(traj), traj.ok

    return jax.vmap(one)(values)


_members_batched = _distributed.batch_map(_member_outputs)


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _read_manifest(path: Path) -> dict:
    """A workdir's manifest: `spec` (the sweep's hash) and `sha256` (chunk file →
    checksum of its bytes). A file that is not such JSON is an `InputError`."""
    fix = f"delete {path.parent} (or give another --workdir) to start the sweep afresh"
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        reason = getattr(e, "strerror", None) or str(e)[:200]
        raise InputError(f"{path}: corrupt sweep manifest ({reason}); {fix}") from None
    sums = data.get("sha256", {}) if isinstance(data, dict) else None
    if (
        not isinstance(data, dict)
        or not isinstance(data.get("spec"), str)
        or not isinstance(sums, dict)
        or not all(isinstance(k, str) and isinstance(v, str) for k, v in sums.items())
    ):
        raise InputError(
            f"{path}: corrupt sweep manifest (not an object with 'spec' and 'sha256'); {fix}"
        )
    return data


def _write_manifest(path: Path, info: dict, sums: dict) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps({**info, "sha256": dict(sorted(sums.items()))}, indent=1))


def evaluate_members(
    model: Hexapod,
    excitation: Excitation,
    ts,
    params: Sequence[FuzzyParameter],
    members,
    *,
    output: Callable | None = None,
    chunk: int = 64,
    workdir: str | os.PathLike | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-12,
    max_steps: int = 200_000,
    path: str = "auto",
    progress: bool = True,
    stream=None,
) -> tuple[np.ndarray, int]:
    """Simulate every parameter set in `members` (M, m) in vmapped chunks.

    `path`: `"auto"` (default) simulates a linear model (linear rods, small angles, a
    modal rod variant) on uniformly spaced `ts` by its exact sample-rate discretisation
    (`simulate_linear`), anything else with the adaptive solver (`"adaptive"` forces it,
    `"exact"` requires the linear one); `rtol`, `atol`, `max_steps` are the adaptive
    solver's.

    `output(trajectory) -> (n, k)` selects the channels (default: the pose `X`); pass a
    module-level function, not a new lambda per call, to reuse the compiled solve.
    Returns `(outputs (M, n, k), number computed now)`. A member whose solve fails
    raises `SimulationError`-style `RuntimeError` naming its parameter values. With
    `workdir`, finished chunks are saved there and reused by a later call with the same
    specification (a different specification in the same workdir is an error).

    Each chunk's members are split over `jax.devices()`, every device of every process
    (docs/cluster.md); every process returns all outputs. In a multi-process run only
    process 0 prints and writes to `workdir`, which must be readable by all processes.
    """
    stream = sys.stderr if stream is None else stream  # resolved now: it may be redirected
    members = np.asarray(members, dtype=float)
    ts = jnp.asarray(ts, dtype=float)
    n_members = members.shape[0]
    path = choose_path(path, model)
    if path == "exact" and not _uniform(ts):
        path = "adaptive"
    chunk = max(1, min(int(chunk), n_members))
    n_chunks = -(-n_members // chunk)

    # Members split over all devices (and processes); one device: a plain jitted vmap.
    # Module-level and cached by shape: a second sweep of the same structure reuses it.
    def batched(values):
        return _members_batched(
            values,
            model,
            excitation,
            ts,
            tuple(params),
            _pose if output is None else output,
            jnp.asarray(rtol, dtype=float),
            jnp.asarray(atol, dtype=float),
            int(max_steps),
            path,
        )

    main = _distributed.is_main_process()  # only process 0 writes files and prints
    progress = progress and main

    directory, sums = None, {}
    if workdir is not None:
        directory = Path(workdir)
        if directory.exists() and not directory.is_dir():
            raise InputError(
                f"workdir {directory}: is a file, not a directory; give a directory (it is "
                "created if missing)"
            )
        directory.mkdir(parents=True, exist_ok=True)
        digest = _spec_hash(
            model,
            excitation,
            ts,
            params,
            members,
            chunk,
            rtol,
            atol,
            f"{getattr(output or _pose, '__name__', 'output')}:{path}",
        )
        manifest = directory / "manifest.json"
        if manifest.exists():
            old = _read_manifest(manifest)
            if old.get("spec") != digest:
                raise ValueError(
                    f"{directory} holds chunks of a different sweep (spec hash "
                    f"{str(old.get('spec', '?'))[:12]} ≠ {digest[:12]}); use another --workdir"
                )
            sums = dict(old.get("sha256", {}))
        info = {"spec": digest, "members": n_members, "chunk": chunk, "chunks": n_chunks}
        if main and not manifest.exists():
            _write_manifest(manifest, info, sums)

    # Process 0 decides which chunks are done, so every process takes the same branches
    # (a workdir on several hosts must be a shared filesystem). A chunk counts only if
    # its bytes have the checksum the manifest recorded when it was written.
    saved = np.zeros(n_chunks, dtype=bool)
    if directory is not None:
        for i in range(n_chunks):
            path = directory / f"chunk_{i:05d}.npz"
            if not path.exists():
                continue
            recorded = sums.get(path.name)
            saved[i] = recorded is not None and _file_sha256(path) == recorded
            if not saved[i] and main:
                why = (
                    "is not recorded in the manifest (the run stopped before recording it)"
                    if recorded is None
                    else "does not match its checksum in the manifest (truncated, corrupt "
                    "or copied from another chunk)"
                )
                print(f"  {path}: {why}; recomputing it", file=stream, flush=True)
        saved = _distributed.broadcast_from_main(saved.astype(np.int32)).astype(bool)
    results, computed, times = [], 0, []
    to_compute = int((~saved).sum())
    for i in range(n_chunks):
        rows = members[i * chunk : (i + 1) * chunk]
        path = None if directory is None else directory / f"chunk_{i:05d}.npz"
        if saved[i]:
            if not path.exists():
                raise FileNotFoundError(
                    f"process {_distributed.process_index()} cannot see {path}, which "
                    "process 0 saved: the workdir of a multi-process sweep must be on a "
                    "filesystem shared by all processes"
                )
            results.append(load_npz(path)["outputs"])
            continue
        if progress and not times:
            print(
                f"  compiling the vmapped simulation of {chunk} members (first chunk)…",
                file=stream,
                flush=True,
            )
        start = time.perf_counter()
        padded = np.concatenate([rows, np.repeat(rows[-1:], chunk - rows.shape[0], axis=0)])
        out, ok = batched(jnp.asarray(padded))
        out = np.asarray(out)[: rows.shape[0]]
        ok = np.asarray(ok)[: rows.shape[0]]
        if not ok.all():
            bad = int(np.argmin(ok))
            labels = [p.label for p in params]
            raise SimulationError(
                f"sweep member {i * chunk + bad} failed to solve (max_steps or non-finite): "
                f"{dict(zip(labels, rows[bad].tolist()))}; check that range, or loosen "
                "rtol/atol"
            )
        if path is not None and main:
            save_npz(path, outputs=out)
            sums[path.name] = _file_sha256(path)
            _write_manifest(directory / "manifest.json", info, sums)
        results.append(out)
        computed += rows.shape[0]
        times.append(time.perf_counter() - start)
        if progress:
            left = to_compute - len(times)
            _progress(i, n_chunks, rows.shape[0], times[-1], left, times, stream)
    return np.concatenate(results, axis=0), computed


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
    **kwargs,
) -> SweepResult:
    """Propagate fuzzy parameters through the simulation (see module docstring).

    **Arguments:** `params`: `FuzzyParameter`s; `alphas`: membership levels in [0, 1];
    `method`: `"vertex"` or `"transformation"`; `output`/`channels`: a function of the
    `Trajectory` returning (n, k) and its channel names (default the pose `X`); other
    keyword arguments go to `evaluate_members` (`chunk`, `workdir`, `rtol`, `atol`,
    `progress`).
    """
    if method not in ("vertex", "transformation"):
        raise ValueError(f"method must be 'vertex' or 'transformation', got {method!r}")
    alphas = np.asarray(sorted(float(a) for a in alphas))
    if alphas.size == 0 or alphas[0] < 0 or alphas[-1] > 1:
        raise ValueError(f"alpha levels must lie in [0, 1], got {alphas.tolist()}")
    if not params:
        raise ValueError("fuzzy_sweep: no fuzzy parameters given")
    start = time.perf_counter()
    per_level = _cut_points(params, alphas, method)
    corners = _cut_points(params, alphas, "vertex")
    check_members(model, params, corners[0])
    members, inverse = np.unique(np.concatenate(per_level + corners), axis=0, return_inverse=True)
    n_out = np.asarray(ts).shape[0] * len(channels)
    check.check_memory(3 * 8 * members.shape[0] * n_out, f"{members.shape[0]} sweep members")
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


@eqx.filter_jit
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
