"""Sweep members: fuzzy parameters and the chunked, resumable evaluation of parameter sets.

`evaluate_members` simulates rows of parameter values with `jax.vmap` in chunks of fixed
size (one compile, bounded memory), each chunk split over all devices of all processes
(`_distributed`, docs/cluster.md). With a `workdir` every finished chunk is saved with
its checksum in a manifest, and an interrupted run resumes without recomputing or losing
finished chunks; a damaged chunk is recomputed.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .._base import _distributed
from .._base import _validation as check
from .._base._compile import jit
from .._base._errors import InputError
from .._data._io import atomic_path, immediate_writes, load_npz, save_npz
from .._physics._excitation import Excitation
from .._physics._fuzzy import TriangularFuzzyNumber
from .._physics._model import Hexapod
from .._physics._parameters import PARAMETER_NAMES, PARAMETERS, apply_parameters, checked_value
from .._solution._discrete import (
    check_linear,
    choose_path,
    compact_plan,
    input_plan,
    simulate_planned,
    split_decision,
)
from .._solution._simulate import SimulationError, simulate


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
        checked_value(name, left, f"fuzzy parameter {name}: left")
        checked_value(name, right, f"fuzzy parameter {name}: right")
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


def uniform_times(ts) -> bool:
    """Whether the times `ts` are equally spaced (to 1e-9 of their mean step), as the
    exact path needs."""
    steps = np.diff(np.asarray(ts))
    return steps.size > 0 and float(np.max(np.abs(steps - steps.mean()))) <= 1e-9 * steps.mean()


def _pose(trajectory):
    """The default sweep output: the platform pose `X` (n, 6)."""
    return trajectory.X


@eqx.debug.assert_max_traces(max_traces=None)  # counts traces (tests read the count)
def _member_outputs(
    values, model, excitation, ts, params, output, rtol, atol, max_steps, path, plan, channels
):
    if path not in ("exact", "adaptive"):
        raise ValueError(f"_member_outputs: path must be 'exact' or 'adaptive', got {path!r}")
    if path == "exact":  # the linear model's exact sample-rate discretisation

        def exact(v):
            member = apply_parameters(model, params, v)
            traj = simulate_planned(member, excitation, ts, plan, channels, throw=False)
            return output(traj), traj.ok

        # One member at a time: XLA:CPU's batched 72×72 products and exponentials cost
        # about twice as much per member as unbatched ones (measured).
        return jax.lax.map(exact, values)

    def adaptive(v):
        member = apply_parameters(model, params, v)
        traj = simulate(
            member, excitation, ts, rtol=rtol, atol=atol, max_steps=max_steps, throw=False
        )
        return output(traj), traj.ok

    return jax.vmap(adaptive)(values)


_plan = jit(input_plan)


_members_batched = _distributed.batch_map(_member_outputs, quick=False)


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
    # A workdir's files are the resume state: written at once even inside a command's
    # output transaction, so that an interrupted sweep keeps its finished chunks.
    with immediate_writes(), atomic_path(path) as tmp:
        tmp.write_text(json.dumps({**info, "sha256": dict(sorted(sums.items()))}, indent=1))


def _exact_plan(model, excitation, ts):
    """The exact path's input plan of `excitation` at `ts` and its input channels,
    `(plan, channels)`; `ValueError` when `model` is not linear."""
    # The excitation's inputs and kink pieces do not depend on the members: computed
    # once, without the kinks and input channels that contribute exactly zero.
    check_linear(model, "the exact path")
    split = split_decision(excitation, ts) is not False  # no split on the sample grid
    return compact_plan(_plan(excitation, ts, smooth_knots=split))


def _workdir(workdir: str | os.PathLike) -> Path:
    """The workdir as a `Path`, created if missing; `InputError` for a file there."""
    directory = Path(workdir)
    if directory.exists() and not directory.is_dir():
        raise InputError(
            f"workdir {directory}: is a file, not a directory; give a directory (it is "
            "created if missing)"
        )
    directory.mkdir(parents=True, exist_ok=True)
    return directory


def _resume_manifest(directory: Path, digest: str, n_members, chunk, n_chunks, main: bool):
    """The checksums of the chunks a workdir holds for the sweep `digest` (none in a new
    one) and the sweep's manifest entries: `(sums, info)`. Process 0 (`main`) writes a
    new workdir's manifest; `ValueError` for a workdir of another sweep."""
    sums = {}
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
    return sums, info


def _saved_chunks(directory: Path | None, sums: dict, n_chunks: int, main: bool, stream):
    """Which chunks are saved in `directory` with the checksum `sums` records (bool,
    `(n_chunks,)`), as process 0 sees them; none without a workdir. Process 0 prints
    why it recomputes a chunk file it finds."""
    # Process 0 decides which chunks are done, so every process takes the same branches
    # (a workdir on several hosts must be a shared filesystem). A chunk counts only if
    # its bytes have the checksum the manifest recorded when it was written.
    saved = np.zeros(n_chunks, dtype=bool)
    if directory is not None:
        for i in range(n_chunks):
            chunk_file = directory / f"chunk_{i:05d}.npz"
            if not chunk_file.exists():
                continue
            recorded = sums.get(chunk_file.name)
            saved[i] = recorded is not None and _file_sha256(chunk_file) == recorded
            if not saved[i] and main:
                why = (
                    "is not recorded in the manifest (the run stopped before recording it)"
                    if recorded is None
                    else "does not match its checksum in the manifest (truncated, corrupt "
                    "or copied from another chunk)"
                )
                print(f"  {chunk_file}: {why}; recomputing it", file=stream, flush=True)
        saved = _distributed.broadcast_from_main(saved.astype(np.int32)).astype(bool)
    return saved


def _load_saved_chunk(chunk_file: Path) -> np.ndarray:
    """The outputs process 0 saved in `chunk_file`; `FileNotFoundError` where this
    process cannot see it."""
    if not chunk_file.exists():
        raise FileNotFoundError(
            f"process {_distributed.process_index()} cannot see {chunk_file}, which "
            "process 0 saved: the workdir of a multi-process sweep must be on a "
            "filesystem shared by all processes"
        )
    return load_npz(chunk_file)["outputs"]


def _compute_chunk(batched, rows, chunk: int, first: int, params) -> np.ndarray:
    """The outputs of the members `rows` (member `first` on), padded to `chunk` rows
    by repeating the last for the compiled `batched`; `SimulationError` naming the
    first member whose solve failed."""
    padded = np.concatenate([rows, np.repeat(rows[-1:], chunk - rows.shape[0], axis=0)])
    out, ok = batched(jnp.asarray(padded))
    out = np.asarray(out)[: rows.shape[0]]
    ok = np.asarray(ok)[: rows.shape[0]]
    if not ok.all():
        bad = int(np.argmin(ok))
        labels = [p.label for p in params]
        raise SimulationError(
            f"sweep member {first + bad} failed to solve (max_steps or non-finite): "
            f"{dict(zip(labels, rows[bad].tolist()))}; check that range, or loosen "
            "rtol/atol"
        )
    return out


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
    progress: bool = False,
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
    if path == "exact" and not uniform_times(ts):
        path = "adaptive"
    chunk = max(1, min(int(chunk), n_members))
    n_chunks = -(-n_members // chunk)
    plan, channels = _exact_plan(model, excitation, ts) if path == "exact" else (None, None)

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
            plan,
            channels,
        )

    main = _distributed.is_main_process()  # only process 0 writes files and prints
    progress = progress and main

    directory, sums, info = None, {}, None
    if workdir is not None:
        directory = _workdir(workdir)
        output_name = f"{getattr(output or _pose, '__name__', 'output')}:{path}"
        digest = _spec_hash(model, excitation, ts, params, members, chunk, rtol, atol, output_name)
        sums, info = _resume_manifest(directory, digest, n_members, chunk, n_chunks, main)
    saved = _saved_chunks(directory, sums, n_chunks, main, stream)
    results, computed, times = [], 0, []
    to_compute = int((~saved).sum())
    for i in range(n_chunks):
        rows = members[i * chunk : (i + 1) * chunk]
        chunk_file = None if directory is None else directory / f"chunk_{i:05d}.npz"
        if saved[i]:
            results.append(_load_saved_chunk(chunk_file))
            continue
        if progress and not times:
            print(
                f"  compiling the vmapped simulation of {chunk} members (first chunk)…",
                file=stream,
                flush=True,
            )
        start = time.perf_counter()
        out = _compute_chunk(batched, rows, chunk, i * chunk, params)
        if chunk_file is not None and main:
            with immediate_writes():  # resume state (see _write_manifest)
                save_npz(chunk_file, outputs=out)
            sums[chunk_file.name] = _file_sha256(chunk_file)
            _write_manifest(directory / "manifest.json", info, sums)
        results.append(out)
        computed += rows.shape[0]
        times.append(time.perf_counter() - start)
        if progress:
            left = to_compute - len(times)
            _progress(i, n_chunks, rows.shape[0], times[-1], left, times, stream)
    return np.concatenate(results, axis=0), computed
