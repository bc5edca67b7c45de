"""How jaxhex compiles its programs: `jit`, `equinox.filter_jit` with XLA options.

**Quick-compile options.** Most of jaxhex's programs are compiled once and run for less
time than they took to compile: a fit on the exact discretisation runs its
Levenberg–Marquardt iterations in ≈ 0.4 s after ≈ 5 s of compilation, and XLA's CPU
back end spends most of that compilation generating code for the fused kernels. Its
older loop emitters (`xla_cpu_use_fusion_emitters=False`) generate that code about a
third faster, and the programs they produce run as fast on these small-matrix
programs (measured on 2 cores: the two-parameter exact-path fit 7.7 s → 5.4 s, its
iterations 0.33 s either way; an adaptive 1 s forward solve 0.17 s either way). So
jaxhex compiles its programs with them. The exception is the vmapped sweep of many
members, which runs for a minute on the adaptive path and ran 12 % slower with them:
it keeps XLA's defaults (`quick=False`).

The options apply only to jaxhex's own programs, never to other JAX code in the
process. On a back end other than the CPU, on an XLA that no longer knows the option
(probed once with a tiny compile), or with `JAXHEX_XLA_DEFAULTS=1` in the environment,
every program is compiled with XLA's defaults.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax

QUICK_OPTIONS: dict[str, Any] = {"xla_cpu_use_fusion_emitters": False}
ENV_DEFAULTS = "JAXHEX_XLA_DEFAULTS"


def supported(options: dict[str, Any]) -> bool:
    """Whether this process's XLA compiles a program with `options` (a tiny probe)."""
    try:
        jax.jit(lambda x: x + 1.0, compiler_options=options).lower(1.0).compile()
    except Exception:  # noqa: BLE001 — any refusal means: use XLA's defaults
        return False
    return True


@functools.cache
def quick_options() -> dict[str, Any]:
    """The XLA options jaxhex compiles its programs with (module docstring); `{}` means
    XLA's defaults. Decided once per process, at the first compilation."""
    if os.environ.get(ENV_DEFAULTS, "") not in ("", "0"):
        return {}
    if jax.default_backend() != "cpu" or not supported(QUICK_OPTIONS):
        return {}
    return dict(QUICK_OPTIONS)


try:
    from jax._src.core import trace_state_clean as _trace_state_clean
except ImportError:  # a JAX without it: every call counts as nested (no options)
    _trace_state_clean = None


def _top_level() -> bool:
    """Whether no JAX transformation is tracing: only a top-level jit may carry compiler
    options (an inner one is inlined into the outer program anyway)."""
    return _trace_state_clean is not None and bool(_trace_state_clean())


class _Jitted:
    """`eqx.filter_jit(fun)`, with the options when called at top level. Built at the
    first call: the options need the back end, which must not start at import."""

    def __init__(self, fun: Callable, quick: bool, jit_kwargs: dict[str, Any]):
        self._fun, self._quick, self._jit_kwargs = fun, quick, jit_kwargs
        self._variants: dict[bool, Callable] = {}
        functools.update_wrapper(self, fun)

    def jitted(self, top_level: bool = True) -> Callable:
        """The `eqx.filter_jit` wrapper used at top level (or, with `False`, nested)."""
        if top_level not in self._variants:
            options = quick_options() if (self._quick and top_level) else {}
            self._variants[top_level] = eqx.filter_jit(
                self._fun, compiler_options=options or None, **self._jit_kwargs
            )
        return self._variants[top_level]

    def __call__(self, *args, **kwargs):
        return self.jitted(_top_level())(*args, **kwargs)


def jit(fun: Callable | None = None, *, quick: bool = True, **jit_kwargs):
    """`equinox.filter_jit(fun)`, compiled with `quick_options()` (default) or, with
    `quick=False`, XLA's defaults. Usable as `@jit` or `@jit(quick=False)`."""
    if fun is None:
        return functools.partial(jit, quick=quick, **jit_kwargs)
    return _Jitted(fun, quick, jit_kwargs)
