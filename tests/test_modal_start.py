"""The start from measured modes: the sensors' linearised readings, the pairing of the
model's modes with the measured ones, and the modal fit from far starts."""

from pathlib import Path

import numpy as np
import pytest

import jaxhex
from jaxhex._identification._modal_start import modal_start, pair_modes, sensor_matrix

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "data" / "records" / "impulse_linear.csv"
SHAPES = np.array(
    [
        [1.0, 0.3 + 0.1j, -0.2],
        [0.5 - 0.2j, 1.0, 0.4],
        [-0.3, 0.6, 1.0 + 0.3j],
        [0.2, -0.8 + 0.2j, 0.5],
    ]
)


@pytest.fixture(scope="module")
def impulse():
    record = jaxhex.load_record(RECORD)
    return record, jaxhex.record_model(record)


def test_pairing_follows_shapes_under_a_swap_of_close_modes():
    """Model modes 2 and 3 are 1 % apart and in the other order than the measured ones:
    frequency alone pairs them wrongly, frequency and MAC rightly; a common ratio of 1.4
    (a stiffness start off by 2) is taken out."""
    f_meas = np.array([12.0, 31.5, 31.8])
    f_model = 1.4 * np.array([12.1, 31.5, 31.8])
    model_shapes = SHAPES[:, [0, 2, 1]]  # model mode 1 has measured mode 2's shape
    pairs, ratio = pair_modes(f_meas, SHAPES, f_model, model_shapes)
    assert {(i, j) for i, j, _ in pairs} == {(0, 0), (1, 2), (2, 1)}
    assert ratio == pytest.approx(1.4, rel=0.02)
    assert all(m > 0.999 for *_, m in pairs)


def test_sensor_matrix_is_the_linearised_reading():
    record = jaxhex.load_record(RECORD)
    s, used = sensor_matrix(record)
    x = np.array([1e-7, -2e-7, 3e-7, 1e-7, 2e-7, -1e-7])
    points = np.stack([np.asarray(q.point) for q in record.sensors])
    directions = np.stack([np.asarray(q.direction) for q in record.sensors])
    exact = np.asarray(jaxhex.sensor_readings(x, points, directions))
    assert used == list(range(6))
    np.testing.assert_allclose(s @ x, exact, rtol=1e-6, atol=1e-18)


@pytest.mark.slow
def test_modal_start_from_far_starts_in_both_directions(impulse):
    """C ×2 with c_h ×½ and the reverse end at the same point near the truth."""
    record, model = impulse
    free = jaxhex.parse_free("C,c_h")
    truth = np.array([p.value_in(model) for p in free])
    ends = []
    for fac in ((2.0, 0.5), (0.5, 2.0)):
        values, info = modal_start(model, free, list(truth * fac), record)
        assert info["used"], info["reason"]
        assert len(info["pairs"]) >= 5
        ends.append(np.array(values))
    np.testing.assert_allclose(ends[0], ends[1], rtol=2e-3)
    np.testing.assert_allclose(ends[0], truth, rtol=0.1)


def test_first_stage_falls_back_to_the_spectrum_start_without_measured_modes():
    from jaxhex._identification._modal_start import first_stage

    full = jaxhex.load_record(
        ROOT / "data" / "records" / "robustness" / "r03_proto_harmonic_linear.csv"
    )
    model = jaxhex.record_model(full)
    # 15 samples of a harmonic drive: no free decay, too few samples for OKID.
    record = jaxhex.Record.from_arrays(
        full.ts[:15],
        {c: full.values[:15, i] for i, c in enumerate(full.channels)},
        excitation=full.excitation,
        sensors={s.name: s for s in full.sensors},
    )
    free = jaxhex.parse_free("C,c_h")
    values = [2 * p.value_in(model) for p in free]
    out, info = first_stage(("modal", "spectrum"), model, free, values, record, False, None)
    assert out == values and not info["used"]
    assert info["fallback"] == "spectrum" and "too few" in info["reason"]
    _, info = first_stage(("modal",), model, free, values, record, False, None)
    assert info["fallback"] is None
