"""The rod modes a fuzzy sweep simulates: the band reduction chosen once for every
member, at the α = 0 box's corners, and its envelopes against the full model's."""

from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex
from jaxhex._sweeps._rod_modes import sweep_rod_modes

DATA = Path(__file__).resolve().parents[1] / "data"
TS = np.arange(41) * 5e-4  # 0.5 ms outputs: the band's edge at 1 kHz


def _corners(params):
    lo = [float(p.number.left) for p in params]
    hi = [float(p.number.right) for p in params]
    return np.array([[a, b] for a in (lo[0], hi[0]) for b in (lo[1], hi[1])])


def test_the_corner_with_the_softest_rods_decides_the_modes_kept():
    """The stiff-rod robot (first rod mode ≈ 2.9 kHz) with `C_m` fuzzy down to a ninth
    (rod frequencies down to a third): the softest corner keeps more modes than the
    nominal robot, and the sweep's model keeps as many."""
    model = jaxhex.load_config(DATA / "stiff_rods.toml")
    nominal = jaxhex.BandReduction().choose(model, TS)[1]
    params = [
        jaxhex.FuzzyParameter("C_m", 2.2e6, 2.0e7, 2.2e7),
        jaxhex.FuzzyParameter("A_1", 4e-6, 6e-6, 8e-6),
    ]
    swept, choice = sweep_rod_modes(model, params, _corners(params), TS, jaxhex.BandReduction())
    assert choice.reduced and nominal.reduced
    assert choice.n_dynamic > nominal.n_dynamic
    assert swept.variant.n_dynamic == choice.n_dynamic
    for row in _corners(params):  # every corner's own choice keeps at most as many
        corner = jaxhex.apply_parameters(model, params, jnp.asarray(row))
        assert jaxhex.BandReduction().choose(corner, TS)[1].n_dynamic <= choice.n_dynamic
    # The swept model keeps the robot's own parameters: only the rod variant changed.
    assert np.array_equal(
        np.asarray(swept.rods.stiffness.C_m), np.asarray(model.rods.stiffness.C_m)
    )


def test_soft_rods_the_full_model_and_the_exact_path_keep_the_model():
    params = [jaxhex.FuzzyParameter("C_m", 1.0e6, 1.2e6, 1.4e6)]
    corners = np.array([[1.0e6], [1.4e6]])
    proto = jaxhex.load_config(DATA / "records" / "prototype_fuzzy.toml")
    kept, choice = sweep_rod_modes(proto, params, corners, TS, jaxhex.BandReduction())
    assert kept is proto and not choice.reduced
    stiff = jaxhex.load_config(DATA / "stiff_rods.toml")
    kept, choice = sweep_rod_modes(stiff, params, corners, TS, jaxhex.FullModel())
    assert kept is stiff and not choice.reduced
    linear = jaxhex.load_config(DATA / "prototype.toml").with_options(kinematics="linear")
    params = [jaxhex.FuzzyParameter("C", 1.0e6, 1.2e6, 1.4e6)]
    assert sweep_rod_modes(linear, params, corners, TS, jaxhex.BandReduction()) == (linear, None)


def test_a_reduction_must_be_an_object():
    model = jaxhex.load_config(DATA / "stiff_rods.toml")
    exc = jaxhex.Excitation(drive=jaxhex.impulse(1, 1e-5, 2e-3, 1e-3))
    params = [jaxhex.FuzzyParameter("C_m", 1.8e7, 2.0e7, 2.2e7)]
    with pytest.raises(jaxhex.InputError, match="reduction = 'band'"):
        jaxhex.fuzzy_sweep(model, exc, TS, params, (0.0, 1.0), reduction="band")


@pytest.mark.slow  # the full stiff-rod model takes ≈ 200 000 steps per simulated second
def test_reduced_envelopes_equal_the_full_models_within_the_band():
    """A 20 ms sweep of `C_m` and `A_1` on the stiff-rod robot under a 2 ms half-sine
    in rod 1, with the default reduction and with every mode: the envelopes agree to
    1e-3 of their range (the choice's bound on the rods' end stiffness at the band's
    edge), and the sweep says what it kept."""
    model = jaxhex.load_config(DATA / "stiff_rods.toml")
    exc = jaxhex.Excitation(drive=jaxhex.impulse(1, 100e-6, 2e-3, 2e-3))
    params = [
        jaxhex.FuzzyParameter("C_m", 1.8e7, 2.0e7, 2.2e7),
        jaxhex.FuzzyParameter("A_1", 4e-6, 6e-6, 8e-6),
    ]
    kwargs = dict(method="vertex", max_steps=400_000)
    reduced = jaxhex.fuzzy_sweep(model, exc, TS, params, (0.0, 1.0), **kwargs)
    full = jaxhex.fuzzy_sweep(
        model, exc, TS, params, (0.0, 1.0), reduction=jaxhex.FullModel(), **kwargs
    )
    assert "condensed" in reduced.rod_modes and "rod modes:" in reduced.summary()
    assert full.rod_modes.startswith("all 12 kept")
    scale = np.max(np.abs(np.asarray(full.upper)), axis=(0, 1))  # per channel
    for a, b in ((reduced.lower, full.lower), (reduced.upper, full.upper)):
        err = np.max(np.abs(np.asarray(a) - np.asarray(b)), axis=(0, 1)) / scale
        print(f"\nrelative envelope difference per channel: {err}")
        assert np.all(err < 1e-3), err
