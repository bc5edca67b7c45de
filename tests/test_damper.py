"""Inertial dampers: rigid-mass limit, conservation laws, linearisation, Den Hartog."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from jax.flatten_util import ravel_pytree

import jaxhex
from jaxhex._physics._damper import (
    DampedHexapod,
    InertialDamper,
    assemble_linear_damped,
    attachment_matrix,
    den_hartog,
    tmd_receptance,
)

M_D = 0.75  # kg, 5 % of the prototype's platform


@pytest.fixture(scope="module")
def small(prototype):
    """The prototype with one mode per rod (cheap compiles), undamped."""
    model = prototype.with_options(n_modes=1)
    return eqx.tree_at(
        lambda m: (m.rods.drive_damping, m.rods.hinge_damping, m.rods.modal_damping),
        model,
        (jnp.zeros(6), jnp.zeros(6), jnp.zeros((6, 1))),
    )


def _frequencies(system, count=6):
    w2 = np.sort(
        np.linalg.eigvals(np.linalg.solve(np.asarray(system.M), np.asarray(system.K))).real
    )
    return np.sqrt(w2[:count])


def test_rigid_limit_at_pole(small):
    """A damper at the pole with a huge spring is added mass: the platform modes are
    those of a platform of mass M + m_d (same inertia)."""
    damped = DampedHexapod(small, [InertialDamper(M_D, jnp.zeros(3), 1e11, 0.0)])
    w_damped = _frequencies(assemble_linear_damped(damped))
    heavier = eqx.tree_at(lambda m: m.platform.mass, small, small.platform.mass + M_D)
    w_heavy = _frequencies(jaxhex.assemble_linear(heavier))
    w_bare = _frequencies(jaxhex.assemble_linear(small))
    rel = np.max(np.abs(w_damped - w_heavy) / w_heavy)
    shift = np.max(np.abs(w_bare - w_heavy) / w_heavy)
    print(f"\nrigid damper at the pole vs M + m_d: {rel:.1e} (the added mass shifts {shift:.1e})")
    assert rel < 1e-5
    assert shift > 1e-2


def test_rigid_limit_off_pole(small):
    """Off the pole the stiff damper adds `m_d SᵀS` to the platform's mass matrix
    (`S = [I, −[r]×]`): mass, first moment and `m_d (|r|² I − r rᵀ)` inertia."""
    r = jnp.array([0.12, -0.05, 0.2])
    damped = DampedHexapod(small, [InertialDamper(M_D, r, 1e11, 0.0)])
    w_damped = _frequencies(assemble_linear_damped(damped))
    base = jaxhex.assemble_linear(small)
    s = attachment_matrix(r)
    np.testing.assert_allclose(  # the rotational block is the parallel-axis inertia
        np.asarray(s.T @ s)[3:, 3:], np.asarray(r @ r * jnp.eye(3) - jnp.outer(r, r)), atol=1e-15
    )
    rigid = eqx.tree_at(lambda b: b.M, base, base.M.at[:6, :6].add(M_D * s.T @ s))
    w_rigid = _frequencies(rigid)
    rel = np.max(np.abs(w_damped - w_rigid) / w_rigid)
    print(f"\nrigid damper at r: {rel:.1e}")
    assert rel < 1e-5


@pytest.mark.parametrize("kinematics", ["linear", "finite"])
def test_linear_modes_match_vector_field(small, kinematics):
    model = eqx.tree_at(
        lambda m: (m.rods.drive_damping, m.rods.hinge_damping),
        small,
        (jnp.full(6, 500.0), jnp.full(6, 150.0)),
    ).with_options(kinematics=kinematics)
    dampers = [
        InertialDamper(0.4, [0.0, 0.0, 0.15], [2e4, 3e4, 5e4], [20.0, 30.0, 10.0]),
        InertialDamper(0.3, [0.15, 0.02, 0.0], 4e4, 15.0),
    ]
    damped = DampedHexapod(model, dampers)
    y0 = damped.rest_state()
    flat, unravel = ravel_pytree(y0)
    exc = jaxhex.Excitation()
    jac = jax.jit(jax.jacfwd(lambda y: ravel_pytree(damped.vector_field(0.0, unravel(y), exc))[0]))(
        flat
    )
    eig_vf = np.linalg.eigvals(np.asarray(jac))
    if kinematics == "finite":  # the quaternion's norm adds one zero eigenvalue
        eig_vf = np.delete(eig_vf, np.argmin(np.abs(eig_vf)))
    eig_mk = np.linalg.eigvals(np.asarray(assemble_linear_damped(damped).state_matrix()))
    a, b = np.sort_complex(eig_vf), np.sort_complex(eig_mk)
    rel = np.max(np.abs(a - b) / np.abs(b))
    print(f"\n{kinematics}: max rel. eigenvalue difference {rel:.1e}")
    assert rel < 1e-9


@pytest.mark.slow
def test_free_platform_conserves_energy_and_momentum(small):
    """Hinges cut, finite rotations, undamped anisotropic dampers: the platform and its
    dampers conserve energy, momentum and angular momentum (about the base origin)."""
    model = eqx.tree_at(lambda m: m.rods.hinge_stiffness, small, jnp.zeros(6)).with_options(
        kinematics="finite"
    )
    dampers = [
        InertialDamper(0.5, [0.0, 0.0, 0.2], [2e3, 5e3, 1e4], 0.0),
        InertialDamper(0.25, [0.15, -0.05, 0.0], [8e3, 3e3, 4e3], 0.0),
    ]
    damped = DampedHexapod(model, dampers)
    y0 = damped.rest_state()
    y0 = eqx.tree_at(
        lambda y: (
            y.hexapod.platform.velocity,
            y.hexapod.platform.angular_velocity,
            y.dampers.velocity,
        ),
        y0,
        (
            jnp.array([0.1, -0.05, 0.02]),
            jnp.array([3.0, -2.0, 5.0]),
            jnp.array([[0.0, 0.2, 0.0], [-0.1, 0.0, 0.3]]),
        ),
    )
    ts = jnp.linspace(0.0, 0.4, 41)
    traj = jaxhex.simulate(
        damped, jaxhex.Excitation(), ts, y0=y0, outputs=("state",), rtol=1e-11, atol=1e-13
    )
    plat, dmp = traj.state.hexapod.platform, traj.state.dampers
    mass, inertia = float(model.platform.mass), np.asarray(model.platform.inertia)
    m_d, r = np.asarray(damped.mass), np.asarray(damped.position)
    k = np.asarray(damped.stiffness)
    pole = np.asarray(model.geometry.pole)
    energy, momentum, angular = [], [], []
    angle = []
    for i in range(ts.shape[0]):
        q = np.asarray(plat.attitude[i])
        rot = np.asarray(jaxhex.quaternion_to_matrix(jnp.asarray(q)))
        p, v, w = (np.asarray(a[i]) for a in (plat.position, plat.velocity, plat.angular_velocity))
        u_d, v_d = np.asarray(dmp.displacement[i]), np.asarray(dmp.velocity[i])
        x_d = pole + r + u_d  # absolute positions of the damper masses
        x_a = pole + p + r @ rot.T
        e = (x_d - x_a) @ rot
        energy.append(
            0.5 * mass * v @ v
            + 0.5 * w @ inertia @ w
            + 0.5 * np.sum(m_d[:, None] * v_d**2)
            + 0.5 * np.sum(k * e**2)
        )
        momentum.append(mass * v + np.sum(m_d[:, None] * v_d, 0))
        angular.append(
            rot @ inertia @ w
            + np.cross(pole + p, mass * v)
            + np.sum(np.cross(x_d, m_d[:, None] * v_d), 0)
        )
        angle.append(2 * np.arccos(min(1.0, abs(q[0]))))
    energy, momentum, angular = np.array(energy), np.array(momentum), np.array(angular)
    de = np.max(np.abs(energy - energy[0])) / energy[0]
    dp = np.max(np.linalg.norm(momentum - momentum[0], axis=1)) / np.linalg.norm(momentum[0])
    dl = np.max(np.linalg.norm(angular - angular[0], axis=1)) / np.linalg.norm(angular[0])
    swing = np.max(
        np.linalg.norm(np.asarray(dmp.displacement) - np.asarray(plat.position)[:, None], axis=-1)
    )
    print(
        f"\nfree platform: rotation up to {max(angle):.2f} rad, damper swing {swing * 1e3:.1f} mm; "
        f"|ΔE|/E {de:.1e}, |ΔP|/|P| {dp:.1e}, |ΔL|/|L| {dl:.1e}"
    )
    assert max(angle) > 1.0
    assert de < 1e-8 and dp < 1e-8 and dl < 1e-8


def test_receptance_is_the_two_mass_solution():
    """`tmd_receptance` against a direct 2×2 solve of the primary with its damper."""
    m1, k1, mu, f, xi = 2.0, 5e4, 0.07, 0.9, 0.11
    w1 = np.sqrt(k1 / m1)
    m2, k2, c = mu * m1, mu * m1 * (f * w1) ** 2, 2 * xi * mu * m1 * w1
    g = np.linspace(0.5, 1.5, 7)
    x = []
    for w in g * w1:
        a = np.array(
            [
                [k1 + k2 - w**2 * m1 + 1j * w * c, -k2 - 1j * w * c],
                [-k2 - 1j * w * c, k2 - w**2 * m2 + 1j * w * c],
            ]
        )
        x.append(abs(np.linalg.solve(a, [1.0, 0.0])[0]) * k1)
    np.testing.assert_allclose(np.asarray(tmd_receptance(mu, f, xi, g)), x, rtol=1e-12)


def hinf_gradient_optimum(mu, steps=2000):
    """Minimise `max_g |x_1| k_1/F` over (f, ξ) by Adam on a log-sum-exp smooth max
    whose sharpness rises from 30 to 3000 (the max itself is not smooth at the optimum,
    where the two peaks are equal)."""
    g = jnp.linspace(0.6, 1.4, 4001)

    def soft_hinf(p, beta):
        f, xi = jnp.exp(p)
        return jax.nn.logsumexp(beta * jnp.log(tmd_receptance(mu, f, xi, g))) / beta

    opt = optax.adam(optax.exponential_decay(0.02, steps, 1e-3))

    @jax.jit
    def run(p):
        def body(carry, i):
            p, state = carry
            beta = 30.0 * 100.0 ** (i / steps)
            update, state = opt.update(jax.grad(soft_hinf)(p, beta), state, p)
            return (optax.apply_updates(p, update), state), None

        (p, _), _ = jax.lax.scan(body, (p, opt.init(p)), jnp.arange(steps))
        return jnp.exp(p)

    f, xi = run(jnp.log(jnp.array([1.0, 0.05])))
    return float(f), float(xi), float(jnp.max(tmd_receptance(mu, f, xi, g))), g


def test_den_hartog_is_the_hinf_optimum():
    """Criterion: H∞ of the undamped primary's displacement under a harmonic force (Den
    Hartog's). The gradient optimum lands on `f = 1/(1 + μ)`; Den Hartog's ξ averages the
    two fixed-point conditions, so it is slightly off the exact optimum (by < 1 % here)
    and its peak barely higher; both peaks are near `√(1 + 2/μ)`."""
    mu = 0.05
    f, xi, peak, g = hinf_gradient_optimum(mu)
    f_dh, xi_dh = (float(v) for v in den_hartog(mu))
    peak_dh = float(jnp.max(tmd_receptance(mu, f_dh, xi_dh, g)))
    print(
        f"\nμ = {mu}: gradient f = {f:.5f}, ξ = {xi:.5f}, H∞ = {peak:.5f}; "
        f"Den Hartog f = {f_dh:.5f}, ξ = {xi_dh:.5f}, H∞ = {peak_dh:.5f}"
    )
    assert abs(f / f_dh - 1) < 1e-3
    assert abs(xi / xi_dh - 1) < 0.02
    assert peak <= peak_dh * (1 + 1e-6)
    assert peak > 0.999 * peak_dh
    assert abs(peak_dh / np.sqrt(1 + 2 / mu) - 1) < 0.01
    # Detuned by 5 % the peak is clearly higher: the optimum is sharp in f.
    assert float(jnp.max(tmd_receptance(mu, 1.05 * f_dh, xi_dh, g))) > 1.2 * peak_dh


def test_bad_input(small):
    with pytest.raises(ValueError, match="at least one"):
        DampedHexapod(small, [])
    with pytest.raises(ValueError, match="position"):
        InertialDamper(1.0, [0.0, 0.0], 1e4, 1.0)
    with pytest.raises(ValueError, match="InertialDamper"):
        DampedHexapod(small, [(1.0, [0, 0, 0], 1e4, 1.0)])
