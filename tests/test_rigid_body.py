"""Torque-free rigid platform in finite-rotation mode: conservation laws and precession."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

from jaxhex import quaternion_to_matrix
from jaxhex._physics._platform import (
    PlatformState,
    RigidPlatform,
    angular_momentum_world,
    kinetic_energy,
    platform_rates,
    rest_state,
    solve3,
)


def _free_solve(platform, omega0, ts):
    def rhs(t, y, args):
        return platform_rates(platform, y, jnp.zeros(3), jnp.zeros(3), "finite")

    y0 = PlatformState(
        jnp.zeros(3),
        jnp.array([0.01, -0.02, 0.005]),
        rest_state("finite").attitude,
        jnp.asarray(omega0),
    )
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rhs),
        diffrax.Dopri8(),
        ts[0],
        ts[-1],
        None,
        y0,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=1e-13, atol=1e-15),
        max_steps=100_000,
    )
    return sol.ys


def test_energy_and_world_momentum_conserved_full_tensor(prototype):
    platform = prototype.platform  # full tensor with products of inertia
    assert np.abs(np.asarray(platform.inertia)[0, 1]) > 0
    ts = jnp.linspace(0.0, 1.0, 201)
    ys = _free_solve(platform, [3.0, -5.0, 8.0], ts)  # rad/s: a tumbling body
    energy = jax.vmap(lambda y: kinetic_energy(platform, y))(ys)
    momentum = jax.vmap(lambda y: angular_momentum_world(platform, y, "finite"))(ys)
    de = float(jnp.max(jnp.abs(energy - energy[0])) / energy[0])
    dl = float(
        jnp.max(jnp.linalg.norm(momentum - momentum[0], axis=1)) / jnp.linalg.norm(momentum[0])
    )
    qnorm = float(jnp.max(jnp.abs(jnp.linalg.norm(ys.attitude, axis=1) - 1.0)))
    print(
        f"rel. drift over 1 s: energy {de:.2e}, world angular momentum {dl:.2e}; |q|−1 {qnorm:.1e}"
    )
    assert de <= 1e-9 and dl <= 1e-9
    # The body really tumbles: ω in body axes changes by O(1).
    w = np.asarray(ys.angular_velocity)
    assert np.max(np.linalg.norm(w - w[0], axis=1)) > 1.0


def test_symmetric_body_precession_rate():
    i1, i3 = 0.12, 0.21  # kg·m², axisymmetric about the body z axis
    platform = RigidPlatform(15.0, np.diag([i1, i1, i3]))
    w0 = np.array([1.5, 0.0, 10.0])
    ts = jnp.linspace(0.0, 1.0, 401)
    ys = _free_solve(platform, w0, ts)
    t = np.asarray(ts)
    # Body frame: ω1 + iω2 turns at Ω = (I3 − I1) ω3 / I1; ω3 is constant.
    big_omega = (i3 - i1) * w0[2] / i1
    expected = (w0[0] + 1j * w0[1]) * np.exp(1j * big_omega * t)
    w = np.asarray(ys.angular_velocity)
    err_body = np.max(np.abs(w[:, 0] + 1j * w[:, 1] - expected)) / abs(w0[0])
    # Space frame: the symmetry axis precesses about L at |L| / I1.
    rot = np.asarray(jax.vmap(quaternion_to_matrix)(ys.attitude))
    axis = rot[:, :, 2]
    ell = np.diag([i1, i1, i3]) @ w0
    lhat = ell / np.linalg.norm(ell)
    e1 = np.cross(lhat, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(lhat, e1)
    phase = np.unwrap(np.arctan2(axis @ e2, axis @ e1))
    rate = np.polyfit(t, phase, 1)[0]
    rate_exact = np.linalg.norm(ell) / i1
    print(
        f"body cone rate error {err_body:.2e}; "
        f"space precession {rate:.9f} vs {rate_exact:.9f} rad/s"
    )
    assert err_body <= 1e-9
    assert abs(rate - rate_exact) / rate_exact <= 1e-9


def test_solve3_equals_lapack_solve_and_its_derivatives():
    """The cofactor solve of the Euler equations against `numpy.linalg.solve`: random
    inertia tensors (condition numbers up to ≈ 1e3) and a general 3 × 3 matrix, and its
    derivative with respect to the matrix against the closed form `−a⁻¹ da a⁻¹ b`."""
    rng = np.random.default_rng(7)
    for k in range(20):
        q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
        inertia = q @ np.diag(10.0 ** rng.uniform(-3, 0, 3)) @ q.T
        b = rng.standard_normal(3)
        want = np.linalg.solve(inertia, b)
        got = np.asarray(solve3(jnp.asarray(inertia), jnp.asarray(b)))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
    a = rng.standard_normal((3, 3))
    b = rng.standard_normal(3)
    np.testing.assert_allclose(
        np.asarray(solve3(jnp.asarray(a), jnp.asarray(b))), np.linalg.solve(a, b), rtol=1e-12
    )
    da = rng.standard_normal((3, 3))
    _, tangent = jax.jvp(lambda m: solve3(m, jnp.asarray(b)), (jnp.asarray(a),), (jnp.asarray(da),))
    ainv = np.linalg.inv(a)
    np.testing.assert_allclose(np.asarray(tangent), -ainv @ da @ ainv @ b, rtol=1e-10)
