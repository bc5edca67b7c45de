"""Property-based fuzzing of the command line (hypothesis, fixed seed).

Robot configurations, records, sidecars, excitation specifications and flags are
mutated at random; for every generated case the command must

- exit 0 or 2 (never 1, an internal error), and print no Python traceback;
- leave every input file as it was;
- on exit 0, write outputs whose every number is finite (strict JSON: no NaN or
  Infinity tokens);
- on exit 2, write no output file (and leave no temporary file).

The runs are deterministic (`derandomize=True`: the seed is derived from each test).
The default suite runs a small budget; `-m slow` a ten times larger one. Valid cases
of one structure reuse one compilation, so the mutations keep shapes mostly fixed
(e.g. a record of 21 samples) and vary values and text.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import io
import json
import math
import shutil
import tempfile
import tomllib
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import jaxhex
from jaxhex.cli import main

ROOT = Path(__file__).resolve().parents[1]
PROTOTYPE_TEXT = (ROOT / "data" / "prototype.toml").read_text()
PROTOTYPE = tomllib.loads(PROTOTYPE_TEXT)
SMALL = {"configs": 25, "excitations": 30, "flags": 40, "records": 25}
SLOW_FACTOR = 10
CASES: dict[str, int] = {}
OUTCOMES: dict[str, dict[int, int]] = {}


def fuzz_settings(n: int):
    return settings(
        max_examples=n,
        derandomize=True,
        database=None,
        deadline=None,
        suppress_health_check=list(HealthCheck),
        print_blob=True,
    )


# --------------------------------------------------------------------------------------
# Running one case
# --------------------------------------------------------------------------------------


def _digests(directory: Path) -> dict[str, str]:
    return {
        p.relative_to(directory).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(directory.rglob("*"))
        if p.is_file()
    }


def _finite_json(value) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_finite_json(v) for v in value.values())
    if isinstance(value, list):
        return all(_finite_json(v) for v in value)
    return True


def _check_output(path: Path, kind: str) -> None:
    if kind == "csv":
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        assert data.size and np.all(np.isfinite(data)), path
    elif kind == "npz":
        for name, arr in jaxhex.load_npz(path).items():
            if arr.dtype.kind in "fc":
                assert np.all(np.isfinite(arr)), (path, name)
    elif kind == "json":

        def refuse(token):
            raise AssertionError(f"{path}: non-standard JSON token {token}")

        data = json.loads(path.read_text(), parse_constant=refuse)
        assert _finite_json(data), path
    elif kind == "figure":
        assert path.stat().st_size > 0


KINDS = {"simulate": "csv", "sweep": "npz", "identify": "json"}
# identify's exit codes for a fit that ran (converged, misfit, at a bound, stalled, step
# limit, failed simulation, not reached, undetermined): the report and the plot are written
FIT_OUTCOMES = (0, 3, 4, 5, 6, 7, 8, 9)


def outputs_of(argv: list[str]) -> list[tuple[str, str]]:
    """The outputs `argv` asks for, as argparse reads it (the last --out/--plot wins)."""
    found = {}
    for i, a in enumerate(argv[:-1]):
        if a in ("--out", "--plot"):
            found[a] = argv[i + 1]
    out = []
    if "--out" in found:
        out.append((found["--out"], KINDS[argv[0]]))
    if "--plot" in found:
        out.append((found["--plot"], "figure"))
    return out


def run_case(kind: str, argv: list[str], directory: Path, extra: tuple[str, ...] = ()) -> int:
    """Run `main(argv)` in `directory` and assert the four properties; `extra`: other
    paths that must not exist after an exit 2 (a workdir)."""
    outputs = outputs_of(argv)
    before = _digests(directory)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.chdir(directory), contextlib.redirect_stdout(out):
        with contextlib.redirect_stderr(err):
            code = main(argv)
    text = err.getvalue() + out.getvalue()
    CASES[kind] = CASES.get(kind, 0) + 1
    OUTCOMES.setdefault(kind, {}).setdefault(code, 0)
    OUTCOMES[kind][code] += 1
    allowed = (2, *FIT_OUTCOMES) if argv[0] == "identify" else (0, 2)
    assert code in allowed, f"exit {code} for {argv}:\n{text[-2000:]}"
    assert "Traceback" not in text, text[-2000:]
    if code == 2:
        assert "error:" in err.getvalue(), text[-2000:]
    after = _digests(directory)
    for name, digest in before.items():
        assert after.get(name) == digest, f"input {name} modified by {argv}"
    made = set(after) - set(before)
    assert not [m for m in made if Path(m).name.startswith(".")], made  # temporaries
    for name, what in outputs:
        path = directory / name
        if name in before:
            continue  # an input named as an output: refused, and checked above
        if code == 2:
            assert not path.exists(), f"exit 2 but {name} written by {argv}"
        else:
            assert path.is_file(), f"exit 0 without {name}: {argv}"
            _check_output(path, what)
    if code == 2:
        for name in extra:
            assert not (directory / name).exists() or name in before, (name, argv)
    return code


@contextlib.contextmanager
def scratch():
    with tempfile.TemporaryDirectory(prefix="jaxhex-fuzz-") as d:
        yield Path(d)


# --------------------------------------------------------------------------------------
# Values
# --------------------------------------------------------------------------------------

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
numbers = st.one_of(
    finite,
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(2**63), 2**63 - 1),
    st.sampled_from([0, -1, 1, 0.0, -0.0, 1e-300, 1e300, 5e-324, 1e308, 0.999999, 1.0]),
)
junk = st.one_of(
    st.booleans(),
    st.text(max_size=12),
    st.lists(numbers, max_size=7),
    st.lists(st.lists(numbers, min_size=3, max_size=3), min_size=3, max_size=3),
    st.dictionaries(st.text("abcxyz_", min_size=1, max_size=4), numbers, max_size=2),
)
values = st.one_of(numbers, junk)


def _leaves(table, prefix=()):
    for key, value in table.items():
        if isinstance(value, dict):
            yield from _leaves(value, prefix + (key,))
        else:
            yield prefix + (key,)


CONFIG_LEAVES = sorted(_leaves(PROTOTYPE))
# Structural keys take their valid values only sometimes: each valid structure is a
# compilation of its own.
STRUCTURE = {
    ("model", "n_modes"): st.sampled_from([4, 2, 0, -1, 65, 10_000, 2.5, "4", True]),
    ("model", "kinematics"): st.sampled_from(["linear", "finite", "curved", 1, ""]),
    ("model", "variant"): st.sampled_from(["consistent", "printed", "bogus", None]),
}


def _set(table, path, value):
    for key in path[:-1]:
        table = table.setdefault(key, {}) if isinstance(table, dict) else table
    if isinstance(table, dict):
        if value is _DELETE:
            table.pop(path[-1], None)
        else:
            table[path[-1]] = value


_DELETE = object()


@st.composite
def mutated_config(draw):
    """The prototype's TOML with one to three values replaced, scaled or deleted, an
    unknown key added, or the text itself damaged."""
    data = json.loads(json.dumps(PROTOTYPE))
    for _ in range(draw(st.integers(0, 3))):
        path = draw(st.sampled_from(CONFIG_LEAVES + [("rods", "bogus"), ("bogus",)]))
        op = draw(st.sampled_from(["set", "scale", "scale", "scale", "delete"]))
        if path in STRUCTURE:
            value = draw(STRUCTURE[path])
        elif op == "delete":
            value = _DELETE
        elif op == "scale":
            factor = draw(st.sampled_from([0.5, 2.0, 0.9, 1.1, -1.0, 0.0, 1e-9, 1e9, math.nan]))
            old = PROTOTYPE
            for key in path:
                old = old.get(key, 0.0) if isinstance(old, dict) else 0.0
            scale = np.vectorize(lambda v: v * factor if isinstance(v, int | float) else v)
            value = np.asarray(scale(np.asarray(old, dtype=object))).tolist()
        else:
            value = draw(values)
        _set(data, path, value)
    try:
        text = jaxhex.toml_dumps(data)
    except (TypeError, ValueError):
        text = PROTOTYPE_TEXT
    damage = draw(st.sampled_from(["none"] * 8 + ["bom", "binary", "truncate", "garbage"]))
    raw = text.encode()
    if damage == "bom":
        raw = b"\xef\xbb\xbf" + raw
    elif damage == "binary":
        raw = raw[:50] + b"\x80\xff\x00" + raw[50:]
    elif damage == "truncate":
        raw = raw[: draw(st.integers(0, len(raw)))]
    elif damage == "garbage":
        raw = raw + draw(st.text(max_size=40)).encode()
    return raw


SIM = ["--duration", "0.002", "--dt", "5e-4", "--max-steps", "5000"]


def _configs(n):
    @fuzz_settings(n)
    @given(raw=mutated_config())
    def run(raw):
        with scratch() as d:
            (d / "robot.toml").write_bytes(raw)
            run_case("configs", ["simulate", "robot.toml", *SIM, "--out", "a.csv"], d)

    run()


def test_fuzz_configs():
    _configs(SMALL["configs"])


@pytest.mark.slow
def test_fuzz_configs_long():
    _configs(SMALL["configs"] * SLOW_FACTOR)


# --------------------------------------------------------------------------------------
# Excitation specifications
# --------------------------------------------------------------------------------------

EXC_KEYS = ["rod", "amplitude", "duration", "start", "spacing", "rods", "frequency", "phase"]
EXC_KEYS += ["rise_time", "target", "bogus", ""]
spec_values = st.one_of(
    st.sampled_from(["1", "0", "7", "-1", "1e-5", "5e-4", "0.01", "nan", "inf", "-inf"]),
    st.sampled_from(["1e308", "1e-320", "1/2", "1/x", "2/2", "base", "drive", "", "x"]),
    st.text(",=:/ 0123456789.e-abc", max_size=10),
)


@st.composite
def excitation_spec(draw):
    kind = draw(st.sampled_from(["impulse", "packet", "harmonic", "step", "sampled", "wiggle"]))
    items = draw(
        st.lists(
            st.tuples(st.sampled_from(EXC_KEYS), spec_values),
            max_size=4,
            unique_by=lambda kv: kv[0],
        )
    )
    sep = draw(st.sampled_from([":", ":", " : ", ""]))
    return kind + sep + ",".join(f"{k}={v}" for k, v in items)


@st.composite
def excitation_file(draw):
    tables = draw(
        st.lists(
            st.dictionaries(
                st.sampled_from(EXC_KEYS + ["kind"]),
                st.one_of(
                    numbers, junk, st.sampled_from(["impulse", "packet", "harmonic", "step"])
                ),
                max_size=4,
            ),
            max_size=2,
        )
    )
    top = draw(st.sampled_from(["excitation", "excitation", "other"]))
    data = {top: tables} if draw(st.booleans()) else {top: draw(values)}
    try:
        return jaxhex.toml_dumps(data).encode()
    except (TypeError, ValueError):
        return b"excitation = 1\n"


def _excitations(n):
    @fuzz_settings(n)
    @given(spec=excitation_spec(), raw=excitation_file(), use_file=st.booleans())
    def run(spec, raw, use_file):
        with scratch() as d:
            if use_file:
                (d / "exc.toml").write_bytes(raw)
                spec = "exc.toml"
            argv = ["simulate", "--excitation", spec, *SIM, "--out", "a.csv"]
            run_case("excitations", argv, d)

    run()


def test_fuzz_excitations():
    _excitations(SMALL["excitations"])


@pytest.mark.slow
def test_fuzz_excitations_long():
    _excitations(SMALL["excitations"] * SLOW_FACTOR)


# --------------------------------------------------------------------------------------
# Flags of the three commands
# --------------------------------------------------------------------------------------

FLAG_VALUES = {
    # (valid values that keep the compiled structure, other values)
    "--rtol": ["1e-8", "1e-6", "-1", "0", "1", "10", "1e8", "nan", "inf", "x", ""],
    "--atol": ["1e-12", "1e-10", "-1", "0", "inf", "nan", "1e300", "x"],
    "--duration": ["0.002", "0", "-1", "inf", "nan", "1e9", "1e300", "x", "1e-9"],
    "--dt": ["5e-4", "0.001", "0", "-1", "inf", "nan", "0.5", "x"],
    "--max-steps": ["5000", "0", "-3", "x", "1.5", "1e9", "999999999999"],
    "--solver": ["tsit5", "bogus"],
    "--excitation": ["impulse", "impulse:start=-1", "packet:rods=1/x", "x.toml", ":"],
    "--alpha": ["0,1", "0.5", "nan", "-0.1", "2", "", ",", "x", "0,,1"],
    "--method": ["transformation", "vertex", "bogus"],
    "--chunk": ["2", "0", "-1", "x", "1e9"],
    "--fuzzy": [
        "C=0.9e6/1e6/1.1e6@1",
        "C=1/2",
        "xi=0.5/0.9/1.5",
        "mass=-1/1/2",
        "C=a/b/c",
        "C=2e6/1e6/3e6",
        "C=1e6/1.1e6/1.2e6@9",
        "spread",
        "bogus=1/2/3",
        "x.toml",
    ],
    "--workdir": ["wd", "robot.toml", "a.csv"],
    "--free": ["C", "C@x", "C[1:]", "C[2:1]", "bogus", "", ",", "C@1/1", "offset:", "xi[0:2]"],
    "--start": ["C=1.1e6", "C=-1", "C=nan", "C=x", "C", "=", "c_h=1", "C=1e400"],
    "--starts": ["1", "0", "-3", "x", "1e3"],
    "--strategy": ["none", "bogus", "", "window,window", "spectrum,bogus", "restart,none"],
    "--prior": ["C=1e6±1e5", "C=1e6±-1", "C=1e6", "C=x±1", "C=1e6+-0", "C=nan±1"],
    "--out": ["a.csv", "robot.toml", ".", "robot.toml/x", "/proc/x.csv", "a.png"],
    "--plot": ["a.png", "a.gif", "robot.toml", ".", "a.csv"],
    "--config": ["robot.toml", "missing.toml", "."],
}
COMMON = ["--rtol", "--atol", "--duration", "--dt", "--excitation", "--out", "--plot"]
COMMAND_FLAGS = {
    "simulate": COMMON + ["--max-steps", "--solver"],
    "sweep": COMMON + ["--alpha", "--method", "--chunk", "--fuzzy", "--workdir"],
    "identify": [
        "--free",
        "--start",
        "--starts",
        "--strategy",
        "--max-steps",
        "--out",
        "--plot",
        "--config",
    ],
}
BASE = {
    "simulate": ["simulate", "robot.toml", *SIM, "--out", "a.csv"],
    "sweep": [
        "sweep",
        "--fuzzy",
        "C=0.9e6/1e6/1.1e6@1",
        "--alpha",
        "0,1",
        "--chunk",
        "2",
        "--duration",
        "0.002",
        "--out",
        "a.npz",
    ],
    "identify": [
        "identify",
        "rec.csv",
        "--free",
        "C",
        "--strategy",
        "none",
        "--max-steps",
        "2",
        "--out",
        "a.json",
    ],
}
PATHS = {"--out", "--plot", "--workdir", "--config"}
# Flags whose other values change what is compiled: the fuzz keeps them at the base.
KEEP = {
    "sweep": {"--duration", "--dt", "--chunk", "--method"},
    "identify": {"--starts", "--max-steps", "--prior"},
}


@st.composite
def command_line(draw):
    command = draw(st.sampled_from(list(COMMAND_FLAGS)))
    argv = list(BASE[command])
    for flag in draw(st.lists(st.sampled_from(COMMAND_FLAGS[command]), max_size=3, unique=True)):
        choices = FLAG_VALUES[flag]
        if flag in KEEP.get(command, ()):
            choices = choices[1:]  # only invalid ones: the base keeps the valid value
        # random text for paths stays inside the scratch directory (no '/', no '..')
        text = st.text("abcxyz_.", max_size=8) if flag in PATHS else st.text(max_size=8)
        value = draw(st.one_of(st.sampled_from(choices), text))
        if flag in PATHS and (value.startswith("..") or value in ("", ".")):
            value = "a.out"
        argv += [flag, value]
    return argv


def _small_record(directory: Path) -> None:
    """A 21-sample record of the prototype (x, y) with its sidecar and config."""
    shutil.copy(ROOT / "data" / "prototype.toml", directory / "robot.toml")
    csv, toml = small_record()
    (directory / "rec.csv").write_text(csv)
    (directory / "rec.toml").write_text(toml)


@functools.cache
def small_record() -> tuple[str, str]:
    model = jaxhex.load_prototype()
    ts = jnp.linspace(0.0, 0.01, 21)
    exc = [{"kind": "impulse", "rod": 1, "amplitude": 1e-5, "duration": 5e-4, "start": 0.0}]
    traj = jaxhex.simulate(model, jaxhex.excitation_from_dicts(exc), ts)
    with scratch() as d:
        shutil.copy(ROOT / "data" / "prototype.toml", d / "robot.toml")
        jaxhex.write_record(
            d / "rec.csv",
            ts,
            {"x": traj.X[:, 0], "y": traj.X[:, 1]},
            {"config": "robot.toml", "excitation": exc},
            fmt="%.16e",
        )
        return (d / "rec.csv").read_text(), (d / "rec.toml").read_text()


def _flags(n):
    @fuzz_settings(n)
    @given(argv=command_line())
    def run(argv):
        with scratch() as d:
            _small_record(d)
            # (a --workdir is not an output: it keeps finished chunks, on purpose also
            # when a later member fails, so that a rerun resumes)
            run_case("flags", argv, d)

    run()


def test_fuzz_flags():
    _flags(SMALL["flags"])


@pytest.mark.slow
def test_fuzz_flags_long():
    _flags(SMALL["flags"] * SLOW_FACTOR)


# --------------------------------------------------------------------------------------
# Records and sidecars
# --------------------------------------------------------------------------------------

cell_text = st.one_of(
    st.sampled_from(["", " ", "nan", "inf", "-Infinity", "1e999", "1e-999", "0x10", "1,5"]),
    st.sampled_from(["1_000", "+.5", "-.", "1e", "e5", "١٢", "1" * 2000 + "x", '"1"']),
    st.text(max_size=8),
    finite.map(repr),
)
SIDECAR_LEAVES = [("config",), ("description",), ("truth", "C"), ("meta", "note")]
EXCITATION_KEYS = ["kind", "rod", "amplitude", "duration", "start", "target"]


@st.composite
def mutated_record(draw):
    """The small record with cells, header, rows or sidecar values damaged."""
    record_csv, record_toml = small_record()
    lines = record_csv.splitlines()
    side = tomllib.loads(record_toml)
    for _ in range(draw(st.integers(1, 3))):
        op = draw(
            st.sampled_from(
                [
                    "cell",
                    "cell",
                    "header",
                    "row",
                    "sidecar",
                    "sidecar",
                    "excitation",
                    "sensor",
                    "raw",
                ]
            )
        )
        if op == "cell":
            i = draw(st.integers(1, len(lines) - 1))
            cells = lines[i].split(",")
            cells[draw(st.integers(0, len(cells) - 1))] = draw(cell_text)
            lines[i] = ",".join(cells)
        elif op == "header":
            lines[0] = draw(
                st.sampled_from(
                    [
                        "t,x",
                        "x,t",
                        "t,x,x",
                        "t,q",
                        "t",
                        "t,x,y,s1",
                        "t,x,y,d1",
                        "\ufefft,x,y",
                        "t,,y",
                        "t;x;y",
                    ]
                )
            )
        elif op == "row":
            i = draw(st.integers(1, len(lines) - 1))
            how = draw(st.sampled_from(["drop", "duplicate", "blank", "extra", "short"]))
            if how == "drop" and i < len(lines) - 1:
                del lines[i]
            elif how == "duplicate":
                lines.insert(i, lines[i])
            elif how == "blank":
                lines.insert(i, "")
            elif how == "extra":
                lines[i] += ",1.0"
            elif how == "short":
                lines[i] = lines[i].split(",")[0]
        elif op == "sidecar":
            path = draw(st.sampled_from(SIDECAR_LEAVES + [("bogus",), ("truth",), ("meta",)]))
            _set(side, path, draw(st.one_of(values, st.just(_DELETE))))
        elif op == "excitation":
            key = draw(st.sampled_from(EXCITATION_KEYS + ["bogus"]))
            value = (
                draw(st.one_of(numbers, junk))
                if key != "kind"
                else draw(st.sampled_from(["bogus", "sampled", 1]))
            )
            side["excitation"][0][key] = value
        elif op == "sensor":
            side["sensor"] = [
                draw(
                    st.dictionaries(
                        st.sampled_from(
                            ["name", "point", "direction", "range", "noise", "resolution", "bogus"]
                        ),
                        st.one_of(
                            st.sampled_from(["s1", "s2", "x"]),
                            values,
                            st.lists(
                                st.sampled_from([0.0, 1.0, 1e300, -1e300, math.nan]),
                                min_size=3,
                                max_size=3,
                            ),
                        ),
                        max_size=6,
                    )
                )
            ]
        else:
            lines.append(draw(st.text(max_size=30)))
    try:
        sidecar = jaxhex.toml_dumps(side).encode()
    except (TypeError, ValueError):
        sidecar = record_toml.encode()
    if draw(st.integers(0, 9)) == 0:
        sidecar = draw(
            st.sampled_from(
                [
                    b"\x80\xff",
                    b"[[sensor]\n",
                    b"config = 1\n",
                    b"\xef\xbb\xbf" + sidecar,
                    b"",
                    b"[" + b" " * 5000 + b"x",
                ]
            )
        )
    return ("\n".join(lines) + "\n").encode(), sidecar


def _records(n):
    @fuzz_settings(n)
    @given(record=mutated_record())
    def run(record):
        csv, sidecar = record
        with scratch() as d:
            shutil.copy(ROOT / "data" / "prototype.toml", d / "robot.toml")
            (d / "rec.csv").write_bytes(csv)
            (d / "rec.toml").write_bytes(sidecar)
            argv = [
                "identify",
                "rec.csv",
                "--free",
                "C",
                "--strategy",
                "none",
                "--max-steps",
                "2",
                "--out",
                "a.json",
            ]
            run_case("records", argv, d)

    run()


def test_fuzz_records():
    _records(SMALL["records"])


@pytest.mark.slow
def test_fuzz_records_long():
    _records(SMALL["records"] * SLOW_FACTOR)


# The case the record fuzz found (before the identification's report went through
# jaxhex.write_json): a first sample of 1 m in a µm-scale record made the fit's
# Jacobian numerically singular, and the report carried `Infinity` standard errors.
FOUND_CELL = "1"


def test_identify_report_is_strict_json():
    csv, toml = small_record()
    lines = csv.splitlines()
    cells = lines[1].split(",")
    cells[1] = FOUND_CELL
    lines[1] = ",".join(cells)
    with scratch() as d:
        shutil.copy(ROOT / "data" / "prototype.toml", d / "robot.toml")
        (d / "rec.csv").write_text("\n".join(lines) + "\n")
        (d / "rec.toml").write_text(toml)
        argv = ["identify", "rec.csv", "--free", "C", "--strategy", "none", "--max-steps", "2"]
        with contextlib.chdir(d), contextlib.redirect_stdout(io.StringIO()):
            with contextlib.redirect_stderr(io.StringIO()):
                code = main([*argv, "--out", "a.json"])
        assert code in FIT_OUTCOMES
        text = (d / "a.json").read_text()
    assert "Infinity" not in text and "NaN" not in text


def test_fuzz_counts(request):
    """Runs last in this module: print how many cases were generated and their exits."""
    for kind in sorted(CASES):
        print(f"fuzz {kind}: {CASES[kind]} cases, exits {dict(sorted(OUTCOMES[kind].items()))}")
