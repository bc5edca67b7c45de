"""The modal rod model against an independent finite-element reference.

The FE model is `experiments/fe_rod.py` (bar-element chains, NumPy, SciPy's DOP853).

Run with `pytest -s` to see the errors.
"""

import time

import numpy as np
import pytest

import jaxhex
from experiments.fe_rod import (
    AMPLITUDE,
    N_ELEMENTS,
    N_ELEMENTS_COARSE,
    N_MODES,
    ROD,
    TOLERANCE,
    bar_chain,
    fe_matrices,
    fe_simulate,
    jaxhex_simulate,
    parameters,
    relative_error,
    show,
)

# --- fixtures -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def model():
    return jaxhex.load_prototype()


@pytest.fixture(scope="module")
def par(model):
    return parameters(model)


@pytest.fixture(scope="module")
def fe_reference(par):
    start = time.perf_counter()
    x = fe_simulate(par, N_ELEMENTS)
    print(f"\nFE n_e={N_ELEMENTS}: {time.perf_counter() - start:.1f} s")
    return x


_modal = {}


def modal(model, n_modes):
    if n_modes not in _modal:
        start = time.perf_counter()
        _modal[n_modes] = jaxhex_simulate(model, n_modes)
        print(f"\njaxhex N={n_modes}: {time.perf_counter() - start:.1f} s")
    return _modal[n_modes]


# --- checks of the FE model on its own ----------------------------------------------


def test_fe_chain_frequencies(par):
    """A fixed–fixed FE chain has the rod's frequencies `iπ √(C/m_r)`."""
    mass, stiff, _ = bar_chain(par["C"][0], par["rod_mass"][0], N_ELEMENTS)
    inner = slice(1, N_ELEMENTS)
    lam = np.linalg.eigvals(np.linalg.solve(mass[inner, inner], stiff[inner, inner]))
    omega = np.sqrt(np.sort(lam.real)[:4])
    exact = np.arange(1, 5) * np.pi * np.sqrt(par["C"][0] / par["rod_mass"][0])
    print("\nFE chain / exact fixed-fixed frequencies:", omega / exact)
    np.testing.assert_allclose(omega, exact, rtol=2e-3)


def test_fe_static_eigenstrain(par):
    """Static FE response to a held drive change d = A in the driven rod equals rod
    and hinge in series pushing the platform: `αᵀ k_s α X = αᵀ k_s e_rod A`."""
    _, stiff, _, g, _ = fe_matrices(par, N_ELEMENTS, ROD)
    x_fe = np.linalg.solve(stiff, g * AMPLITUDE)[-6:]
    k_s = par["C"] * par["c_h"] / (par["C"] + par["c_h"])
    alpha = par["alpha"]
    e = np.zeros(6)
    e[ROD - 1] = AMPLITUDE
    x_series = np.linalg.solve(alpha.T @ (k_s[:, None] * alpha), alpha.T @ (k_s * e))
    np.testing.assert_allclose(x_fe, x_series, rtol=1e-9, atol=1e-12 * AMPLITUDE)
    # d > 0 lengthens the rod: the driven platform joint moves out along n_rod.
    assert alpha[ROD - 1] @ x_fe > 0


def test_fe_converged(par, fe_reference):
    """The FE reference is converged in the element count well below the tolerance."""
    start = time.perf_counter()
    coarse = fe_simulate(par, N_ELEMENTS_COARSE)
    print(f"\nFE n_e={N_ELEMENTS_COARSE}: {time.perf_counter() - start:.1f} s")
    err = relative_error(coarse, fe_reference)
    show(f"FE n_e={N_ELEMENTS_COARSE} vs n_e={N_ELEMENTS}", err)
    assert np.all(err < TOLERANCE / 10)


# --- the comparison -----------------------------------------------------------------


def test_modal_model_matches_fe(model, fe_reference):
    print("\nRMS of the FE signal:", np.sqrt(np.mean(fe_reference**2, axis=0)))
    err = relative_error(modal(model, N_MODES), fe_reference)
    show(f"jaxhex N={N_MODES} vs FE n_e={N_ELEMENTS}", err)
    assert np.all(err < TOLERANCE)


def test_more_modes_reduce_error(model, fe_reference):
    """The comparison is sharp: one mode per rod is measurably worse than N_MODES."""
    err_1 = relative_error(modal(model, 1), fe_reference)
    err_n = relative_error(modal(model, N_MODES), fe_reference)
    show(f"\njaxhex N=1 vs FE n_e={N_ELEMENTS}", err_1)
    show(f"jaxhex N={N_MODES} vs FE n_e={N_ELEMENTS}", err_n)
    assert np.all(err_n < err_1 / 10)
