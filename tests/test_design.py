"""Experiment design: the design gradient against finite differences, the Fisher
information against the fit's own uncertainty, the amplitude set by the sensor ranges,
the shipped record's predicted errors; slow: a designed experiment with a rod channel
meets the ξ and C targets, predicted and realised."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex
from jaxhex._identification._design import (
    DesignSpace,
    ExperimentDesign,
    _Search,
    design_errors,
    design_value_and_grad,
    reference_values,
)
from jaxhex._identification._design_check import predict_design, record_errors

FREE = jaxhex.parse_free("C,xi")


@pytest.fixture(scope="module")
def small(prototype):
    return prototype.with_options(n_modes=2)


def short_design(kind="impulse", lasers=2):
    sensors = (
        jaxhex.Sensor("s1", [0.168, 0.008, 0.02], [1.0, 0.0, 0.0]),
        jaxhex.Sensor("s2", [0.148, 0.008, 0.03], [0.0, 0.0, 1.0]),
    )[:lasers]
    rods = (jaxhex.RodSensor("r1", 1, "displacement", 0.4),)
    return ExperimentDesign(
        kind,
        1,
        jnp.asarray(2e-4),
        jnp.asarray(6e-4),
        jnp.asarray(120.0),
        jnp.asarray(0.01),
        sensors,
        rods,
        start=2e-3,
        length=0.04,
        dt=5e-4,
    )


@pytest.mark.parametrize("kind", ["impulse", "tap", "harmonic", "packet"])
def test_the_sidecar_tables_are_the_designed_experiment(kind):
    # What `jaxhex design --sidecar` writes, read back as a record's excitation, is the
    # drive the design was optimised for (every rod, drive and its rate).
    design = dataclasses.replace(short_design(kind), rod=2)
    tables = design.tables()
    back = jaxhex.excitation_from_dicts(tables["excitation"])
    ts = jnp.linspace(0.0, 0.04, 801)
    a, b = jax.vmap(design.excitation().inputs)(ts), jax.vmap(back.inputs)(ts)
    assert float(jnp.max(jnp.abs(a.drive))) > 0
    np.testing.assert_allclose(np.asarray(b.drive), np.asarray(a.drive), rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(
        np.asarray(b.drive_rate), np.asarray(a.drive_rate), rtol=1e-12, atol=1e-15
    )
    assert [s["name"] for s in tables["rod_sensor"]] == ["r1"]


@pytest.mark.slow
def test_design_gradient_matches_finite_differences(small):
    space = DesignSpace(move_lasers=True)
    search = _Search(short_design(), space)
    refs = jnp.asarray(reference_values(small, FREE))
    u0 = jnp.asarray(search.to_u(search.base)) + 0.3 * jnp.sin(jnp.arange(14.0))
    value, grad = (np.asarray(a) for a in design_value_and_grad(u0, search, small, FREE, refs))
    names = search.names()
    assert names[:2] == ["duration", "position:r1"] and len(names) == 14
    for j in [0, 1, 2, 5, 9, 13]:  # duration, position, a point and a beam of each laser
        h = 1e-3
        e = jnp.zeros(u0.shape[0]).at[j].set(h)
        up = float(design_value_and_grad(u0 + e, search, small, FREE, refs)[0])
        down = float(design_value_and_grad(u0 - e, search, small, FREE, refs)[0])
        fd = (up - down) / (2 * h)
        err = abs(grad[j] - fd) / max(abs(fd), 1e-3 * np.max(np.abs(grad)))
        print(f"{names[j]}: gradient {grad[j]:.6e}, central difference {fd:.6e}, {err:.1e}")
        assert err < 2e-3


@pytest.mark.slow
def test_predicted_errors_are_the_fits_errors(small):
    # A noise-free record of a design, fitted from its truth: the fit's nominal standard
    # errors (Gauss–Newton at the optimum) are the design's Fisher prediction.
    design = short_design()
    space = DesignSpace(margin=1.0, amplitude=(1e-9, 1.0))
    se, amp, _ = design_errors(small, FREE, design, space)
    design = dataclasses.replace(design, amplitude=amp)
    clean = np.asarray(predict_design(small, design))
    names = ["s1", "s2", "r1"]
    rec = jaxhex.Record.from_arrays(
        design.ts,
        {c: clean[:, j] for j, c in enumerate(names)},
        excitation=design.excitation(),
        sensors={s.name: s for s in design.sensors},
        rod_sensors={s.name: s for s in design.rod_sensors},
    )
    fit = jaxhex.identify([rec], FREE, model=small, strategy=(), insist=["C", "xi"], progress=False)
    truth = reference_values(small, FREE)
    rel = np.asarray(fit.standard_error) / truth
    print("predicted", np.asarray(se), "fit", rel)
    np.testing.assert_allclose(rel, np.asarray(se), rtol=1e-4)
    # the amplitude puts the largest reading at the edge of its range
    ranges = np.array([float(s.range) for s in (*design.sensors, *design.rod_sensors)])
    np.testing.assert_allclose(np.max(np.abs(clean) / (ranges / 2)), 1.0, rtol=1e-9)


def test_the_shipped_record_does_not_determine_xi(prototype):
    # The finding, from the Fisher information of impulse_linear as recorded:
    # ξ to ≈ 92 %, C and c_h to a few 0.1 %.
    record = jaxhex.load_record(jaxhex.example_record("impulse_linear"))
    free = jaxhex.parse_free("C,c_h,xi")
    se = record_errors(prototype, free, record)
    print("impulse_linear predicted relative SE:", se)
    assert 0.8 < se[2] < 1.05
    assert se[0] < 1e-3 and se[1] < 3e-3


@pytest.mark.slow
def test_a_designed_experiment_with_a_rod_channel_determines_xi(prototype):
    # The design on the prototype (free C, c_h, a shared ξ; the six shipped lasers and
    # one laser on the driven rod) and 20 noisy records of it: predicted and realised
    # relative standard errors of ξ ≤ 20 % and of C ≤ 0.5 %, realised within ±30 % of
    # the predicted ones.
    from jaxhex._identification._design_check import design_experiment

    record = jaxhex.load_record(jaxhex.example_record("impulse_linear"))
    free = jaxhex.parse_free("C,c_h,xi")
    like = dataclasses.replace(
        short_design(),
        sensors=record.sensors,
        length=0.3,
        rod_sensors=(jaxhex.RodSensor("r1", 1, "displacement", 0.5),),
    )
    report = design_experiment(
        prototype, free, like, DesignSpace(kinds=("impulse", "tap")), baseline=record, check=20
    )
    print(report.summary())
    predicted = report.design_se
    realised = np.asarray(report.check["realised_relative_se"])
    assert report.baseline_se[2] > 0.8  # the shipped design: ξ to ≈ 92 %
    assert predicted[2] <= 0.20 and realised[2] <= 0.20
    assert predicted[0] <= 0.005 and realised[0] <= 0.005
    ratio = realised / predicted
    assert np.all((0.7 <= ratio) & (ratio <= 1.3)), ratio
