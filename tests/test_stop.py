"""Paper 001's drive-on-the-stop closed form (eq. 4), corrected, vs an ODE solve; the
critically damped and overdamped forms (the braking recommendation) likewise."""

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jaxhex._solution._stop import (  # noqa: E402
    StopDrive,
    stop_ode_rhs,
    stop_response,
    stop_response_printed,
    stop_settling_time,
)

M1, M2, C_E, F_C = 2.0, 6.0, 2e7, 5e3  # kg, kg, N/m, N


def make_drive(xi, V_0):
    """Drive with damping ratio `xi` (b_e chosen to match) and impact speed `V_0`."""
    b_e = 2.0 * xi * np.sqrt((M1 + M2) * C_E)
    return StopDrive(m1=M1, m2=M2, b_e=b_e, c_e=C_E, F_c=F_C, V_0=V_0)


# T V_e − ξK > 0 (fast impact, light damping) and < 0 (the printed arctan's bad branch).
CASES = {
    "positive": make_drive(xi=0.05, V_0=0.2),
    "negative": make_drive(xi=0.3, V_0=0.05),
    "rebound": make_drive(xi=0.1, V_0=-0.05),
}


def branch_sign(drive):
    return float(drive.time_constant * drive.entry_speed - drive.damping_ratio * drive.gain)


def ode_solution(drive, ts):
    """`δ(ts)` from a tight Dopri8 solve of `m_e δ̈ + b_e δ̇ + c_e δ = F_c`."""
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(stop_ode_rhs),
        diffrax.Dopri8(),
        t0=0.0,
        t1=float(ts[-1]),
        dt0=float(drive.time_constant) / 20.0,
        y0=jnp.array([0.0, float(drive.entry_speed)]),
        args=drive,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=1e-12, atol=1e-15),
        max_steps=200_000,
    )
    return np.asarray(sol.ys[:, 0])


def rel_err(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b)))


def time_grid(drive, n=200, settling_times=5.0):
    return jnp.linspace(0.0, settling_times * float(stop_settling_time(drive)), n)


def test_branch_signs_of_cases():
    assert branch_sign(CASES["positive"]) > 0
    assert branch_sign(CASES["negative"]) < 0
    assert branch_sign(CASES["rebound"]) < 0


@pytest.mark.parametrize("name", sorted(CASES))
def test_closed_form_matches_ode(name):
    drive = CASES[name]
    ts = time_grid(drive)
    err = rel_err(stop_response(drive, ts), ode_solution(drive, ts))
    print(f"\n[{name}] corrected closed form vs Dopri8: max rel err {err:.3e}")
    assert err <= 1e-8


@pytest.mark.parametrize("name", sorted(CASES))
def test_printed_arctan_branch_error(name):
    drive = CASES[name]
    ts = time_grid(drive)
    err = rel_err(stop_response_printed(drive, ts), ode_solution(drive, ts))
    print(f"\n[{name}] printed-arctan form vs Dopri8: max rel err {err:.3e}")
    if branch_sign(drive) > 0:
        assert err <= 1e-8
    else:
        assert err > 0.1
        # the π branch error flips the oscillation: δ(0) = 2K instead of 0
        delta0 = float(stop_response_printed(drive, 0.0))
        np.testing.assert_allclose(delta0, 2.0 * float(drive.gain), rtol=1e-12)


@pytest.mark.parametrize("name", sorted(CASES))
def test_initial_and_final_conditions(name):
    drive = CASES[name]
    K, V_e = float(drive.gain), float(drive.entry_speed)
    delta0 = float(stop_response(drive, 0.0))
    rate0 = float(jax.grad(lambda t: stop_response(drive, t))(0.0))
    t_late = 50.0 * float(stop_settling_time(drive))
    late = float(stop_response(drive, t_late))
    e0, e1, e_inf = abs(delta0) / K, abs(rate0 - V_e) / abs(V_e), abs(late - K) / K
    print(f"\n[{name}] |δ(0)|/K {e0:.1e}, |δ̇(0)−V_e|/|V_e| {e1:.1e}, |δ(50 t_s)−K|/K {e_inf:.1e}")
    assert e0 <= 1e-12
    assert e1 <= 1e-12
    assert e_inf <= 1e-12
    # the envelope bound: after t_s the response stays within 2 % of K
    ts = jnp.linspace(1.0, 3.0, 400) * float(stop_settling_time(drive))
    assert float(jnp.max(jnp.abs(stop_response(drive, ts) - K))) <= 0.02 * K


def test_derived_constants():
    drive = StopDrive.from_pressure(
        m1=M1, m2=M2, b_e=4e3, c_e=C_E, pressure=5e6, area=1e-3, V_0=0.05
    )
    m_e = M1 + M2
    np.testing.assert_allclose(drive.F_c, 5e3, rtol=1e-15)
    np.testing.assert_allclose(drive.mass, m_e, rtol=1e-15)
    np.testing.assert_allclose(drive.entry_speed, 0.05 * M1 / m_e, rtol=1e-15)
    np.testing.assert_allclose(drive.gain, 5e3 / C_E, rtol=1e-15)
    np.testing.assert_allclose(drive.time_constant, np.sqrt(m_e / C_E), rtol=1e-15)
    xi = 4e3 / (2.0 * np.sqrt(m_e * C_E))
    np.testing.assert_allclose(drive.damping_ratio, xi, rtol=1e-15)
    np.testing.assert_allclose(
        drive.damped_frequency, np.sqrt(1 - xi**2) / np.sqrt(m_e / C_E), rtol=1e-15
    )


@pytest.mark.slow
def test_jit_vmap_grad():
    ts = jnp.linspace(0.0, 0.02, 50)
    xis = jnp.array([0.05, 0.1, 0.2, 0.3])
    V0s = jnp.array([0.2, 0.05, -0.05, 0.0])
    batch = StopDrive(
        m1=M1,
        m2=M2,
        b_e=2.0 * xis * jnp.sqrt((M1 + M2) * C_E),
        c_e=C_E,
        F_c=F_C,
        V_0=V0s,
    )
    batched = jax.jit(jax.vmap(stop_response, in_axes=(0, None)))(batch, ts)
    looped = jnp.stack([stop_response(make_drive(x, v), ts) for x, v in zip(xis, V0s)])
    err_vmap = rel_err(batched, looped)
    t_s = jax.vmap(stop_settling_time)(batch)
    err_ts = rel_err(
        t_s, jnp.stack([stop_settling_time(make_drive(x, v)) for x, v in zip(xis, V0s)])
    )
    err_jit = rel_err(
        jax.jit(stop_response)(CASES["negative"], ts),
        stop_response(CASES["negative"], ts),
    )
    print(f"\njit+vmap vs loop {err_vmap:.1e}, settling time {err_ts:.1e}, jit {err_jit:.1e}")
    assert batched.shape == (4, ts.shape[0])
    assert err_vmap <= 1e-14 and err_ts <= 1e-14 and err_jit <= 1e-14

    # d δ(t)/d c_e: autodiff vs central finite differences (relative step 1e-6)
    base = CASES["negative"]
    ts_g = jnp.linspace(0.0, 5.0 * 2 * jnp.pi * float(base.time_constant), 40)

    def delta_of_c(c_e):
        drive = StopDrive(base.m1, base.m2, base.b_e, c_e, base.F_c, base.V_0)
        return stop_response(drive, ts_g)

    c0 = float(base.c_e)
    grad = jax.jit(jax.jacfwd(delta_of_c))(c0)

    def delta_at(c_e, t):
        drive = StopDrive(base.m1, base.m2, base.b_e, c_e, base.F_c, base.V_0)
        return stop_response(drive, t)

    grad_rev = jax.vmap(jax.grad(delta_at), in_axes=(None, 0))(c0, ts_g)
    h = 1e-6 * c0
    fd = (delta_of_c(c0 + h) - delta_of_c(c0 - h)) / (2.0 * h)
    err_fd = rel_err(grad_rev, fd)
    err_modes = rel_err(grad, grad_rev)
    print(f"grad wrt c_e vs central FD: {err_fd:.1e} (jacfwd vs grad {err_modes:.1e})")
    assert err_fd <= 1e-6
    assert err_modes <= 1e-12


def test_rejects_unphysical_and_printed_aperiodic():
    with pytest.raises(ValueError, match="m1"):
        StopDrive(m1=0.0, m2=M2, b_e=1e3, c_e=C_E, F_c=F_C, V_0=0.05)
    with pytest.raises(ValueError, match="m2"):
        StopDrive(m1=M1, m2=-1.0, b_e=1e3, c_e=C_E, F_c=F_C, V_0=0.05)
    with pytest.raises(ValueError, match="c_e"):
        StopDrive(m1=M1, m2=M2, b_e=1e3, c_e=0.0, F_c=F_C, V_0=0.05)
    with pytest.raises(ValueError, match="b_e"):
        StopDrive(m1=M1, m2=M2, b_e=-1.0, c_e=C_E, F_c=F_C, V_0=0.05)
    # the printed form is underdamped only
    for xi in (1.0, 1.5):
        with pytest.raises(ValueError, match="underdamped"):
            stop_response_printed(make_drive(xi=xi, V_0=0.05), 1e-3)
    with pytest.raises(ValueError, match="underdamped"):  # one bad member of a batch
        batch = StopDrive(m1=M1, m2=M2, b_e=jnp.array([1e3, 1e6]), c_e=C_E, F_c=F_C, V_0=0.05)
        stop_response_printed(batch, 1e-3)

    # under tracing every regime is finite
    def traced(b_e):
        return stop_response(StopDrive(M1, M2, b_e, C_E, F_C, 0.05), 1e-3)

    b_crit = 2.0 * np.sqrt((M1 + M2) * C_E)
    for scale in (0.5, 1.0, 1.5):
        assert np.isfinite(float(jax.jit(traced)(scale * b_crit)))


# --- the braking recommendation: critically damped and overdamped stops --------------

# (ξ, V_0): both signs of the impact speed, one fast enough to overshoot the band
# after the zero crossing of δ − K, and ξ just either side of 1.
APERIODIC = {
    "critical": (1.0, 0.05),
    "critical_fast": (1.0, 4.0),
    "near_critical_over": (1.0 + 1e-7, 0.05),
    "near_critical_under": (1.0 - 1e-7, 0.05),
    "over": (1.5, 0.05),
    "over_fast": (1.5, 4.0),
    "over_rebound": (3.0, -4.0),
    "heavy": (50.0, 0.2),
}


@pytest.mark.parametrize("name", sorted(APERIODIC))
def test_aperiodic_closed_forms_match_ode(name):
    xi, V_0 = APERIODIC[name]
    drive = make_drive(xi=xi, V_0=V_0)
    ts = jnp.linspace(0.0, 3.0 * float(stop_settling_time(drive)), 300)
    err = rel_err(stop_response(drive, ts), ode_solution(drive, ts))
    delta0 = float(stop_response(drive, 0.0))
    rate0 = float(jax.grad(lambda t: stop_response(drive, t))(0.0))
    print(f"\n[{name}] ξ = {xi}: closed form vs Dopri8 max rel err {err:.2e}")
    assert err <= 1e-8
    assert abs(delta0) <= 1e-12 * float(drive.gain)
    assert abs(rate0 - float(drive.entry_speed)) <= 1e-9 * abs(V_0)


@pytest.mark.parametrize("name", ["critical_fast", "over", "over_fast", "over_rebound", "heavy"])
def test_aperiodic_settling_time_is_the_last_band_crossing(name):
    xi, V_0 = APERIODIC[name]
    drive = make_drive(xi=xi, V_0=V_0)
    K, t_s = float(drive.gain), float(stop_settling_time(drive, 0.02))
    after = jnp.linspace(t_s, 20.0 * t_s, 2000)
    before = t_s * (1.0 - 1e-6)
    dev_after = float(jnp.max(jnp.abs(stop_response(drive, after) - K)))
    dev_before = abs(float(stop_response(drive, before)) - K)
    print(
        f"\n[{name}] t_s = {t_s:.6e} s: after {dev_after / K:.6f} K, before {dev_before / K:.6f} K"
    )
    assert dev_after <= 0.02 * K * (1 + 1e-9)
    assert dev_before > 0.02 * K


def test_aperiodic_gradients_match_finite_differences():
    """d/dc_e of δ(t) and of the settling time: overdamped, and δ(t) exactly at ξ = 1."""
    ts = jnp.linspace(0.0, 0.01, 30)

    def drive_at(c_e, b_e):
        return StopDrive(M1, M2, b_e, c_e, F_C, 0.5)

    for xi in (1.0, 1.5, 8.0):
        b_e = 2.0 * xi * np.sqrt((M1 + M2) * C_E)  # ξ = xi at c_e = C_E
        h = 1e-6 * C_E

        def resp(c_e, b_e=b_e):
            return jnp.sum(stop_response(drive_at(c_e, b_e), ts))

        fd = (resp(C_E + h) - resp(C_E - h)) / (2.0 * h)
        err = abs(float(jax.grad(resp)(C_E)) - float(fd)) / abs(float(fd))
        print(f"\nξ = {xi}: d Σδ/dc_e autodiff vs FD {err:.1e}")
        assert err <= 1e-6
        if xi == 1.0:  # the settling time switches definition at ξ = 1: not differentiable
            continue

        def settle(c_e, b_e=b_e):
            return stop_settling_time(drive_at(c_e, b_e))

        fd = (settle(C_E + h) - settle(C_E - h)) / (2.0 * h)
        err = abs(float(jax.grad(settle)(C_E)) - float(fd)) / abs(float(fd))
        print(f"ξ = {xi}: d t_s/dc_e autodiff vs FD {err:.1e}")
        assert err <= 1e-5


def test_batch_mixes_regimes():
    xis = jnp.array([0.05, 0.7, 1.0, 1.5, 20.0])
    batch = StopDrive(M1, M2, 2.0 * xis * jnp.sqrt((M1 + M2) * C_E), C_E, F_C, 0.05)
    ts = jnp.linspace(0.0, 0.02, 60)
    batched = jax.vmap(stop_response, in_axes=(0, None))(batch, ts)
    looped = jnp.stack([stop_response(make_drive(float(x), 0.05), ts) for x in xis])
    assert rel_err(batched, looped) <= 1e-14
    assert np.all(np.asarray(batch.damped_frequency)[2:] == 0.0)
