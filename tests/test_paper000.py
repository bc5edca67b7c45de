"""The paper 000 studies (experiments/paper000_*.py): measurement helpers against exact
answers, and each study's `main(quick=True)` as a smoke test with a physical check."""

import importlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from experiments import paper000_common as pc

ROOT = Path(__file__).resolve().parents[1]


def _load(name):
    return importlib.import_module(f"experiments.{name}")


def _finite(tree):
    if isinstance(tree, dict):
        return all(_finite(v) for v in tree.values())
    if isinstance(tree, list):
        return all(_finite(v) for v in tree)
    if isinstance(tree, float):
        return math.isfinite(tree)
    return True


# --- measurement helpers (fast: no simulation) -------------------------------------


def test_enclosing_ellipse_recovers_an_ellipse():
    t = np.linspace(0, 2 * np.pi, 721)
    angle = 0.5
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    boundary = (np.c_[3e-7 * np.cos(t), 1e-7 * np.sin(t)] @ rot.T) + [1e-7, -2e-7]
    rng = np.random.default_rng(0)
    inside = (rng.uniform(-0.7, 0.7, (500, 2)) * [3e-7, 1e-7]) @ rot.T + [1e-7, -2e-7]
    e = pc.enclosing_ellipse(np.vstack([inside, boundary]))
    # Khachiyan's stopping tolerance 1e-3 bounds the area error; the axes come out to ~1e-4.
    assert e["semi_axes"] == pytest.approx([3e-7, 1e-7], rel=2e-3)
    assert pc.line_angle(e["major"], rot[:, 0]) < 0.2
    assert np.allclose(e["centre"], [1e-7, -2e-7], atol=1e-10)
    # Every point is inside the returned ellipse.
    pts = np.vstack([inside, boundary]) - e["centre"]
    assert np.einsum("ni,ij,nj->n", pts, e["shape"], pts).max() <= 1 + 1e-12


def test_convex_hull_of_a_square():
    rng = np.random.default_rng(1)
    pts = np.vstack([rng.uniform(0.1, 0.9, (200, 2)), [[0, 0], [1, 0], [1, 1], [0, 1]]])
    hull = pc.convex_hull(pts)
    assert sorted(map(tuple, hull)) == [(0, 0), (0, 1), (1, 0), (1, 1)]


def test_loop_frequency_and_sense_of_a_rotating_ellipse():
    ts = np.linspace(0, 1, 4001)
    f = 23.0
    xy = np.c_[2 * np.cos(2 * np.pi * f * ts), -np.sin(2 * np.pi * f * ts)]  # clockwise
    lf = pc.loop_frequency(ts, xy)
    assert lf["f"] == pytest.approx(f, abs=lf["resolution"] / 8)
    assert lf["sense"] == -1


def test_line_angle_and_direction():
    assert pc.line_angle([1, 0], [-1, 1e-9]) < 1e-6  # undirected
    assert pc.line_angle([1, 0], [0, 2]) == pytest.approx(90.0)
    assert pc.direction_deg([0, -1]) == pytest.approx(90.0)
    assert pc.direction_deg([-1, -1]) == pytest.approx(45.0)


# --- the studies, at reduced length -------------------------------------------------


@pytest.fixture(scope="module")
def impulse(tmp_path_factory):
    out = tmp_path_factory.mktemp("impulse")
    return _load("paper000_impulse").main(quick=True, out_dir=out), out


@pytest.mark.slow
def test_impulse_study(impulse):
    result, out = impulse
    on_disk = json.loads((out / "impulse.json").read_text())
    assert on_disk["rod1"]["loop"]["f"] == result["rod1"]["loop"]["f"]
    for name in ("impulse.png", "impulse_rods.png"):
        assert (out / name).stat().st_size > 10_000
    for key in (
        "stiffness_axes",
        "lateral_modes",
        "rod_first_frequency",
        "rod1",
        "per_rod",
        "printed_variant",
        "platform_mass_scan",
    ):
        assert key in on_disk
    r = on_disk["rod1"]
    for key in (
        "enclosing_ellipse",
        "covariance_ellipse",
        "velocity_ratio_stiff_over_soft",
        "loop",
        "loop_over_rod_first_frequency",
    ):
        assert key in r
    assert _finite(on_disk) and len(on_disk["per_rod"]) == 6
    # The static principal stiffness axes are the directions of the two lateral modes.
    for mode in on_disk["lateral_modes"]:
        assert min(mode["angle_to_soft_axis_deg"], 90 - mode["angle_to_soft_axis_deg"]) < 1.0
    # The spiral's loops are one of the lateral platform modes, far below the rod mode.
    lateral = [m["f_hz"] for m in on_disk["lateral_modes"]]
    assert min(abs(r["loop"]["f"] - f) for f in lateral) <= r["loop"]["resolution"]
    assert r["loop_over_rod_first_frequency"] < 0.1
    # A lighter platform raises the lowest mode, which stays below the rods' first mode.
    scan = [s["lowest_hz"] for s in on_disk["platform_mass_scan"]]
    assert all(b > a for a, b in zip(scan, scan[1:]))
    assert scan[-1] < min(on_disk["rod_first_frequency"]["fixed_fixed_hz"])


@pytest.fixture(scope="module")
def packets(tmp_path_factory):
    out = tmp_path_factory.mktemp("packets")
    return _load("paper000_packets").main(quick=True, out_dir=out), out


@pytest.mark.slow
def test_packet_study(packets):
    result, out = packets
    on_disk = json.loads((out / "packets.json").read_text())
    assert (out / "packets.png").stat().st_size > 10_000
    for key in ("kinks", "packet_phase", "single_impulse_same_window", "fading_phase"):
        assert key in on_disk
    assert _finite(on_disk) and len(on_disk["kinks"]) == 6
    # Kinks: each pulse changes the velocity far more than the same time between pulses.
    for k in on_disk["kinks"]:
        assert k["dv_m_s"] > 3 * k["control_dv_m_s"]
    # The envelope fades at the rate of the lateral modes' damping (within a factor 2).
    tau = on_disk["fading_phase"]["decay"]["tau_s"]
    modal = on_disk["lateral_modes_tau_s"]
    assert 0.5 * min(modal) < tau < 2 * max(modal)


@pytest.fixture(scope="module")
def fuzzy(tmp_path_factory):
    out = tmp_path_factory.mktemp("fuzzy")
    return _load("paper000_fuzzy").main(quick=True, out_dir=out), out


@pytest.mark.slow
def test_fuzzy_study(fuzzy):
    result, out = fuzzy
    on_disk = json.loads((out / "fuzzy.json").read_text())
    for name in ("fuzzy.png", "fuzzy_sweep_small.png", "fuzzy_sweep_large.png"):
        assert (out / name).stat().st_size > 10_000
    for key in ("runs", "sweep", "linear_lateral_modes_hz", "loop_ratio_large_over_small"):
        assert key in on_disk
    assert _finite(on_disk)
    small, large = on_disk["runs"]["small"], on_disk["runs"]["large"]
    # The small run stays below A_1: its soft-axis mode is the linear one at C_m (±3 %).
    assert small["fraction_below_A1"] > 0.99
    lin = on_disk["linear_soft_axis_mode_hz"]
    assert small["soft_axis_frequency"]["early_hz"] == pytest.approx(lin["at_C_m"], rel=0.03)
    # The fuzzy law is stiffer at large amplitude (C_a > C_m): the large run starts
    # faster, between the C_m and C_a frequencies, and slows down as it decays.
    f_large = large["soft_axis_frequency"]
    assert small["soft_axis_frequency"]["early_hz"] + 1.0 < f_large["early_hz"] < lin["at_C_a"]
    assert f_large["late_hz"] < f_large["early_hz"]
    # α = 0 is the widest envelope, α = 1 the crisp run (zero width).
    for name in ("small", "large"):
        w = on_disk["sweep"][name]["max_width_over_peak"]
        assert w[0] > w[1] > w[2] and w[2] < 1e-12
