"""The search box of the leading windows (`_starts.window_box`, the walls of
`_problem.Problem`): exactly nothing inside, a steep wall outside, and a short window
that no longer walks along the direction it does not resolve."""

from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex
from jaxhex._identification._assessment import small_angle_twin
from jaxhex._identification._least_squares import LevenbergMarquardt, evaluate, solve
from jaxhex._identification._problem import WALL, make_problem
from jaxhex._identification._starts import start_point, window_box

ROBUSTNESS = Path(__file__).resolve().parents[1] / "data" / "records" / "robustness"


def test_the_box_spans_both_starts_a_factor_each_way_for_stiffnesses_only():
    free = jaxhex.parse_free("C,c_h,xi,m_j,A_1")
    values = [2.0e6, 3.0e6, 0.01, 0.25, 1e-6]  # the stage's start (z = 0)
    refs, _ = start_point(free, values)
    given = {"C": 1.0e6, "c_h": 3.0e6, "xi": 0.02, "m_j": 0.3, "A_1": 2e-6}
    lower, upper = window_box(free, refs, given, 3.0)
    # C: given at half the stage start, so the box runs from (1e6)/3 to (2e6)·3.
    np.testing.assert_allclose(np.exp(lower[0]) * 2.0e6, 1.0e6 / 3, rtol=1e-12)
    np.testing.assert_allclose(np.exp(upper[0]) * 2.0e6, 2.0e6 * 3, rtol=1e-12)
    np.testing.assert_allclose([lower[1], upper[1]], [-np.log(3.0), np.log(3.0)], rtol=1e-12)
    # ξ (its transform bounds it), a mass and a breakpoint (from a grid) are not boxed.
    assert np.all(lower[2:] == -np.inf) and np.all(upper[2:] == np.inf)


@pytest.fixture(scope="module")
def prototype_problem():
    record = jaxhex.load_record(jaxhex.example_record("impulse_linear"))
    model = jaxhex.load_config(jaxhex.example_config("prototype"))
    free = jaxhex.parse_free("C,c_h")
    refs, _ = start_point(free, [1.3e6, 2.2e6])

    def problem(box=None):
        return make_problem(model, free, refs, [record], box=box, path="exact")

    return problem


def test_the_walls_are_zero_inside_and_steep_outside(prototype_problem):
    plain = prototype_problem()
    boxed = prototype_problem((np.array([-0.5, -0.5]), np.array([0.5, 0.5])))
    inside = jnp.array([0.3, -0.2])
    r_plain, j_plain = (np.asarray(a) for a in evaluate(inside, plain))
    r_boxed, j_boxed = (np.asarray(a) for a in evaluate(inside, boxed))
    assert np.array_equal(r_plain, r_boxed) and np.array_equal(j_plain, j_boxed)

    outside = jnp.array([0.7, -0.9])  # 0.2 above the upper wall, 0.4 below the lower
    r_plain, j_plain = (np.asarray(a) for a in evaluate(outside, plain))
    r_boxed, j_boxed = (np.asarray(a) for a in evaluate(outside, boxed))
    np.testing.assert_array_equal(r_boxed[:-2], r_plain[:-2])  # the data rows unchanged
    np.testing.assert_allclose(r_boxed[-2:], WALL * np.array([0.2, -0.4]), rtol=1e-12)
    np.testing.assert_allclose(j_boxed[-2:], WALL * np.eye(2), rtol=1e-12)


def test_a_short_window_stays_in_the_box_where_it_would_walk_to_a_rigid_hinge():
    """The wide 6-6 robot from C ×½ and c_h ×1.5: on a quarter of the record only the
    series stiffness is resolved, and unboxed the fit walks c_h up by a factor of about
    e^11 (1e12 N/m, where the finite-kinematics simulation cannot finish)."""
    manifest = jaxhex.load_record(ROBUSTNESS / "r26_wide_sampled_linear.csv")
    model = small_angle_twin(jaxhex.load_config(ROBUSTNESS / "robots" / "r26.toml"))
    free = jaxhex.parse_free("C,c_h")
    start = [0.5 * 8.6e6, 1.5 * 1.99e7]
    refs, z0 = start_point(free, start)
    box = window_box(free, refs, dict(zip(("C", "c_h"), start)), 3.0)
    solver = LevenbergMarquardt(1e-3, 12, resolve=0.5)

    def end(b):
        problem = make_problem(
            model, free, refs, [manifest], window=(0.0, 0.25), box=b, path="exact"
        )
        return solve(solver, jnp.asarray(z0), problem, 60)

    free_walk, boxed = end(None), end(box)
    assert float(free_walk.z[1]) > 5.0  # the walk the box is there to stop
    z = np.asarray(boxed.z)
    assert np.all(z <= box[1] + 0.01) and np.all(z >= box[0] - 0.01)
    assert np.isfinite(float(boxed.cost))
    # In the box the window finds the series stiffness C·c_h/(C + c_h) of the truth.
    c, c_h = np.asarray(refs) * np.exp(z)
    np.testing.assert_allclose(c * c_h / (c + c_h), 8.6e6 * 1.99e7 / (8.6e6 + 1.99e7), rtol=0.05)
