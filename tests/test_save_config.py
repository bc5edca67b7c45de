"""`jaxhex.save_config`: a model written as a robot TOML is read back by `load_config`
bit for bit, for every geometry kind, stiffness law, variant and per-rod values."""

import tomllib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex

DATA = jaxhex.prototype_path().parent


def _assert_identical(a, b):
    la, ta = jax.tree.flatten(a)
    lb, tb = jax.tree.flatten(b)
    assert ta == tb  # same classes and static options (kinematics, variant, smooth)
    for x, y in zip(la, lb, strict=True):
        x, y = np.asarray(x), np.asarray(y)
        assert x.dtype == y.dtype and x.shape == y.shape
        assert np.array_equal(x, y), np.max(np.abs(x - y))


def _perturbed(model, seed):
    """Every per-rod leaf different on every rod, and irrational-looking values."""
    rng = np.random.default_rng(seed)

    def jitter(x):
        return x * (1 + 0.1 * rng.random(np.shape(x)) + 1e-13 * np.pi)

    rods = model.rods
    return eqx.tree_at(
        lambda m: (
            m.rods.density,
            m.rods.area,
            m.rods.joint_mass,
            m.rods.hinge_stiffness,
            m.rods.hinge_damping,
            m.rods.drive_damping,
            m.platform.mass,
            m.geometry.platform_joints,
        ),
        model,
        tuple(
            jnp.asarray(jitter(np.asarray(v)))
            for v in (
                rods.density,
                rods.area,
                rods.joint_mass,
                rods.hinge_stiffness,
                rods.hinge_damping,
                rods.drive_damping,
                model.platform.mass,
                model.geometry.platform_joints,
            )
        ),
    )


CASES = {
    "prototype": lambda: jaxhex.load_prototype(),
    "octahedron": lambda: jaxhex.load_config(DATA / "octahedron.toml"),
    "fuzzy": lambda: jaxhex.load_config(DATA / "records" / "prototype_fuzzy.toml"),
    "finite static_correction": lambda: jaxhex.load_prototype().with_options(
        kinematics="finite", variant="static_correction", n_modes=3
    ),
    "printed": lambda: jaxhex.load_prototype().with_options(variant="printed"),
}


@pytest.mark.parametrize("name", CASES)
def test_round_trip_is_exact(name, tmp_path):
    model = CASES[name]()
    path = jaxhex.save_config(model, tmp_path / "robot.toml", comment="round trip\ntest")
    _assert_identical(model, jaxhex.load_config(path))
    text = path.read_text(encoding="utf-8")
    assert text.startswith("# jaxhex robot configuration") and "# round trip\n# test\n" in text


def test_round_trip_per_rod_values_and_modal_damping(tmp_path):
    model = _perturbed(jaxhex.load_prototype(), seed=3)
    xi = jnp.broadcast_to(jnp.array([0.004, 0.0061, 0.0072, 0.0093]), (6, 4))
    model = eqx.tree_at(
        lambda m: (m.rods.modal_damping, m.rods.stiffness.C),
        model,
        (xi, jnp.array([1.1e6, 0.9e6, 1.0e6, 1.05e6, 0.97e6, 1.3e6]) / 3),
    )
    path = jaxhex.save_config(model, tmp_path / "fit.toml")
    _assert_identical(model, jaxhex.load_config(path))
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    assert len(data["rods"]["density"]) == 6 and len(data["rods"]["modal_damping"]) == 4
    assert data["geometry"]["kind"] == "joints"
    # Shared values are written once, as a configuration would.
    plain = tomllib.loads(
        jaxhex.save_config(jaxhex.load_prototype(), tmp_path / "p.toml").read_text()
    )
    assert plain["rods"]["density"] == 7850.0 and plain["rods"]["stiffness"]["C"] == 1.0e6


def test_rod_specific_modal_damping_round_trips(tmp_path):
    """As an identification with `xi@3` leaves it: rod 3's ξ differs from the others'."""
    model = jaxhex.load_prototype()
    xi = model.rods.modal_damping.at[2].set(0.0123)
    fitted = eqx.tree_at(lambda m: m.rods.modal_damping, model, xi)
    path = jaxhex.save_config(fitted, tmp_path / "xi.toml")
    rows = tomllib.loads(path.read_text())["rods"]["modal_damping"]
    assert len(rows) == 6 and rows[2] == [0.0123] * 4 and rows[0] == [0.005] * 4
    _assert_identical(fitted, jaxhex.load_config(path))
    bad = path.read_text().replace("[0.0123, 0.0123, 0.0123, 0.0123]", "[0.0123]")
    path.write_text(bad)
    with pytest.raises(jaxhex.ConfigError, match="per-rod form needs 6 rows of 4 values"):
        jaxhex.load_config(path)


def test_smooth_fuzzy_and_dict_round_trip():
    fuzzy = jaxhex.load_config(DATA / "records" / "prototype_fuzzy.toml")
    smooth = eqx.tree_at(
        lambda m: m.rods.stiffness,
        fuzzy,
        jaxhex.FuzzyStiffness(
            *(
                getattr(fuzzy.rods.stiffness, k)
                for k in ("C_m", "C_a", "dC_m", "dC_a", "A_1", "A_2")
            ),
            smooth=True,
        ),
    )
    data = jaxhex.config_to_dict(smooth)
    assert data["rods"]["stiffness"]["smooth"] is True
    _assert_identical(smooth, jaxhex.config_from_dict(data))


def test_refusals_write_nothing(tmp_path):
    model = jaxhex.load_prototype()
    out = tmp_path / "x.toml"
    fuzzy = jaxhex.load_config(DATA / "records" / "prototype_fuzzy.toml")
    shifted = eqx.tree_at(lambda m: m.rods.stiffness.shift, fuzzy, jnp.full(6, 0.5))
    with pytest.raises(ValueError, match="shifted"):
        jaxhex.save_config(shifted, out)
    degenerate = eqx.tree_at(lambda m: m.platform.mass, model, jnp.asarray(-1.0))
    with pytest.raises(jaxhex.ConfigError, match="mass"):
        jaxhex.save_config(degenerate, out)
    damped = jaxhex.DampedHexapod(model, [jaxhex.InertialDamper(0.5, [0.0, 0.0, 0.1], 1e4, 10.0)])
    with pytest.raises(TypeError, match="Hexapod"):
        jaxhex.save_config(damped, out)
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_existing_file_is_replaced_atomically(tmp_path):
    out = tmp_path / "robot.toml"
    out.write_text("old", encoding="utf-8")
    jaxhex.save_config(jaxhex.load_prototype(), out)
    assert "[rods.stiffness]" in out.read_text(encoding="utf-8")
    assert [p.name for p in tmp_path.iterdir()] == ["robot.toml"]
