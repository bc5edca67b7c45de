"""`jaxhex._base._compile`: jaxhex's programs are compiled with the quick-compile options at
top level only, the options are probed, and they do not change the results."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex
from jaxhex._base import _compile


def test_unknown_option_is_refused_not_raised():
    assert _compile.supported({}) is True
    assert _compile.supported({"xla_no_such_option": True}) is False


def test_environment_switch_restores_xla_defaults(monkeypatch):
    _compile.quick_options.cache_clear()
    try:
        monkeypatch.setenv(_compile.ENV_DEFAULTS, "1")
        assert _compile.quick_options() == {}
        monkeypatch.setenv(_compile.ENV_DEFAULTS, "0")
        _compile.quick_options.cache_clear()
        expected = _compile.QUICK_OPTIONS if _compile.supported(_compile.QUICK_OPTIONS) else {}
        assert _compile.quick_options() == expected
    finally:
        _compile.quick_options.cache_clear()


def test_options_reach_the_top_level_program_only(monkeypatch):
    """An option XLA refuses makes the top-level call fail — so the options are passed —
    while the same function called inside `jax.jit` and `jax.vmap` runs (nested jits
    must not carry options)."""
    monkeypatch.setattr(_compile, "quick_options", lambda: {"xla_no_such_option": True})

    @_compile.jit
    def f(x):
        return jnp.sin(x) * 2.0

    x = jnp.linspace(0.0, 1.0, 5)
    np.testing.assert_allclose(jax.jit(f)(x), 2.0 * np.sin(x), rtol=1e-15)
    np.testing.assert_allclose(jax.vmap(f)(x), 2.0 * np.sin(x), rtol=1e-15)
    np.testing.assert_allclose(jax.grad(lambda y: jnp.sum(f(y)))(x), 2.0 * np.cos(x), rtol=1e-15)
    with pytest.raises(Exception, match="xla_no_such_option"):
        f(x)

    @_compile.jit(quick=False)
    def g(x):
        return jnp.sin(x) * 2.0

    np.testing.assert_allclose(g(x), 2.0 * np.sin(x), rtol=1e-15)  # no options: runs


def test_quick_options_do_not_change_the_discretisation():
    """The exact discretisation of the prototype (a chain of 72×72 products: Taylor
    series, 12 squarings), compiled with the options (a top-level call) and with XLA's
    defaults (the same function inside a plain `jax.jit`), agrees to rounding."""
    if not _compile.quick_options():
        pytest.skip("this XLA compiles with its defaults (no quick options)")
    model = jaxhex.load_prototype()
    quick = jaxhex.discretise(model, 5e-4)
    plain = jax.jit(lambda m: jaxhex.discretise(m, 5e-4))(model)
    for name in ("phi", "gamma", "level_phi"):
        a, b = np.asarray(getattr(quick, name)), np.asarray(getattr(plain, name))
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * np.abs(b).max(), err_msg=name)
