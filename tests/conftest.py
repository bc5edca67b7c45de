"""Shared fixtures. Importing jaxhex enables float64; compiled functions are shared
through session-scoped fixtures so each JAX compile is paid once per run."""

import jax
import pytest

jax.config.update("jax_enable_x64", True)

import jaxhex  # noqa: E402


@pytest.fixture(scope="session")
def prototype() -> jaxhex.Hexapod:
    return jaxhex.load_prototype()
