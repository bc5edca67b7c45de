"""Records with rod channels, pose-channel noise and the test rig (docs/records.md): the
loader's errors for the new sidecar tables name file, line and key; the noise of every
channel comes from its table; rod-test records load as rig setups."""

import re

import numpy as np
import pytest

import jaxhex
from jaxhex import RecordError, load_record

DT = 5e-5
ROD = '[[rod_sensor]]\nname = "r1"\nrod = 1\nkind = "displacement"\nposition = 0.5\n'
LASER = '[[sensor]]\nname = "s1"\npoint = [0.15, 0.0, 0.0]\ndirection = [1.0, 0.0, 0.0]\n'


def make(tmp_path, header, toml_text, n=6, value=1e-6, stem="rec"):
    path = tmp_path / f"{stem}.csv"
    width = len(header.split(",")) - 1
    rows = [
        ",".join([f"{i * DT:.10e}"] + [f"{value * (1 + j):.10e}" for j in range(width)])
        for i in range(n)
    ]
    path.write_text(header + "\n" + "\n".join(rows) + "\n", encoding="utf-8")
    path.with_suffix(".toml").write_text(toml_text, encoding="utf-8")
    return path


def rejects(path, line, key, match):
    with pytest.raises(RecordError) as info:
        load_record(path)
    msg = str(info.value)
    side = str(path.with_suffix(".toml"))
    assert side in msg or str(path) in msg, msg
    if line is not None:
        assert re.search(rf"\bline {line}\b", msg), msg
    if key is not None:
        assert key in msg, msg
    assert re.search(match, msg), msg
    return msg


def test_a_rod_channel_loads_with_its_sensor(tmp_path):
    toml = (
        ROD
        + "\n"
        + '[[rod_sensor]]\nname = "r2"\nrod = 3\nkind = "acceleration"\nposition = 0.2\n'
        + "range = 100.0\nnoise = 0.01\nresolution = 0.001\n"
    )
    rec = load_record(make(tmp_path, "t,r2,r1", toml))
    assert rec.channels == ("r2", "r1")
    r2, r1 = rec.rod_sensors
    assert (r2.name, r2.rod, r2.kind, float(r2.position)) == ("r2", 3, "acceleration", 0.2)
    assert (float(r2.range), float(r2.noise), float(r2.resolution)) == (100.0, 0.01, 0.001)
    # a displacement sensor defaults to the papers' laser
    assert (float(r1.range), float(r1.noise), float(r1.resolution)) == (2e-3, 0.2e-6, 0.0)
    obs = rec.observation()
    assert obs.noise_known and np.allclose(obs.sigma, [0.01, 0.2e-6])
    assert isinstance(rec.setup, jaxhex.RobotSetup)


@pytest.mark.parametrize(
    "extra, line, key, match",
    [
        ("colour = 1\n", 6, "colour", "unknown key"),
        ('kind = "strain"\n', None, "noise", "missing key"),
        ("position = 1.5\n", 5, "position", r"\[0, 1\]"),
        ("rod = 7\n", 3, "rod", "integer 1…6"),
        ("noise = 0.0\n", 6, "noise", "must be > 0"),
        ("range = -1.0\n", 6, "range", "must be > 0"),
        ('kind = "velocity"\n', 4, "kind", "must be one of"),
        ('name = "q1"\n', 2, "name", "'r1', 'r2'"),
    ],
)
def test_rod_sensor_table_errors_name_file_line_and_key(tmp_path, extra, line, key, match):
    # A repeated key replaces the base table's (TOML forbids duplicates, so rebuild).
    base = dict(line.split(" = ", 1) for line in ROD.strip().splitlines()[1:] if " = " in line)
    k, _, v = extra.strip().partition(" = ")
    base[k] = v
    body = "[[rod_sensor]]\n" + "".join(f"{kk} = {vv}\n" for kk, vv in base.items())
    rejects(make(tmp_path, "t,r1", body), line, key, match)


def test_rod_channels_and_tables_must_match(tmp_path):
    # a column without a table
    rejects(make(tmp_path, "t,r1,r2", ROD), 1, "'r2'", "no \\[\\[rod_sensor\\]\\] table")
    # a table without a column
    two = ROD + "\n" + ROD.replace('"r1"', '"r2"')
    rejects(make(tmp_path, "t,r1", two), 8, "'r2'", "has no column")
    # two tables for one channel
    rejects(make(tmp_path, "t,r1", ROD + "\n" + ROD), 8, "'r1'", "a second table")


def test_rod_readings_outside_their_range(tmp_path):
    toml = ROD + "range = 4.0e-6\n"
    assert load_record(make(tmp_path, "t,r1", toml, value=2e-6)).values.shape == (6, 1)
    rejects(make(tmp_path, "t,r1", toml, value=2.5e-6), 2, "'r1'", "outside the rod sensor")


def test_pose_noise_tables(tmp_path):
    toml = '[[pose]]\nname = "x"\nnoise = 1e-7\n\n[[pose]]\nname = "psi"\nnoise = 2e-6\n'
    rec = load_record(make(tmp_path, "t,x,psi", toml))
    obs = rec.observation()
    assert obs.noise_known and np.allclose(obs.sigma, [1e-7, 2e-6])
    # a pose channel without a table: a placeholder σ, and the noise is not known
    rec = load_record(make(tmp_path, "t,x,y", toml.split("\n\n")[0] + "\n"))
    assert not rec.observation().noise_known
    assert rec.pose_noise == {"x": 1e-7}


@pytest.mark.parametrize(
    "toml, line, key, match",
    [
        ('[[pose]]\nname = "x"\n', 1, None, r"missing key\(s\) \['noise'\]"),
        ('[[pose]]\nname = "s1"\nnoise = 1e-7\n', 2, "name", "must be a pose channel"),
        ('[[pose]]\nname = "x"\nnoise = 0.0\n', 3, "noise", "must be > 0"),
        ('[[pose]]\nname = "x"\nnoise = 1e-7\nunit = "m"\n', 4, "unit", "unknown key"),
        ('[[pose]]\nname = "z"\nnoise = 1e-7\n', 2, "'z'", "has no column"),
        ('[[pose]]\nname = "x"\nnoise = 1e-7\nrange = 1e-6\n', None, "'x'", "outside"),
    ],
)
def test_pose_table_errors(tmp_path, toml, line, key, match):
    rejects(make(tmp_path, "t,x", toml), line, key, match)


def test_rig_records(tmp_path):
    rec = load_record(make(tmp_path, "t,r1", ROD + "\n[rig]\nstretch = 3e-5\n"))
    assert isinstance(rec.setup, jaxhex.RigSetup)
    np.testing.assert_array_equal(np.asarray(rec.setup.stretch), np.full(6, 3e-5))
    rec = load_record(make(tmp_path, "t,r1", ROD + "\n[rig]\n"))
    np.testing.assert_array_equal(np.asarray(rec.setup.stretch), np.zeros(6))
    # a rig has no platform to measure
    rejects(
        make(tmp_path, "t,r1,s1", ROD + "\n" + LASER + "\n[rig]\n"),
        12,
        "rig",
        "platform channel",
    )
    rejects(
        make(tmp_path, "t,r1", ROD + "\n[rig]\nstretch = [1e-6, 2e-6]\n"), 8, "stretch", "1 or 6"
    )
    rejects(make(tmp_path, "t,r1", ROD + "\n[rig]\nheld = true\n"), 8, "held", "unknown key")


def test_shipped_rod_test_records_load():
    for name in ("tap_linear", "tap_small", "tap_large"):
        rec = load_record(f"data/records/rods/{name}.csv")
        assert isinstance(rec.setup, jaxhex.RigSetup)
        assert rec.observation().noise_known
        assert {s.rod for s in rec.rod_sensors} == {1}
        model = jaxhex.record_model(rec)
        assert model.n_modes == 4
