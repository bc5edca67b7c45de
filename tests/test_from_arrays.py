"""`Record.from_arrays`: data in memory is a record like a loaded file — the same fit —
and bad arrays are refused with the channel or sample named."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex


@pytest.fixture(scope="module")
def loaded():
    return jaxhex.load_record(jaxhex.example_record("impulse_linear"))


def _from(record, **kw):
    return jaxhex.Record.from_arrays(
        record.ts,
        {c: record.values[:, i] for i, c in enumerate(record.channels)},
        excitation=record.excitation,
        sensors={s.name: s for s in record.sensors},
        **kw,
    )


def test_in_memory_record_holds_the_same_data(loaded):
    import jax

    memory = _from(loaded, config=jaxhex.record_model(loaded))
    for field in ("ts", "values", "sensors", "excitation"):
        a, b = jax.tree.flatten(getattr(loaded, field)), jax.tree.flatten(getattr(memory, field))
        assert a[1] == b[1], field
        assert all(np.array_equal(x, y) for x, y in zip(a[0], b[0])), field
    assert memory.channels == loaded.channels and memory.dt == loaded.dt
    assert memory.observation() == loaded.observation()


@pytest.mark.slow
def test_in_memory_record_fits_like_the_file(loaded):
    model = jaxhex.record_model(loaded)
    memory = _from(loaded, config=model, truth=loaded.truth)
    assert jaxhex.record_model(memory) == model
    free = jaxhex.parse_free("C")
    opts = jaxhex.FitOptions(max_steps=3)
    kw = dict(model=model, start={"C": 1.1e6}, strategy=(), options=opts, progress=False)
    a = jaxhex.identify([loaded], free, **kw)
    b = jaxhex.identify([memory], free, **kw)
    print(f"\nC from the file {a.estimate[0]!r}, from arrays {b.estimate[0]!r}")
    np.testing.assert_array_equal(a.estimate, b.estimate)
    np.testing.assert_array_equal(a.standard_error, b.standard_error)


def test_bad_arrays_are_refused(loaded):
    ts = np.linspace(0.0, 0.01, 21)
    x = np.zeros(21)
    with pytest.raises(jaxhex.RecordError, match="increase uniformly: .* at sample 5"):
        bad = ts.copy()
        bad[5] += 1e-5
        jaxhex.Record.from_arrays(bad, {"x": x})
    with pytest.raises(jaxhex.RecordError, match="'w' is not a measured channel"):
        jaxhex.Record.from_arrays(ts, {"w": x})
    with pytest.raises(jaxhex.RecordError, match="'s1' needs a Sensor named 's1'"):
        jaxhex.Record.from_arrays(ts, {"s1": x})
    with pytest.raises(jaxhex.RecordError, match="'y' has shape"):
        jaxhex.Record.from_arrays(ts, {"y": x[:-1]})
    with pytest.raises(jaxhex.RecordError, match="non-finite"):
        jaxhex.Record.from_arrays(ts, {"z": np.where(ts > 0.005, np.nan, 0.0)})
    rec = jaxhex.Record.from_arrays(
        jnp.asarray(ts), {"x": x, "psi": x}, config=jaxhex.prototype_path()
    )
    assert rec.channels == ("x", "psi") and rec.warnings and rec.dt == pytest.approx(5e-4)
    assert isinstance(jaxhex.record_model(rec), jaxhex.Hexapod)
