"""Free parameters named in Python: labels, a mapping label → start, objects, or the
command line's string — all the same parameters."""

import pytest

import jaxhex


def _labels(free):
    params, starts = jaxhex.free_parameters(free)
    return [p.label for p in params], starts


def test_every_way_names_the_same_parameters():
    want = ["C", "c_h"]
    assert _labels(["C", "c_h"]) == (want, {})
    assert _labels("C,c_h") == (want, {})
    assert _labels(jaxhex.parse_free("C,c_h")) == (want, {})
    assert _labels([jaxhex.FreeParameter("C"), "c_h"]) == (want, {})
    assert _labels({"C": 1.3e6, "c_h": None}) == (want, {"C": 1.3e6})
    params, _ = jaxhex.free_parameters({"C@1/2": 2e6, "xi[0.001:0.05]": None})
    assert [p.label for p in params] == ["C@1/2", "xi"] and params[0].rods == (1, 2)
    assert (params[1].lower, params[1].upper) == (0.001, 0.05)
    assert jaxhex.free_parameters(jaxhex.FreeParameter("E"))[0][0].label == "E"


def test_bad_names_are_clear_errors():
    with pytest.raises(ValueError, match="unknown free parameter 'stiffness'"):
        jaxhex.free_parameters({"stiffness": 1.0})
    with pytest.raises(ValueError, match="one parameter per entry"):
        jaxhex.free_parameters(["C,c_h"])
    with pytest.raises(ValueError, match="FreeParameter objects or labels"):
        jaxhex.free_parameters([3])


def test_identify_takes_the_starts_of_a_mapping_and_start_wins():
    # Checked before any compilation: a start outside the domain names the parameter.
    record = jaxhex.Record.from_arrays([0.0, 1e-3, 2e-3], {"x": [0.0, 0.0, 0.0]})
    model = jaxhex.load_prototype()
    with pytest.raises(ValueError, match="C: a log-transformed value must be > 0"):
        jaxhex.identify([record], {"C": -1.0}, model=model)
    with pytest.raises(ValueError, match="C: a log-transformed value must be > 0"):
        jaxhex.identify([record], {"C": 1e6}, model=model, start={"C": -2.0})
