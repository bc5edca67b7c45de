"""Property-based fuzzing of the Python API's constructors (hypothesis, fixed seed),
the companion of `test_fuzz.py` (the command line); `identify`'s arguments are fuzzed
in `test_arguments.py`.

Every argument is drawn from hostile values: NaN, infinities, negative and huge
numbers, booleans, strings, None, dicts, ragged and wrong-length lists. For every case
the call must either succeed with values in their domain or raise a `ValueError` kin
(`jaxhex.InputError`, `RecordError`, …) with a message naming the argument, never
another exception (a `TypeError`, `AttributeError`, a bare NumPy error).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

import jaxhex

from .test_fuzz import fuzz_settings

ROOT = Path(__file__).resolve().parents[1]


NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e-2, max_value=1e-2),
    st.integers(min_value=-10, max_value=10),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, -5e-4, 5e-4, 1e-5, 1.0]),
)
JUNK = st.one_of(
    st.booleans(),
    st.text(max_size=6),
    st.none(),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=2),
    st.lists(st.text(max_size=2), min_size=1, max_size=3),
)
VECTORS = st.one_of(
    st.lists(NUMBERS, min_size=6, max_size=6),
    st.lists(NUMBERS, min_size=0, max_size=8),
    st.lists(st.one_of(NUMBERS, JUNK), min_size=1, max_size=6),
    st.lists(st.lists(NUMBERS, max_size=3), min_size=1, max_size=3),
)
HOSTILE = st.one_of(NUMBERS, NUMBERS, JUNK, VECTORS)


def _refused_cleanly(call):
    """Run `call`; True if it succeeded, False if it raised a `ValueError` kin with a
    message; anything else fails the test."""
    try:
        call()
    except ValueError as e:
        assert str(e).strip(), f"{type(e).__name__} without a message"
        return False
    return True


def _finite(*arrays) -> bool:
    return all(np.all(np.isfinite(np.asarray(a, dtype=float))) for a in arrays)


@fuzz_settings(150)
@given(
    kind=st.sampled_from(["HalfSine", "Tap", "Step", "Harmonic"]), a=HOSTILE, b=HOSTILE, c=HOSTILE
)
def test_fuzz_signal_constructors(kind, a, b, c):
    made = {}

    def build():
        made["signal"] = getattr(jaxhex, kind)(a, b, c)

    if _refused_cleanly(build):
        sig = made["signal"]
        leaves = [np.asarray(v) for v in vars(sig).values() if hasattr(v, "shape")]
        assert all(v.shape == (6,) for v in leaves) and _finite(*leaves)
        if kind in ("HalfSine", "Tap"):
            assert np.all(np.asarray(sig.duration) > 0) and np.all(np.asarray(sig.start) >= 0)
        if kind == "Step":
            assert np.all(np.asarray(sig.rise_time) >= 0) and np.all(np.asarray(sig.start) >= 0)
        if kind == "Harmonic":
            assert np.all(np.asarray(sig.omega) > 0)


@fuzz_settings(100)
@given(rod=st.one_of(st.integers(-2, 8), JUNK, NUMBERS), amplitude=HOSTILE, duration=HOSTILE)
def test_fuzz_impulse(rod, amplitude, duration):
    made = {}

    def build():
        made["signal"] = jaxhex.impulse(rod, amplitude, duration)

    if _refused_cleanly(build):
        assert isinstance(rod, int) and 1 <= rod <= 6
        assert np.all(np.asarray(made["signal"].duration) > 0)


NAMES = st.one_of(
    st.sampled_from(["C", "E", "xi", "xi_2", "c_h", "h_h", "b_r", "m_j", "mass", "C_m", "dC_m"]),
    st.sampled_from(["offset", "delay", "spread"]),
    st.text(max_size=4),
)
BOUNDS = st.one_of(st.none(), NUMBERS, JUNK)


@fuzz_settings(150)
@given(name=NAMES, lower=BOUNDS, upper=BOUNDS)
def test_fuzz_free_parameter(name, lower, upper):
    made = {}

    def build():
        channel = "s1" if name == "offset" else None
        made["p"] = jaxhex.FreeParameter(name, lower=lower, upper=upper, channel=channel)

    if _refused_cleanly(build):
        p = made["p"]
        info = jaxhex.PARAMETERS.get(p.name)
        for bound in (p.lower, p.upper):
            assert bound is None or math.isfinite(bound)
        if info is not None and info.domain != "any":
            assert p.lower is None or p.lower >= 0
        if info is not None and info.domain == "unit":
            assert p.upper is None or p.upper <= 1


@fuzz_settings(120)
@given(name=NAMES, left=HOSTILE, peak=HOSTILE, right=HOSTILE)
def test_fuzz_fuzzy_parameter(name, left, peak, right):
    made = {}

    def build():
        made["p"] = jaxhex.FuzzyParameter(name, left, peak, right)

    if _refused_cleanly(build):
        n = made["p"].number
        lo, pk, hi = float(n.left), float(n.peak), float(n.right)
        assert _finite(lo, pk, hi) and lo <= pk <= hi and lo < hi


@fuzz_settings(100)
@given(value=HOSTILE)
def test_fuzz_linear_stiffness(value):
    made = {}

    def build():
        made["law"] = jaxhex.LinearStiffness(value)

    if _refused_cleanly(build):
        c = np.asarray(made["law"].C)
        assert _finite(c) and np.all(c > 0) and np.all(c <= 1e13)


TIMES = st.one_of(
    st.just(list(np.arange(6) * 1e-3)),
    st.lists(st.one_of(NUMBERS, JUNK), min_size=0, max_size=7),
    JUNK,
)
CHANNELS = st.one_of(st.sampled_from(["x", "psi", "s1", "r1", "t"]), st.text(max_size=3))


@fuzz_settings(150)
@given(ts=TIMES, channel=CHANNELS, values=st.one_of(VECTORS, JUNK, NUMBERS))
def test_fuzz_record_from_arrays(ts, channel, values):
    made = {}

    def build():
        made["r"] = jaxhex.Record.from_arrays(ts, {channel: values})

    if _refused_cleanly(build):
        r = made["r"]
        assert _finite(r.ts, r.values) and r.values.shape == (r.ts.shape[0], 1)
        assert np.all(np.diff(np.asarray(r.ts)) > 0)
