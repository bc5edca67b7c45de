"""`to_state_space`: the linearised model as (A, B, C, D), whose frequency response is
`frf`'s (here and in python-control) and whose time response is `simulate_linear`'s
(through `scipy.signal.lsim`)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal

import jaxhex

FREQS = np.array([0.5, 10.0, 55.0, 300.0, 2000.0])  # Hz: static, platform modes, rods


def _relative(got, want):
    """Worst over frequencies and inputs of max_o |ΔH| / max_o |H| (the outputs of one
    input column together, so a near-zero coupling is not divided by itself)."""
    return np.max(np.abs(got - want).max(axis=1) / np.abs(want).max(axis=1))


@pytest.fixture(scope="module")
def spaces(prototype):
    return {
        inputs: jaxhex.to_state_space(prototype, inputs=inputs, outputs="all")
        for inputs in ("force", "drive", "base")
    }


@pytest.fixture(scope="module")
def responses(prototype):
    return {
        inputs: np.asarray(jaxhex.frf(prototype, FREQS, inputs=inputs, outputs="all").response)
        for inputs in ("force", "drive", "base")
    }


@pytest.mark.parametrize("inputs", ["force", "drive", "base"])
def test_state_space_response_is_frf(spaces, responses, inputs):
    ss = spaces[inputs]
    A, B, C, D = ss
    n = A.shape[0] // 2
    assert B.shape == (2 * n, 6) and C.shape == (n, 2 * n) and D.shape == (n, 6)
    err = _relative(ss.frequency_response(FREQS), responses[inputs])
    print(f"\n{inputs}: state space vs frf, max relative {err:.1e}")
    assert err < 1e-10
    # The feedthrough is the base's inertial part only.
    assert (np.abs(D).max() > 0) == (inputs == "base")


@pytest.mark.parametrize("inputs", ["force", "drive", "base"])
def test_python_control_round_trip(spaces, responses, inputs):
    control = pytest.importorskip("control")
    sys = control.ss(*spaces[inputs])
    # python-control: (out, in, ω) in rad/s; frf: (f, out, in) in Hz.
    got = np.moveaxis(sys.frequency_response(2 * np.pi * FREQS).complex, -1, 0)
    err = _relative(got, responses[inputs])
    print(f"\n{inputs}: python-control vs frf, max relative {err:.1e}")
    assert err < 1e-10


def test_scipy_lsim_is_simulate_linear(prototype):
    """A drive ramp on rod 2 (0 → 1 µm over 2 ms, then held): piecewise linear, so
    `scipy.signal.lsim`'s first-order hold is exact at the samples, as is
    `simulate_linear`'s integration across the kink."""
    ss = jaxhex.to_state_space(prototype, inputs="drive", outputs="pose")
    ts = np.arange(401) * 1e-4
    ramp = np.clip(ts / 2e-3, 0.0, 1.0) * 1e-6
    u = np.zeros((ts.size, 6))
    u[:, 1] = ramp
    _, y, _ = scipy.signal.lsim(scipy.signal.StateSpace(*ss), u, ts, interp=True)
    values = np.zeros((2, 6))
    values[1, 1] = 1e-6
    excitation = jaxhex.Excitation(drive=jaxhex.Sampled(jnp.array([0.0, 2e-3]), values))
    X = np.asarray(jaxhex.simulate_linear(prototype, excitation, jnp.asarray(ts)).X)
    err = np.max(np.abs(y - X)) / np.max(np.abs(X))
    print(f"\nlsim vs simulate_linear: max |ΔX| / max |X| = {err:.1e}")
    assert err < 1e-7


def test_outputs_inputs_labels_and_errors(prototype):
    ss = jaxhex.to_state_space(prototype, inputs=("z", "phi"), outputs=("x", "u1"))
    assert ss.inputs == ("z", "phi") and ss.outputs == ("x", "u1")
    assert ss.input_units == ("N", "N·m") and ss.states[:2] == ("x", "y")
    H = np.asarray(jaxhex.frf(prototype, FREQS, inputs=("z", "phi"), outputs=("x", "u1")).response)
    assert _relative(ss.frequency_response(FREQS), H) < 1e-10
    base = jaxhex.to_state_space(prototype, inputs="base")
    assert base.inputs == tuple(f"u0{k}" for k in range(1, 7)) and base.outputs[0] == "x"
    with pytest.raises(jaxhex.InputError, match="inputs must be"):
        jaxhex.to_state_space(prototype, inputs="wiggle")
    with pytest.raises(jaxhex.InputError, match="unknown output"):
        jaxhex.to_state_space(prototype, outputs=("nope",))


def test_sensor_outputs_are_the_linearised_readings(prototype):
    """Laser-sensor outputs: `C` holds the readings' Jacobian at rest, so the response
    is that Jacobian times the pose response."""
    record = jaxhex.load_record(jaxhex.example_record("impulse_linear"))  # six laser sensors s1…s6
    obs = record.observation()
    ss = jaxhex.to_state_space(prototype, inputs="drive", outputs=obs)
    pose = np.asarray(jaxhex.frf(prototype, FREQS, inputs="drive").response)

    jac = np.asarray(jax.jacfwd(lambda x: obs.predict(x[None])[0])(jnp.zeros(6)))
    assert ss.outputs == obs.channels
    want = np.einsum("kp,fpi->fki", jac, pose)
    # 1e-9, not the pose outputs' 1e-10: a sensor reads x + 0.02 θ − …, and at 2 kHz the
    # pose terms cancel to about 1/5 of the largest (measured 1.1e-10 there, 1e-14 below).
    assert _relative(ss.frequency_response(FREQS), want) < 1e-9
    assert np.abs(ss.C[:, 6:]).max() == 0  # the sensors see the platform only


def test_rod_channel_outputs_follow_the_rod_field(prototype):
    """Rod channels: the displacement at x/l is u_0(1 − ξ) + u_R ξ + Σ q φ(x), so with
    drive inputs its response is the field's combination of frf's `u_k` and `q_k_i`
    responses; a rod's acceleration channel under force inputs is −ω² times it."""
    record = jaxhex.load_record(jaxhex.example_record("rods/joint_impulse"))
    obs = record.observation()
    rods = [s for s in obs.rod_sensors]
    ss = jaxhex.to_state_space(prototype, inputs="drive", outputs=obs)
    assert ss.outputs == obs.channels
    H = np.asarray(jaxhex.frf(prototype, FREQS, inputs="drive", outputs="all").response)
    n_modes, labels = prototype.n_modes, jaxhex.coordinate_labels(prototype)
    from jaxhex._physics._rods._rod import rod_mass

    got = ss.frequency_response(FREQS)
    for s in rods:
        k, xi = s.rod - 1, float(s.position)
        shape, _ = prototype.variant.mode_shapes(n_modes, jnp.asarray([xi]))
        root = np.sqrt(2.0 / float(rod_mass(prototype.rods, prototype.rod_lengths)[k]))
        q = [labels.index(f"q{k + 1}_{i}") for i in range(1, n_modes + 1)]
        want = xi * H[:, labels.index(f"u{k + 1}")] + np.einsum(
            "i,fij->fj", root * np.asarray(shape)[0], H[:, q]
        )
        row = obs.channels.index(s.name)
        # 1e-8: the field sums u_R and modal terms that nearly cancel at 2 kHz (measured
        # 4e-9 there); a wrong shape, scale or position would be off by O(1).
        assert _relative(got[:, row : row + 1], want[:, None]) < 1e-8, s.name
    acc = jaxhex.RodSensor("r9", rod=2, kind="acceleration", position=0.5)
    disp = jaxhex.RodSensor("r9", rod=2, kind="displacement", position=0.5)
    one = [
        jaxhex.Record.from_arrays([0.0, 1.0], {"r9": [0.0, 0.0]}, rod_sensors={"r9": x})
        for x in (acc, disp)
    ]
    a = jaxhex.to_state_space(prototype, inputs="force", outputs=one[0].observation())
    d = jaxhex.to_state_space(prototype, inputs="force", outputs=one[1].observation())
    w2 = (2 * np.pi * FREQS) ** 2
    want = -w2[:, None, None] * d.frequency_response(FREQS)
    assert _relative(a.frequency_response(FREQS), want) < 1e-9
    with pytest.raises(jaxhex.InputError, match="acceleration channels"):
        jaxhex.to_state_space(prototype, inputs="drive", outputs=one[0].observation())
