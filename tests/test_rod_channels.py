"""Rod channels (displacement, strain, acceleration along a rod) against closed forms:
the quasi-static field of a rod under a uniform inertial load, the corrected W1 identity
at the midsection, strain = ∂u/∂x − d/l, acceleration = ü, and the midsection output."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex


def harmonic_base(amplitude, omega, phase=0.0, rod=1):
    mask = np.eye(6)[rod - 1]
    return jaxhex.Excitation(base=jaxhex.Harmonic(mask * amplitude, omega, phase))


def sensors(kind, positions, rod=1):
    return [
        jaxhex.RodSensor(f"r{j + 1}", rod, kind, x, range=1.0, noise=1.0)
        for j, x in enumerate(positions)
    ]


@pytest.mark.parametrize(
    "variant, n_modes, rtol",
    [
        ("static_correction", 1, {"displacement": 1e-12, "strain": 1e-12}),
        ("static_correction", 3, {"displacement": 1e-12, "strain": 1e-12}),
        # the plain truncation: Σ_{i>N} sin(iπξ)/i³ and (slope) Σ_{i>N} cos(iπξ)/i² left out
        ("consistent", 4, {"displacement": 2e-2, "strain": 6e-2}),
        ("consistent", 64, {"displacement": 5e-6, "strain": 8e-4}),
    ],
)
def test_static_field_under_a_uniform_inertial_load(prototype, variant, n_modes, rtol):
    # Rod 1 on the rig, its base accelerating at a constant a, top end held at the
    # stretch s: the quasi-static field is the end line plus the fixed–fixed bar's
    # response to the body load ρ a (1 − x/l): w(ξ) = −(ρ a l²/E)(2ξ − 3ξ² + ξ³)/6.
    # The static correction's residual modes carry the truncated modes' quasi-static
    # share exactly at every position; the plain truncation converges to it.
    model = prototype.with_options(n_modes=n_modes, variant=variant)
    stretch = 3e-6
    rig = jaxhex.RodRig.from_model(model, stretch)
    amp, omega = 2e-7, 1.0e3
    a = amp * omega**2  # ü_0 at t = 0 of −amp·sin(ωt − π/2)·(−1)
    exc = harmonic_base(amp, omega, -np.pi / 2)
    system, (_, _, b_acc) = rig.linear_system()
    q = np.linalg.solve(np.asarray(system.K), np.asarray(b_acc)[:, 0] * a)
    state = eqx.tree_at(lambda s: s.modal, rig.rest_state(), jnp.asarray(q).reshape(6, -1))
    states = jax.tree.map(lambda x: x[None], state)
    ts = jnp.zeros(1)
    xi = np.array([0.1, 0.3, 0.5, 0.8])
    rho, length = float(model.rods.density[0]), float(model.rod_lengths[0])
    modulus = float(
        jaxhex.modulus_from_stiffness(model.rods.stiffness.C[0], length, model.rods.area[0])
    )
    u0 = -amp  # u_0(0)
    w = -(rho * a * length**2 / modulus) * (2 * xi - 3 * xi**2 + xi**3) / 6
    dw = -(rho * a * length / modulus) * (2 - 6 * xi + 3 * xi**2) / 6
    expect = {
        "displacement": u0 * (1 - xi) + stretch * xi + w,
        "strain": (stretch - u0) / length + dw,
        "acceleration": a * (1 - xi),
    }
    for kind, want in expect.items():
        got = np.asarray(jaxhex.rod_readings(rig, exc, ts, states, sensors(kind, xi)))[0]
        # relative to the load's own share (w, w', a): the line is exact anyway
        scale = {"displacement": np.abs(w).max(), "strain": np.abs(dw).max(), "acceleration": a}
        err = np.max(np.abs(got - want)) / scale[kind]
        print(f"{variant} N={n_modes} {kind}: max error / load share {err:.2e}")
        assert err < (1e-12 if kind == "acceleration" else rtol[kind])


def test_midsection_channel_is_the_corrected_w1(prototype):
    # Steady harmonic base motion of the rig (top end held): u_mid/u_0 = W2(jω) = W1(jω)
    # (the fixed–fixed rod is symmetric), the corrected form of paper 000 eq. 9.
    model = jaxhex.set_parameter(prototype, "xi", None, 0.05)
    rig = jaxhex.RodRig.from_model(model, 0.0)
    n = model.n_modes
    length = float(model.rod_lengths[0])
    wave = length * float(jnp.sqrt(model.rods.stiffness.C[0] / model.rod_masses[0]))
    p1 = np.pi * wave / length
    dt = 2e-5
    ts = jnp.arange(10001) * dt  # 0.2 s: transients decay by e^-30
    tail = np.asarray(ts) > 0.15
    for ratio in (0.3, 1.5, 2.7):
        omega = ratio * p1
        exc = harmonic_base(1e-6, omega)
        traj = jaxhex.simulate_rig(rig, exc, ts, outputs=("state",))
        mid = np.asarray(
            jaxhex.rod_readings(rig, exc, ts, traj.state, sensors("displacement", [0.5]))
        )
        t = np.asarray(ts)[tail]
        basis = np.stack([np.sin(omega * t), np.cos(omega * t)], 1)
        (c_sin, c_cos), *_ = np.linalg.lstsq(basis, mid[tail, 0], rcond=None)
        measured = (c_sin + 1j * c_cos) / 1e-6  # u_0 = Im e^{jωt}: u_mid = Im(W e^{jωt})
        w1 = complex(jaxhex.w1_transfer(1j * omega, length, wave, 0.05, n))
        err = abs(measured - w1) / abs(w1)
        print(f"ω/p_1 = {ratio}: |W| = {abs(w1):.4f}, relative error {err:.1e}")
        assert err < 1e-6


@pytest.mark.slow
def test_rod_channel_displacement_at_the_midsection_is_the_midsection_output(prototype):
    exc = jaxhex.Excitation(drive=jaxhex.impulse(1, 2e-5, 5e-4, 1e-3))
    ts = jnp.arange(201) * 2.5e-4
    rods = (jaxhex.RodSensor("r1", 1, "displacement"), jaxhex.RodSensor("r2", 4, "displacement"))
    obs = jaxhex.Observation(("r1", "r2"), (), jnp.ones(2), True, rods)
    for traj in (
        jaxhex.simulate_linear(prototype, exc, ts, outputs=("state", "midsection")),
        jaxhex.simulate(
            prototype, exc, ts, outputs=("state", "midsection"), rtol=1e-10, atol=1e-14
        ),
    ):
        got = np.asarray(obs.predict_trajectory(prototype, exc, traj))
        want = np.asarray(traj.midsection)[:, [0, 3]]
        assert np.max(np.abs(got - want)) <= 1e-12 * np.max(np.abs(want))


@pytest.fixture(scope="module")
def pulse_trajectory(prototype):
    # A drive pulse in rod 1, sampled finely, so that d ≠ 0 at the samples in the pulse.
    exc = jaxhex.Excitation(drive=jaxhex.impulse(1, 2e-5, 1e-3, 0.5e-3))
    ts = jnp.arange(401) * 1e-5
    return exc, ts, jaxhex.simulate_linear(prototype, exc, ts, outputs=("state",))


@pytest.mark.slow
def test_strain_is_the_slope_of_the_displacement_less_the_drive(prototype, pulse_trajectory):
    exc, ts, traj = pulse_trajectory
    length = float(prototype.rod_lengths[0])
    positions = [0.05, 0.3, 0.62]

    def displacement(x):
        sens = [jaxhex.RodSensor("r1", 1, "displacement", x)]
        return jaxhex.rod_readings(prototype, exc, ts, traj.state, sens)[:, 0]

    drive = np.asarray(jax.vmap(exc.drive)(ts))[:, 0]
    assert np.max(np.abs(drive)) > 1e-5  # the pulse is inside the record
    strain = np.asarray(
        jaxhex.rod_readings(prototype, exc, ts, traj.state, sensors("strain", positions))
    )
    for j, x in enumerate(positions):
        slope = np.asarray(jax.jacfwd(displacement)(jnp.asarray(x))) / length
        want = slope - drive / length
        err = np.max(np.abs(strain[:, j] - want)) / np.max(np.abs(want))
        print(f"ξ = {x}: |ε − (∂u/∂x − d/l)| / max = {err:.1e}")
        assert err < 1e-10


def test_acceleration_is_the_second_time_derivative(prototype, pulse_trajectory):
    exc, ts, traj = pulse_trajectory
    sens = sensors("displacement", [0.3]) + [
        jaxhex.RodSensor("r9", 1, "acceleration", 0.3, range=1e4, noise=1.0)
    ]
    r = np.asarray(jaxhex.rod_readings(prototype, exc, ts, traj.state, sens))
    dt = float(ts[1] - ts[0])
    fd = (r[2:, 0] - 2 * r[1:-1, 0] + r[:-2, 0]) / dt**2
    # ḋ jumps at the pulse's ends (b_r ḋ in the top end's force): ü jumps there, and a
    # central difference across a jump is not a derivative
    t = np.asarray(ts)[1:-1]
    smooth = np.min(np.abs(t[:, None] - np.array([0.5e-3, 1.5e-3])[None]), 1) > 1.5 * dt
    err = np.max(np.abs(fd - r[1:-1, 1])[smooth]) / np.max(np.abs(r[:, 1]))
    print(f"acceleration vs central second difference: {err:.1e}")
    assert err < 2e-3


def test_a_bending_rod_channel_reads_the_axial_motion(prototype):
    # BendingRodModel's rods carry the consistent model's axial state: its rod channels
    # read that state exactly as the consistent model's do, whatever the bending.
    bending = prototype.with_options(variant=jaxhex.BendingRodModel(5.5e3, n_bending=2))
    state = prototype.rest_state()
    modal = jnp.linspace(1e-8, 4e-8, 6 * prototype.n_modes).reshape(6, -1)
    state = eqx.tree_at(lambda s: (s.rods.modal, s.rods.top), state, (modal, 1e-6 * jnp.ones(6)))
    bent = bending.rest_state()
    bent = eqx.tree_at(
        lambda s: (s.rods.axial, s.rods.bend), bent, (state.rods, 1e-7 + bent.rods.bend)
    )
    exc = harmonic_base(1e-6, 2 * np.pi * 300.0)
    chosen = [
        jaxhex.RodSensor("r1", 1, "displacement", 0.2),
        jaxhex.RodSensor("r2", 1, "displacement", 0.5),
        jaxhex.RodSensor("r3", 2, "strain", 0.3, range=1.0, noise=1e-9),
    ]
    ts = jnp.array([1e-3])
    lead = jax.tree_util.tree_map(lambda x: x[None], state)
    expected = jaxhex.rod_readings(prototype, exc, ts, lead, chosen)
    got = jaxhex.rod_readings(
        bending, exc, ts, jax.tree_util.tree_map(lambda x: x[None], bent), chosen
    )
    np.testing.assert_allclose(np.asarray(got), np.asarray(expected), rtol=1e-14, atol=0)
    assert np.all(np.abs(np.asarray(expected)) > 0)
