"""Batches split across devices and processes.

A sweep's members and an identification's starts are independent solves.
`batch_map(fn)` evaluates a batched function `fn(batch, *args)` (vectorised over the
leading axis of `batch`, e.g. a `jax.vmap`) with that axis split over a 1-D
`jax.sharding.Mesh` of every device in `jax.devices()` (axis `"batch"`). The batch is
padded with copies of its last row to a multiple of the device count; the padding is
stripped from the outputs.

Two ways to split, both compiled once for all devices:

- `partition="shard_map"` (sweeps): `jax.shard_map`, every device runs its own
  vectorised solver loop on its rows, with no communication until the gather. Each
  member's result is then bit-identical to a one-device run whose chunk is the
  per-device batch (XLA's code depends on the batch size, not on the other members).
- `partition="jit"` (multi-start Levenberg–Marquardt): the batch-sharded input handed
  to `jit`, which partitions the computation; the loops stay in lockstep through one
  all-reduce of the "all done?" flag per iteration. Used where `shard_map` does not
  trace: lineax's linear solves compare array structures that carry the manual mesh
  inside `shard_map`, and the comparison fails there (lineax 0.1.1, jax 0.10.2).

Several processes (hosts) join through JAX's multi-process runtime
(`jax.distributed.initialize`, before any computation); `jax.devices()` then lists the
devices of all processes. Every process runs the same program on the same batch,
materialises only its own devices' shards (`jax.make_array_from_callback`), and the
outputs are gathered (`process_allgather`; on CPU through JAX's default "gloo"
collectives) so that every process returns the whole result. With one device in one
process, `fn` is simply jitted (`_compile.jit`): the same computation as without this
module.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import equinox as eqx
import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ._compile import jit
from ._runtime import _backends_initialised

AXIS = "batch"
PARTITIONS = ("shard_map", "jit")


def process_index() -> int:
    """This process's index (0 when JAX runs in one process)."""
    return jax.process_index()


def is_main_process() -> bool:
    """True in process 0, the one that prints progress and writes files."""
    return jax.process_index() == 0


# Seconds a process other than 0 waits for the coordinator (process 0) to answer.
COORDINATOR_TIMEOUT = 120.0


def wait_for_coordinator(address: str, timeout: float) -> None:
    """Wait until a TCP connection to `address` (HOST:PORT, process 0's coordinator)
    succeeds, for at most `timeout` seconds; then `ValueError` saying so. JAX's own
    wait for an absent coordinator ends by aborting the process (a C++ fatal error, no
    message a user can act on), so the other processes check first."""
    import socket
    import time

    host, _, port = address.rpartition(":")
    deadline = time.monotonic() + timeout
    while True:
        try:
            with socket.create_connection((host.strip("[]"), int(port)), timeout=1.0):
                return
        except OSError as e:
            if time.monotonic() >= deadline:
                raise ValueError(
                    f"--coordinator {address}: no coordinator answered within {timeout:g} s "
                    f"({e.strerror or e}); start process 0 (it runs the coordinator) with the "
                    "same --coordinator, check the address and port, or raise "
                    "--coordinator-timeout"
                ) from None
            time.sleep(0.2)


def initialize(
    coordinator_address: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
    timeout: float = COORDINATOR_TIMEOUT,
) -> None:
    """Join JAX's multi-process runtime (`jax.distributed.initialize`).

    Settings left `None` are detected by JAX from the environment (SLURM, Open MPI;
    `JAX_COORDINATOR_ADDRESS` for the coordinator). Must run before any JAX computation.
    A process other than 0 waits at most `timeout` seconds (> 0) for the coordinator.
    Raises `ValueError` naming a bad setting, or when the runtime cannot be joined.
    """
    if not (isinstance(timeout, int | float) and 0 < timeout < float("inf")):
        raise ValueError(
            f"coordinator timeout must be a positive number of seconds, got {timeout!r}"
        )
    if num_processes is not None and num_processes < 1:
        raise ValueError(f"number of processes must be ≥ 1, got {num_processes}")
    if process_id is not None and not (
        0 <= process_id < (process_id + 1 if num_processes is None else num_processes)
    ):
        raise ValueError(f"process id must lie in 0…N−1 for N = {num_processes}, got {process_id}")
    if coordinator_address is not None and not coordinator_address.rpartition(":")[2].isdigit():
        raise ValueError(f"coordinator address must be HOST:PORT, got {coordinator_address!r}")
    # Wait for the coordinator only where joining can succeed: after JAX has started
    # its backend, jax.distributed.initialize refuses at once (and says why).
    if coordinator_address is not None and process_id not in (None, 0):
        if not _backends_initialised():
            wait_for_coordinator(coordinator_address, timeout)
    try:
        jax.distributed.initialize(
            coordinator_address,
            num_processes,
            process_id,
            initialization_timeout=max(1, int(math.ceil(timeout))),
        )
    except (RuntimeError, ValueError) as e:
        raise ValueError(
            f"cannot join the multi-process run (coordinator {coordinator_address!r}, "
            f"{num_processes!r} processes, process id {process_id!r}): {e}"
        ) from e


def batch_mesh(devices=None) -> Mesh:
    """A 1-D mesh with axis `"batch"` over `devices` (default: `jax.devices()`, every
    device of every process)."""
    devices = jax.devices() if devices is None else list(devices)
    return Mesh(np.asarray(devices), (AXIS,))


def broadcast_from_main(value) -> np.ndarray:
    """Process 0's `value` (a numeric array) on every process; the identity in one
    process. Every process must pass an array of the same shape and dtype."""
    if jax.process_count() == 1:
        return np.asarray(value)
    from jax.experimental import multihost_utils

    return np.asarray(multihost_utils.broadcast_one_to_all(np.asarray(value)))


def _shard_mapped(fn, mesh, batch, dynamic, static):
    def body(b, d):
        return fn(b, *eqx.combine(d, static))

    # No collectives inside, so nothing for check_vma to guard; it would trip over solver
    # loops that mix replicated constants into per-device carries.
    return jax.shard_map(
        body,
        mesh=mesh,
        in_specs=(PartitionSpec(AXIS), PartitionSpec()),
        out_specs=PartitionSpec(AXIS),
        check_vma=False,
    )(batch, dynamic)


def _global(x: np.ndarray, sharding: NamedSharding) -> jax.Array:
    # Every process holds the whole `x`; each materialises only its own devices' shards.
    return jax.make_array_from_callback(x.shape, sharding, lambda index: x[index])


class _BatchMap:
    def __init__(self, fn: Callable, partition: str, quick: bool):
        if partition not in PARTITIONS:
            raise ValueError(f"partition must be one of {PARTITIONS}, got {partition!r}")
        self.partition = partition
        self._jit = jit(fn, quick=quick)
        self._shard_map = jit(functools.partial(_shard_mapped, fn), quick=quick)

    def __call__(self, batch, *args):
        if jax.device_count() == 1:
            return self._jit(batch, *args)
        mesh = batch_mesh()
        batch = np.asarray(batch)
        n = batch.shape[0]
        padded = np.concatenate([batch, np.repeat(batch[-1:], -n % mesh.size, axis=0)])
        x = _global(padded, NamedSharding(mesh, PartitionSpec(AXIS)))
        dynamic, static = eqx.partition(args, eqx.is_array)
        replicated = NamedSharding(mesh, PartitionSpec())
        dynamic = jax.tree.map(lambda a: _global(np.asarray(a), replicated), dynamic)
        if self.partition == "shard_map":
            out = self._shard_map(mesh, x, dynamic, static)
        else:
            out = self._jit(x, *eqx.combine(dynamic, static))
        if jax.process_count() > 1:
            from jax.experimental import multihost_utils

            out = multihost_utils.process_allgather(out, tiled=True)
        return jax.tree.map(lambda a: np.asarray(a)[:n], out)


def batch_map(fn: Callable, partition: str = "shard_map", quick: bool = True) -> Callable:
    """`fn(batch, *args)`, vectorised over the leading axis of the array `batch`, as a
    jitted callable whose batch is split over all devices of all processes.

    `args` are replicated (their arrays traced, the rest static, as with
    `eqx.filter_jit`). `partition`: `"shard_map"` or `"jit"` (module docstring). On
    several devices the outputs are NumPy arrays, every process holding all rows; on one
    device the call is exactly `jit(fn, quick=quick)(batch, *args)` (`_compile.jit`;
    `quick=False` keeps XLA's default compiler options, for long-running batches).
    """
    return _BatchMap(fn, partition, quick)
