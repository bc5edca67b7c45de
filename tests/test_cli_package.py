"""The command line as a user meets it after `pip install`: the version, the shipped
examples by `jaxhex:NAME`, the modes table and figure, figures in the format their
extension names (checked by file signature), progress on stderr, and the identified
robot written as a configuration."""

import json
import tomllib

import numpy as np
import pytest

import jaxhex
from jaxhex.cli import main

SIGNATURES = {".png": b"\x89PNG\r\n\x1a\n", ".pdf": b"%PDF-", ".svg": b"<?xml"}


def _is_format(path, ext):
    data = path.read_bytes()
    ok = data.startswith(SIGNATURES[ext])
    return ok and (ext != ".svg" or b"<svg" in data[:2000])


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"jaxhex {jaxhex.__version__}"


@pytest.mark.parametrize("ext", [".png", ".pdf", ".svg"])
def test_modes_table_json_and_figure_formats(tmp_path, capsys, ext):
    fig, out = tmp_path / f"modes{ext}", tmp_path / "modes.json"
    assert (
        main(["modes", "jaxhex:prototype", "--max", "8", "--plot", str(fig), "--out", str(out)])
        == 0
    )
    captured = capsys.readouterr()
    table = captured.out.splitlines()
    assert table[0].split()[:3] == ["mode", "f_n", "(Hz)"] and len(table) == 9
    report = json.loads(out.read_text())
    expected = jaxhex.modes(jaxhex.load_prototype())
    np.testing.assert_allclose(report["frequency"], np.asarray(expected.frequency), rtol=1e-12)
    assert float(table[1].split()[1]) == pytest.approx(float(expected.frequency[0]), abs=0.006)
    assert _is_format(fig, ext), fig.read_bytes()[:16]
    assert "wrote" in captured.err and "wrote" not in captured.out


@pytest.mark.parametrize("ext", [".pdf", ".svg"])
def test_simulate_figure_format_and_progress_on_stderr(tmp_path, capsys, ext):
    out, fig = tmp_path / "t.csv", tmp_path / f"t{ext}"
    args = ["simulate", "jaxhex:octahedron", "--duration", "0.05", "--out", str(out)]
    assert main([*args, "--plot", str(fig), "--progress"]) == 0
    captured = capsys.readouterr()
    assert _is_format(fig, ext)
    assert captured.out == ""  # diffrax's progress meter included: all on stderr
    assert "compiling" in captured.err and "100.00%" in captured.err


def test_unknown_figure_extension_fails_before_computing(tmp_path, capsys):
    out = tmp_path / "t.csv"
    assert main(["simulate", "--out", str(out), "--plot", str(tmp_path / "t.jpg")]) == 2
    assert "a figure must end in .png, .pdf, .svg" in capsys.readouterr().err
    assert not out.exists()
    assert main(["modes", "jaxhex:cube"]) == 2
    assert "no shipped configuration 'jaxhex:cube'" in capsys.readouterr().err


def test_sidecar_names_a_shipped_robot(tmp_path):
    src = jaxhex.example_record("impulse_linear")
    csv, toml = tmp_path / "copy.csv", tmp_path / "copy.toml"
    csv.write_bytes(src.read_bytes())
    toml.write_text(
        src.with_suffix(".toml").read_text().replace('"../prototype.toml"', '"jaxhex:prototype"')
    )
    record = jaxhex.load_record(csv)
    assert jaxhex.record_model(record) == jaxhex.load_prototype()
    toml.write_text(toml.read_text().replace('"jaxhex:prototype"', '"jaxhex:nothing"'))
    with pytest.raises(jaxhex.RecordError, match=r"copy.toml: line 1: .*no shipped configuration"):
        jaxhex.load_record(csv)


@pytest.mark.slow
def test_identify_saves_the_identified_robot(tmp_path, capsys):
    fitted, report = tmp_path / "fitted.toml", tmp_path / "fit.json"
    code = main(
        [
            "identify",
            "jaxhex:impulse_linear",
            "--free",
            "C,c_h",
            "--start",
            "C=1.3e6,c_h=2.2e6",
            "--out",
            str(report),
            "--plot",
            str(tmp_path / "fit.svg"),
            "--save-config",
            str(fitted),
        ]
    )
    assert code == 0
    estimates = {k: v["estimate"] for k, v in json.loads(report.read_text())["parameters"].items()}
    model = jaxhex.load_config(fitted)
    assert np.all(np.asarray(model.rods.stiffness.C) == estimates["C"])
    assert np.all(np.asarray(model.rods.hinge_stiffness) == estimates["c_h"])
    assert float(model.platform.mass) == 15.0  # the rest as in the starting robot
    text = fitted.read_text()
    assert "# identified by jaxhex identify from" in text and tomllib.loads(text)["model"]
    assert _is_format(tmp_path / "fit.svg", ".svg")
    assert "compiling" in capsys.readouterr().err
