"""Paper 001 studies (experiments/paper001_stop.py, paper001_timescales.py): physics
checks of their pieces against exact answers, and smoke runs of each `main(quick=True)`."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

import jaxhex
from experiments import paper001_stop, paper001_timescales

ROOT = Path(__file__).resolve().parents[1]


stop = paper001_stop
timescales = paper001_timescales


@pytest.fixture(scope="module")
def octahedron():
    return jaxhex.load_config(stop.OCTAHEDRON)


@pytest.fixture(scope="module")
def drive():
    return stop.load_stop(stop.STOP)


def test_config_sources(octahedron, drive):
    """The octahedron is regular with the prototype's rods; the stop has ξ < 1."""
    np.testing.assert_allclose(np.asarray(octahedron.rod_lengths), 0.44, rtol=1e-12)
    assert 0.0 < float(drive.damping_ratio) < 1.0
    np.testing.assert_allclose(float(drive.F_c), 6.3e6 * 3.78e-4, rtol=1e-12)


def test_load_stop_rejects_bad_files(tmp_path):
    bad = tmp_path / "s.toml"
    bad.write_text("[stop]\nm1 = 1.0\n")
    with pytest.raises(ValueError, match="missing"):
        stop.load_stop(bad)
    text = (ROOT / "data" / "paper001_stop.toml").read_text().replace("V_0 = 0.005", 'V_0 = "x"')
    bad.write_text(text)
    with pytest.raises(ValueError, match="V_0"):
        stop.load_stop(bad)


def test_impact_twist_kinematics(octahedron):
    """Master drive shortening at V_0, the others locked: α Ẋ = −V_0 e_1 exactly, and
    hinge U moves along the master axis at −V_0."""
    kin = stop.kinematics_report(octahedron.geometry)
    rates = np.array(kin["rod_rates_over_V0"])
    np.testing.assert_allclose(rates, -np.eye(6)[0], atol=1e-12)
    assert abs(kin["V_U_along_master_axis_over_V0"] + 1.0) < 1e-12
    # regular octahedron: |V_U| = sqrt(11/8) V_0, independent of the edge
    assert abs(kin["V_U_magnitude_over_V0"] - math.sqrt(11.0 / 8.0)) < 1e-12
    v_drive = np.array(kin["V_U_drive_frame_over_V0"])
    np.testing.assert_allclose(v_drive, [math.sqrt(3) / 2, -0.5, -math.sqrt(3 / 8)], atol=1e-12)
    # the exact (Newton) kinematics at the stop give the same hinge velocity
    exact = stop.hinge_velocity_along_stroke(octahedron.geometry, (1.0,))[0]
    np.testing.assert_allclose(exact["V_U_drive_frame_over_V0"], v_drive, atol=1e-10)


def test_static_pose_is_eq5(octahedron, drive):
    """The static solve of the full linear model under d_1 = −δ_m is J[:, 0](−δ_m)."""
    s = stop.static_pose(octahedron, float(drive.gain))
    scale = np.max(np.abs(s["eq5"]))
    assert np.max(np.abs(s["linear_static"] - s["eq5"])) <= 1e-10 * scale


def test_sequential_pieces(octahedron, drive):
    """The oscillator closed form is eq. 4 (= stop_response for the drive), and the
    massless-rod platform stiffness is the stiffness matrix of the series load paths."""
    t = np.linspace(0.0, 0.02, 400)
    x = timescales.oscillator_step(
        float(drive.mass),
        float(drive.b_e),
        float(drive.c_e),
        float(drive.F_c),
        float(drive.entry_speed),
        t,
    )
    ref = np.asarray(jaxhex.stop_response(drive, t))
    assert np.max(np.abs(x - ref)) <= 1e-12 * np.max(np.abs(ref))
    M6, D, K, *_ = timescales.load_path_matrices(octahedron)
    K_ref = jaxhex.stiffness_matrix(octahedron.geometry, octahedron.series_stiffness())
    np.testing.assert_allclose(np.asarray(K), np.asarray(K_ref), rtol=1e-12, atol=1e-6)


def test_transient_metrics_on_a_damped_step():
    """Second-order step response: overshoot exp(−πξ/√(1−ξ²)), period 2π/ω_d."""
    xi, wn = 0.1, 2 * np.pi * 10.0
    t = np.linspace(0.0, 2.0, 40001)
    x = timescales.oscillator_step(1.0, 2 * xi * wn, wn**2, wn**2, 0.0, t)
    m = stop.transient_metrics(t, x, 1.0)
    expected = 100 * np.exp(-np.pi * xi / np.sqrt(1 - xi**2))
    assert abs(m["overshoot_pct"] - expected) < 0.05
    wd = wn * np.sqrt(1 - xi**2)
    assert abs(m["period_s"] - 2 * np.pi / wd) / (2 * np.pi / wd) < 0.01
    # 5 % band of the largest deviation (|x(0) − 1| = 1): envelope e^{−ξ ω_n t} ≤ 0.05
    t_env = np.log(1 / 0.05 * 1 / np.sqrt(1 - xi**2)) / (xi * wn)
    assert 0.8 * t_env <= m["settling_time_s"] <= t_env


def _check_json(path, keys):
    data = json.loads(Path(path).read_text())
    for key in keys:
        assert key in data, key
    return data


@pytest.mark.slow
def test_paper001_stop_quick(tmp_path):
    res = stop.main(quick=True, out_dir=tmp_path)
    data = _check_json(
        tmp_path / "paper001_stop.json",
        ("drive", "kinematics", "static", "coupled", "definitions", "paper", "figures"),
    )
    for name in data["figures"]:
        assert (tmp_path / name).stat().st_size > 1000
    d = data["drive"]
    assert d["closed_vs_ode_max_rel_err"] < 1e-8
    assert 0.005 < d["fade_envelope_2pct_s"] < 0.012
    for c in stop.CHANNELS:
        m = data["coupled"]["metrics"][c]
        assert all(math.isfinite(m[k]) for k in ("final", "settling_time_s", "period_s"))
    assert res["static"]["linear_static_vs_eq5_max_abs"] < 1e-15


@pytest.mark.slow
def test_paper001_timescales_quick(tmp_path):
    timescales.main(quick=True, out_dir=tmp_path)
    data = _check_json(
        tmp_path / "paper001_timescales.json",
        ("metrics", "time_scales", "sequential_vs_massless", "massless_vs_jaxhex", "eq5_pose"),
    )
    assert (tmp_path / "paper001_timescales.png").stat().st_size > 1000
    # the massless-rod coupled model follows jaxhex's full model closely: the rods'
    # own modes (≥ 0.4 kHz) barely touch the platform transients
    diff = data["max_abs_difference_over_peak"]["massless_vs_jaxhex"]
    assert all(math.isfinite(v) for v in diff)
    assert max(diff[:3]) < 0.3
    pc = data["parameter_changes"]
    assert pc["drive_damping_for_0p1s"]["factor"] > 1.0
    assert math.isfinite(pc["inertia_factor_for_2p5hz"])


# --- paper 001's rotations (experiments/paper001_rotations.py) ------------------------

from experiments import paper001_rotations as rotations  # noqa: E402


@pytest.mark.parametrize("iota", [0.05, 0.217, 1.0, 7.0, 300.0])
def test_rotation_closed_form_is_the_massless_model(octahedron, iota):
    """The octahedron's six closed-form modes (docs/rotations.md) are the eigenvalues of
    the massless-rod platform model; its damping is `β K` (legs and hinges), so every
    modal damping ratio is `β ω/2`."""
    (row,) = rotations.check_closed_form(octahedron, (iota,))
    assert row["closed_vs_massless_max_rel"] < 1e-12
    M6, D, K, *_ = timescales.load_path_matrices(octahedron)
    k, beta, r, mass = rotations.octahedron_numbers(octahedron)
    np.testing.assert_allclose(np.asarray(D), float(beta) * np.asarray(K), rtol=1e-12, atol=1e-9)


def test_rotation_period_ratio_and_the_inertia_it_needs():
    # ι → ∞: T_rot/T_trans → sqrt(2ι/3) (the condensed tilt stiffness 3kr²/2 over k)
    assert float(rotations.period_ratio(1e6)) == pytest.approx(math.sqrt(2e6 / 3), rel=1e-5)
    iota = rotations.iota_for_ratio(4.0)
    assert float(rotations.period_ratio(iota)) == pytest.approx(4.0, rel=1e-10)
    # the closed form of the root: ι λ² − (2 + ι) λ + 3/2 = 0 with λ_trans/λ_rot = 16
    lam = np.sort(np.roots([iota, -(2 + iota), 1.5]))
    assert lam[1] / lam[0] == pytest.approx(16.0, rel=1e-9)
    # a compact platform (ι ≤ 1): the rotation is the faster mode
    assert float(rotations.period_ratio(1.0)) < 1.0


def test_overshoot_damping_inverts_the_step_overshoot():
    for pct in (10.0, 25.0, 60.0):
        z = rotations.overshoot_damping(pct)
        assert 100 * math.exp(-math.pi * z / math.sqrt(1 - z * z)) == pytest.approx(pct, rel=1e-12)


@pytest.mark.slow
def test_paper001_rotations_quick(tmp_path):
    rotations.main(quick=True, out_dir=tmp_path)
    data = _check_json(tmp_path / "paper001_rotations.json", ("bound", "fits", "coupled"))
    assert (tmp_path / "paper001_rotations.png").stat().st_size > 10_000
    assert data["bound"]["iota_for_period_ratio_4"] > 10.0
    for fit in data["fits"].values():
        assert math.isfinite(fit["cost"])


@pytest.mark.slow
def test_paper001_braking_quick(tmp_path):
    from experiments import paper001_braking

    result = paper001_braking.main(quick=True, out_dir=tmp_path)
    assert (tmp_path / "paper001_braking.png").stat().st_size > 10_000
    rows = result["damping_scan"]
    # the aperiodic stop (ξ ≥ 1) settles faster than ξ = 0.05 and presses the stop less
    assert rows[1]["settling_2pct_s"] < rows[0]["settling_2pct_s"]
    assert rows[1]["peak_stop_force_over_F_c"] < rows[0]["peak_stop_force_over_F_c"]


def test_window_oscillations_count_crossings_in_the_transient():
    """A damped 86 Hz sinusoid on a slow 30 Hz tail: inside the first 52 ms the crossings
    give 86 Hz; the whole-record spectrum would give the tail."""
    t = np.linspace(0.0, 1.0, 40001)
    dev = np.exp(-60 * t) * np.sin(2 * np.pi * 86 * t + 0.3)
    w = stop.window_oscillations(t, dev, 0.052)
    # zero crossings of sin(2π·86 t + 0.3) in (0, 0.052]: floor((2π·86·0.052 + 0.3)/π)
    assert w["crossings"] == int((2 * np.pi * 86 * 0.052 + 0.3) // np.pi)
    assert w["period_s"] == pytest.approx(1 / 86, rel=1e-6)
    assert w["oscillations"] == 0.5 * w["crossings"]


def test_sequential_finals_as_the_paper_states(octahedron, drive):
    """With the paper's finals every stage ends at eq. 5; the split-statics variant
    does not (its translation ignores the rotations' relief)."""
    ts = np.linspace(0.0, 3.0, 3001)
    eq5 = stop.static_pose(octahedron, float(drive.gain))["eq5"]
    paper = timescales.sequential(octahedron, drive, ts, "eq5")
    np.testing.assert_allclose(paper["final"], eq5, rtol=1e-12)
    np.testing.assert_allclose(paper["X"][-1], eq5, rtol=1e-4, atol=1e-12)
    split = timescales.sequential(octahedron, drive, ts, "split")
    assert np.max(np.abs(split["final"] - eq5) / np.abs(eq5).max()) > 0.1
    with pytest.raises(ValueError, match="finals"):
        timescales.sequential(octahedron, drive, ts, "other")
