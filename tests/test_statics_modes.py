"""Statics against the stiffness matrix (and paper 001 eq. 5), linear modes against M, K."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

import jaxhex


def _heavily_damped(model):
    # Damping only speeds up settling; the static pose does not depend on it.
    return eqx.tree_at(
        lambda m: (m.rods.drive_damping, m.rods.hinge_damping, m.rods.modal_damping),
        model,
        (jnp.full(6, 6e3), jnp.full(6, 600.0), jnp.full_like(model.rods.modal_damping, 0.3)),
    )


def _settle(model, d):
    exc = jaxhex.Excitation(jaxhex.Step(d, start=0.0, rise_time=2e-3))
    traj = jaxhex.simulate(model, exc, jnp.linspace(0.0, 1.0, 11), rtol=1e-10, atol=1e-16)
    return np.asarray(traj.X)


def test_static_pose_equals_stiffness_solution(prototype):
    model = _heavily_damped(prototype)
    d = jnp.array([8.0, -3.0, 5.0, 1.0, -6.0, 2.0]) * 1e-6  # m, constant drive offsets
    x = _settle(model, d)
    k_s = model.series_stiffness()
    alpha = jaxhex.inverse_jacobian(model.geometry)
    k = jaxhex.stiffness_matrix(model.geometry, k_s)
    x_static = np.asarray(jnp.linalg.solve(k, alpha.T @ (k_s * d)))
    rel = np.max(np.abs(x[-1] - x_static)) / np.max(np.abs(x_static))
    change = np.max(np.abs(x[-1] - x[-2])) / np.max(np.abs(x_static))
    print(f"prototype static pose: rel. error {rel:.2e} (last 0.1 s changed {change:.1e})")
    assert rel <= 1e-6
    # With six rods the static pose is pure kinematics: X = α⁻¹ d.
    np.testing.assert_allclose(
        x_static, np.asarray(jaxhex.jacobian(model.geometry) @ d), rtol=1e-10
    )


def test_octahedron_static_pose_paper001_eq5(prototype):
    geometry = jaxhex.octahedron(0.45)
    model = _heavily_damped(eqx.tree_at(lambda m: m.geometry, prototype, geometry))
    delta_m = 5e-6  # m: the master drive U0U shortened by δ_m on the stop
    d = jnp.array([-delta_m, 0, 0, 0, 0, 0])
    x = _settle(model, d)
    expected = np.asarray(jaxhex.jacobian(geometry)[:, 0]) * (-delta_m)  # eq. 5
    rel = np.max(np.abs(x[-1] - expected)) / np.max(np.abs(expected))
    unit = np.asarray(jaxhex.jacobian(jaxhex.octahedron(1.0))[:, 0])
    print(f"octahedron eq. 5 pose: rel. error {rel:.2e}; ∂X/∂L_1 (edge 1) = {np.round(unit, 4)}")
    assert rel <= 1e-6


@pytest.mark.parametrize("damped", [False, True])
def test_linear_modes_match_assembled_matrices(prototype, damped):
    model = prototype
    if not damped:
        model = eqx.tree_at(
            lambda m: (m.rods.drive_damping, m.rods.hinge_damping, m.rods.modal_damping),
            model,
            (jnp.zeros(6), jnp.zeros(6), jnp.zeros_like(model.rods.modal_damping)),
        )
    flat, unravel = ravel_pytree(model.rest_state())
    exc = jaxhex.Excitation()
    jac = jax.jacfwd(lambda y: ravel_pytree(model.vector_field(0.0, unravel(y), exc))[0])(flat)
    eig_vf = np.linalg.eigvals(np.asarray(jac))
    system = jaxhex.assemble_linear(model)
    if damped:
        eig_mk = np.linalg.eigvals(np.asarray(system.state_matrix()))
        a, b = np.sort_complex(eig_vf), np.sort_complex(eig_mk)
        rel = np.max(np.abs(a - b) / np.abs(b))
    else:
        # Generalised eigenproblem K φ = ω² M φ.
        w2 = np.sort(np.linalg.eigvals(np.linalg.solve(system.M, system.K)).real)
        omega_mk = np.sqrt(w2)
        omega_vf = np.sort(np.abs(eig_vf.imag))[::2]
        assert np.max(np.abs(eig_vf.real)) < 1e-6 * np.max(np.abs(eig_vf))  # undamped
        rel = np.max(np.abs(omega_vf - omega_mk) / omega_mk)
        print("lowest eigenfrequencies (Hz):", np.round(omega_mk[:8] / 2 / np.pi, 2))
    print(f"{'damped' if damped else 'undamped'}: max rel. eigenvalue difference {rel:.2e}")
    assert rel <= 1e-10
