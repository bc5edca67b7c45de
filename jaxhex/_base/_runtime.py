"""Process-wide JAX settings jaxhex applies once, at import.

**One CPU worker thread on jaxlib 0.10.0–0.11.0.** These jaxlib releases split a
batched LAPACK call (QR, SVD, LU, Cholesky, triangular solves of a stack of matrices)
into chunks scheduled on XLA's CPU worker pool, and the calling worker, itself a pool
thread, blocks until its chunks are done. When as many such calls run concurrently as
the pool has threads (on a 2-core machine: two, e.g. the QR of a trust-region step
beside the SVD of the stopping rule in a batch of fits) every worker waits for chunks
that no free worker is left to run: the process hangs with no CPU in use. jaxlib
0.11.1 no longer splits LAPACK batches in its public builds. With a pool of one thread
the calls run their batch in place, so on the affected releases jaxhex sets
`PJRT_NPROC=1` (XLA's CPU worker count) before JAX creates its CPU client. Measured on
2 cores, the fits are no slower for it (XLA's own loops over small matrices gain
little from a second worker).

A value of `PJRT_NPROC` already in the environment is respected. If JAX's backend was
initialised before jaxhex was imported the setting cannot take effect; a warning says
so and how to avoid the hang.
"""

from __future__ import annotations

import os
import re
import sys
import warnings

# The releases whose CPU LAPACK kernels split a batch over the worker pool.
AFFECTED = ((0, 10, 0), (0, 11, 1))


def version_tuple(version: str) -> tuple[int, int, int]:
    """`"0.10.2"` → `(0, 10, 2)`; suffixes such as `.dev2026` or `rc1` are ignored."""
    parts = [int(m) for m in re.findall(r"\d+", version)[:3]]
    return tuple(parts + [0] * (3 - len(parts)))  # type: ignore[return-value]


def batched_lapack_can_deadlock(version: str) -> bool:
    """Whether jaxlib `version` splits batched LAPACK calls over its worker pool."""
    lo, hi = AFFECTED
    return lo <= version_tuple(version) < hi


def _backends_initialised() -> bool:
    if "jax" not in sys.modules:  # no backend without JAX (and no JAX import to ask)
        return False
    try:
        from jax._src import xla_bridge
    except ImportError:  # a JAX without the private module: assume not yet
        return False
    probe = getattr(xla_bridge, "backends_are_initialized", None)
    return bool(probe()) if probe is not None else False


def configure_cpu_threads(environ=os.environ, version: str | None = None) -> str | None:
    """Set `PJRT_NPROC=1` where the jaxlib in use needs it (module docstring).

    Returns the value set, or None when nothing was changed (not an affected release,
    a value already given, or a backend already running — then with a warning).
    """
    if version is None:
        import jaxlib  # here, not at the top: after the command line's interrupt handler

        version = jaxlib.__version__
    if "PJRT_NPROC" in environ or not batched_lapack_can_deadlock(version):
        return None
    if _backends_initialised():
        warnings.warn(
            f"JAX's CPU backend was started before jaxhex was imported, with jaxlib "
            f"{version}: its batched LAPACK calls can hang batched fits and sweeps on "
            "few cores. Import jaxhex before running any JAX computation, or set "
            "PJRT_NPROC=1 in the environment.",
            RuntimeWarning,
            stacklevel=3,
        )
        return None
    environ["PJRT_NPROC"] = "1"
    return "1"


def enable_x64() -> None:
    """float64 in JAX: set now if JAX is imported, else through `JAX_ENABLE_X64`, which
    JAX reads when it loads (so `import jaxhex` need not import JAX)."""
    if "jax" in sys.modules:
        sys.modules["jax"].config.update("jax_enable_x64", True)
    else:
        os.environ["JAX_ENABLE_X64"] = "1"


CONSOLE_SCRIPTS = ("jaxhex", "jaxhex.exe", "jaxhex-script.py")


def command_line_interrupts(argv: list[str] | None = None) -> bool:
    """When this process is the `jaxhex` command (its console script, or `python -m
    jaxhex` while Python locates the module, when `sys.argv[0]` is `"-m"`), make Ctrl-C
    end it at once with exit 130 and one line from the first instant: the package's
    own imports come before `jaxhex.cli.main` installs its handler, and Python's
    default one would print a traceback from inside them. Nothing has been written
    yet. A library import is left alone. Returns whether the handler was installed."""
    import signal
    import threading

    argv = sys.argv if argv is None else argv
    # The console script's names (POSIX, Windows launchers); a user's `jaxhex.py` is not it.
    if not argv or (argv[0] != "-m" and os.path.basename(argv[0]) not in CONSOLE_SCRIPTS):
        return False
    if threading.current_thread() is not threading.main_thread():
        return False
    command = next((w for w in argv[1:] if not w.startswith("-")), None)
    name = f"jaxhex {command}" if command else "jaxhex"

    def on_sigint(signum, frame):
        sys.stderr.write(f"{name}: interrupted; no output file was written\n")
        sys.stderr.flush()
        os._exit(130)

    signal.signal(signal.SIGINT, on_sigint)
    return True


# --------------------------------------------------------------------------------------
# The persistent compilation cache of the command line
# --------------------------------------------------------------------------------------

CACHE_OFF = "JAXHEX_NO_COMPILE_CACHE"  # set (to anything but "" or "0") to turn it off
CACHE_DIR = "JAXHEX_COMPILE_CACHE"  # where the cache lives (default: user_cache_dir())


def user_cache_dir(environ=os.environ) -> str:
    """jaxhex's compilation cache in the user's cache directory: `$XDG_CACHE_HOME` (or
    `~/.cache`) on Linux, `~/Library/Caches` on macOS, `%LOCALAPPDATA%` on Windows, then
    `jaxhex/jax-<jax version>` (a new JAX starts a new cache)."""
    import sys

    import jax

    if sys.platform == "darwin":
        base = os.path.expanduser("~/Library/Caches")
    elif sys.platform == "win32":
        base = environ.get("LOCALAPPDATA") or os.path.expanduser("~\\AppData\\Local")
    else:
        base = environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache")
    return os.path.join(base, "jaxhex", f"jax-{jax.__version__}")


def enable_compilation_cache(disabled: bool = False, environ=os.environ) -> str | None:
    """Turn on JAX's persistent compilation cache for this process (the command line
    calls it before it computes): compiled programs are stored on disk and a second run
    of the same command loads them instead of compiling again.

    Off when `disabled` (the `--no-compile-cache` flag), when `$JAXHEX_NO_COMPILE_CACHE`
    is set (not "" or "0"), or when JAX's own `JAX_COMPILATION_CACHE_DIR` already chose a
    directory (then JAX's settings stand). The directory is `$JAXHEX_COMPILE_CACHE` or
    `user_cache_dir()`. Programs are stored when they took at least 0.5 s to compile
    (`jax_persistent_cache_min_compile_time_secs`; smaller ones cost about as much to
    load); programs with host callbacks (progress lines compiled into a solve) are never
    stored by JAX. Returns the directory, or None when off. A directory that cannot be
    created leaves the cache off (the run is only slower)."""
    if disabled or environ.get(CACHE_OFF, "") not in ("", "0"):
        return None
    if environ.get("JAX_COMPILATION_CACHE_DIR"):
        return environ["JAX_COMPILATION_CACHE_DIR"]
    import jax

    path = environ.get(CACHE_DIR) or user_cache_dir(environ)
    try:
        os.makedirs(path, mode=0o700, exist_ok=True)  # trusted: only the user writes it
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", path)
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in environ:  # JAX's own wins
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    return path
