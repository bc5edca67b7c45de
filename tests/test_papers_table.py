"""The papers' table in `experiments/README.md`: regenerated from the committed results
(`experiments/results/*.json`, no study is run here), it must equal the committed one;
every row carries one grade; the headline numbers are pinned with their tolerances."""

from __future__ import annotations

import json
import math
import re

import pytest

from experiments import headline, papers_rows, papers_table


@pytest.fixture(scope="module")
def results():
    return papers_table.load_results()


def test_committed_table_is_the_generated_one(results):
    text = papers_table.README.read_text(encoding="utf-8")
    assert papers_table.committed_block(text) == papers_table.generate(results), (
        "experiments/README.md's table is stale: run `python -m experiments.papers_table`"
    )


def test_every_row_has_one_grade_and_the_summary_counts_them(results):
    rows = papers_rows.ROWS + papers_rows.ID_ROWS
    assert all(r["grade"] in papers_rows.GRADES for r in rows)
    counts = papers_table.counts(papers_rows.ROWS)
    assert sum(counts.values()) == len(papers_rows.ROWS)
    block = papers_table.generate(results)
    summary = next(line for line in block.splitlines() if line.startswith("**Summary**"))
    for grade, n in counts.items():
        assert f"{grade} {n}" in summary
    reproduced = next(line for line in block.splitlines() if line.startswith("**Reproduced**"))
    for r in papers_rows.ROWS:
        quantity = papers_table.render(r["quantity"], results)
        assert (quantity in reproduced) == (r["grade"] == "yes"), quantity


def test_every_field_is_read_from_a_committed_result(results):
    for r in papers_rows.ROWS + papers_rows.ID_ROWS:
        for study, path in papers_table.fields(r["value"] + r["note"]):
            value = papers_table.lookup(results, study, path)
            assert value is not None, (study, path)


# Digits the jaxhex column may hold outside a field: names and settings, not results.
_SETTINGS = re.compile(
    r"rods? \d( or \d)?|\d+ ms spacing|\(\d+ µm\)|N = [\d, ]+|ξ = \d|Fig\. \d+|"
    r"\d+ realisations|\d+ of \d+|D_xyz|× \d|x_\d|A_\d|\d+ %|C_[ma]|Prt\d|[₀₁₂]|"
    r"eq\. \d|\d{3}'s"
)


def test_the_jaxhex_column_holds_no_typed_result(results):
    """Outside its fields, the jaxhex column holds no measured number: every digit left
    once the fields and the named settings (`_SETTINGS`) are removed fails the test."""
    for r in papers_rows.ROWS + papers_rows.ID_ROWS:
        text = papers_table.FIELD.sub("", r["value"])
        text = re.sub(r"`[^`]*`", "", text)  # file names
        leftover = _SETTINGS.sub("", text)
        assert not re.search(r"\d", leftover), (r["quantity"], leftover)


def test_a_missing_result_fails_loudly(results):
    with pytest.raises(KeyError):
        papers_table.render("{imp:no.such.key:.2f}", results)
    with pytest.raises(KeyError):
        papers_table.render("{no_such_study:x:.2f}", results)


def test_results_are_small_strict_json():
    def refuse(token):
        raise ValueError(f"non-strict JSON token {token}")

    for path in sorted(headline.RESULTS_DIR.glob("*.json")):
        text = path.read_text(encoding="utf-8")
        assert len(text) < 100_000, path.name
        json.loads(text, parse_constant=refuse)
        if path.stem in papers_rows.ALIASES.values():  # the table's sources
            assert '"/' not in text, f"{path.name} holds an absolute path"


def test_quick_runs_never_write_the_committed_results(tmp_path):
    assert headline.write_result("x", {"a": 1}, quick=True) is None
    path = headline.write_result("x", {"a": list(range(100)), "b": [1, 2]}, True, tmp_path)
    data = json.loads(path.read_text())
    assert data == {"a": {"omitted_list_of": 100}, "b": [1, 2]}
    root = str(headline.ROOT)
    assert headline.prune(f"{root}/data/x.toml") == "data/x.toml"


# (study, path, value, relative tolerance): the table's headline numbers as measured in
# the committed run; a re-run that moves one beyond its tolerance must be looked at.
PINS = [
    ("paper000_impulse", "rod1.enclosing_ellipse.ratio", 1.4325, 2e-3),
    ("paper000_impulse", "rod1.covariance_ellipse.ratio", 1.1263, 2e-3),
    ("paper000_impulse", "rod1.enclosing_ellipse.major_angle_to_soft_axis_deg", 67.25, 5e-3),
    ("paper000_impulse", "rod1.velocity_ratio_stiff_over_soft", 2.1977, 2e-3),
    ("paper000_impulse", "rod1.loop.f", 20.499, 1e-3),
    ("paper000_impulse", "rod1.spiral.final_over_peak", 0.1197, 1e-2),
    ("paper000_impulse", "rod1.spiral.tau_s", 0.4438, 1e-2),
    ("paper000_impulse", "platform_mass_scan.4.lowest_hz", 192.30, 1e-3),
    ("paper000_packets", "kink_dv_over_control_median", 8.8945, 1e-2),
    ("paper000_packets", "packet_phase.enclosing_ratio", 2.1581, 2e-3),
    ("paper000_packets", "fading_phase.enclosing_ratio", 8.7886, 5e-3),
    ("paper000_packets", "fading_phase.decay.tau_s", 0.3119, 1e-2),
    ("paper000_fuzzy", "runs.small.soft_axis_frequency.early_hz", 16.667, 1e-3),
    ("paper000_fuzzy", "runs.large.soft_axis_frequency.early_hz", 20.723, 1e-3),
    ("paper000_bending", "robots.prototype.fig10.bending.lowest_mode_shift.0", -0.05865, 1e-2),
    ("paper000_bending", "robots.prototype.identification.bending.C_bias", -0.07654, 1e-2),
    ("paper000_robot", "fig10.ratio", 1.5378, 2e-3),
    ("paper000_robot", "fig10.angle_deg", 7.891, 5e-3),
    ("paper000_robot", "fig10.velocity_ratio", 0.6440, 2e-3),
    ("paper000_robot", "fig10.spiral.final_over_peak", 0.04464, 1e-2),
    ("paper000_robot", "fig11_found.packet_ratio", 1.0587, 2e-3),
    ("paper000_robot", "fig11_found.fading_ratio", 1.5432, 2e-3),
    ("paper001_rotations", "bound.iota_tilt.psi (I_xx)", 0.132893, 1e-4),
    ("paper001_rotations", "bound.period_ratio_tilt.psi (I_xx)", 0.219405, 1e-4),
    ("paper001_rotations", "bound.iota_for_period_ratio_4", 22.919, 1e-4),
    ("coverage_impulse_linear_50", "summary.C.coverage", 0.90, 1e-12),
    ("coverage_impulse_linear_50", "summary.c_h.coverage", 0.92, 1e-12),
    ("coverage_impulse_linear_50", "diagnostics.C.scatter_over_se", 1.1278, 1e-3),
    ("coverage_impulse_linear_200", "summary.C.coverage", 0.94, 1e-12),
    ("coverage_impulse_linear_200", "summary.c_h.coverage", 0.955, 1e-12),
    ("coverage_impulse_linear_200", "diagnostics.C.scatter_over_se", 0.9964, 1e-3),
    ("paper001_dampers_stop", "configurations.no damper.settling_translation_s", 0.42475, 1e-2),
    ("identify_fuzzy_5param", "parameters.C_m.relative_error", -0.001394, 5e-2),
    ("identify_fuzzy_5param", "parameters.A_1.relative_error", -0.006357, 5e-2),
    ("identify_C_ch_xi", "parameters.C.relative_error", -0.000581, 5e-2),
    ("identify_C_ch_xi", "parameters.xi.estimate", 0.006467, 1e-2),
    ("paper001_dampers", "configurations.no damper.settling_translation_s", 0.77, 1e-2),
    ("paper001_dampers", "gradient.gradient_optimum.f", 0.9414, 1e-3),
    ("convergence_modes", "variants.consistent.2.error_max", 4.934e-4, 1e-2),
    ("paper001_stop", "drive.fade_envelope_2pct_s", 0.007826, 1e-3),
    ("paper001_stop", "drive.fade_envelope_1pct_s", 0.009212, 1e-3),
    ("paper001_stop", "kinematics.angle_to_paper_deg_drive_frame", 13.869, 1e-3),
    ("paper001_stop", "coupled.metrics.x.settling_time_s", 0.42525, 5e-3),
    ("paper001_stop", "coupled.metrics.psi.overshoot_pct", 128.24, 5e-3),
    ("paper001_stop", "coupled.metrics.phi.overshoot_pct", 114.43, 5e-3),
    ("paper001_stop", "coupled.psi_over_phi_settling", 8.198, 1e-2),
    ("paper001_stop", "shapes.pole_covariance_ellipsoid.middle_over_major", 0.07945, 1e-2),
    ("paper001_braking", "damping_scan.3.peak_stop_force_over_F_c", 1.1353, 1e-3),
    ("paper001_timescales", "parameter_changes.drive_damping_for_0p1s.factor", 4.2486, 1e-3),
]


@pytest.mark.parametrize(("study", "path", "value", "rel"), PINS)
def test_headline_numbers_are_pinned(results, study, path, value, rel):
    got = papers_table.lookup(results, study, path)
    assert math.isfinite(got)
    assert got == pytest.approx(value, rel=rel), f"{study}: {path} = {got}"
