"""The process-wide JAX settings of `jaxhex._base._runtime`: the CPU worker count on the jaxlib
releases whose batched LAPACK calls can hang side by side."""

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import jaxlib
import pytest

from jaxhex._base import _runtime

# Two batched factorisations with no data dependence between them: XLA runs them side
# by side, and on an affected jaxlib with two CPU workers each one blocks its worker
# waiting for chunks that the other blocked worker would have to run.
_SIDE_BY_SIDE = textwrap.dedent(
    """
    import os, sys
    import jaxhex
    import jax, jax.numpy as jnp

    @jax.jit
    def f(a, b):
        q, r = jnp.linalg.qr(a)
        s = jnp.linalg.svd(b, compute_uv=False)
        return q.sum() + r.sum() + s.sum()

    a = jax.random.normal(jax.random.PRNGKey(0), (16, 3000, 3))
    for i in range(40):
        f(a + i, a - i).block_until_ready()
    print("PJRT_NPROC", os.environ.get("PJRT_NPROC"))
    """
)


def _env_without_setting():
    env = dict(os.environ)
    env.pop("PJRT_NPROC", None)  # this process set it when it imported jaxhex
    return env


def test_the_affected_releases():
    assert _runtime.version_tuple("0.10.2") == (0, 10, 2)
    assert _runtime.version_tuple("0.11.0.dev20260701") == (0, 11, 0)
    assert _runtime.version_tuple("1.0") == (1, 0, 0)
    for v in ("0.10.0", "0.10.2", "0.11.0", "0.11.0rc1"):
        assert _runtime.batched_lapack_can_deadlock(v), v
    for v in ("0.9.2", "0.4.38", "0.11.1", "0.12.0", "1.0.0"):
        assert not _runtime.batched_lapack_can_deadlock(v), v


def test_the_setting_respects_the_environment_and_the_release(monkeypatch):
    monkeypatch.setattr(_runtime, "_backends_initialised", lambda: False)
    env = {}
    assert _runtime.configure_cpu_threads(env, version="0.10.2") == "1"
    assert env == {"PJRT_NPROC": "1"}
    env = {"PJRT_NPROC": "4"}
    assert _runtime.configure_cpu_threads(env, version="0.10.2") is None
    assert env == {"PJRT_NPROC": "4"}
    env = {}
    assert _runtime.configure_cpu_threads(env, version="0.9.2") is None
    assert env == {}


def test_a_running_backend_is_reported_not_silently_left(monkeypatch):
    monkeypatch.setattr(_runtime, "_backends_initialised", lambda: True)
    env = {}
    with pytest.warns(RuntimeWarning, match="PJRT_NPROC=1"):
        assert _runtime.configure_cpu_threads(env, version="0.10.2") is None
    assert env == {}


def test_side_by_side_batched_factorisations_finish():
    """On jaxlib 0.10.2 without the setting this program hangs at its first call (all
    threads waiting, no CPU used); the timeout makes that a failure, not a hung run."""
    res = subprocess.run(
        [sys.executable, "-c", _SIDE_BY_SIDE],
        env=_env_without_setting(),
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    expected = "1" if _runtime.batched_lapack_can_deadlock(jaxlib.__version__) else "None"
    assert f"PJRT_NPROC {expected}" in res.stdout


def test_the_early_interrupt_handler_is_only_the_commands():
    previous = signal.getsignal(signal.SIGINT)
    try:
        others = (["/usr/bin/python"], ["script.py", "simulate"], ["jaxhex.py", "simulate"], [])
        for argv in others:
            assert not _runtime.command_line_interrupts(argv)
            assert signal.getsignal(signal.SIGINT) is previous
        assert _runtime.command_line_interrupts(["/venv/bin/jaxhex", "simulate", "--out", "a"])
        assert signal.getsignal(signal.SIGINT) is not previous
    finally:
        signal.signal(signal.SIGINT, previous)


# The command line's persistent compilation cache: where it lives, how it is turned off,
# and that a second run loads what the first stored.

_ROOT = Path(__file__).resolve().parents[1]


def test_off_by_flag_or_environment(tmp_path):
    env = {_runtime.CACHE_DIR: str(tmp_path / "c")}
    assert _runtime.enable_compilation_cache(True, environ=env) is None
    assert (
        _runtime.enable_compilation_cache(False, environ={**env, _runtime.CACHE_OFF: "1"}) is None
    )
    assert not (tmp_path / "c").exists()  # nothing created when off
    # JAX's own variable wins: its settings stand.
    own = {"JAX_COMPILATION_CACHE_DIR": str(tmp_path / "jax")}
    assert _runtime.enable_compilation_cache(False, environ=own) == str(tmp_path / "jax")


def test_user_cache_dir_follows_xdg(tmp_path):
    import jax

    if sys.platform in ("darwin", "win32"):
        pytest.skip("XDG_CACHE_HOME is the Linux convention")
    path = _runtime.user_cache_dir({"XDG_CACHE_HOME": str(tmp_path)})
    assert path == os.path.join(str(tmp_path), "jaxhex", f"jax-{jax.__version__}")


def _modes(cache: Path, out: Path, *flags):
    env = {k: v for k, v in os.environ.items() if k != _runtime.CACHE_OFF}
    env[_runtime.CACHE_DIR] = str(cache)
    # Every program stored: whether one compiles in more than the default 0.5 s depends
    # on the machine's speed and load, and the mechanism is what is tested here.
    env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    return subprocess.run(
        [sys.executable, "-m", "jaxhex", "modes", "--out", str(out), *flags],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
        cwd=_ROOT,
    )


@pytest.mark.slow
def test_second_run_loads_the_stored_programs(tmp_path):
    cache = tmp_path / "cache"
    first = _modes(cache, tmp_path / "a.json")
    assert first.returncode == 0, first.stderr
    stored = sorted(p.name for p in cache.iterdir())
    assert any(name.startswith("jit_assemble_linear") for name in stored), stored
    second = _modes(cache, tmp_path / "b.json")
    assert second.returncode == 0 and second.stdout == first.stdout
    assert sorted(p.name for p in cache.iterdir()) == stored  # loaded, nothing new
    off = _modes(tmp_path / "off", tmp_path / "c.json", "--no-compile-cache")
    assert off.returncode == 0 and off.stdout == first.stdout
    assert not (tmp_path / "off").exists()
