"""Static stiffness tests (paper 000 eq. 3–4, Fig. 7): loader, classes, triangle fit."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import jaxhex
from experiments import make_static_tests
from jaxhex._identification._static_test import (
    StaticTests,
    StaticTestsError,
    classify,
    fit_membership,
    fit_static_tests,
    load_static_tests,
    read_static_fit_json,
    write_static_fit_json,
)

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data" / "static_tests.csv"
TRUTH = ROOT / "data" / "static_tests_truth.json"
HEADER = "amplitude,force_change,length_change"


@pytest.fixture(scope="module")
def shipped(prototype):
    tests = load_static_tests(DATA)
    length, area = float(prototype.rod_lengths[0]), float(prototype.rods.area[0])
    return tests, fit_static_tests(tests, length, area), json.loads(TRUTH.read_text())


def test_fit_recovers_the_truth_on_the_shipped_data(shipped):
    """Criterion: |C − C_true| ≤ 4 SE with SE = ΔC_true/√(6n), the standard error of the
    mean of n draws from the triangle (its standard deviation is ΔC/√6); ΔC within 20 %.

    Calibration (300 data sets from the generator, seeds 0–299, default bins): the
    histogram fit's peak scatters with standard deviation 1.3–1.4 SE (the sample mean:
    1.0 SE), so 4 SE is ≈ 3σ; its ΔC scatters by 8 % (bias −1…−3 %), so 20 % is ≈ 2.5σ.
    """
    tests, fit, truth = shipped
    assert len(tests) == 600
    assert fit.method == "2-means log amplitude"
    assert 2e-6 < float(fit.threshold) < 8e-6  # inside the gap between the classes
    for name, m in (("small", fit.small), ("large", fit.large)):
        t = truth["classes"][name]
        assert m.n == t["n"] == 300
        se = t["dC"] / np.sqrt(6 * m.n)
        err_c = (float(m.centre) - t["C"]) / se
        err_dc = float(m.half_width) / t["dC"] - 1
        print(
            f"{name}: C = {float(m.centre):.6g} (truth {t['C']:.6g}, {err_c:+.2f} SE), "
            f"ΔC = {float(m.half_width):.6g} (truth {t['dC']:.6g}, {100 * err_dc:+.1f} %)"
        )
        assert abs(err_c) <= 4.0
        assert abs(err_dc) <= 0.2
        assert float(m.residual_rms) < 0.2
    ratio = float(fit.C_a / fit.C_m)
    assert 2.0 < ratio < 3.0  # paper 000: C_a/C_m ≈ 2…3
    # E = C l / s_e (paper 000 eq. 4), with the rod's l and s_e.
    np.testing.assert_allclose(fit.E_m, fit.C_m * fit.length / fit.area, rtol=1e-15)
    np.testing.assert_allclose(
        fit.E_a, jaxhex.modulus_from_stiffness(fit.C_a, fit.length, fit.area), rtol=0
    )
    np.testing.assert_allclose(fit.dE_a / fit.E_a, fit.dC_a / fit.C_a, rtol=1e-15)


def test_shipped_data_is_what_the_documented_seed_makes():
    rows, truth = make_static_tests.make()
    tests = load_static_tests(DATA)
    np.testing.assert_allclose(tests.amplitude, rows[:, 0], rtol=1e-7)
    np.testing.assert_allclose(tests.force_change, rows[:, 1], rtol=1e-7)
    np.testing.assert_allclose(tests.length_change, rows[:, 2], rtol=1e-7)
    assert json.loads(TRUTH.read_text()) == json.loads(json.dumps(truth))
    assert DATA.stat().st_size < 100_000


@pytest.mark.parametrize("half_width_bins", [5.0, 5.5, 3.25])
def test_exact_triangle_histogram_gives_exact_parameters(half_width_bins):
    # Bins of width 1e4 N/m centred on 0.6e6 + j·1e4; put round(K·tri) values in each,
    # with K chosen so that the counts are exactly proportional to the triangle there.
    width, peak, j = 1e4, 0.6e6, np.arange(-6, 7)
    tri = np.maximum(0.0, 1.0 - np.abs(j) / half_width_bins)
    counts = np.rint(tri * 4 * half_width_bins).astype(int)
    np.testing.assert_allclose(counts / counts.max(), tri, rtol=0, atol=1e-15)
    rng = np.random.default_rng(0)
    values = np.concatenate(
        [peak + width * (jj + rng.uniform(-0.4, 0.4, cnt)) for jj, cnt in zip(j, counts)]
    )
    edges = peak + width * np.arange(-6.5, 7.0)
    m = fit_membership(values, bins=edges)
    np.testing.assert_array_equal(m.counts, counts)
    np.testing.assert_allclose(m.centre, peak, rtol=1e-12)
    np.testing.assert_allclose(m.half_width, half_width_bins * width, rtol=1e-12)
    assert float(m.residual_rms) < 1e-12
    number = m.fuzzy_number()
    np.testing.assert_allclose(number.membership(m.bin_centres), m.heights, atol=1e-12)


def _write(tmp_path, text, name="tests.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


GOOD_ROW = "1e-6,1.2,2e-6"


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "empty file"),
        ("# only a comment\n\n", "empty file"),
        (HEADER + "\n", "no measurements after the header"),
        ("amplitude,force_change\n1e-6,1.2\n", "line 1: .*missing column\\(s\\) length_change"),
        (HEADER + ",temperature\n1,2,3,4\n", "line 1: .*unknown column\\(s\\) 'temperature'"),
        (HEADER + ",amplitude\n1,2,3,4\n", "line 1: .*repeated column\\(s\\) amplitude"),
        (f"{HEADER}\n{GOOD_ROW}\n1e-6,1.2\n", "line 3: 2 fields, expected 3"),
        (f"{HEADER}\n{GOOD_ROW}\n1e-6,abc,2e-6\n", "line 3, column 'force_change': 'abc' is not"),
        (
            f"{HEADER}\n{GOOD_ROW}\n1e-6,nan,2e-6\n",
            "line 3, column 'force_change': 'nan' is not finite",
        ),
        (f"{HEADER}\n1e-6,1.2,inf\n", "line 2, column 'length_change': 'inf' is not finite"),
        (f"{HEADER}\n{GOOD_ROW}\n1e-6,1.2,0\n", "line 3, column 'length_change': must be > 0 m"),
        (f"{HEADER}\n1e-6,1.2,-2e-6\n", "line 2, column 'length_change': must be > 0 m, got -2e-6"),
        (f"{HEADER}\n-1e-6,1.2,2e-6\n", "line 2, column 'amplitude': must be > 0 m"),
        (f"{HEADER}\n0,1.2,2e-6\n", "line 2, column 'amplitude': must be > 0 m"),
        (f"{HEADER}\n1e-6,-1.2,2e-6\n", "line 2, column 'force_change': must be > 0 N"),
    ],
)
def test_loader_rejections_name_file_line_and_column(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(StaticTestsError, match=message) as err:
        load_static_tests(path)
    assert str(path) in str(err.value)


def test_loader_accepts_reordered_columns_comments_and_blank_lines(tmp_path):
    path = _write(
        tmp_path,
        "# rod 1, bench B\nlength_change, amplitude ,force_change\n\n2e-6,1e-6,1.2\n4e-6,2e-6,2\n",
    )
    tests = load_static_tests(path)
    np.testing.assert_array_equal(tests.amplitude, [1e-6, 2e-6])
    np.testing.assert_allclose(tests.stiffness, [0.6e6, 0.5e6], rtol=1e-15)  # eq. 3
    with pytest.raises(StaticTestsError, match="cannot read"):
        load_static_tests(tmp_path / "missing.csv")


def test_classify():
    amp = np.array([1e-6, 1.5e-6, 2e-6, 10e-6, 20e-6, 0.8e-6])
    classes = classify(amp)
    assert classes.method == "2-means log amplitude"
    np.testing.assert_allclose(classes.threshold, np.sqrt(2e-6 * 10e-6), rtol=1e-14)
    np.testing.assert_array_equal(classes.is_small, [True, True, True, False, False, True])
    assert (classes.n_small, classes.n_large) == (4, 2)
    given = classify(amp, threshold=1.2e-6)
    assert given.method == "given" and (given.n_small, given.n_large) == (2, 4)
    with pytest.raises(StaticTestsError, match="all 3 amplitudes are 1e-06 m"):
        classify([1e-6, 1e-6, 1e-6])
    with pytest.raises(StaticTestsError, match="threshold must be > 0 m"):
        classify(amp, threshold=-1.0)


def test_empty_class_is_a_clear_error(shipped):
    tests, _, _ = shipped
    with pytest.raises(
        StaticTestsError, match="small-amplitude class is empty.*below the threshold"
    ):
        fit_static_tests(tests, 0.44, 3e-4, threshold=1e-7)
    with pytest.raises(StaticTestsError, match="large-amplitude class is empty"):
        fit_static_tests(tests, 0.44, 3e-4, threshold=1.0)
    one = StaticTests([1e-6, 10e-6, 11e-6], [1.0, 20.0, 22.0], [2e-6, 20e-6, 22e-6])
    with pytest.raises(StaticTestsError, match="small-amplitude class \\(1 tests\\)"):
        fit_static_tests(one, 0.44, 3e-4)
    with pytest.raises(StaticTestsError, match="l > 0 m"):
        fit_static_tests(tests, 0.0, 3e-4)


def test_json_round_trip(tmp_path, shipped):
    _, fit, truth = shipped
    path = tmp_path / "fit" / "static_fit.json"
    write_static_fit_json(path, fit, truth)
    assert not list(path.parent.glob(".*.tmp"))
    data = json.loads(path.read_text())
    assert data["small"]["n"] == 300 and data["large"]["n"] == 300
    assert sum(data["small"]["counts"]) == 300
    assert len(data["small"]["bin_edges"]) == len(data["small"]["heights"]) + 1
    assert max(data["large"]["heights"]) == 1.0
    assert data["truth"] == truth
    back, back_truth = read_static_fit_json(path)
    assert back_truth == truth
    for a, b in ((back.small, fit.small), (back.large, fit.large)):
        for field in ("centre", "half_width", "bin_edges", "heights", "counts", "mean", "std"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        assert a.n == b.n
    for name in ("C_m", "dC_m", "C_a", "dC_a", "E_m", "E_a", "threshold"):
        assert float(getattr(back, name)) == float(getattr(fit, name))
    assert back.method == fit.method
    np.testing.assert_array_equal(back.small_amplitudes, fit.small_amplitudes)
    # Without a truth the key is absent; a foreign file is refused.
    write_static_fit_json(path, fit)
    assert "truth" not in json.loads(path.read_text()) and read_static_fit_json(path)[1] is None
    other = tmp_path / "other.json"
    other.write_text('{"format": "something else"}')
    with pytest.raises(StaticTestsError, match="not a jaxhex.static_fit/1 file"):
        read_static_fit_json(other)


def test_fit_gives_a_fuzzy_stiffness_law(shipped):
    _, fit, _ = shipped
    law = fit.stiffness()
    np.testing.assert_allclose(law.A_1, fit.small_amplitudes[1])
    np.testing.assert_allclose(law.A_2, fit.large_amplitudes[0])
    c = np.asarray(law.secant(np.array([0.0, 1e-6, 5e-3, 1.0, 1.0, 1.0])))
    np.testing.assert_allclose(c[:2], float(fit.C_m), rtol=1e-15)
    np.testing.assert_allclose(c[2:], float(fit.C_a), rtol=1e-15)
    np.testing.assert_allclose(law.dC_m, float(fit.dC_m), rtol=1e-15)


def test_fig7_script_runs(tmp_path):
    png, out = tmp_path / "fig7.png", tmp_path / "fit.json"
    res = subprocess.run(
        [
            sys.executable,
            str(ROOT / "experiments" / "fig7_static_stiffness.py"),
            "--out",
            str(png),
            "--json",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,  # the default data paths do not depend on the working directory
        check=True,
    )
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads(out.read_text())
    assert data["truth"]["seed"] == json.loads(TRUTH.read_text())["seed"]
    assert "C_m" in res.stdout and "E_a" in res.stdout
