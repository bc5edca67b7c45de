"""The command line under bad input: each case a careless or hostile user tried.

Every error a user can cause exits 2 with a message naming the file or flag, the
value and a fix; no Python traceback; no output file written; no input modified.
"""

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import jaxhex
from jaxhex.cli import main

ROOT = Path(__file__).resolve().parents[1]
PROTOTYPE = ROOT / "data" / "prototype.toml"
RECORD = ROOT / "data" / "records" / "impulse_linear.csv"


@pytest.fixture
def work(tmp_path, monkeypatch):
    """A scratch directory with a robot config and a record (sidecar and its config)."""
    shutil.copy(PROTOTYPE, tmp_path / "robot.toml")
    records = tmp_path / "records"
    records.mkdir()
    shutil.copy(RECORD, records / "rec.csv")
    side = RECORD.with_suffix(".toml").read_text().replace("../prototype.toml", "../robot.toml")
    (records / "rec.toml").write_text(side)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def digests(directory: Path) -> dict:
    return {
        p.relative_to(directory).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(directory.rglob("*"))
        if p.is_file()
    }


def run_rejected(argv, *fragments, capsys, directory):
    """`main(argv)` exits 2 naming every fragment, writes nothing, changes nothing."""
    before = digests(directory)
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    for fragment in fragments:
        assert fragment in err, err
    assert digests(directory) == before  # no input modified, no output written
    return err


# Wrong results with exit 0 ------------------------------------------------------------

SIMULATE_FLAGS = [
    (["--duration", "0.02", "--atol", "-1"], "--atol = -1.0: must be > 0"),
    (["--rtol", "-1"], "--rtol = -1.0: must lie in (0, 1)"),
    (["--rtol", "10", "--atol", "1"], "--rtol = 10.0: must lie in (0, 1)"),
    (["--rtol", "1e8"], "--rtol = 100000000.0: must lie in (0, 1)"),
    (["--rtol", "nan"], "--rtol = nan: must be finite"),
    (["--duration", "inf"], "--duration = inf: must be finite"),
    (["--duration", "1e9"], "asks for 2e+12 output samples"),
    (["--duration", "0.01", "--dt", "0.1"], "--dt = 0.1: must be <= --duration"),
    (["--max-steps", "0"], "--max-steps = 0: must be >= 1"),
    (["--excitation", "impulse:start=-1"], "start = -1: must be >= 0"),
    (["--excitation", "packet:rods=1/x"], "rods = '1/x': must be rod numbers 1…6"),
]


@pytest.mark.parametrize("flags, fragment", SIMULATE_FLAGS, ids=lambda v: str(v)[:40])
def test_simulate_flags_rejected(work, capsys, flags, fragment):
    run_rejected(["simulate", "--out", "a.csv", *flags], fragment, capsys=capsys, directory=work)


@pytest.mark.parametrize(
    "flags, fragment",
    [
        (["--rtol", "-1"], "--rtol = -1.0: must lie in (0, 1)"),
        (["--atol", "0"], "--atol = 0.0: must be > 0"),
        (["--fuzzy", "xi=0.5/0.9/1.5"], "right = 1.5: must lie in [0, 1)"),
        (["--fuzzy", "mass=-1/1/2"], "left = -1.0: must be > 0"),
        (["--fuzzy", "C=-1e6/1e6/2e6"], "left = -1000000.0: must be > 0"),
        (["--fuzzy", "b_r=-20000/500/1000"], "left = -20000.0: must be >= 0"),
        (["--fuzzy", "C=1e6/1.2e6/1.4e6", "--alpha", "nan"], "'nan' must lie in [0, 1]"),
        (["--fuzzy", "C=1e6/1.2e6/1.4e6@1/x"], "rods = '1/x'"),
        (["--fuzzy", "C=1e6/x/1.4e6"], "peak = 'x': must be a number"),
        (["--fuzzy", "C=1e6/1.2e6/1.4e6", "--chunk", "0"], "--chunk = 0: must be >= 1"),
    ],
    ids=lambda v: str(v)[:40],
)
def test_sweep_flags_rejected(work, capsys, flags, fragment):
    run_rejected(["sweep", "--out", "n.npz", *flags], fragment, capsys=capsys, directory=work)


def test_sweep_ranges_checked_against_the_model(work, capsys):
    fuzzy = work / "fuzzy.toml"
    text = PROTOTYPE.read_text()
    start = text.index("[rods.stiffness]")
    fuzzy.write_text(
        text[:start] + '[rods.stiffness]\nkind = "fuzzy"\nC_m = 1.2e6\nC_a = 1.5e6\ndC_m = 1e5\n'
        "dC_a = 1e5\nA_1 = 1e-6\nA_2 = 5e-6\n"
    )
    # ΔC_m beyond the peak C_m at a corner of the box: a negative stiffness
    run_rejected(
        ["sweep", str(fuzzy), "--fuzzy", "dC_m=1e5/5e5/1.3e6", "--out", "n.npz"],
        "dC_m",
        "must be smaller than the peak stiffness",
        "narrow the ranges",
        capsys=capsys,
        directory=work,
    )
    run_rejected(
        ["sweep", str(fuzzy), "--fuzzy", "A_1=1e-6/3e-6/6e-6", "--out", "n.npz"],
        "A_1",
        "must be < A_2",
        capsys=capsys,
        directory=work,
    )


# Lost or destroyed data ---------------------------------------------------------------


def test_output_that_is_an_input_is_refused(work, capsys):
    run_rejected(
        ["identify", "records/rec.csv", "--free", "C", "--out", "records/rec.csv"],
        "--out records/rec.csv: is the input records/rec.csv",
        capsys=capsys,
        directory=work,
    )
    run_rejected(
        ["identify", "records/rec.csv", "--free", "C", "--out", "records/rec.toml"],
        "is the input",
        capsys=capsys,
        directory=work,
    )
    run_rejected(  # the robot the sidecar names is an input too
        ["identify", "records/rec.csv", "--free", "C", "--out", "x.json", "--plot", "robot.toml"],
        "--plot robot.toml: is the input",
        capsys=capsys,
        directory=work,
    )
    run_rejected(
        ["simulate", "robot.toml", "--out", "robot.toml"],
        "--out robot.toml: is the input robot.toml",
        capsys=capsys,
        directory=work,
    )
    os.symlink(work / "robot.toml", work / "link.csv")  # resolved, not compared by name
    run_rejected(
        ["simulate", "robot.toml", "--out", "link.csv"],
        "is the input",
        capsys=capsys,
        directory=work,
    )
    run_rejected(
        ["simulate", "--out", "a.png", "--plot", "a.png"],
        "is also the --out output",
        capsys=capsys,
        directory=work,
    )


@pytest.mark.parametrize(
    "out, fragment",
    [
        (".", "is a directory"),
        ("robot.toml/a.csv", "is not a directory"),
        ("/proc/jaxhex.csv", "cannot write in /proc"),
        ("/dev/null", "is not a regular file"),
    ],
)
def test_unwritable_outputs_refused_before_computing(work, capsys, out, fragment):
    for command in (["simulate"], ["identify", "records/rec.csv", "--free", "C"]):
        start = time.perf_counter()
        run_rejected([*command, "--out", out], fragment, capsys=capsys, directory=work)
        assert time.perf_counter() - start < 5  # refused before any solve
    run_rejected(
        ["simulate", "--out", "a.csv", "--plot", out], fragment, capsys=capsys, directory=work
    )
    run_rejected(
        ["simulate", "--out", "a.csv", "--plot", "a.gif"],
        "a figure must end in",
        capsys=capsys,
        directory=work,
    )


# Tracebacks where exit 2 and a message are promised -----------------------------------


def test_config_and_record_paths_that_are_directories(work, capsys):
    run_rejected(
        ["simulate", "records", "--out", "a.csv"],
        "records: is a directory",
        capsys=capsys,
        directory=work,
    )
    run_rejected(
        ["sweep", "records", "--out", "a.npz"],
        "records: is a directory",
        capsys=capsys,
        directory=work,
    )
    run_rejected(
        ["identify", "records/rec.csv", "--config", "records", "--free", "C", "--out", "r.json"],
        "records: is a directory",
        capsys=capsys,
        directory=work,
    )
    run_rejected(
        ["identify", "records", "--free", "C", "--out", "r.json"],
        "records: is a directory",
        capsys=capsys,
        directory=work,
    )


def test_excitation_and_fuzzy_tables_of_the_wrong_type(work, capsys):
    (work / "exc.toml").write_text("excitation = [1, 2]\n")
    run_rejected(
        ["simulate", "--excitation", "exc.toml", "--out", "a.csv"],
        "exc.toml: excitation item #1 = 1: must be a table",
        capsys=capsys,
        directory=work,
    )
    (work / "exc2.toml").write_text('[[excitation]]\nkind = "impulse"\nstart = -1.0\n')
    run_rejected(
        ["simulate", "--excitation", "exc2.toml", "--out", "a.csv"],
        "exc2.toml: [[excitation]] #1",
        "start = -1.0: must be >= 0",
        capsys=capsys,
        directory=work,
    )
    (work / "f1.toml").write_text('[[fuzzy]]\nname = "C"\nleft = 1e6\nright = 2e6\n')
    run_rejected(
        ["sweep", "--fuzzy", "f1.toml", "--out", "a.npz"],
        "f1.toml: [[fuzzy]] #1: missing key(s) ['peak']",
        capsys=capsys,
        directory=work,
    )
    (work / "f2.toml").write_text("fuzzy = [1, 2]\n")
    run_rejected(
        ["sweep", "--fuzzy", "f2.toml", "--out", "a.npz"],
        "f2.toml: fuzzy item #1 = 1: must be a table",
        capsys=capsys,
        directory=work,
    )
    (work / "f3.toml").write_text(
        '[[fuzzy]]\nname = "C"\nleft = "1e6"\npeak = 1.2e6\nright = 2e6\n'
    )
    run_rejected(
        ["sweep", "--fuzzy", "f3.toml", "--out", "a.npz"],
        "left = '1e6': must be a number",
        capsys=capsys,
        directory=work,
    )


def test_binary_and_bom_configs(work, capsys):
    (work / "binary.toml").write_bytes(b"\x80\x81\x00\xff" * 10)
    run_rejected(
        ["simulate", "binary.toml", "--out", "a.csv"],
        "binary.toml: line 1: not a UTF-8 text file",
        capsys=capsys,
        directory=work,
    )
    bom = work / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + PROTOTYPE.read_bytes())
    assert jaxhex.load_config(bom).n_modes == jaxhex.load_prototype().n_modes


@pytest.mark.parametrize(
    "flags, fragment",
    [
        (["--free", "C@x"], "--free 'C@x': rods = 'x': must be rod numbers 1…6"),
        (["--free", "C[1:]"], "--free 'C[1:]': upper bound '' must be a number"),
        (["--free", "C[2:1]"], "need lower < upper"),
        (["--free", "C@7"], "rods = 7: must be <= 6"),
        (["--free", "bogus"], "unknown free parameter 'bogus'"),
        (["--starts", "0"], "--starts = 0: must be >= 1"),
        (["--starts", "-3"], "--starts = -3: must be >= 1"),
        (
            ["--strategy", "bogus"],
            "--strategy = 'bogus': give any of modal, spectrum, peaks, window",
        ),
        (["--strategy", "window,window"], "each once"),
        (["--free", "C", "--prior", "C=1e6±-1"], "--prior C: SD = -1.0: must be > 0"),
        (["--free", "C", "--prior", "C=x±1"], "are not numbers"),
        (["--max-steps", "0"], "--max-steps = 0: must be >= 1"),
        (["--free", "C", "--start", "C=-1"], "--start C = -1.0: must be > 0"),
        (["--free", "C,xi", "--start", "xi=1.5"], "--start xi = 1.5: must lie in [0, 1)"),
        (["--free", "C", "--start", "C=x"], "--start C = 'x': must be a number"),
    ],
    ids=lambda v: str(v)[:40],
)
def test_identify_flags_rejected_before_fitting(work, capsys, flags, fragment):
    start = time.perf_counter()
    run_rejected(
        ["identify", "records/rec.csv", "--out", "r.json", *flags],
        fragment,
        capsys=capsys,
        directory=work,
    )
    assert time.perf_counter() - start < 5


@pytest.mark.parametrize(
    "change, fragment",
    [
        (("n_modes = 4", "n_modes = 10000"), "[model] n_modes = 10000: must be <= 64"),
        (("mass = 15.0", "mass = true"), "[platform] mass = True: must be a number"),
        (("mass = 15.0", 'mass = "15"'), "[platform] mass = '15': must be a number"),
        (("base_gap_deg = ", "base_gap_deg = 360 #"), "base_gap_deg = 360: must lie in (0°, 120°)"),
    ],
    ids=lambda v: str(v)[:30],
)
def test_config_values_rejected(work, capsys, change, fragment):
    text = PROTOTYPE.read_text()
    assert change[0] in text
    (work / "bad.toml").write_text(text.replace(change[0], change[1], 1))
    run_rejected(
        ["simulate", "bad.toml", "--out", "a.csv"], fragment, capsys=capsys, directory=work
    )


def test_inertia_strings_booleans_and_triangle_inequality(work, capsys):
    text = PROTOTYPE.read_text()
    start = text.index("inertia = ")
    end = text.index("\n]", start) + 2
    for inertia, fragment in (
        ('[["0.1", 0, 0], [0, 0.1, 0], [0, 0, 0.1]]', "every element must be a number, got '0.1'"),
        ("[[true, 0, 0], [0, 0.1, 0], [0, 0, 0.1]]", "every element must be a number, got True"),
        ("[[0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.3]]", "violates the triangle inequality"),
    ):
        (work / "bad.toml").write_text(text[:start] + f"inertia = {inertia}" + text[end:])
        run_rejected(
            ["simulate", "bad.toml", "--out", "a.csv"],
            "bad.toml: [platform] inertia",
            fragment,
            capsys=capsys,
            directory=work,
        )


def test_debug_flag_shows_the_traceback(work, capsys):
    assert main(["simulate", "--rtol", "-1", "--out", "a.csv", "--debug"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and "--rtol = -1.0: must lie in (0, 1)" in err


def test_internal_error_is_one_line_and_exit_1(work, capsys, monkeypatch):
    import jaxhex.cli as cli

    def broken(args):
        raise RuntimeError("something internal")

    parser = cli.build_parser

    def patched():
        p = parser()
        for action in p._subparsers._group_actions:
            action.choices["simulate"].set_defaults(func=broken)
        return p

    monkeypatch.setattr(cli, "build_parser", patched)
    assert main(["simulate", "--out", "a.csv"]) == 1
    err = capsys.readouterr().err
    assert "internal error (RuntimeError: something internal)" in err and "--debug" in err
    assert "Traceback" not in err


def test_argparse_errors_return_2(capsys):
    assert main(["simulate", "--duration", "abc", "--out", "a.csv"]) == 2
    assert main(["simulate", "--strategy", "x"]) == 2
    assert main(["frobnicate"]) == 2
    assert "Traceback" not in capsys.readouterr().err


# Sweep workdirs ---------------------------------------------------------------------

SWEEP = ["sweep", "--fuzzy", "C=0.9e6/1e6/1.1e6@1", "--alpha", "0,1", "--duration", "0.005"]
SWEEP += ["--chunk", "2", "--workdir", "wd", "--out", "s.npz"]


def test_sweep_workdir_checksums(work, capsys):
    assert main(SWEEP) == 0
    capsys.readouterr()
    reference = (work / "s.npz").read_bytes()
    manifest = json.loads((work / "wd" / "manifest.json").read_text())
    chunks = sorted(p.name for p in (work / "wd").glob("chunk_*.npz"))
    assert chunks == ["chunk_00000.npz", "chunk_00001.npz"]
    assert sorted(manifest["sha256"]) == chunks

    # a chunk copied over another, and a truncated one: found and recomputed
    wd = work / "wd"
    shutil.copy(wd / "chunk_00000.npz", wd / "chunk_00001.npz")
    assert main(SWEEP) == 0
    err = capsys.readouterr().err
    assert "chunk_00001.npz: does not match its checksum" in err and "recomputing it" in err
    assert "(1 computed now)" in err or "(2 computed now)" in err
    assert (work / "s.npz").read_bytes() == reference
    data = (wd / "chunk_00000.npz").read_bytes()
    (wd / "chunk_00000.npz").write_bytes(data[: len(data) // 2])
    assert main(SWEEP) == 0
    assert "chunk_00000.npz: does not match its checksum" in capsys.readouterr().err
    assert (work / "s.npz").read_bytes() == reference
    (wd / "chunk_00001.npz").write_bytes(b"")
    assert main(SWEEP) == 0
    assert "chunk_00001.npz: does not match" in capsys.readouterr().err
    assert (work / "s.npz").read_bytes() == reference

    # a corrupt manifest: exit 2 and a message
    (work / "s.npz").unlink()
    for text in ("{not json", "[1, 2]", '{"spec": 3}'):
        (wd / "manifest.json").write_text(text)
        run_rejected(
            SWEEP, "manifest.json: corrupt sweep manifest", "delete", capsys=capsys, directory=work
        )
    shutil.rmtree(wd)
    (work / "wd").write_text("a file")
    run_rejected(SWEEP, "--workdir wd: is a file", capsys=capsys, directory=work)


# Ctrl-C -------------------------------------------------------------------------------


@pytest.mark.slow
def test_ctrl_c_during_a_long_simulation(tmp_path):
    """SIGINT during a 60 s simulation (solved in 1 s segments) ends it within a few
    seconds with exit 130 and no output."""
    exe = Path(sys.executable).with_name("jaxhex")
    out = tmp_path / "long.csv"
    proc = subprocess.Popen(
        [str(exe), "simulate", "--duration", "60", "--progress", "--out", str(out)],
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
    )
    segments = 0
    while segments < 2:  # compiled and solving
        line = proc.stderr.readline()
        assert line, "the simulation ended before it was interrupted"
        segments += "segment" in line
    sent = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    rest = proc.stderr.read()
    code = proc.wait(timeout=60)
    response = time.perf_counter() - sent
    print(f"Ctrl-C response {response:.2f} s (load {os.getloadavg()[0]:.1f})")
    assert code == 130 and "interrupted; no output file was written" in rest
    assert response < 10
    assert not out.exists() and not list(tmp_path.glob(".*.tmp"))


def test_an_output_under_another_formats_extension_is_refused(work, capsys):
    """A `.toml` name is a configuration's (the fuzz suite found `sweep --out robot.toml`
    overwriting a robot file that was not the sweep's input); a sweep writes `.npz`."""
    for argv, fragment in (
        (["sweep", "--fuzzy", "C=0.9e6/1e6/1.1e6", "--out", "robot.toml"], "an NPZ archive"),
        (["sweep", "--fuzzy", "C=0.9e6/1e6/1.1e6", "--out", "s.csv"], "ending in .npz"),
        (["simulate", "--out", "other.toml"], "the trajectory CSV"),
        (["identify", "records/rec.csv", "--free", "C", "--out", "fit.toml"], "JSON report"),
    ):
        start = time.perf_counter()
        run_rejected(argv, fragment, capsys=capsys, directory=work)
        assert time.perf_counter() - start < 5  # before any solve
