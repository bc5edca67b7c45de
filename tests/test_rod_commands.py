"""`jaxhex rodtest` and `jaxhex design` on the command line: a rod test of a shipped
record written as JSON and robot-configuration tables, and every flag and output checked
before any computation (exit 2, a message naming flag and value, nothing written)."""

import hashlib
import json
import shutil
import time
import tomllib
from pathlib import Path

import pytest

import jaxhex
from jaxhex.cli import main

ROOT = Path(__file__).resolve().parents[1]
RODS = ROOT / "data" / "records" / "rods"


@pytest.fixture
def work(tmp_path, monkeypatch):
    """A scratch directory with a rod-test record (sidecar and its robot) and a platform
    record with its robot."""
    for name in ("tap_linear.csv", "tap_linear.toml", "robot.toml"):
        shutil.copy(RODS / name, tmp_path / name)
    shutil.copy(ROOT / "data" / "prototype.toml", tmp_path / "prototype.toml")
    record = ROOT / "data" / "records" / "impulse_linear"
    shutil.copy(record.with_suffix(".csv"), tmp_path / "rec.csv")
    side = record.with_suffix(".toml").read_text().replace("../prototype.toml", "prototype.toml")
    (tmp_path / "rec.toml").write_text(side)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def digests(directory: Path) -> dict:
    return {
        p.relative_to(directory).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(directory.rglob("*"))
        if p.is_file()
    }


def rejected(argv, fragment, capsys, directory):
    before = digests(directory)
    start = time.perf_counter()
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and fragment in err, err
    assert digests(directory) == before  # nothing written, no input changed
    assert time.perf_counter() - start < 5  # refused before any fit or design


RODTEST_CASES = [
    (["--max-steps", "0"], "--max-steps = 0: must be >= 1"),
    (["--start", "C=1e6"], "--start 'C': the rod test starts from E, xi"),
    (["--start", "xi=1.5"], "--start xi = 1.5: must lie in [0, 1)"),
    (["--start", "E=-1"], "--start E = -1.0: must be > 0"),
    (["--plot", "fit.gif"], "a figure must end in"),
    (["--toml", "tap_linear.toml"], "is the input tap_linear.toml"),
    (["--toml", "robot.toml"], "is the input robot.toml"),
    (["--toml", "out.json"], "is also the --out output"),
    (["--config", "missing.toml"], "missing.toml"),
]


def test_a_json_report_is_not_written_under_a_toml_name(work, capsys):
    rejected(["rodtest", "tap_linear.csv", "--out", "new.toml"], "give another name", capsys, work)
    argv = ["design", "prototype.toml", "--baseline", "rec.csv", "--out", "d.toml"]
    rejected(argv, "this command writes the design's JSON report", capsys, work)


@pytest.mark.parametrize("extra, fragment", RODTEST_CASES)
def test_rodtest_flags_are_checked_first(work, capsys, extra, fragment):
    rejected(["rodtest", "tap_linear.csv", "--out", "out.json", *extra], fragment, capsys, work)


def test_rodtest_refuses_to_overwrite_its_record(work, capsys):
    rejected(["rodtest", "tap_linear.csv", "--out", "tap_linear.csv"], "is the input", capsys, work)
    # a platform record is not a rod test
    rejected(["rodtest", "rec.csv", "--out", "o.json"], "rig", capsys, work)


DESIGN_CASES = [
    (["--rods", "7"], "--rods = 7: must be <= 6"),
    (["--rods", "1,a"], "--rods = '1,a': must be rod numbers"),
    (["--kinds", "sweep"], "--kinds = 'sweep': give any of impulse, tap, harmonic, packet"),
    (["--margin", "1.5"], "--margin = 1.5: must be <= 1"),
    (["--duration", "1e-3:2e-4"], "--duration = '1e-3:2e-4': expected LOWER:UPPER"),
    (["--frequency", "5"], "--frequency = '5': expected LOWER:UPPER"),
    (["--positions", "0.1:1.5"], "ξ = x/l is at most 1"),
    (["--rod-channel", "strain"], "a strain channel needs noise= and range="),
    (["--rod-channel", "velocity"], "kind 'velocity' must be one of"),
    (["--rod-channel", "displacement@9"], "rod = 9: must be <= 6"),
    (["--rod-channel", "displacement:position=2"], "position = 2.0 must lie in [0, 1]"),
    (["--rod-channel", "displacement:noise=0"], "noise = 0.0: must be > 0"),
    (["--rod-channel", "displacement:colour=1"], "expected position=, noise="),
    (["--rod-channel", "none", "--lasers", "none"], "design: no sensors"),
    (["--check", "1"], "--check = 1: the realised spread needs at least 2"),
    (["--check", "-3"], "--check = -3: must be >= 0"),
    (["--dt", "0"], "--dt = 0.0: must be > 0"),
    (["--length", "0.001", "--start", "0.002"], "--start = 0.002: must be < --length"),
    (["--modes", "0"], "--modes = 0: must be >= 1"),
    (["--free", "C,bogus"], "unknown free parameter 'bogus'"),
    (["--sidecar", "rec.toml"], "is the input rec.toml"),
    (["--sidecar", "design.json"], "is also the --out output"),
    (["--baseline", "missing.csv"], "missing.csv"),
]


@pytest.mark.parametrize("extra, fragment", DESIGN_CASES)
def test_design_flags_are_checked_first(work, capsys, extra, fragment):
    argv = ["design", "prototype.toml", "--baseline", "rec.csv", "--out", "design.json", *extra]
    rejected(argv, fragment, capsys, work)


def test_design_needs_a_linear_robot(work, capsys):
    fuzzy = str(jaxhex.example_config("prototype_fuzzy"))
    argv = ["design", fuzzy, "--baseline", "", "--out", "d.json", "--length", "0.01"]
    assert main(argv) == 2
    assert "linear" in capsys.readouterr().err
    assert not (work / "d.json").exists()


@pytest.mark.slow
def test_rodtest_of_a_shipped_record(work, capsys):
    # The shipped rod test (rod 1 tapped on the rig, lasers at x/l = 0.5 and 0.2), fitted
    # from E 15 % high and ξ = 0.004: E within 0.5 %, ξ_1 within 10 %, ξ_2 within 20 %,
    # each inside its 95 % interval; the tables are a robot configuration's.
    argv = ["rodtest", "tap_linear.csv", "--start", "E=1.7e9,xi=0.004"]
    code = main([*argv, "--out", "out.json", "--toml", "rods.toml"])
    out = capsys.readouterr().out
    assert code == 0, out
    report = json.loads((work / "out.json").read_text())
    (level,) = report["levels"]
    params = level["identification"]["parameters"]
    for label, tol in (("E@1", 0.005), ("xi_1@1", 0.10), ("xi_2@1", 0.20)):
        p = params[label]
        assert p["start"] != p["truth"] and not p["held"], (label, p)
        assert abs(p["relative_error"]) < tol and p["truth_in_interval"], (label, p)
    tables = tomllib.loads((work / "rods.toml").read_text())
    truth = tomllib.loads((work / "tap_linear.toml").read_text())["truth"]
    assert len(tables["rods"]["modal_damping"]) == 4
    stiffness = tables["rods"]["stiffness"]
    assert stiffness["kind"] == "linear"
    assert abs(stiffness["C"] / truth["C"] - 1) < 0.005
    assert tables["rods"]["modal_damping"] == pytest.approx(level["modal_damping"], rel=1e-12)


@pytest.mark.slow
def test_rod_tests_over_fresh_noise():
    # The three shipped rod tests (linear rods; fuzzy rods in the small- and in the
    # large-amplitude regime), each refitted on 20 fresh noise realisations of its clean
    # finite-element readings from E 20 % high: E within 0.5 %, ξ_1 within 10 %, ξ_2
    # within 20 %, intervals covering the truth in at least 85 % of the fits.
    from experiments import rodtest_study

    for name in ("tap_linear", "tap_small", "tap_large"):
        result = rodtest_study.study(name, 20)
        assert result["outcomes"] == {"converged": 20}, result["outcomes"]
        for key, target in rodtest_study.TARGETS.items():
            s = result["summary"][key]
            print(name, key, s)
            assert s["fitted_in"] == 20
            assert s["max_abs_relative_error"] <= target and s["coverage"] >= 0.85, (name, key)
