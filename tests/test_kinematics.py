"""Exact rod kinematics and the finite-rotation model against the linear map α."""

import jax
import jax.numpy as jnp
import numpy as np

import jaxhex
from jaxhex import quaternion_to_vector, rotation_matrix_from_vector, vector_to_quaternion


def test_exact_rod_extension_linearises_to_alpha(prototype):
    g = prototype.geometry
    jac = jax.jacfwd(lambda x: jaxhex.rod_extension_exact_from_pose(g, x))(jnp.zeros(6))
    np.testing.assert_allclose(np.asarray(jac), np.asarray(jaxhex.inverse_jacobian(g)), atol=1e-14)
    # Second-order remainder: halving the pose quarters the linearisation error.
    x = jnp.array([2e-3, -1e-3, 1.5e-3, 4e-3, -3e-3, 5e-3])
    err = [
        float(
            jnp.max(
                jnp.abs(
                    jaxhex.rod_extension_exact_from_pose(g, s * x)
                    - jaxhex.inverse_jacobian(g) @ (s * x)
                )
            )
        )
        for s in (1.0, 0.5)
    ]
    assert 3.9 < err[0] / err[1] < 4.1


def test_rotation_vector_round_trip():
    for v in ([0.0, 0.0, 0.0], [1e-9, -2e-9, 3e-9], [0.3, -1.2, 2.0]):
        v = jnp.array(v)
        np.testing.assert_allclose(quaternion_to_vector(vector_to_quaternion(v)), v, atol=1e-15)
    r = rotation_matrix_from_vector(jnp.array([0.3, -1.2, 2.0]))
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
    # Finite gradients at the identity (series branch).
    g = jax.grad(lambda v: jnp.sum(rotation_matrix_from_vector(v)))(jnp.zeros(3))
    assert np.all(np.isfinite(np.asarray(g)))


def test_finite_rotation_model_agrees_to_second_order(prototype):
    finite = prototype.with_options(kinematics="finite")
    ts = jnp.linspace(0.0, 0.03, 61)

    def gap(amplitude):
        exc = jaxhex.Excitation(jaxhex.impulse(1, amplitude, 0.5e-3))
        a = jaxhex.simulate(prototype, exc, ts, rtol=1e-11, atol=1e-16).X
        b = jaxhex.simulate(finite, exc, ts, rtol=1e-11, atol=1e-16).X
        return float(jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(a)))

    g1, g2 = gap(2e-3), gap(1e-3)  # mm-scale pulses make the nonlinearity visible
    print(f"finite vs linear kinematics: rel. gap {g1:.2e} (2 mm), {g2:.2e} (1 mm)")
    assert g1 < 0.05
    assert 1.8 < g1 / g2 < 2.2  # relative gap ∝ amplitude: a second-order effect


def test_with_options_changes_modes(prototype):
    m8 = prototype.with_options(n_modes=8)
    assert m8.n_modes == 8 and m8.rest_state().rods.modal.shape == (6, 8)
    assert prototype.with_options(n_modes=2).n_modes == 2 and prototype.n_modes == 4


def test_printed_variant_runs_and_differs(prototype):
    printed = prototype.with_options(variant="printed")
    assert isinstance(printed.rest_state().rods, jaxhex.PrintedRodState)
    ts = jnp.linspace(0.0, 0.03, 61)
    exc = jaxhex.Excitation(jaxhex.impulse(1, 10e-6, 0.5e-3))
    a = jaxhex.simulate(prototype, exc, ts, outputs=("midsection",))
    b = jaxhex.simulate(printed, exc, ts, outputs=("midsection",))
    assert bool(b.ok)
    # The printed model imposes the drive disturbance at the midsection (eq. 10).
    d = jax.vmap(exc.drive)(ts)
    np.testing.assert_allclose(np.asarray(b.midsection), np.asarray(d), atol=1e-18)
    rel = float(jnp.max(jnp.abs(a.X - b.X)) / jnp.max(jnp.abs(a.X)))
    print(f"printed vs consistent variant: max rel. difference {rel:.2f}")
    assert rel > 0.05
