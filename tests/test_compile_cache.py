"""The command line's persistent compilation cache: where it lives, how it is turned
off, and that a second run loads what the first stored."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from jaxhex._base import _runtime

ROOT = Path(__file__).resolve().parents[1]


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
    return subprocess.run(
        [sys.executable, "-m", "jaxhex", "modes", "--out", str(out), *flags],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
        cwd=ROOT,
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
