"""The residual problem: its Jacobian through the crisp fuzzy law against finite
differences."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex
from jaxhex._identification._least_squares import evaluate
from jaxhex._identification._problem import make_problem
from tests.synthetic import make_record, prototype_config


@pytest.mark.slow
def test_jacobian_through_the_crisp_fuzzy_law_matches_finite_differences(tmp_path):
    # The forward-mode Jacobian of the residuals through the non-smooth law (the kinks at
    # A_1, A_2 move with the parameters) against central differences, on a record that
    # decays through both regimes, at a start 30 % off (where fits used to stall).
    fuzzy = {
        "rods.stiffness": {
            "kind": "fuzzy",
            "C_m": 6e5,
            "C_a": 1.5e6,
            "dC_m": 1e5,
            "dC_a": 2e5,
            "A_1": 5e-6,
            "A_2": 3.5e-5,
        }
    }
    pulse = [{"kind": "impulse", "rod": 1, "amplitude": 4e-4, "duration": 2e-3, "start": 2e-3}]
    record = make_record(
        tmp_path / "f.csv", prototype_config(**fuzzy), pulse, duration=0.1, exact=False
    )
    model = jaxhex.record_model(record)
    free = jaxhex.parse_free("C_m,C_a,A_1,A_2")
    refs = np.array([0.78e6, 1.05e6, 6.5e-6, 2.5e-5])
    problem = make_problem(model, free, refs, [record], rtol=1e-11, atol=1e-16)
    z = jnp.zeros(4)
    r, jac = (np.asarray(a) for a in evaluate(z, problem))
    h = 1e-5
    for j in range(4):
        dz = np.zeros(4)
        dz[j] = h
        up = np.asarray(evaluate(jnp.asarray(dz), problem)[0])
        down = np.asarray(evaluate(jnp.asarray(-dz), problem)[0])
        fd = (up - down) / (2 * h)
        rel = np.linalg.norm(jac[:, j] - fd) / np.linalg.norm(fd)
        print(f"{free[j].label}: |J − FD|/|FD| = {rel:.2e}")
        assert rel < 1e-3
