"""The shipped example data: every name resolves to a file that loads."""

import pytest

import jaxhex


def test_every_example_loads():
    names = jaxhex.example_names()
    for name in names["configs"]:
        path = jaxhex.example_config(name)
        assert path.is_file(), path
        if name != "paper001_stop":  # a [stop] table, not a robot
            assert isinstance(jaxhex.load_config(path), jaxhex.Hexapod)
    for name in names["records"]:
        record = jaxhex.load_record(jaxhex.example_record(name))
        assert record.truth and isinstance(jaxhex.record_model(record), jaxhex.Hexapod), name
    assert len(names["records"]) == 19


def test_names_are_forgiving_and_errors_list_the_known_ones():
    a = jaxhex.example_record("impulse_linear")
    assert jaxhex.example_record("jaxhex:impulse_linear") == a
    assert jaxhex.example_record("records/impulse_linear.csv") == a
    assert jaxhex.example_config("jaxhex:octahedron").name == "octahedron.toml"
    assert jaxhex.example_config() == jaxhex.prototype_path()
    with pytest.raises(ValueError, match="known: impulse_linear"):
        jaxhex.example_record("impulse")
    with pytest.raises(ValueError, match="known: prototype, octahedron"):
        jaxhex.example_config("cube")
