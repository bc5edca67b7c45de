"""jit, vmap over parameter sets, and gradients against central finite differences."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex

TS = jnp.linspace(0.0, 0.02, 41)  # s
EXC = jaxhex.Excitation(jaxhex.impulse(1, 10e-6, 0.5e-3))
# A smooth input for the fixed-step comparisons: a kink inside a fixed step would make
# the discrete solution first-order accurate (the adaptive default steps to kinks).
SMOOTH = jaxhex.Excitation(jaxhex.Harmonic([5e-6, 0, 0, 0, 0, 0], 2 * np.pi * 300.0))


def _with(model, theta):
    """Model with (C, c_h, ξ, M) scaled by exp(theta): all six rods, all modes."""
    s = jnp.exp(theta)
    return eqx.tree_at(
        lambda m: (
            m.rods.stiffness.C,
            m.rods.hinge_stiffness,
            m.rods.modal_damping,
            m.platform.mass,
        ),
        model,
        (
            model.rods.stiffness.C * s[0],
            model.rods.hinge_stiffness * s[1],
            model.rods.modal_damping * s[2],
            model.platform.mass * s[3],
        ),
    )


# Fixed steps make the solution a smooth function of the parameters, so central
# differences see no step-size-controller noise; dt is 1/20 of the stability limit.
FIXED = dict(stepsize_controller=diffrax.ConstantStepSize(), dt0=1e-5, max_steps=2_001)


def _loss(model, theta, exc=SMOOTH, **kw):
    kw = {"rtol": 1e-12, "atol": 1e-18, **kw}
    traj = jaxhex.simulate(_with(model, theta), exc, TS, **kw)
    return jnp.sum((traj.X[:, :3] * 1e6) ** 2)  # µm²


@pytest.fixture(scope="module")
def loss_and_grad(prototype):
    return jax.jit(jax.value_and_grad(lambda th: _loss(prototype, th, **FIXED)))


def test_grad_matches_central_differences(prototype, loss_and_grad):
    theta = jnp.zeros(4)
    value, grad = loss_and_grad(theta)
    loss = jax.jit(lambda th: _loss(prototype, th, **FIXED))
    h = 1e-4
    fd = np.array(
        [(loss(theta.at[i].add(h)) - loss(theta.at[i].add(-h))) / (2 * h) for i in range(4)]
    )
    rel = np.abs(np.asarray(grad) - fd) / np.abs(fd)
    print(
        f"loss {float(value):.6g} µm²; d/dlog(C, c_h, ξ, M): AD {np.asarray(grad)}\n"
        f"  FD {fd}\n  rel. diff {rel}"
    )
    assert np.all(np.abs(fd) > 0)
    assert np.all(rel <= 1e-5)


def test_adaptive_gradient_is_the_converged_gradient(prototype, loss_and_grad):
    # Reverse mode through the adaptive solve (tight tolerance) equals the fixed-step
    # gradient: both converge to the derivative of the exact trajectory.
    _, grad_fixed = loss_and_grad(jnp.zeros(4))
    grad = jax.jit(jax.grad(lambda th: _loss(prototype, th)))(jnp.zeros(4))
    rel = np.abs(np.asarray(grad) - np.asarray(grad_fixed)) / np.abs(np.asarray(grad_fixed))
    print(f"adaptive vs fixed-step gradient: rel. diff {rel}")
    assert np.all(rel <= 1e-6)


@pytest.mark.slow
def test_adaptive_gradient_through_impulse_matches_differences(prototype):
    # The impulse has kinks; the adaptive solve steps to them. Central differences with
    # a larger step stay clear of the step-size controller's noise (≈ 1e-11 relative).
    loss = jax.jit(lambda th: _loss(prototype, th, exc=EXC))
    grad = jax.jit(jax.grad(lambda th: _loss(prototype, th, exc=EXC)))(jnp.zeros(4))
    h = 1e-3
    e = np.eye(4)

    def fd4(i):  # fourth-order central difference: truncation O(h⁴)
        f = [float(loss(jnp.asarray(k * h * e[i]))) for k in (2, 1, -1, -2)]
        return (-f[0] + 8 * f[1] - 8 * f[2] + f[3]) / (12 * h)

    fd = np.array([fd4(i) for i in range(4)])
    rel = np.abs(np.asarray(grad) - fd) / np.abs(fd)
    print(f"impulse, adaptive: AD {np.asarray(grad)} FD {fd} rel. diff {rel}")
    assert np.all(rel <= 1e-5)


def test_forward_mode_jacobian_matches_reverse(prototype, loss_and_grad):
    _, grad = loss_and_grad(jnp.zeros(4))
    fwd = jax.jacfwd(lambda th: _loss(prototype, th, adjoint=diffrax.ForwardMode(), **FIXED))(
        jnp.zeros(4)
    )
    np.testing.assert_allclose(np.asarray(fwd), np.asarray(grad), rtol=1e-9)


def test_vmap_over_parameter_sets_matches_loop(prototype):
    thetas = jnp.array([[0.0, 0.0, 0.0, 0.0], [0.2, -0.1, 0.5, 0.1], [-0.3, 0.2, -0.5, -0.2]])

    def pose(th):
        return jaxhex.simulate(_with(prototype, th), EXC, TS, **FIXED).X

    batched = jax.jit(jax.vmap(pose))(thetas)
    single = jax.jit(pose)
    loop = jnp.stack([single(th) for th in thetas])
    scale = float(jnp.max(jnp.abs(loop)))
    err = float(jnp.max(jnp.abs(batched - loop))) / scale
    print(f"vmap vs loop: max rel. difference {err:.2e}")
    assert err <= 1e-12
    assert float(jnp.max(jnp.abs(batched[1] - batched[0]))) > 1e-3 * scale  # members differ


def test_no_recompile_on_new_values(prototype):
    @eqx.filter_jit
    @eqx.debug.assert_max_traces(max_traces=1)
    def run(model, amplitude, rtol):
        exc = jaxhex.Excitation(jaxhex.impulse(1, 1.0, 0.5e-3))
        exc = eqx.tree_at(lambda e: e.drive.amplitude, exc, exc.drive.amplitude * amplitude)
        return jaxhex.simulate(model, exc, TS, rtol=rtol).X

    run(prototype, jnp.array(1e-5), jnp.array(1e-8))
    run(_with(prototype, jnp.full(4, 0.1)), jnp.array(2e-5), jnp.array(1e-9))
