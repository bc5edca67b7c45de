"""The least-squares core on problems with known answers: a linear least-squares problem
(the optimum in closed form), a stall (a cost the Gauss–Newton model cannot lower), a
failing member of a batch, and the uncertainty against the closed form."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

from jaxhex._identification._least_squares import LevenbergMarquardt, solve, solve_all, uncertainty


class Linear(eqx.Module):
    """`r = (A z − b)/σ` with σ = 1 (the noise is stated)."""

    a: jnp.ndarray
    b: jnp.ndarray

    def residuals(self, z):
        return self.a @ z - self.b

    def n_data(self):
        return self.b.shape[0]

    @property
    def noise_known(self) -> bool:
        return True


class Cliff(eqx.Module):
    """`r = z − 1` left of `z = 0.5`, and a wall of `r = 100` right of it: from `z = 0`
    every Gauss–Newton step aims at `z = 1` behind the wall. The cost falls towards the
    wall but never reaches a point where the model predicts no gain: a stall, not an
    optimum (a rule that watches only the change of the cost calls it converged)."""

    def residuals(self, z):
        return jnp.where(z < 0.5, z - 1.0, 100.0)

    def n_data(self):
        return 1

    @property
    def noise_known(self) -> bool:
        return True


class Failing(eqx.Module):
    """A linear problem whose 'simulation' fails (infinite residuals) for `z[0] > 5`."""

    inner: Linear

    def residuals(self, z):
        r = self.inner.residuals(z)
        return jnp.where(z[0] > 5.0, jnp.inf, r)

    def n_data(self):
        return self.inner.n_data()

    @property
    def noise_known(self) -> bool:
        return True


@pytest.fixture(scope="module")
def linear():
    rng = np.random.default_rng(0)
    a = rng.standard_normal((50, 3))
    z_true = np.array([1.0, -2.0, 0.5])
    b = a @ z_true + rng.standard_normal(50)
    return Linear(jnp.asarray(a), jnp.asarray(b))


def test_linear_least_squares_reaches_the_closed_form(linear):
    exact = np.linalg.lstsq(np.asarray(linear.a), np.asarray(linear.b), rcond=None)[0]
    se = np.sqrt(np.diag(np.linalg.inv(np.asarray(linear.a).T @ np.asarray(linear.a))))
    # The default test stops within √(2·1e-3) ≈ 0.045 standard errors of the optimum …
    state = solve(LevenbergMarquardt(), jnp.zeros(3), linear, 50)
    assert bool(state.converged(1e-3)) and not bool(state.max_steps_reached)
    assert np.all(np.abs(np.asarray(state.z) - exact) / se <= np.sqrt(2e-3))
    # … and a tight one at the optimum itself.
    state = solve(LevenbergMarquardt(gain_tol=1e-16), jnp.zeros(3), linear, 50)
    np.testing.assert_allclose(np.asarray(state.z), exact, rtol=0, atol=1e-8)
    # The uncertainty is the closed form (AᵀA)⁻¹ (σ = 1) and its χ²/dof scaling.
    r = np.asarray(linear.residuals(state.z))
    unc = uncertainty(np.asarray(linear.a), r, state.z, lambda z: z, 50)
    cov = np.linalg.inv(np.asarray(linear.a).T @ np.asarray(linear.a))
    np.testing.assert_allclose(unc.standard_error, np.sqrt(np.diag(cov)), rtol=1e-10)
    s = np.sqrt(float(r @ r) / 47)
    np.testing.assert_allclose(unc.standard_error_scaled, s * np.sqrt(np.diag(cov)), rtol=1e-10)
    np.testing.assert_allclose(
        unc.interval[:, 1] - unc.interval[:, 0], 2 * 1.959964 * np.sqrt(np.diag(cov)), rtol=1e-9
    )


def test_a_combination_the_data_cannot_separate_has_infinite_errors():
    """Two columns that only enter as a sum (a stiffness and a breakpoint that only act
    through the ramp's slope): a pseudo-inverse drops that direction and reported the
    smallest standard errors for exactly those two (r23 of the robustness benchmark:
    C_a +18 % at "151 SE"). The third parameter keeps its closed-form error given the
    determined combination."""
    rng = np.random.default_rng(3)
    base = rng.standard_normal((40, 2))
    jac = np.column_stack([base[:, 0], base[:, 1], 2.0 * base[:, 1]])  # z2, z3 only as z2+2 z3
    jac[:, 2] *= 1.0 + 1e-12 * rng.standard_normal(40)  # AD-level noise, not information
    r = rng.standard_normal(40)
    z = jnp.asarray([0.1, 0.2, 0.3])
    unc = uncertainty(jac, r, z, lambda z: jnp.exp(z), 40)
    assert np.all(np.isinf(unc.standard_error[1:])) and np.all(
        np.isinf(unc.standard_error_scaled[1:])
    )
    np.testing.assert_allclose(unc.interval[1:], [[0.0, np.inf], [0.0, np.inf]])  # the domain
    # z1 is orthogonal to the null direction: its error is that of the reduced problem.
    reduced = np.column_stack([base[:, 0], base[:, 1]])
    se1 = np.sqrt(np.linalg.inv(reduced.T @ reduced)[0, 0]) * np.exp(0.1)
    np.testing.assert_allclose(unc.standard_error[0], se1, rtol=1e-6)


def test_the_quadratic_model_is_checked_at_two_standard_errors(linear):
    """A linear problem passes the check unchanged; a cost that stops rising beyond the
    optimum (a breakpoint at the edge of the amplitudes a record reaches) widens the
    error of the direction that leaves the data, not the others."""
    a = np.asarray(linear.a)
    z = np.linalg.lstsq(a, np.asarray(linear.b), rcond=None)[0]
    r = a @ z - np.asarray(linear.b)

    def chi2(zz):
        res = a @ np.asarray(zz) - np.asarray(linear.b)
        return float(res @ res)

    plain = uncertainty(a, r, z, lambda z: z, 50)
    checked = uncertainty(a, r, z, lambda z: z, 50, chi2_at=chi2)
    np.testing.assert_allclose(checked.standard_error, plain.standard_error, rtol=1e-9)

    def flat_beyond(zz):  # z_0 past the optimum + 0.2 SE costs nothing more
        zz = np.asarray(zz).copy()
        edge = z[0] + 0.2 * plain.standard_error[0]
        zz[0] = min(zz[0], edge)
        return chi2(zz)

    kinked = uncertainty(a, r, z, lambda z: z, 50, chi2_at=flat_beyond)
    assert kinked.standard_error[0] > 3 * plain.standard_error[0]
    assert np.all(kinked.standard_error >= plain.standard_error * (1 - 1e-9))


def test_a_stall_is_not_convergence():
    state = solve(LevenbergMarquardt(patience=8), jnp.zeros(1), Cliff(), 200)
    assert float(state.z[0]) < 0.5  # it stayed left of the wall
    assert not bool(state.converged(1e-3))  # the model still predicts a gain
    assert float(state.gain) > 0.1 * float(state.scale)
    assert int(state.rejected_in_a_row) >= 8 or bool(state.max_steps_reached)


def test_a_failing_member_costs_that_member_not_the_batch(linear):
    problem = Failing(linear)
    starts = jnp.array([[0.0, 0.0, 0.0], [7.0, 0.0, 0.0], [1.0, 1.0, 1.0]])  # member 1 fails
    state = solve_all(LevenbergMarquardt(), starts, problem, 50)
    cost = np.asarray(state.cost)
    assert np.isinf(cost[1]) and np.all(np.isfinite(cost[[0, 2]]))
    ok = state.converged(1e-3)
    assert ok[0] and ok[2] and not ok[1]
    exact = np.linalg.lstsq(np.asarray(linear.a), np.asarray(linear.b), rcond=None)[0]
    se = np.sqrt(np.diag(np.linalg.inv(np.asarray(linear.a).T @ np.asarray(linear.a))))
    for k in (0, 2):  # both within the test's ≈ 0.045 standard errors of the optimum
        assert np.all(np.abs(np.asarray(state.z)[k] - exact) / se <= np.sqrt(2e-3))


class Exponential(eqx.Module):
    """`r = eᶻ − 1000` (σ = 1): the optimum `ln 1000 ≈ 6.91`; from `z = 0` the
    Gauss–Newton step is 999, which lands where `eᶻ` overflows."""

    def residuals(self, z):
        return jnp.exp(z) - 1000.0

    def n_data(self):
        return 1

    @property
    def noise_known(self) -> bool:
        return True


def test_steps_are_capped_in_the_unconstrained_coordinates():
    solver = LevenbergMarquardt(gain_tol=1e-12, max_step=1.0)
    moved = []
    for k in (1, 2, 3, 4):  # k iterations (the first evaluates the start) move ≤ k units
        state = solve(solver, jnp.zeros(1), Exponential(), k)
        moved.append(float(state.z[0]))
        assert 0.0 <= moved[-1] <= k + 1e-12
    assert moved[-1] > 1.0  # and it does move, step by step, without overflowing
    state = solve(solver, jnp.zeros(1), Exponential(), 60)
    assert bool(state.converged(1e-12)) and not bool(state.max_steps_reached)
    np.testing.assert_allclose(float(state.z[0]), np.log(1000.0), rtol=1e-10)
    # Steps within the cap are the damped Newton steps themselves: on a problem whose
    # optimum lies within one unit of the start every iterate is the uncapped one's.
    problem = Linear(jnp.eye(2), jnp.array([0.6, -0.9]))
    for k in (2, 3, 5):
        capped = solve(solver, jnp.zeros(2), problem, k)
        free = solve(LevenbergMarquardt(gain_tol=1e-12, max_step=np.inf), jnp.zeros(2), problem, k)
        np.testing.assert_array_equal(np.asarray(capped.z), np.asarray(free.z))
