"""Sweeps and multi-start fits split over devices and processes give the one-device
result: bit for bit against a one-device run whose chunk is the per-device batch.

The device count is fixed when JAX starts, so every multi-device run is a subprocess
(tests/_distributed_worker.py) with XLA_FLAGS set, or two subprocesses joined through
`jax.distributed.initialize` on 127.0.0.1.
"""

import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import jaxhex
from jaxhex.cli import main
from tests import _distributed_worker as worker

HERE = Path(__file__).resolve().parent

TIMEOUT = 420  # s per subprocess: a safety net on a loaded machine, not the expected time


def _env(devices: int, **extra) -> dict:
    env = dict(os.environ)
    env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
    env["PYTHONPATH"] = os.pathsep.join([str(HERE.parent), env.get("PYTHONPATH", "")])
    env.update(extra)
    return env


def _start(args, env):
    return subprocess.Popen(
        [sys.executable, "-m", "tests._distributed_worker", *args],
        cwd=HERE.parent,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _finish(procs):
    """Wait for every worker; on a failure or a timeout, kill the rest and fail with
    each one's stderr."""
    logs, failed = [], False
    for i, p in enumerate(procs):
        try:
            out, err = p.communicate(timeout=TIMEOUT)
        except subprocess.TimeoutExpired:
            for q in procs:
                q.kill()
            out, err = p.communicate()
            err += f"\n[timed out after {TIMEOUT} s]"
        failed |= p.returncode != 0
        logs.append(f"--- worker {i} (exit {p.returncode}) stderr:\n{err[-4000:]}")
        print(f"worker {i}: {err.strip().splitlines()[-1] if err.strip() else ''}")
    assert not failed, "a distributed worker failed:\n" + "\n".join(logs)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def single(prototype):
    """The one-device results: chunk 2 (the per-device batch of chunk 4 on two devices),
    chunk 4, and the toy multi-start fit."""
    exc, params = worker.sweep_setup()
    ts, members = worker.TS, worker.MEMBERS

    class Lazy(dict):  # each reference costs a compile: computed when first asked for
        def __missing__(self, key):
            if key == "toy":
                self[key] = worker.solve_toy()
            else:
                chunk = int(key.removeprefix("chunk"))
                self[key] = jaxhex.evaluate_members(
                    prototype, exc, ts, params, members, chunk=chunk, progress=False
                )[0]
            return self[key]

    return Lazy()


def _check(result, single, same_chunk=False):
    outputs = result["outputs"]
    assert outputs.shape == single["chunk2"].shape == (5, 21, 6)
    assert np.array_equal(outputs, single["chunk2"]), (
        "sharded sweep differs from the one-device run with the per-device batch by "
        f"{np.max(np.abs(outputs - single['chunk2'])):.3e} m"
    )
    if same_chunk:  # XLA's code for another batch size rounds differently
        scale = np.max(np.abs(single["chunk4"]))
        rel = np.max(np.abs(outputs - single["chunk4"])) / scale
        print(f"sharded vs one device at the same chunk: max |Δ| / max |x| = {rel:.2e}")
        assert rel <= 1e-12
    for key, ref in single["toy"].items():
        assert np.array_equal(result[f"toy_{key}"], ref), f"multi-start {key} differs"
    assert single["toy"]["ok"].all()  # the toy fit converged from every start
    # The least-squares optimum; with σ = 0.1 µm the statistical stopping rule (≪ 0.1
    # standard error) fixes it to better than 1e-8.
    np.testing.assert_allclose(single["toy"]["values"], [[2.00744159, 3.00441877]] * 5, rtol=1e-8)


@pytest.fixture
def two_devices(tmp_path):
    """The worker on two CPU devices, started before `single` so that they overlap."""
    return [_start([str(tmp_path)], _env(2))]


@pytest.fixture
def two_processes(tmp_path):
    """Two one-device workers joined on 127.0.0.1, started before `single`."""
    port = _free_port()
    # Bind the coordinator to loopback only (JAX's default listens on every interface).
    env = _env(1, JAX_COORDINATOR_BIND_ADDRESS=f"127.0.0.1:{port}")
    dist = ["--coordinator", f"127.0.0.1:{port}", "--num-processes", "2"]
    args = [str(tmp_path), *dist, "--cli", "--resume", "--process-id"]
    return [_start([*args, str(i)], env) for i in range(2)]


@pytest.mark.slow
def test_two_devices_match_one(tmp_path, two_devices, single):
    _finish(two_devices)
    result = jaxhex.load_npz(tmp_path / "result_0.npz")
    assert result["devices"].item() == 2 and result["processes"].item() == 1
    assert result["computed"].item() == 5
    _check(result, single)


@pytest.mark.slow
def test_two_processes_gather_the_single_process_result(tmp_path, two_processes, single):
    # Meanwhile the one-process CLI reference (chunk 2 = the per-device batch).
    ref = tmp_path / "cli_reference.npz"
    assert main([*worker.CLI_SWEEP, "--chunk", "2", "--out", str(ref)]) == 0
    _finish(two_processes)

    results = [jaxhex.load_npz(tmp_path / f"result_{i}.npz") for i in range(2)]
    for r in results:
        assert r["devices"].item() == 2 and r["local_devices"].item() == 1
        assert r["processes"].item() == 2
        assert r["computed"].item() == 5
        _check(r, single, same_chunk=True)
        # The rerun after process 0 dropped the last chunk recomputed exactly its member.
        assert r["recomputed"].item() == 1
        assert np.array_equal(r["resumed"], r["outputs"])
    # Only process 0 wrote files: its CLI output (bytes equal to the one-process run, in
    # the run and in the rerun from the workdir), and the chunks.
    assert not (tmp_path / "cli_1.npz").exists() and not (tmp_path / "cli_rerun_1.npz").exists()
    assert (tmp_path / "cli_0.npz").read_bytes() == ref.read_bytes()
    assert (tmp_path / "cli_rerun_0.npz").read_bytes() == ref.read_bytes()
    assert sorted(p.name for p in (tmp_path / "work").iterdir()) == [
        "chunk_00000.npz",
        "chunk_00001.npz",
        "manifest.json",
    ]


def test_cli_rejects_bad_distributed_settings(tmp_path, capsys):
    import jax

    jax.devices()  # JAX has started here, so joining a run must fail (and not wait)
    out = tmp_path / "s.npz"
    base = [*worker.CLI_SWEEP, "--out", str(out)]
    cases = [
        (["--coordinator", "127.0.0.1", "--num-processes", "2", "--process-id", "0"], "HOST:PORT"),
        (["--num-processes", "2", "--process-id", "2"], "process id must lie in 0…N−1"),
        (["--num-processes", "0"], "number of processes must be ≥ 1"),
        (
            ["--coordinator", "127.0.0.1:1", "--num-processes", "2", "--process-id", "1"],
            "cannot join the multi-process run",
        ),
    ]
    for flags, message in cases:
        assert main([*base, *flags]) == 2
        assert message in capsys.readouterr().err
    assert not out.exists()


def test_an_absent_coordinator_is_waited_for_with_a_deadline():
    """A process other than 0 waits for the coordinator's port at most the timeout,
    then says so (JAX's own wait ends in a C++ abort), and returns once it listens."""
    import time

    from jaxhex._base._distributed import wait_for_coordinator

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    start = time.perf_counter()
    with pytest.raises(ValueError, match=f"--coordinator 127.0.0.1:{port}: no coordinator"):
        wait_for_coordinator(f"127.0.0.1:{port}", 0.5)
    assert 0.5 <= time.perf_counter() - start < 5
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        wait_for_coordinator(f"127.0.0.1:{server.getsockname()[1]}", 0.5)
