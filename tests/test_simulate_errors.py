"""Failures are loud: step limit and non-finite states raise outside jit, report inside."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex

TS = jnp.linspace(0.0, 0.01, 21)
EXC = jaxhex.Excitation(jaxhex.impulse(1, 10e-6, 0.5e-3))


def test_max_steps_raises_clear_error(prototype):
    with pytest.raises(jaxhex.SimulationError, match=r"max_steps=50.*raise max_steps"):
        jaxhex.simulate(prototype, EXC, TS, max_steps=50)


def test_non_finite_parameters_raise(prototype):
    bad = eqx.tree_at(lambda m: m.platform.mass, prototype, jnp.array(jnp.nan))
    with pytest.raises(jaxhex.SimulationError, match="not finite at the start"):
        jaxhex.simulate(bad, EXC, TS, max_steps=2000)


def test_inside_jit_the_failure_is_raised_at_run_time(prototype):
    run = jax.jit(lambda m: jaxhex.simulate(m, EXC, TS, max_steps=50).X)
    with pytest.raises(Exception, match="max_steps"):
        run(prototype).block_until_ready()


def test_throw_false_reports_per_member_under_vmap(prototype):
    masses = jnp.array([15.0, jnp.nan, 12.0])

    def one(mass):
        m = eqx.tree_at(lambda m: m.platform.mass, prototype, mass)
        traj = jaxhex.simulate(m, EXC, TS, max_steps=4000, throw=False)
        return traj.ok, traj.X

    ok, x = jax.jit(jax.vmap(one))(masses)
    assert np.asarray(ok).tolist() == [True, False, True]
    assert np.all(np.isfinite(np.asarray(x[0]))) and np.all(np.isfinite(np.asarray(x[2])))


def test_bad_output_times_and_names(prototype):
    with pytest.raises(ValueError, match="strictly increasing"):
        jaxhex.simulate(prototype, EXC, jnp.array([0.0, 0.02, 0.01]))
    with pytest.raises(ValueError, match="unknown outputs"):
        jaxhex.simulate(prototype, EXC, TS, outputs=("velocity",))


def test_requested_outputs_are_consistent(prototype):
    traj = jaxhex.simulate(
        prototype, EXC, TS, outputs=("hinge_force", "midsection", "elongation", "state")
    )
    assert traj.hinge_force.shape == (21, 6) and traj.midsection.shape == (21, 6)
    # The saved state reproduces the saved pose.
    x = jax.vmap(prototype.pose)(traj.state)
    np.testing.assert_allclose(np.asarray(x), np.asarray(traj.X), rtol=0, atol=1e-20)
    # The impulse is in rod 1: its hinge carries the largest force.
    assert int(np.argmax(np.max(np.abs(np.asarray(traj.hinge_force)), axis=0))) == 0


def test_default_solver_follows_the_rod_law(prototype):
    """Dopri8 for linear rods, Tsit5 for fuzzy ones and for a tree without a rod law."""
    import diffrax

    fuzzy = eqx.tree_at(
        lambda m: m.rods.stiffness,
        prototype,
        jaxhex.FuzzyStiffness(1.0e6, 2.0e6, 1e5, 2e5, 4e-6, 30e-6),
    )
    assert isinstance(jaxhex.default_solver(prototype), diffrax.Dopri8)
    assert isinstance(jaxhex.default_solver(fuzzy), diffrax.Tsit5)
    assert isinstance(jaxhex.default_solver(prototype.platform), diffrax.Tsit5)
