"""`identify`'s arguments at its entry (`jaxhex._identification._arguments`): the
command line's grammar for a free-parameter string, and hostile values fuzzed."""

from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

import jaxhex
from jaxhex._identification._arguments import identify_arguments

from .test_fuzz_api import JUNK, NUMBERS, fuzz_settings

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def record():
    return jaxhex.load_record(ROOT / "data" / "records" / "impulse_linear.csv")


@pytest.fixture(scope="module")
def prototype_robot(record):
    return jaxhex.record_model(record)


def test_identify_reads_a_free_string_with_the_command_line_grammar(prototype_robot, record):
    assert [p.label for p in jaxhex.free_parameters("C,c_h@1/2,xi[0:0.1]")[0]] == [
        "C",
        "c_h@1/2",
        "xi",
    ]
    assert [p.label for p in jaxhex.free_parameters(["C", jaxhex.FreeParameter("xi")])[0]] == [
        "C",
        "xi",
    ]
    for bad, fragment in ((42, "free = 42"), ([jaxhex.FreeParameter("C"), 3], r"free\[1\] = 3")):
        with pytest.raises(jaxhex.InputError, match=fragment):
            jaxhex.identify([record], bad, model=prototype_robot)
    with pytest.raises(jaxhex.InputError, match="lower bound = -5.0"):
        jaxhex.identify([record], "C[-5:2e6]", model=prototype_robot)
    with pytest.raises(jaxhex.InputError, match=r"records\[0\] = 'rec.csv': not a Record"):
        jaxhex.identify(["rec.csv"], "C", model=prototype_robot)


FREE = st.one_of(
    st.sampled_from(["C", "C,c_h", "xi[0:0.1]", "C[-5:2e6]", "C[1:0]", "nope", "", "C@9"]),
    st.lists(st.sampled_from(["C", "xi", 3, None]), max_size=3),
    JUNK,
    NUMBERS,
)
WINDOWS = st.one_of(
    st.lists(NUMBERS, max_size=4),
    st.sampled_from([(0.25, 0.5, 1.0), (0.0, -1.0), (0.5, 0.25), (1.0,)]),
    JUNK,
)


@fuzz_settings(120)
@given(
    which=st.sampled_from(["one", "twice", "junk"]),
    free=FREE,
    windows=WINDOWS,
    starts=st.one_of(st.integers(-2, 5), NUMBERS, JUNK),
    spread=st.one_of(NUMBERS, JUNK),
)
def test_fuzz_identify_arguments(record, prototype_robot, which, free, windows, starts, spread):
    """Whatever `identify` is handed, its entry refuses it as the validation layer
    does (same type, same message) or the layer accepts it; accepted cases are not
    fitted (a fit costs seconds)."""
    records = {"one": [record], "twice": [record, record], "junk": [record, "rec.csv"]}[which]
    try:
        identify_arguments(records, free, windows, starts, spread)
    except ValueError as e:
        assert isinstance(e, jaxhex.InputError), type(e)
        with pytest.raises(jaxhex.InputError) as info:
            jaxhex.identify(
                records,
                free,
                model=prototype_robot,
                windows=windows,
                starts=starts,
                start_spread=spread,
                progress=False,
            )
        assert str(info.value) == str(e)
        return
    assert which == "one"
