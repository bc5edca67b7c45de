"""Guards that run before any work, the library as strict as the command line, and
every command's outputs written as one transaction.

Each case is one a careless or hostile user tried: a sweep whose member count explodes,
a read-only output, a profile with nothing to re-fit, bounds outside a parameter's
domain, a record given twice, an absent coordinator, an implausible stiffness, and
the same bad values handed to the Python API instead of the command line.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import jaxhex
from jaxhex.cli import main

from .test_cli_errors import PROTOTYPE, RECORD, digests, run_rejected

ROOT = Path(__file__).resolve().parents[1]
SEVEN = (
    "C=0.9e6/1e6/1.1e6;c_h=2.5e6/3e6/3.5e6;xi=0.001/0.002/0.003;m_j=0.1/0.2/0.3;"
    "mass=1/2/3;h_h=1/2/3;b_r=1/2/3"
)
FIVE = ";".join(SEVEN.split(";")[:5])
ELEVEN = ",".join(f"{a / 10:g}" for a in range(11))


@pytest.fixture
def work(tmp_path, monkeypatch):
    """A scratch directory with a robot config and a record (as in test_cli_errors)."""
    shutil.copy(PROTOTYPE, tmp_path / "robot.toml")
    (tmp_path / "records").mkdir()
    shutil.copy(RECORD, tmp_path / "records" / "rec.csv")
    side = RECORD.with_suffix(".toml").read_text().replace("../prototype.toml", "../robot.toml")
    (tmp_path / "records" / "rec.toml").write_text(side)
    monkeypatch.chdir(tmp_path)
    return tmp_path


# Guards before work -------------------------------------------------------------------


@pytest.mark.parametrize(
    "spec, fragment", [(FIVE, "4,084,101 sweep members"), (SEVEN, "more than")]
)
def test_sweep_member_guard_runs_first_and_names_the_cause(work, capsys, spec, fragment):
    """Five fuzzy parameters at eleven α-levels (21^5 members) were refused after 66 s
    and 2.2 GB with advice about the duration; seven (21^7 ≈ 1.8e9) hung."""
    start = time.perf_counter()
    argv = ["sweep", "--fuzzy", spec, "--alpha", ELEVEN, "--out", "s.npz"]
    err = run_rejected(argv, "--fuzzy × --alpha", fragment, capsys=capsys, directory=work)
    assert "α-level" in err and "fewer α-levels" in err
    assert time.perf_counter() - start < 10


def test_read_only_output_is_refused_before_solving(work, capsys):
    out = work / "a.csv"
    out.write_text("keep me\n")
    out.chmod(stat.S_IRUSR | stat.S_IRGRP | stat.S_IROTH)
    start = time.perf_counter()
    err = run_rejected(
        ["simulate", "--out", "a.csv"],
        "--out a.csv: exists and is read-only",
        capsys=capsys,
        directory=work,
    )
    assert ".tmp" not in err and time.perf_counter() - start < 5
    assert out.read_text() == "keep me\n"


def test_profile_with_one_free_parameter_is_refused_before_the_fit(work, capsys):
    start = time.perf_counter()
    run_rejected(
        ["identify", "records/rec.csv", "--free", "C", "--profile", "C", "--out", "f.json"],
        "--profile C: needs another free parameter",
        capsys=capsys,
        directory=work,
    )
    assert time.perf_counter() - start < 5


@pytest.mark.parametrize(
    "spec, fragment",
    [
        ("C[-5:2e6]", "lower bound = -5.0: lies outside the parameter's domain"),
        ("C[-1:1e6]", "lower bound = -1.0"),
        ("xi[0:1.5]", "upper bound = 1.5"),
        ("h_h[-1:5]", "lower bound = -1.0"),
    ],
)
def test_bounds_outside_the_domain_are_refused(work, capsys, spec, fragment):
    err = run_rejected(
        ["identify", "records/rec.csv", "--free", spec, "--out", "f.json"],
        f"--free '{spec}'",
        fragment,
        capsys=capsys,
        directory=work,
    )
    assert "start" not in err


def test_bounds_in_the_domain_closure_are_accepted():
    assert jaxhex.FreeParameter("C", lower=0.0, upper=2e6).lower == 0.0
    assert jaxhex.FreeParameter("xi", lower=0.0, upper=1.0).upper == 1.0
    with pytest.raises(jaxhex.InputError, match="free parameter C: lower bound"):
        jaxhex.FreeParameter("C", lower=-5.0, upper=2e6)


# The smaller cases --------------------------------------------------------------------


def test_design_length_is_named_as_length(work, capsys):
    err = run_rejected(
        ["design", "--length", "1e9", "--out", "d.json"], "--length", capsys=capsys, directory=work
    )
    assert "--duration" not in err


def test_modes_max_must_be_positive(work, capsys):
    run_rejected(
        ["modes", "--max", "-5"], "--max = -5: must be >= 1", capsys=capsys, directory=work
    )


def test_sidecar_config_that_is_a_directory(work, capsys):
    (work / "robots").mkdir()
    side = work / "records" / "rec.toml"
    side.write_text(side.read_text().replace("../robot.toml", "../robots"))
    err = run_rejected(
        ["identify", "records/rec.csv", "--free", "C", "--out", "f.json"],
        "is a directory",
        capsys=capsys,
        directory=work,
    )
    assert "not found" not in err


def test_the_same_record_twice_is_refused(work, capsys):
    """Refused, not warned about: the fit would count the samples twice and report
    standard errors √2 too small, and no warning makes that result right."""
    run_rejected(
        ["identify", "records/rec.csv", "./records/../records/rec.csv", "--out", "f.json"],
        "is given twice",
        "÷ √2",
        capsys=capsys,
        directory=work,
    )


def test_the_same_record_twice_is_refused_by_the_library(prototype):
    record = jaxhex.load_record(ROOT / "data" / "records" / "impulse_linear.csv")
    again = jaxhex.load_record(ROOT / "data" / "records" / "impulse_linear.csv")
    with pytest.raises(jaxhex.InputError, match=r"records\[0\] and records\[1\] are the same"):
        jaxhex.identify([record, again], "C", model=prototype)


def test_an_output_inside_the_workdir_is_refused(work, capsys):
    (work / "wd").mkdir()
    run_rejected(
        ["sweep", "--fuzzy", "C=0.9e6/1e6/1.1e6", "--workdir", "wd", "--out", "wd/chunk_00000.npz"],
        "--out wd/chunk_00000.npz: lies in --workdir wd",
        capsys=capsys,
        directory=work,
    )


@pytest.mark.slow
def test_an_absent_coordinator_times_out_with_a_message(tmp_path):
    """`--process-id 1` with nobody at `--coordinator` waited silently for more than
    100 s; now it stops after `--coordinator-timeout` with exit 2 and a message (a
    process of its own: joining needs a JAX that has not started)."""
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    argv = ["sweep", "--fuzzy", "C=0.9e6/1e6/1.1e6", "--out", "s.npz", "--coordinator"]
    argv += [f"127.0.0.1:{port}", "--num-processes", "2", "--process-id", "1"]
    proc = _jaxhex(*argv, "--coordinator-timeout", "1", cwd=tmp_path)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 2, err
    assert f"--coordinator 127.0.0.1:{port}: no coordinator answered within 1 s" in err
    assert "waiting up to 1 s" in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())


def test_an_implausible_stiffness_is_refused(tmp_path):
    text = PROTOTYPE.read_text()
    assert "C = 1.0e6" in text
    path = tmp_path / "robot.toml"
    path.write_text(text.replace("C = 1.0e6", "C = 1e300", 1))
    with pytest.raises(ValueError, match=r"C = \[1e\+300, .*\]: exceeds 1e\+13 N/m"):
        jaxhex.load_config(path)
    with pytest.raises(jaxhex.InputError, match="exceeds"):
        jaxhex.LinearStiffness(1e14)
    jaxhex.LinearStiffness(5e12)  # stiff but possible


# The library as strict as the command line ------------------------------------------


def test_impulse_with_a_negative_duration():
    with pytest.raises(jaxhex.InputError, match=r"HalfSine: duration = -0.0005: must be > 0"):
        jaxhex.impulse(1, 1e-5, -5e-4)
    with pytest.raises(jaxhex.InputError, match="rod = 7"):
        jaxhex.impulse(7, 1e-5, 5e-4)
    with pytest.raises(jaxhex.InputError, match="Tap: amplitude"):
        jaxhex.Tap("big", 0.0, 1e-3)


def test_simulate_with_a_negative_rtol(prototype):
    ts = np.linspace(0.0, 0.01, 11)
    with pytest.raises(jaxhex.InputError, match=r"simulate: rtol = -1.0: must lie in \(0, 1\)"):
        jaxhex.simulate(prototype, jaxhex.Excitation(), ts, rtol=-1.0)
    with pytest.raises(jaxhex.InputError, match="simulate: max_steps"):
        jaxhex.simulate(prototype, jaxhex.Excitation(), ts, max_steps=0)


@pytest.fixture(scope="module")
def record():
    return jaxhex.load_record(ROOT / "data" / "records" / "impulse_linear.csv")


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"windows": (0.0, -1.0)}, "identify: windows = 0.0: must be > 0"),
        ({"windows": (0.5, 0.25)}, "must increase"),
        ({"windows": (0.5, 2.0)}, "exceeds 1"),
        ({"starts": 0}, "identify: starts = 0: must be >= 1"),
        ({"starts": 2.5}, "must be an integer"),
    ],
)
def test_identify_arguments_are_checked_at_the_entry(prototype, record, kwargs, fragment):
    start = time.perf_counter()
    with pytest.raises(jaxhex.InputError, match=fragment):
        jaxhex.identify([record], "C", model=prototype, **kwargs)
    assert time.perf_counter() - start < 5


def test_from_arrays_with_strings_names_the_channel():
    ts = np.arange(5) * 1e-3
    with pytest.raises(jaxhex.RecordError, match=r"channel 'x'.*every element must be a number"):
        jaxhex.Record.from_arrays(ts, {"x": ["a", "b", "c", "d", "e"]})
    with pytest.raises(jaxhex.RecordError, match=r"ts.*every element must be a number, got 'a'"):
        jaxhex.Record.from_arrays(["a"] * 5, {"x": np.zeros(5)})
    with pytest.raises(jaxhex.RecordError, match="channel 'x'.*True"):
        jaxhex.Record.from_arrays(ts, {"x": [True] * 5})


# Outputs as one transaction -----------------------------------------------------------


def _interrupt_in(target: str, monkeypatch, swallowed: bool = False):
    """Patch `target` (module:function, a figure writer) to deliver SIGINT to this
    process as it runs: after the command's first output was written. With `swallowed`,
    the signal arrives inside a finaliser, where Python ignores the KeyboardInterrupt
    (as it does in XLA's garbage-collector callback)."""
    import importlib

    module, _, name = target.partition(":")

    class Finalised:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # the handler runs here, inside __del__

    def interrupted(*args, **kwargs):
        if swallowed:
            Finalised()
        else:
            os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.5)
        raise AssertionError("the interrupt was not raised")

    monkeypatch.setattr(importlib.import_module(module), name, interrupted)


@pytest.mark.parametrize("swallowed", [False, True], ids=["plain", "in-a-finaliser"])
def test_ctrl_c_between_output_writes_leaves_no_output(work, capsys, monkeypatch, swallowed):
    """`modes --out m.json --plot m.png` interrupted while writing the figure, after
    the JSON: exit 130, one line, and neither file (the JSON used to stay)."""
    _interrupt_in("jaxhex._data._plot:plot_modes", monkeypatch, swallowed)
    before = digests(work)
    assert main(["modes", "--out", "m.json", "--plot", "m.png"]) == 130
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1] == "jaxhex modes: interrupted; no output file was written"
    assert "Traceback" not in err and "Exception ignored" not in err
    assert digests(work) == before


# Start-up -----------------------------------------------------------------------------


def _jaxhex(*argv, **kwargs):
    """`python -m jaxhex ARGV` on this source tree."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, "-m", "jaxhex", *argv],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kwargs,
    )


def test_help_and_version_do_not_import_jax():
    code = (
        "import sys, contextlib, io\n"
        "from jaxhex.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    assert main(['--version']) == 0 and main(['--help']) == 0\n"
        "    assert main(['sweep', '--help']) == 0\n"
        "heavy = sorted(m for m in ('jax', 'jaxlib.xla_client', 'numpy', 'diffrax') "
        "if m in sys.modules)\n"
        "print(heavy)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.3, 1.0, 2.5, 5.0])
def test_ctrl_c_at_startup(tmp_path, delay):
    """SIGINT while the command's modules and JAX load (before the handler: at ≈ 1 s "Exception
    ignored in _xla_gc_callback", exit 0 and the CSV written; at 2.5 s a traceback):
    exit 130, one line on stderr, no output file."""
    # A solve long enough to be still running at the last delay on a quick machine (a
    # 0.05 s one had finished and written its file by 5 s).
    proc = _jaxhex("simulate", "--duration", "20", "--out", "a.csv", cwd=tmp_path)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == (
        "jaxhex simulate: interrupted; no output file was written"
    )
    assert "Traceback" not in err and "Exception ignored" not in err
    assert not list(tmp_path.iterdir())


@pytest.mark.slow
def test_ctrl_c_mid_solve_with_two_outputs(tmp_path):
    """SIGINT while a long simulation with `--out` and `--plot` solves: exit 130 within
    seconds, neither file, no temporary."""
    proc = _jaxhex(
        "simulate",
        "--duration",
        "60",
        "--progress",
        "--out",
        "p.csv",
        "--plot",
        "p.png",
        cwd=tmp_path,
    )
    segments = 0
    while segments < 2:
        line = proc.stderr.readline()
        assert line, "the simulation ended before it was interrupted"
        segments += "segment" in line
    sent = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    _, rest = proc.communicate(timeout=60)
    print(f"Ctrl-C response {time.perf_counter() - sent:.2f} s (load {os.getloadavg()[0]:.1f})")
    assert proc.returncode == 130
    assert rest.strip().splitlines()[-1] == (
        "jaxhex simulate: interrupted; no output file was written"
    )
    assert "Traceback" not in rest
    assert not list(tmp_path.iterdir())


def test_the_cli_choices_match_the_library():
    import inspect

    import jaxhex.cli as cli

    default = inspect.signature(jaxhex.identify).parameters["strategy"].default
    assert tuple(default) == cli.DEFAULT_STRATEGY
    record = jaxhex.load_record(RECORD)
    with pytest.raises(ValueError, match="unknown strategy") as info:
        jaxhex.identify([record], "C", model=jaxhex.load_prototype(), strategy=("bogus",))
    assert str(list(cli.STRATEGIES)) in str(info.value)
    with pytest.raises(SystemExit):  # argparse refuses a solver the parser does not list
        cli.build_parser().parse_args(["simulate", "--solver", "bogus", "--out", "a.csv"])


def test_the_lazy_public_names_are_the_type_checking_block():
    """Every name the `TYPE_CHECKING` block imports is in `dir(jaxhex)` and resolves
    on first use; an unknown name is an `AttributeError`."""
    import ast

    tree = ast.parse(Path(jaxhex.__file__).read_text(encoding="utf-8"))
    blocks = [n for n in tree.body if isinstance(n, ast.If)]
    block = next(n for n in blocks if getattr(n.test, "id", None) == "TYPE_CHECKING")
    expected = {a.asname or a.name for n in block.body for a in n.names}
    assert len(expected) > 100 and expected <= set(dir(jaxhex))
    for name in expected:
        assert getattr(jaxhex, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        jaxhex.nope  # noqa: B018


@pytest.mark.parametrize(
    "call, fragment",
    [
        (lambda: jaxhex.packet("a", 1e-3, 2e-3), "packet: amplitude = 'a': must be a number"),
        (lambda: jaxhex.packet(1e-5, 1e-3, 2e-3, rods=["x"]), "packet: rods"),
        (lambda: jaxhex.packet(1e-5, 1e-3, -2e-3), "packet: spacing = -0.002: must be > 0"),
        (lambda: jaxhex.Excitation(drive="x"), "Excitation: drive = 'x': must be a signal"),
        (lambda: jaxhex.Sampled(["a", "b"], [[0] * 6] * 2), "Sampled: times"),
        (lambda: jaxhex.Sampled([0.0, 1.0], [["a"] * 6] * 2), "Sampled: values"),
        (lambda: jaxhex.Record.from_arrays(np.arange(3.0), ["x"]), "channels = ['x']: must map"),
    ],
    ids=[
        "packet-amplitude",
        "packet-rods",
        "packet-spacing",
        "excitation",
        "sampled-t",
        "sampled-v",
        "from-arrays-channels",
    ],
)
def test_more_constructors_refuse_bad_values_by_name(call, fragment):
    with pytest.raises(ValueError, match=re.escape(fragment)):
        call()


def test_identify_start_strategy_and_profile_arguments(prototype):
    record = jaxhex.load_record(RECORD)
    with pytest.raises(jaxhex.InputError, match=r"identify: start\['C'\] = 'big'"):
        jaxhex.identify([record], "C", model=prototype, start={"C": "big"})
    with pytest.raises(ValueError, match=r"unknown strategy \['bogus'\]"):  # a string is a list
        jaxhex.identify([record], "C", model=prototype, strategy="window,bogus")
    with pytest.raises(jaxhex.InputError, match="profile: result = None"):
        jaxhex.profile([record], "C,c_h", "C", model=prototype, result=None)
    with pytest.raises(jaxhex.InputError, match="fuzzy_sweep: alphas"):
        jaxhex.fuzzy_sweep(
            prototype,
            jaxhex.Excitation(),
            np.linspace(0, 0.01, 11),
            [jaxhex.FuzzyParameter("C", 0.9e6, 1e6, 1.1e6)],
            ["a"],
        )
