"""The command line and the README's Python example, run as a user would."""

import re
from pathlib import Path

import numpy as np
import pytest

from jaxhex.cli import main, parse_excitation

ROOT = Path(__file__).resolve().parents[1]


def test_simulate_writes_csv_and_png(tmp_path, capsys):
    out, png = tmp_path / "t.csv", tmp_path / "t.png"
    code = main(["simulate", "--duration", "0.05", "--out", str(out), "--plot", str(png)])
    assert code == 0
    lines = out.read_text().splitlines()
    assert lines[0] == "t,x,y,z,psi,theta,phi"
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (101, 7)
    np.testing.assert_allclose(data[:, 0], np.linspace(0, 0.05, 101), atol=1e-12)
    assert np.all(np.isfinite(data)) and np.max(np.abs(data[:, 1:3])) > 1e-8  # it moved
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out.stat().st_mode & 0o044 == 0o044  # readable by others, like any file
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary files left behind
    assert "wrote" in capsys.readouterr().err


def test_simulate_rejects_bad_input_with_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    text = (ROOT / "data" / "prototype.toml").read_text().replace("mass = 15.0", "mass = -15.0")
    bad.write_text(text)
    out = tmp_path / "t.csv"
    assert main(["simulate", str(bad), "--out", str(out)]) == 2
    assert "[platform] mass = -15.0: must be > 0" in capsys.readouterr().err
    assert main(["simulate", "--excitation", "impulse:rod=9", "--out", str(out)]) == 2
    assert "rod = 9: rod must be an integer 1…6" in capsys.readouterr().err
    assert main(["simulate", "--excitation", "wiggle", "--out", str(out)]) == 2
    assert not out.exists()  # nothing half-written


def test_excitation_spec_parsing(tmp_path):
    assert parse_excitation("packet:spacing=0.02,rods=1/3/5") == [
        {"kind": "packet", "spacing": 0.02, "rods": [1, 3, 5]}
    ]
    f = tmp_path / "exc.toml"
    f.write_text('[[excitation]]\nkind = "impulse"\nrod = 2\n\n[[excitation]]\nkind = "step"\n')
    assert [t["kind"] for t in parse_excitation(str(f))] == ["impulse", "step"]
    with pytest.raises(ValueError, match="key=value"):
        parse_excitation("impulse:rod")


def test_readme_python_example_runs(capsys):
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, flags=re.S)
    assert blocks, "README has no Python example"
    exec(compile(blocks[0], "README.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "(101, 6)"
    grad = np.array([float(v) for v in re.findall(r"[-+]?[0-9.]+e[-+][0-9]+", " ".join(out[1:]))])
    assert grad.size == 6 and np.all(np.isfinite(grad)) and np.any(grad != 0)


def test_readme_opens_with_the_two_commands():
    readme = (ROOT / "README.md").read_text()
    first_block = re.search(r"```bash\n(.*?)```", readme, flags=re.S).group(1)
    commands = [line.split("#")[0].strip() for line in first_block.strip().splitlines()]
    assert commands == ["make demo", "make test"]
    ci = (ROOT / ".ci" / "run").read_text()
    assert "make test" in ci


def test_timing_experiment_runs():
    import subprocess
    import sys

    script = ROOT / "experiments" / "time_simulation.py"
    res = subprocess.run(
        [sys.executable, str(script), "--repeats", "1", "--duration", "0.01"],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    assert "run median" in res.stdout
