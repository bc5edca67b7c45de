"""The validation layer: its rules, the constructors that use it, the record parser's
linear time and short messages."""

import time
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex
from jaxhex._base import _validation as check


def test_numbers_are_numbers():
    assert check.real(1, "x") == 1.0 and check.real(np.float32(2.5), "x") == 2.5
    for bad in ("1", True, np.bool_(False), None, [1.0], b"1"):
        with pytest.raises(jaxhex.InputError, match="must be a number"):
            check.real(bad, "x")
    with pytest.raises(jaxhex.InputError, match="x = 1e309|out of the float range|finite"):
        check.real(10**309, "x")
    with pytest.raises(jaxhex.InputError, match="must be an integer"):
        check.integer(2.0, "n")
    with pytest.raises(jaxhex.InputError, match="every element must be a number, got True"):
        check.array([[1.0, True]], "m")


@pytest.mark.parametrize(
    "rtol, atol, fragment",
    [
        (0.0, 1e-12, "--rtol = 0.0: must lie in (0, 1)"),
        (1.0, 1e-12, "--rtol = 1.0: must lie in (0, 1)"),
        (1e-8, 0.0, "--atol = 0.0: must be > 0"),
        (1e-8, float("inf"), "--atol = inf: must be finite"),
    ],
)
def test_tolerances(rtol, atol, fragment):
    with pytest.raises(jaxhex.InputError) as info:
        check.tolerances(rtol, atol)
    assert fragment in str(info.value)
    assert check.tolerances(1e-8, 1e-12) == (1e-8, 1e-12)


def test_output_times_are_bounded_and_memory_estimated(monkeypatch):
    assert check.output_times(1.0, 5e-4) == 2001
    with pytest.raises(jaxhex.InputError, match="more than 5e\\+07"):
        check.output_times(1e9, 5e-4)
    monkeypatch.setattr(check, "memory_available", lambda: 2**30)  # a 1 GiB machine
    with pytest.raises(jaxhex.InputError, match="would need ≈ .* GiB of memory"):
        check.output_times(1e3, 1e-4)  # 1e7 samples × 200 B = 2 GB


def test_inertia_rules():
    good = [[0.2, 0.0, 0.0], [0.0, 0.3, 0.0], [0.0, 0.0, 0.4]]
    assert check.inertia(good).shape == (3, 3)
    cases = [
        ([[0.2, 0.1, 0.0], [0.0, 0.3, 0.0], [0.0, 0.0, 0.4]], "symmetric"),
        ([[0.2, 0.0, 0.0], [0.0, -0.3, 0.0], [0.0, 0.0, 0.4]], "positive definite"),
        ([[0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.25]], "triangle inequality"),
        ([[0.1, 0.0], [0.0, 0.1]], "3×3"),
    ]
    for tensor, fragment in cases:
        with pytest.raises(jaxhex.InputError, match=fragment):
            check.inertia(tensor)
    # a thin rod's limit I_3 = I_1 + I_2 (a flat plate) is allowed
    check.inertia([[0.1, 0.0, 0.0], [0.0, 0.15, 0.0], [0.0, 0.0, 0.25]])


def test_constructors_validate_concrete_values_only(prototype):
    with pytest.raises(jaxhex.InputError, match="mass = -1.0: must be > 0"):
        jaxhex.RigidPlatform(-1.0, np.eye(3) * 0.1)
    with pytest.raises(jaxhex.InputError, match="triangle inequality"):
        jaxhex.RigidPlatform(1.0, np.diag([0.1, 0.1, 0.3]))
    rods = prototype.rods
    args = (rods.density, rods.area, rods.joint_mass, rods.hinge_stiffness)
    with pytest.raises(jaxhex.InputError, match="modal_damping .* must lie in \\[0, 1\\)"):
        jaxhex.Rods(*args, rods.hinge_damping, rods.drive_damping, [0.01, 1.5], rods.stiffness)
    with pytest.raises(jaxhex.InputError, match="number of modes = 100: must be <= 64"):
        jaxhex.Rods(*args, rods.hinge_damping, rods.drive_damping, np.zeros(100), rods.stiffness)
    with pytest.raises(jaxhex.InputError, match="drive_damping .* must be >= 0"):
        jaxhex.Rods(*args, rods.hinge_damping, -1.0, 0.01, rods.stiffness)
    with pytest.raises(jaxhex.InputError, match="C = .*-1.0.* must be > 0"):
        jaxhex.LinearStiffness(-1.0)
    with pytest.raises(jaxhex.InputError, match="smaller than the peak"):
        jaxhex.FuzzyStiffness(1e6, 1e6, 2e6, 1e5, 1e-6, 2e-6)
    with pytest.raises(jaxhex.InputError, match="A_1 .* must be < A_2"):
        jaxhex.FuzzyStiffness(1e6, 1e6, 1e5, 1e5, 3e-6, 2e-6)
    with pytest.raises(jaxhex.InputError, match="shift .* stiffness C_m"):
        jaxhex.FuzzyStiffness(1e6, 1e6, 1e5, 1e5, 1e-6, 2e-6, shift=-20.0)
    with pytest.raises(ValueError, match="n_modes = 65: must be <= 64"):
        prototype.with_options(n_modes=65)

    # traced values are not checked: a constructor inside jit/vmap/grad still works
    def mass_of(m):
        return jaxhex.RigidPlatform(m, jnp.eye(3) * 0.1).mass

    assert float(jax.jit(mass_of)(-1.0)) == -1.0
    assert jax.vmap(lambda c: jaxhex.LinearStiffness(c).C[0])(jnp.array([-1.0, 2.0])).shape == (2,)
    # eqx.tree_at (how sweeps and fits set parameters) does not re-run the checks
    eqx.tree_at(lambda m: m.platform.mass, prototype, jnp.asarray(-1.0))


def test_fuzzy_parameters_stay_in_their_domain():
    with pytest.raises(ValueError, match="right = 1.5: must lie in \\[0, 1\\)"):
        jaxhex.FuzzyParameter("xi", 0.5, 0.9, 1.5)
    with pytest.raises(ValueError, match="left = -1: must be > 0"):
        jaxhex.FuzzyParameter("mass", -1, 1, 2)
    with pytest.raises(ValueError, match="left = 'a': must be a number"):
        jaxhex.FuzzyParameter("C", "a", 1, 2)
    with pytest.raises(ValueError, match="peak = nan: must be finite"):
        jaxhex.FuzzyParameter("C", 1.0, float("nan"), 2.0)
    assert jaxhex.FuzzyParameter("spread", -3.0, 0.0, 3.0).label == "spread"  # "any"


def _record(tmp_path, cell: str, sidecar: str | None = None):
    rows = "\n".join(f"{0.001 * i},{1e-6 * i}" for i in range(1, 4))
    path = tmp_path / "r.csv"
    path.write_text(f"t,x\n0.0,{cell}\n{rows}\n")
    if sidecar is not None:
        path.with_suffix(".toml").write_text(sidecar)
    return path


def test_long_cells_are_rejected_in_linear_time_and_shortened(tmp_path):
    cell = "1" * 40_000 + "x"
    start = time.perf_counter()
    with pytest.raises(jaxhex.RecordError) as info:
        jaxhex.load_record(_record(tmp_path, cell))
    seconds = time.perf_counter() - start
    assert seconds < 0.5, seconds  # was 25 s: a quadratic regular expression
    message = str(info.value)
    assert "line 2, column 'x'" in message and "(40003 characters)" in message
    assert len(message) < 300


def test_long_sidecar_lines_parse_in_linear_time(tmp_path):
    line = "[" + "a " * 20_000 + "x"  # an unclosed header of 40 000 characters
    start = time.perf_counter()
    with pytest.raises(jaxhex.RecordError, match="not valid TOML"):
        jaxhex.load_record(_record(tmp_path, "0.0", line + "\n"))
    assert time.perf_counter() - start < 0.5


def test_record_messages_show_plain_numbers(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("t,x\n0.0,0\n0.5,0\n0.25,0\n")
    with pytest.raises(jaxhex.RecordError) as info:
        jaxhex.load_record(path)
    assert "t = 0.25 after t = 0.5" in str(info.value) and "np.float64" not in str(info.value)


def test_huge_sensor_direction_is_normalised_without_overflow(tmp_path):
    side = '[[sensor]]\nname = "s1"\npoint = [0.0, 0.0, 0.0]\ndirection = [1e300, 1e300, 0.0]\n'
    rows = "\n".join(f"{0.001 * i},{1e-6 * i}" for i in range(4))
    path = tmp_path / "r.csv"
    path.write_text(f"t,s1\n{rows}\n")
    path.with_suffix(".toml").write_text(side)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        record = jaxhex.load_record(path)
    np.testing.assert_allclose(record.sensors[0].direction, [2**-0.5, 2**-0.5, 0.0])


def test_excitation_starts_at_or_after_zero():
    with pytest.raises(ValueError, match="start = -1: must be >= 0"):
        jaxhex.signal_from_dict({"kind": "impulse", "start": -1})
    with pytest.raises(ValueError, match="start = -0.1: must be >= 0"):
        jaxhex.signal_from_dict({"kind": "step", "start": -0.1})
    jaxhex.signal_from_dict({"kind": "packet", "start": 0.0})


def test_write_json_is_strict(tmp_path):
    import json

    path = jaxhex.write_json(tmp_path / "a.json", {"a": float("inf"), "b": np.nan, "c": [1.0]})
    text = path.read_text()
    assert "Infinity" not in text and "NaN" not in text
    assert json.loads(text, parse_constant=lambda c: pytest.fail(c)) == {
        "a": None,
        "b": None,
        "c": [1.0],
    }
