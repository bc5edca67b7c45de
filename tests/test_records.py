"""Measurement records (docs/records.md): every rejection names file, line and column;
writing and loading round-trip exactly; the laser-sensor model against closed-form
geometry and its derivative; excitations and robot models built from the sidecar."""

import datetime
import math
import re
import tomllib

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import jaxhex  # noqa: E402
from jaxhex import (  # noqa: E402
    Record,
    RecordError,
    Sensor,
    load_record,
    pose_channels,
    predict_channels,
    rotation_matrix_from_vector,
    sensor_readings,
    toml_dumps,
    write_record,
)

DT = 5e-4
SENSOR = '[[sensor]]\nname = "s1"\npoint = [0.15, 0.0, 0.0]\ndirection = [1.0, 0.0, 0.0]\n'


def make(tmp_path, csv_text, toml_text=None, stem="rec"):
    path = tmp_path / f"{stem}.csv"
    path.write_text(csv_text, encoding="utf-8")
    if toml_text is not None:
        path.with_suffix(".toml").write_text(toml_text, encoding="utf-8")
    return path


def table(header, rows):
    return header + "\n" + "".join(",".join(str(c) for c in row) + "\n" for row in rows)


def good_rows(n=5, width=2):
    return [[f"{i * DT:.10e}"] + [f"{1e-6 * (i + j):.10e}" for j in range(width)] for i in range(n)]


def rejects(path, line, column, *, file=None, match=None):
    """Load `path`, expect a RecordError naming `file` (default: the CSV), `line N` and
    the column; return the message."""
    with pytest.raises(RecordError) as info:
        load_record(path)
    msg = str(info.value)
    assert str(file or path) in msg, msg
    if line is not None:
        assert re.search(rf"\bline {line}\b", msg), msg
    if column is not None:
        assert column in msg, msg
    if match is not None:
        assert re.search(match, msg), msg
    return msg


# Signals are PyTrees: one compiled evaluator serves every signal of a structure.
_evaluate = jax.jit(lambda signal, times: jax.vmap(signal)(times))


def evaluate(signal, times):
    return np.asarray(_evaluate(signal, jnp.asarray(times, dtype=float)))


def representable(x):
    """Round to the values `%.10e` writes exactly."""
    return np.vectorize(lambda v: float(f"{v:.10e}"))(np.asarray(x, dtype=float))


# --------------------------------------------------------------------------------------
# CSV rejections
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, line, column, match",
    [
        ("", 1, "'t'", "empty"),
        ("\n\n", 1, "'t'", "empty"),
        (table("x,y", good_rows()), 1, "'t'", "missing"),
        (table("x,t", good_rows()), 1, "'t'", "first"),
        (table("t,x,x", good_rows()), 1, "'x'", "duplicate"),
        (table("t,x,foo", good_rows()), 1, "'foo'", "unknown"),
        (table("t,X", good_rows(width=1)), 1, "'X'", "unknown"),
        (table("t,s01", good_rows(width=1)), 1, "'s01'", "unknown"),
        (table("t,x,d7", good_rows()), 1, "'d7'", "unknown"),
        (table("t,x,u1", good_rows()), 1, "'u1'", "unknown"),
        (table("t,x,", good_rows()), 1, "#3", "empty column name"),
        (table("t,d1,u01", good_rows()), 1, "d1", "no measured channel"),
        (table("t,x", []), 2, "'t'", "at least 2 samples"),
        (table("t,x", good_rows(1, 1)), 3, "'t'", "at least 2 samples"),
    ],
)
def test_header_and_size_rejections(tmp_path, text, line, column, match):
    rejects(make(tmp_path, text), line, column, match=match)


def test_row_with_wrong_number_of_cells(tmp_path):
    rows = good_rows(5, 3)
    short = [r[:] for r in rows]
    short[2] = short[2][:2]  # line 4 lacks y and z
    rejects(make(tmp_path, table("t,x,y,z", short)), 4, "'y'", match="missing cell")
    long = [r[:] for r in rows]
    long[3] = long[3] + ["1.0"]  # line 5 has a fifth cell
    rejects(make(tmp_path, table("t,x,y,z", long)), 5, "'z'", match="extra cell")


@pytest.mark.parametrize(
    "cell, match",
    [
        ("abc", "not a number"),
        ("1_0", "not a number"),
        ("0x10", "not a number"),
        ('"1.0"', "not a number"),
        ("", "empty cell"),
        ("  ", "empty cell"),
        ("nan", "NaN and inf"),
        ("NaN", "NaN and inf"),
        ("inf", "NaN and inf"),
        ("-Infinity", "NaN and inf"),
        ("1e999", "overflows"),
    ],
)
def test_bad_cells(tmp_path, cell, match):
    rows = good_rows(6, 2)
    rows[3][2] = cell  # line 5, column y
    rejects(make(tmp_path, table("t,x,y", rows)), 5, "'y'", match=match)


def test_blank_line_inside_rejected_but_trailing_ones_ignored(tmp_path):
    text = table("t,x", good_rows(4, 1))
    lines = text.splitlines(keepends=True)
    rejects(make(tmp_path, "".join(lines[:3] + ["\n"] + lines[3:])), 4, None, match="empty row")
    assert load_record(make(tmp_path, text + "\n\n  \n")).ts.shape == (4,)


@pytest.mark.parametrize("t3", [1.0e-3, 0.9e-3])  # equal to, then before, line 3's time
def test_time_must_increase(tmp_path, t3):
    rows = good_rows(6, 1)
    rows[3][0] = repr(t3)
    rejects(make(tmp_path, table("t,x", rows)), 5, "'t'", match="increase strictly")


def test_time_must_be_uniform_within_the_documented_tolerance(tmp_path):
    rows = good_rows(8, 1)
    ts = np.arange(8) * DT
    ts[5:] += 2e-6 * DT  # the step into line 7 is off by 2e-6·Δt > 1e-6·median
    for row, t in zip(rows, ts):
        row[0] = repr(float(t))
    rejects(make(tmp_path, table("t,x", rows)), 7, "'t'", match="non-uniform")
    ts[5:] -= 1.5e-6 * DT  # 0.5e-6·Δt: accepted
    for row, t in zip(rows, ts):
        row[0] = repr(float(t))
    assert load_record(make(tmp_path, table("t,x", rows))).dt == pytest.approx(DT, rel=1e-6)


def test_crlf_and_bom_keep_line_numbers(tmp_path):
    rows = good_rows(5, 1)
    rows[2][1] = "oops"
    text = "\ufeff" + table("t,x", rows).replace("\n", "\r\n")
    rejects(make(tmp_path, text), 4, "'x'", match="not a number")


def test_missing_file_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.csv"):
        load_record(tmp_path / "nope.csv")


# --------------------------------------------------------------------------------------
# Sidecar rejections
# --------------------------------------------------------------------------------------


def test_sensor_channel_needs_a_sensor_table(tmp_path):
    text = table("t,x,s1", good_rows())
    rejects(make(tmp_path, text), 1, "'s1'", match=r"needs a \[\[sensor\]\] table")
    other = SENSOR.replace('"s1"', '"s2"')
    path = make(tmp_path, table("t,s1,s2", good_rows()), other)
    rejects(path, 1, "'s1'", match=r"no \[\[sensor\]\] table named 's1'")


def test_sensor_table_needs_a_column(tmp_path):
    toml = 'description = "x"\n\n' + SENSOR + "\n" + SENSOR.replace('"s1"', '"s2"')
    path = make(tmp_path, table("t,s1", good_rows(width=1)), toml)
    # The second table's name is on line 9.
    rejects(path, 9, "'s2'", file=path.with_suffix(".toml"), match="has no column")


def test_readings_outside_the_sensor_range(tmp_path):
    rows = good_rows(6, 2)
    toml = SENSOR + "range = 2.0e-3\n"
    rows[4][2] = "1.0e-3"  # exactly range/2: accepted
    assert load_record(make(tmp_path, table("t,x,s1", rows), toml)).values.shape == (6, 2)
    rows[3][2] = "-1.0000001e-3"  # line 5
    rows[5][1] = "5.0"  # a pose channel has no range
    msg = rejects(make(tmp_path, table("t,x,s1", rows), toml), 5, "'s1'", match="outside")
    assert "1.0000001e-03" in msg or "0.0010000001" in msg


@pytest.mark.parametrize(
    "toml, line, column",
    [
        ('description = "unterminated\n', 1, 28),
        ("a = 1\nb = = 2\n", 2, 5),
        ("[meta]\nx = [1, 2\n", 3, 1),
    ],
)
def test_sidecar_that_does_not_parse(tmp_path, toml, line, column):
    path = make(tmp_path, table("t,x", good_rows(width=1)), toml)
    msg = rejects(path, line, None, file=path.with_suffix(".toml"), match="not valid TOML")
    assert f"column {column}" in msg


def test_unknown_sidecar_keys(tmp_path):
    csv_text = table("t,s1", good_rows(width=1))
    path = make(tmp_path, csv_text, 'description = "a"\n\nsensors = 3\n')
    side = path.with_suffix(".toml")
    rejects(path, 3, "'sensors'", file=side, match="unknown key")
    path = make(tmp_path, csv_text, SENSOR + "gain = 2.0\n")
    msg = rejects(path, 5, "'gain'", file=side, match=r"\[\[sensor\]\] #1")
    assert "unknown key" in msg


def test_sidecar_lines_are_found_past_multiline_values(tmp_path):
    toml = (
        'description = """a header-like line inside a string:\n[[sensor]]\nend"""\n'
        "[meta]\n"
        "grid = [\n  [1.0],\n  [2.0],\n]  # [[sensor]] in a comment\n"
        + SENSOR
        + "\n"
        + SENSOR.replace('"s1"', '"s2"')
        + "offset = 1.0\n"
    )
    path = make(tmp_path, table("t,s1,s2", good_rows()), toml)
    assert toml.splitlines()[17] == "offset = 1.0"
    rejects(path, 18, "'offset'", file=path.with_suffix(".toml"), match=r"#2 \(s2\)")


@pytest.mark.parametrize(
    "extra, key, match",
    [
        ("range = -1.0\n", "range", "must be > 0"),
        ("noise = -1e-9\n", "noise", "must be >= 0"),
        ("resolution = 'fine'\n", "resolution", "must be a number"),
    ],
)
def test_bad_sensor_values(tmp_path, extra, key, match):
    path = make(tmp_path, table("t,s1", good_rows(width=1)), SENSOR + extra)
    rejects(path, 5, key, file=path.with_suffix(".toml"), match=match)


def test_bad_sensor_vectors(tmp_path):
    csv_text = table("t,s1", good_rows(width=1))
    path = make(tmp_path, csv_text, SENSOR.replace("[0.15, 0.0, 0.0]", "[0.15, 0.0]"))
    rejects(path, 3, "point", file=path.with_suffix(".toml"), match="list of 3")
    path = make(tmp_path, csv_text, SENSOR.replace("[1.0, 0.0, 0.0]", "[0.0, 0.0, 0.0]"))
    rejects(path, 1, "direction", file=path.with_suffix(".toml"), match="non-zero")
    path = make(tmp_path, csv_text, SENSOR.replace('"s1"', '"laser"'))
    rejects(path, 2, "'laser'", file=path.with_suffix(".toml"), match="must be 's1'")


def test_config_path_that_does_not_exist(tmp_path):
    path = make(tmp_path, table("t,x", good_rows(width=1)), 'config = "robots/none.toml"\n')
    rejects(path, 1, "robots/none.toml", file=path.with_suffix(".toml"), match="not found")


def test_bad_config_is_wrapped(tmp_path):
    # The record holds where its robot is described; resolving it (record_model) checks
    # the configuration and names the sidecar, its line and the configuration's field.
    with open(jaxhex.prototype_path(), "rb") as f:
        config = tomllib.load(f)
    config["model"]["n_modes"] = 0
    path = make(tmp_path, table("t,x", good_rows(width=1)), toml_dumps({"config": config}))
    rec = load_record(path)
    with pytest.raises(RecordError) as info:
        jaxhex.record_model(rec)
    msg = str(info.value)
    assert str(path.with_suffix(".toml")) in msg and re.search(r"\bline 1\b", msg), msg
    assert "n_modes" in msg and re.search(r"\[config\]", msg), msg


def test_bad_excitation_table_names_the_table(tmp_path):
    toml = '[[excitation]]\nkind = "impulse"\nrod = 1\n\n[[excitation]]\nkind = "step"\nrod = 9\n'
    path = make(tmp_path, table("t,x", good_rows(width=1)), toml)
    msg = rejects(path, 5, None, file=path.with_suffix(".toml"), match=r"\[\[excitation\]\] #2")
    assert "rod = 9" in msg
    path = make(tmp_path, table("t,x", good_rows(width=1)), '[[excitation]]\nkind = "chirp"\n')
    rejects(path, 1, None, file=path.with_suffix(".toml"), match="kind must be one of")


def test_sampled_excitation_needs_input_columns(tmp_path):
    csv_text = table("t,x,d1", good_rows())
    path = make(tmp_path, csv_text, '[[excitation]]\nkind = "sampled"\ntarget = "base"\n')
    rejects(path, 1, "u01", file=path.with_suffix(".toml"), match="needs")
    twice = '[[excitation]]\nkind = "sampled"\n\n[[excitation]]\nkind = "sampled"\n'
    rejects(
        make(tmp_path, csv_text, twice),
        4,
        None,
        match="second sampled",
        file=path.with_suffix(".toml"),
    )


# --------------------------------------------------------------------------------------
# Round trip and the TOML writer
# --------------------------------------------------------------------------------------

SIDECAR = {
    "config": "prototype.toml",
    "description": 'impulse in rod 1, "quoted"\nsecond line',
    "meta": {"operator": "Müller", "run": 3, "ok": True, "when": datetime.date(2026, 12, 1)},
    "sensor": [
        {"name": "s1", "point": [0.15, 0.0, 0.0], "direction": [1.0, 0.0, 0.0]},
        {
            "name": "s2",
            "point": [0.0, 0.15, 0.0],
            "direction": [0.0, 1.0, 0.0],
            "range": 4.0e-3,
            "noise": 1e-7,
            "resolution": 1e-8,
        },
    ],
    "excitation": [{"kind": "impulse", "rod": 1, "amplitude": 1e-5, "duration": 5e-4}],
    "truth": {"C": [1e6, 1.1e6, 0.9e6, 1e6, 1e6, 1e6], "note": "synthetic"},
}


@pytest.fixture
def proto_copy(tmp_path):
    target = tmp_path / "prototype.toml"
    target.write_bytes(jaxhex.prototype_path().read_bytes())
    return target


def test_round_trip_is_exact(tmp_path, proto_copy):
    rng = np.random.default_rng(0)
    n = 400
    ts = representable(0.25 + np.arange(n) * DT)
    channels = {
        "phi": representable(rng.normal(0, 1e-5, n)),
        "s2": representable(rng.uniform(-2e-3, 2e-3, n)),
        "x": representable(rng.normal(0, 1e-6, n)),
        "d3": representable(rng.normal(0, 1e-6, n)),
        "s1": representable(rng.uniform(-1e-3, 1e-3, n)),
    }
    path = write_record(tmp_path / "rec.csv", ts, channels, SIDECAR)
    rec = load_record(path)
    assert isinstance(rec, Record)
    assert rec.path == path and rec.sidecar == path.with_suffix(".toml")
    np.testing.assert_array_equal(np.asarray(rec.ts), ts)
    assert rec.channels == ("phi", "s2", "x", "s1") and rec.inputs == ("d3",)
    for name, col in channels.items():
        np.testing.assert_array_equal(np.asarray(rec.column(name)), col)
    assert rec.description == SIDECAR["description"]
    assert rec.meta == SIDECAR["meta"] and rec.truth == SIDECAR["truth"]
    assert [s.name for s in rec.sensors] == ["s2", "s1"]  # CSV order
    s2 = rec.sensors[0]
    assert float(s2.range) == 4e-3 and float(s2.noise) == 1e-7 and float(s2.resolution) == 1e-8
    s1 = rec.sensors[1]
    assert float(s1.range) == 2e-3 and float(s1.noise) == 0.2e-6 and float(s1.resolution) == 0
    assert isinstance(jaxhex.record_model(rec), jaxhex.Hexapod)
    assert rec.dt == pytest.approx(DT, rel=1e-6)
    # The d3 column is not used: the sidecar's excitation tables have no sampled kind.
    assert any("d3" in w for w in rec.warnings)
    # Writing the loaded data again gives identical files.
    first = path.read_text(), path.with_suffix(".toml").read_text()
    again = write_record(path, rec.ts, {n: rec.column(n) for n in channels}, SIDECAR)
    assert (again.read_text(), again.with_suffix(".toml").read_text()) == first


TOML_CASES = [
    {"a": 1, "b": -2.5, "c": True, "d": "x"},
    {"floats": [0.0, -0.0, 1e-300, 5e-324, 1e16, 0.1, 1 / 3, 123456789.123456789]},
    {"ints": [0, -(2**63), 2**63 - 1], "empty": [], "nested": [[1, 2], [3.0], []]},
    {"s": 'quote " backslash \\ tab \t nl \n cr \r bell \x07 del \x7f ü €'},
    {"key with space": 1, "ü": 2, "": 3, "a.b": {"c": 4}},
    {"t": {"u": {"v": {"w": 1}}, "x": 2}, "empty_table": {}},
    {"arr": [{"a": 1, "sub": {"b": 2}, "deep": [{"c": 3}, {"c": 4}]}, {"a": 5}]},
    {"mixed": [{"inline": 1}, {"inline": 2}], "list_of_lists": [[{"x": 1}]]},
    {
        "when": datetime.datetime(2026, 12, 1, 8, 30, 5, 250000),
        "tz": datetime.datetime(2026, 1, 2, 3, 4, 5, tzinfo=datetime.UTC),
        "day": datetime.date(2026, 12, 1),
        "clock": datetime.time(23, 59, 1),
    },
]


@pytest.mark.parametrize("data", TOML_CASES)
def test_toml_writer_round_trips(data):
    assert tomllib.loads(toml_dumps(data)) == data


def test_toml_writer_special_floats_and_arrays():
    out = tomllib.loads(toml_dumps({"v": [math.inf, -math.inf, math.nan], "a": np.eye(2)}))
    assert out["v"][:2] == [math.inf, -math.inf] and math.isnan(out["v"][2])
    assert out["a"] == [[1.0, 0.0], [0.0, 1.0]]
    out = tomllib.loads(toml_dumps({"j": jnp.arange(3.0), "s": np.float64(0.1), "i": np.int32(7)}))
    assert out == {"j": [0.0, 1.0, 2.0], "s": 0.1, "i": 7}
    with pytest.raises(TypeError):
        toml_dumps({"x": object()})
    with pytest.raises(ValueError):
        toml_dumps({"x": 2**64})


def test_write_refuses_bad_data_and_writes_nothing(tmp_path):
    ts = np.arange(5) * DT
    path = tmp_path / "bad.csv"
    with pytest.raises(RecordError, match=r"bad\.csv: line 4, column 'x'.*NaN"):
        write_record(path, ts, {"x": [0.0, 1.0, np.nan, 2.0, 3.0]})
    with pytest.raises(RecordError, match=r"bad\.toml.*unknown key"):
        write_record(path, ts, {"x": ts}, {"comment": "no such key"})
    assert list(tmp_path.iterdir()) == []
    good = write_record(path, ts, {"x": ts})
    before = good.read_text()
    with pytest.raises(RecordError, match="line 1, column 's1'"):
        write_record(path, ts, {"x": ts, "s1": ts})
    assert good.read_text() == before and sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv"]


def test_write_without_sidecar_removes_a_stale_one(tmp_path):
    ts = np.arange(4) * DT
    sidecar = {"sensor": [{"name": "s1", "point": [0, 0, 0], "direction": [0, 0, 1]}]}
    path = write_record(tmp_path / "r.csv", ts, {"s1": 1e-6 * ts}, sidecar)
    assert path.with_suffix(".toml").exists()
    write_record(path, ts, {"z": 1e-6 * ts})
    assert not path.with_suffix(".toml").exists()
    assert load_record(path).sidecar is None


# --------------------------------------------------------------------------------------
# The measurement model
# --------------------------------------------------------------------------------------


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def test_pure_translation_reads_the_component_along_the_beam():
    rng = np.random.default_rng(1)
    points = rng.normal(0, 0.2, (4, 3))
    dirs = np.array([unit(d) for d in rng.normal(size=(4, 3))])
    dp = rng.normal(0, 1e-5, (7, 3))
    X = np.concatenate([dp, np.zeros((7, 3))], axis=1)
    out = np.asarray(sensor_readings(X, points, dirs))
    np.testing.assert_allclose(out, dp @ dirs.T, rtol=1e-14, atol=0)
    # Along the beam the reading is the displacement; across it, zero.
    e = dirs[0]
    along = np.asarray(sensor_readings(np.r_[3e-6 * e, 0, 0, 0][None], points[:1], e[None]))
    np.testing.assert_allclose(along, [[3e-6]], rtol=1e-14)
    across = unit(np.cross(e, [0.0, 0.0, 1.0]))
    zero = sensor_readings(np.r_[3e-6 * across, 0, 0, 0][None], points[:1], e[None])
    np.testing.assert_allclose(np.asarray(zero), [[0.0]], atol=1e-21)


@pytest.mark.parametrize("alpha", [0.0, 0.7, -2.1])  # where on the circle the point sits
def test_rotation_about_z_moves_a_point_tangentially(alpha):
    r = 0.15
    b = r * np.array([np.cos(alpha), np.sin(alpha), 0.3 / r])  # height does not matter
    tangential = np.array([-np.sin(alpha), np.cos(alpha), 0.0])
    radial = np.array([np.cos(alpha), np.sin(alpha), 0.0])
    vertical = np.array([0.0, 0.0, 1.0])
    phis = np.array([1e-7, 1e-5, 1e-4, 1e-2, 0.3, 1.0])
    X = np.zeros((phis.size, 6))
    X[:, 5] = phis
    out = np.asarray(
        sensor_readings(X, np.stack([b, b, b]), np.stack([tangential, radial, vertical]))
    )
    # R b − b cancels: float64 leaves an absolute error of a few eps·|b| ≈ 1e-17 m.
    atol = 1e-16
    np.testing.assert_allclose(out[:, 0], r * np.sin(phis), rtol=1e-13, atol=atol)
    np.testing.assert_allclose(out[:, 1], r * (np.cos(phis) - 1), rtol=1e-13, atol=atol)
    np.testing.assert_array_equal(out[:, 2], 0.0)  # a rotation about z keeps heights
    # Small-angle limit: r·φ, the error bounded by the next term of the series, r·φ³/6;
    # the radial reading is second order, −r·φ²/2.
    assert np.all(np.abs(out[:, 0] - r * phis) <= r * phis**3 / 6 + atol)
    assert np.all(np.abs(out[:, 1] + r * phis**2 / 2) <= r * phis**4 / 24 + atol)


def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _right_jacobian(v):
    th = np.linalg.norm(v)
    K = _skew(v)
    return np.eye(3) - (1 - np.cos(th)) / th**2 * K + (th - np.sin(th)) / th**3 * K @ K


def test_gradient_of_a_reading():
    """s = e·(Δp + (R(v) − I) b). At rest ∂s/∂Δp = e and ∂s/∂v = b × e (the rotation δv
    moves b by δv × b, and e·(δv × b) = δv·(b × e)). At a finite rotation, with
    R(v + δ) = R(v) exp([J_r(v) δ]×): ∂s/∂v = J_r(v)ᵀ (b × Rᵀ e)."""
    rng = np.random.default_rng(2)
    b = rng.normal(0, 0.2, 3)
    e = unit(rng.normal(size=3))

    def reading(x):
        return sensor_readings(x, b[None], e[None])[0]

    grad = jax.jit(jax.grad(reading))
    g0 = np.asarray(grad(jnp.zeros(6)))
    np.testing.assert_allclose(g0[:3], e, rtol=1e-14)
    np.testing.assert_allclose(g0[3:], np.cross(b, e), rtol=1e-13, atol=1e-16)

    x = np.r_[1e-5, -2e-5, 3e-6, 0.3, -0.5, 0.2]
    R = np.asarray(rotation_matrix_from_vector(jnp.asarray(x[3:])))
    g = np.asarray(grad(jnp.asarray(x)))
    np.testing.assert_allclose(g[:3], e, rtol=1e-14)
    expected = _right_jacobian(x[3:]).T @ np.cross(b, R.T @ e)
    np.testing.assert_allclose(g[3:], expected, rtol=1e-12, atol=1e-15)


def test_sensor_readings_under_jit_and_vmap():
    rng = np.random.default_rng(3)
    points, dirs = rng.normal(0, 0.2, (3, 3)), rng.normal(size=(3, 3))
    X = rng.normal(0, 1e-3, (5, 6))
    direct = np.asarray(sensor_readings(X, points, dirs))
    mapped = jax.jit(jax.vmap(lambda x: sensor_readings(x, points, dirs)))(X)
    np.testing.assert_allclose(np.asarray(mapped), direct, rtol=1e-13, atol=1e-18)
    assert sensor_readings(X[0], points, dirs).shape == (3,)
    assert sensor_readings(X, np.zeros((0, 3)), np.zeros((0, 3))).shape == (5, 0)


def test_sensor_normalises_its_direction():
    s = Sensor("s1", [0.1, 0, 0], [0.0, 3.0, 4.0])
    np.testing.assert_allclose(np.asarray(s.direction), [0, 0.6, 0.8], rtol=1e-15)
    with pytest.raises(ValueError, match="non-zero"):
        Sensor("s1", [0.1, 0, 0], [0.0, 0.0, 0.0])


def test_pose_channels_and_predict_channels_follow_the_csv_order(tmp_path):
    rng = np.random.default_rng(4)
    n = 50
    ts = representable(np.arange(n) * DT)
    X = rng.normal(0, 1e-5, (n, 6))
    np.testing.assert_array_equal(np.asarray(pose_channels(X, ["phi", "x"])), X[:, [5, 0]])
    with pytest.raises(ValueError, match="unknown"):
        pose_channels(X, ["s1"])
    sensors = [
        {"name": "s1", "point": [0.15, 0.0, 0.0], "direction": [1.0, 0.0, 0.0]},
        {"name": "s3", "point": [0.0, 0.15, 0.02], "direction": [0.0, 0.6, 0.8]},
    ]
    spec = [Sensor(s["name"], s["point"], s["direction"]) for s in sensors]
    readings = np.asarray(
        sensor_readings(X, np.stack([s.point for s in spec]), np.stack([s.direction for s in spec]))
    )
    channels = {"s3": readings[:, 1], "theta": X[:, 4], "s1": readings[:, 0], "x": X[:, 0]}
    path = write_record(tmp_path / "p.csv", ts, channels, {"sensor": sensors})
    rec = load_record(path)
    assert rec.channels == ("s3", "theta", "s1", "x")
    predicted = np.asarray(jax.jit(lambda x: predict_channels(x, rec))(X))
    np.testing.assert_allclose(predicted, np.asarray(rec.values), rtol=1e-10, atol=1e-20)
    # The record is a PyTree: it can also be an argument of a filtered jit.
    passed = np.asarray(eqx.filter_jit(predict_channels)(X, rec))
    np.testing.assert_allclose(passed, predicted, rtol=1e-15, atol=1e-25)
    with pytest.raises(ValueError, match="neither"):
        predict_channels(X, type("R", (), {"channels": ("s9",), "sensors": ()})())


# --------------------------------------------------------------------------------------
# Excitation and model from the sidecar
# --------------------------------------------------------------------------------------


def test_sampled_excitation_rebuilds_the_inputs_at_the_sample_times(tmp_path):
    n = 200
    ts = representable(0.1 + np.arange(n) * DT)
    tt = ts - ts[0]
    d2 = representable(1e-5 * np.sin(2 * np.pi * 40 * tt) * np.exp(-tt / 0.03))
    d5 = representable(3e-6 * np.cos(2 * np.pi * 15 * tt))
    u03 = representable(2e-6 * np.sin(2 * np.pi * 25 * tt))
    channels = {"x": 0 * ts, "d2": d2, "u03": u03, "d5": d5}
    toml = {"excitation": [{"kind": "sampled"}, {"kind": "harmonic", "rod": 4, "amplitude": 0.0}]}
    rec = load_record(write_record(tmp_path / "s.csv", ts, channels, toml))
    drive = rec.excitation.drive
    assert isinstance(drive, jaxhex.Sum) and isinstance(drive.terms[0], jaxhex.Sampled)
    assert isinstance(rec.excitation.base, jaxhex.Sampled)
    d = evaluate(drive, ts)
    u0 = evaluate(rec.excitation.base, ts)
    expected_d = np.zeros((n, 6))
    expected_d[:, 1], expected_d[:, 4] = d2, d5
    expected_u = np.zeros((n, 6))
    expected_u[:, 2] = u03
    np.testing.assert_allclose(d, expected_d, rtol=0, atol=1e-12 * np.max(np.abs(d2)))
    np.testing.assert_allclose(u0, expected_u, rtol=0, atol=1e-12 * np.max(np.abs(u03)))
    assert rec.inputs == ("d2", "u03", "d5") and not any("not used" in w for w in rec.warnings)


def test_input_columns_without_tables_are_used_as_sampled(tmp_path):
    ts = representable(np.arange(200) * DT)
    d1 = representable(1e-6 * np.sin(300 * ts))
    rec = load_record(write_record(tmp_path / "i.csv", ts, {"y": 0 * ts, "d1": d1}))
    assert isinstance(rec.excitation.drive, jaxhex.Sampled)
    assert isinstance(rec.excitation.base, jaxhex.Zero)
    np.testing.assert_array_equal(np.asarray(rec.excitation.drive.values[:, 0]), d1)
    assert jaxhex.record_model(rec) is None and any("is None" in w for w in rec.warnings)
    assert rec.sidecar is None and rec.meta == {} and rec.truth == {} and rec.description == ""


def test_no_excitation_is_zero_with_a_warning(tmp_path):
    rec = load_record(make(tmp_path, table("t,z", good_rows(width=1))))
    assert isinstance(rec.excitation.drive, jaxhex.Zero)
    assert isinstance(rec.excitation.base, jaxhex.Zero)
    assert any("excitation is zero" in w for w in rec.warnings)


def test_excitation_tables_match_signal_from_dict(tmp_path):
    specs = [
        {"kind": "impulse", "rod": 2, "amplitude": 1e-5, "duration": 5e-4, "start": 1e-3},
        {"kind": "packet", "amplitude": 2e-6, "duration": 1e-3, "spacing": 2e-3, "rods": [3, 1]},
        {"kind": "harmonic", "rod": 0, "amplitude": 1e-6, "frequency": 50.0, "target": "base"},
        {"kind": "step", "rod": 6, "amplitude": 4e-6, "start": 2e-3, "rise_time": 1e-3},
    ]
    path = make(tmp_path, table("t,x", good_rows(width=1)), toml_dumps({"excitation": specs}))
    rec = load_record(path)
    assert rec.warnings == (
        "no robot configuration ('config' in the sidecar): jaxhex.record_model(record) is None",
    )
    t = jnp.linspace(0.0, 0.01, 41)
    expected = jaxhex.excitation_from_dicts(specs)
    np.testing.assert_array_equal(evaluate(rec.excitation.drive, t), evaluate(expected.drive, t))
    np.testing.assert_array_equal(evaluate(rec.excitation.base, t), evaluate(expected.base, t))
    assert isinstance(rec.excitation.drive, jaxhex.Sum) and len(rec.excitation.drive.terms) == 3


def test_config_path_loads_the_hexapod(tmp_path, prototype):
    csv_text = table("t,x", good_rows(width=1))
    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "proto.toml").write_bytes(jaxhex.prototype_path().read_bytes())
    (tmp_path / "lab").mkdir()
    relative = make(tmp_path / "lab", csv_text, 'config = "../robots/proto.toml"\n')
    absolute = make(tmp_path, csv_text, toml_dumps({"config": str(jaxhex.prototype_path())}))
    with open(jaxhex.prototype_path(), "rb") as f:
        inline = make(tmp_path, csv_text, toml_dumps({"config": tomllib.load(f)}), stem="inline")
    for path in (relative, absolute, inline):
        model = jaxhex.record_model(load_record(path))
        assert isinstance(model, jaxhex.Hexapod)
        for a, b in zip(jax.tree.leaves(model), jax.tree.leaves(prototype)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        assert model.n_modes == prototype.n_modes
