"""Shared fixtures. Importing jaxhex enables float64; compiled functions are shared
through session-scoped fixtures so each JAX compile is paid once per run."""

import os

import jax
import pytest

# The suite does not fill the user's compilation cache when it runs the command line
# in-process; tests of the cache give it a directory of their own.
os.environ.setdefault("JAXHEX_NO_COMPILE_CACHE", "1")

jax.config.update("jax_enable_x64", True)

import jaxhex  # noqa: E402


@pytest.fixture(scope="session")
def prototype() -> jaxhex.Hexapod:
    return jaxhex.load_prototype()
