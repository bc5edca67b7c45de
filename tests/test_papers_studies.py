"""Fast checks of the pieces the papers' table rests on that run no study: the Fig. 10
robot's header (`paper000_robot`), the base-stretch scaling, the damped impact state
(`paper001_dampers_stop`) and the coverage diagnostics (`identify_studies`)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex
from experiments import identify_studies as ids
from experiments import paper000_design as design
from experiments import paper000_robot as robot
from experiments import paper001_dampers as dampers
from experiments import paper001_dampers_stop as dstop
from experiments import paper001_stop as stop


def test_robot_header_rebuilds_the_shipped_joints():
    """The layout parameters in `data/paper000.toml`'s header rebuild its joints (written
    rounded to 1 µm), so the stretch scan starts from the shipped robot."""
    p = robot.header_parameters()
    assert p.shape == (len(design.NAMES),)
    shipped = jaxhex.load_config(robot.ROBOT)
    built = design.geometry(jnp.asarray(p))
    assert (
        np.max(np.abs(np.asarray(built.base_joints) - np.asarray(shipped.geometry.base_joints)))
        < 2e-6
    )
    assert robot.found_spacing() == 65.6e-3


def test_stretch_scaling_is_round_at_zero_and_as_found_at_one():
    p = robot.header_parameters()
    j1, j2 = design.NAMES.index("stretch_1"), design.NAMES.index("stretch_2")
    assert robot.stretched(p, 0.0)[[j1, j2]] == pytest.approx([1.0, 1.0], abs=0)
    assert np.array_equal(robot.stretched(p, 1.0), p)
    half = robot.stretched(p, 0.5)
    assert half[j1] == pytest.approx(0.5 * (1.0 + p[j1]), rel=1e-15)


def test_damped_impact_state_moves_each_damper_with_its_attachment():
    model = jaxhex.load_config(stop.OCTAHEDRON)
    twist = jnp.array([1e-3, -2e-3, 0.5e-3, 0.1, -0.2, 0.3])
    r = np.array([0.1, -0.05, 0.2])
    damped = dampers.padded(model, [r], [0.5], [1e3], [1.0])
    y0 = dstop.damped_initial_state(damped, model, twist)
    v = np.asarray(twist[:3]) + np.cross(np.asarray(twist[3:]), r)  # v + ω × r
    assert np.asarray(y0.dampers.velocity[0]) == pytest.approx(v, rel=1e-12)
    assert np.all(np.asarray(y0.dampers.displacement) == 0.0)
    assert np.asarray(y0.hexapod.platform.velocity) == pytest.approx(np.asarray(twist[:3]))


def test_coverage_diagnostics_on_known_numbers():
    """Clopper–Pearson for 45/50 by its definition (each end leaves 2.5 % of the binomial
    on its side), and a scaled interval that covers when the scatter is exactly twice the
    stated standard errors."""
    from scipy.stats import binom

    lo, hi = ids._clopper_pearson(45, 50)
    assert binom.sf(44, 50, lo) == pytest.approx(0.025, rel=1e-8)  # P(X ≥ 45 | lo)
    assert binom.cdf(45, 50, hi) == pytest.approx(0.025, rel=1e-8)  # P(X ≤ 45 | hi)
    assert 0.78 < lo < 0.79 and 0.96 < hi < 0.97
    rng = np.random.default_rng(0)
    err = 2.0 * rng.standard_normal(4000)
    scaled = ids._scaled_coverage(err, np.ones(4000))
    assert scaled["factors"] == pytest.approx([2.0, 2.0], rel=0.05)
    assert scaled["coverage"] == pytest.approx(0.95, abs=0.01)


@pytest.mark.slow
def test_robot_study_quick(tmp_path):
    """The quick run measures the shipped robot (Fig. 10 within the paper's ranges over
    1.5 s too) and writes its JSON and PNG only under `out_dir`."""
    before = sorted(p.name for p in robot.headline.RESULTS_DIR.glob("*.json"))
    res = robot.main(quick=True, out_dir=tmp_path)
    assert 1.4 <= res["fig10"]["ratio"] <= 1.7
    assert 0.6 <= res["fig10"]["velocity_ratio"] <= 0.7
    assert res["fig11_found"]["spacing_s"] == 65.6e-3
    assert (tmp_path / "paper000_robot.json").exists()
    assert (tmp_path / "paper000_robot_sensitivity.png").exists()
    assert sorted(p.name for p in robot.headline.RESULTS_DIR.glob("*.json")) == before


@pytest.mark.slow
def test_dampers_stop_quick(tmp_path):
    """On the stop case the impact sets the first excursion: no layout changes the peak
    translation by more than 2 %; every layout has a positive modal mass ratio."""
    res = dstop.main(quick=True, out_dir=tmp_path)
    rows = res["configurations"]
    none = rows.pop("no damper")
    for name, row in rows.items():
        assert row["mu"] > 0.0, name
        assert row["peak_translation_um"] == pytest.approx(none["peak_translation_um"], rel=0.02)
    assert (tmp_path / "paper001_dampers_stop.json").exists()
