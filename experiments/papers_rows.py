"""The rows of the papers' table (`papers_table.py`): the paper's claim typed from the
paper (Strutynskyi et al.: paper 000, the mobile robot's platform dynamics with fuzzy
rod stiffness; paper 001, the positioning of a spatial drive system by a sequential
analysis of processes of different speed), jaxhex's numbers as fields read from
`experiments/results/*.json`, and one grade per row (`RULE`).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

# short names of the studies in the row templates
ALIASES = {
    "imp": "paper000_impulse",
    "pkt": "paper000_packets",
    "fuzzy": "paper000_fuzzy",
    "bend": "paper000_bending",
    "robot": "paper000_robot",
    "stop": "paper001_stop",
    "ts": "paper001_timescales",
    "brk": "paper001_braking",
    "rot": "paper001_rotations",
    "damp": "paper001_dampers",
    "conv": "convergence_modes",
    "cov": "coverage_impulse_linear_50",
    "fit5": "identify_fuzzy_5param",
    "fitxi": "identify_C_ch_xi",
    "starts": "starts_16",
}

GRADES = ("yes", "partly", "no", "input", "calibrated", "self-consistency")

RULE = """\
**Grading rule, one for every row.** *yes*: the paper's number or shape reproduced under
the paper's conditions (the paper's robot being the shipped prototype, `data/prototype.toml`,
for paper 000, and the octahedron with the prototype's parameters, `data/octahedron.toml`,
for paper 001; neither paper gives its robot's parameters). *partly*: the shape, not the
number, or the number under other conditions — the cell says which. *no*: neither.
*input*: a value taken from the paper (agreement is by construction). *calibrated*: a
value fitted to the paper's claim (agreement is by construction; it shows that a model
exists on which the claim holds, not that the claim follows). *self-consistency*: a check
of the model against itself or against the project's own finite-element reference, not
against the paper. Every jaxhex number below is read from `experiments/results/*.json`
(`make papers` writes them; `python -m experiments.papers_table` writes this block and
`tests/test_papers_table.py` checks it)."""


def _vec_norm(v):
    return math.sqrt(sum(float(x) ** 2 for x in v))


def _vu(r, k):
    model = r["paper001_stop"]["kinematics"]["V_U_drive_frame_over_V0"][k]
    paper = r["paper001_stop"]["paper"]["V_U_over_V0"][k]
    return abs(model / paper - 1.0)


def _eq5_signs(r):
    paper = r["paper001_stop"]["paper"]["eq5_over_delta_m"]
    pose = r["paper001_stop"]["static"]["eq5_pose"]
    return sum((p > 0) == (q > 0) and p != 0 for p, q in zip(paper, pose))


def _modes(r, robot, fn):
    return fn(r["paper001_stop"]["table1_mechanical_part"][robot]["platform_modes_hz"])


def _settling(r, fn):
    m = r["paper001_stop"]["coupled"]["metrics"]
    return fn(m[c]["settling_time_s"] for c in ("x", "y", "z"))


def _rods45_angle(r):
    per = r["paper000_impulse"]["per_rod"]
    return max(per[k]["enclosing_ellipse"]["major_angle_to_soft_axis_deg"] for k in (3, 4))


def _robot_scan(r, spacing):
    rows = r["paper000_robot"]["spacing_scan"]
    return min(rows, key=lambda row: abs(row["spacing_s"] - spacing))


def _lambdas(r, key):
    """The scanned λ at which `key` holds, as a list."""
    held = [x["lambda"] for x in r["paper000_robot"]["stretch_scan"] if x[key]]
    return "{" + ", ".join(f"{v:g}" for v in held) + "}" if held else "none scanned"


def _coverage_k(r, name, lab):
    return r[name]["diagnostics"][lab]["covered"]


DERIVED = {
    "vu_miss_x": lambda r: _vu(r, 0),
    "vu_miss_z": lambda r: _vu(r, 2),
    "eq5_paper_translation": lambda r: _vec_norm(
        r["paper001_stop"]["paper"]["eq5_over_delta_m"][:3]
    ),
    "fastest_hinge": lambda r: max(
        _vec_norm(v)
        for v in r["paper001_stop"]["kinematics"]["hinge_velocities_base_frame_over_V0"]
    ),
    "eq5_signs": _eq5_signs,
    "eq5_model_4": lambda r: -r["paper001_stop"]["static"]["jacobian_column_master"][3],
    "eq5_nonzero": lambda r: sum(p != 0 for p in r["paper001_stop"]["paper"]["eq5_over_delta_m"]),
    "octa_modes_min": lambda r: _modes(r, "octahedron", min),
    "octa_modes_max": lambda r: _modes(r, "octahedron", max),
    "proto_modes_min": lambda r: _modes(r, "prototype", min),
    "proto_modes_max": lambda r: _modes(r, "prototype", max),
    "settling_min": lambda r: _settling(r, min),
    "settling_max": lambda r: _settling(r, max),
    "drive_separation": lambda r: (
        r["paper001_stop"]["coupled"]["translation_settling_s"]
        / r["paper001_stop"]["drive"]["fade_envelope_2pct_s"]
    ),
    "rods45_angle": _rods45_angle,
    "robot_60ms_fading": lambda r: _robot_scan(r, 0.060)["fading_ratio"],
    "robot_60ms_packet": lambda r: _robot_scan(r, 0.060)["packet_ratio"],
    "robot_round_ratio": lambda r: r["paper000_robot"]["stretch_scan"][0]["ratio"],
    "robot_round_velocity": lambda r: r["paper000_robot"]["stretch_scan"][0]["velocity_ratio"],
    "robot_spacings": lambda r: len(r["paper000_robot"]["spacing_scan"]),
    "robot_spacings_holding": lambda r: sum(
        x["holds"] for x in r["paper000_robot"]["spacing_scan"]
    ),
    "robot_lambda_fig10": lambda r: _lambdas(r, "fig10_holds"),
    "robot_lambda_fig11": lambda r: _lambdas(r, "fig11_holds"),
    "seq_dev_xy": lambda r: max(
        r["paper001_timescales"]["max_abs_difference_over_peak"]["sequential_vs_massless"][:2]
    ),
    "seq_dev_rot": lambda r: max(
        r["paper001_timescales"]["max_abs_difference_over_peak"]["sequential_vs_massless"][3:5]
    ),
    "braking_deviation": lambda r: (
        r["paper001_braking"]["relative_to_shipped"][3]["pole_max_deviation"] - 1.0
    ),
    "braking_speed": lambda r: (
        r["paper001_braking"]["speed_scan"][1]["pole_max_deviation_m"]
        / r["paper001_braking"]["speed_scan"][0]["pole_max_deviation_m"]
        - 1.0
    ),
    "cov50_C": lambda r: _coverage_k(r, "coverage_impulse_linear_50", "C"),
    "cov50_ch": lambda r: _coverage_k(r, "coverage_impulse_linear_50", "c_h"),
}


def row(paper, quantity, reports, grade, value, note="—"):
    return {
        "paper": paper,
        "quantity": quantity,
        "reports": reports,
        "grade": grade,
        "value": value,
        "note": note,
    }


ROWS_000 = [
    row(
        "000",
        "impulse in rod 1 → trajectory (Fig. 10)",
        "spiral in an elliptical region, fading with time",
        "partly",
        "spiral inside an ellipse: the two lateral modes ({imp:lateral_modes.0.f_hz:.2f}, "
        "{imp:lateral_modes.1.f_hz:.2f} Hz), {imp:rod1.spiral.open_loops:d} of "
        "{imp:rod1.spiral.active_windows:d} loop windows open (median openness "
        "{imp:rod1.spiral.median_openness:.2f}), envelope τ = {imp:rod1.spiral.tau_s:.2f} s",
        "the shape, not the fading: the study's own check (below 10 % of the peak by the "
        "record's end) fails, the 1 s record ends at {imp:rod1.spiral.final_over_peak:.0%} "
        "of the peak",
    ),
    row(
        "000",
        "ellipse axis ratio",
        "1.4…1.7",
        "partly",
        "**{imp:rod1.enclosing_ellipse.ratio:.2f}** for the minimum-area ellipse only "
        "(covariance ellipse {imp:rod1.covariance_ellipse.ratio:.2f})",
        "the number under an assumed base stretch (1.12, 0.90) (`data/prototype.toml`, an "
        "assumption); a round base gives {imp:base_stretch_scan.0.enclosing_ratio:.1f}, "
        "(0.9, 1.12) {imp:base_stretch_scan.1.enclosing_ratio:.2f}; the paper does not "
        "say which ellipse",
    ),
    row(
        "000",
        "ellipse along the principal stiffness axes, motion along the soft axis (concl. 4)",
        "yes",
        "no",
        "major axis {imp:rod1.enclosing_ellipse.major_angle_to_soft_axis_deg:.0f}° from the "
        "soft axis (rod 1); within {derived:rods45_angle:.1f}° for an impulse in rod 4 or 5",
        "the struck rod's push direction against the stiffness axes decides it",
    ),
    row(
        "000",
        "velocity along the stiff / the soft axis (concl. 4)",
        "0.6…0.7",
        "no",
        "{imp:rod1.velocity_ratio_stiff_over_soft:.2f} (rod 1); "
        "{imp:per_rod.3.velocity_ratio_stiff_over_soft:.2f} (rod 4)",
        "same cause; base stretch (0.9, 1.12): "
        "{imp:base_stretch_scan.1.velocity_ratio_stiff_over_soft:.2f}, (0.8, 1.0): "
        "{imp:base_stretch_scan.4.velocity_ratio_stiff_over_soft:.2f}, neither with the "
        "orientation",
    ),
    row(
        "000",
        "loops at the rod's first frequency",
        "yes",
        "no",
        "loops at {imp:rod1.loop.f:.2f} Hz, the lowest platform mode (rod's first mode "
        "{imp:rod_first_frequency.fixed_fixed_hz.0:.1f} Hz)",
        "platform mass × 1e-4 only reaches {imp:platform_mass_scan.4.lowest_hz:.0f} Hz; the "
        "paper's printed model loops at {imp:printed_variant.loop.f:.1f} Hz with "
        "{imp:printed_variant.rod_band.f:.0f} Hz ripples",
    ),
    row(
        "000",
        "packets in rods 1…6 → kinks (Fig. 11)",
        "kinks at the impulse instants 1…6",
        "yes",
        "velocity change {pkt:kink_dv_over_control_median:.1f}× larger across a pulse; "
        "turns {pkt:kink_turn_median_deg:.1f}° vs {pkt:control_turn_median_deg:.1f}° between "
        "pulses (medians)",
    ),
    row(
        "000",
        "packets → near-circular region",
        "yes",
        "no",
        "ratio {pkt:packet_phase.enclosing_ratio:.2f} at 20 ms spacing (single impulse, same "
        "window: {pkt:single_impulse_same_window.enclosing_ratio:.2f})",
        "the paper gives no spacing; 40 ms gives "
        "{pkt:spacing_scan.5.packet_phase_enclosing_ratio:.2f}",
    ),
    row(
        "000",
        "then a fading elliptic spiral (point 7 on)",
        "yes",
        "no",
        "a line, not a spiral: ratio {pkt:fading_phase.enclosing_ratio:.2f}, "
        "{pkt:fading_phase.spiral.open_loops:d} of {pkt:fading_phase.spiral.active_windows:d} "
        "loop windows open (median openness {pkt:fading_phase.spiral.median_openness:.2f})",
        "it fades (τ = {pkt:fading_phase.decay.tau_s:.3f} s = 1/(ζω) of the soft mode, "
        "{pkt:lateral_modes_tau_s.0:.3f} s), along the soft axis",
    ),
    row(
        "000",
        "modal damping ξ_i",
        "0.01…0.001",
        "input",
        "{derived:prototype_xi:g} (`data/prototype.toml`)",
        "inside the paper's range by choice",
    ),
    row(
        "000",
        "C_a / C_m (concl. 2)",
        "2…3",
        "input",
        "{fuzzy:stiffness.ratio_C_a_over_C_m:.1f} (`data/records/prototype_fuzzy.toml`)",
        "inside the paper's range by choice",
    ),
    row(
        "000",
        "fuzzy rods: the larger impulse runs stiffer",
        "(no number)",
        "self-consistency",
        "soft-axis frequency early {fuzzy:runs.small.soft_axis_frequency.early_hz:.2f}"
        " Hz (10 µm) → {fuzzy:runs.large.soft_axis_frequency.early_hz:.2f} Hz "
        "(570 µm)",
        "linear model at C_m {fuzzy:linear_soft_axis_mode_hz.at_C_m:.2f} Hz, at C_a "
        "{fuzzy:linear_soft_axis_mode_hz.at_C_a:.2f} Hz",
    ),
]

ROWS_000.append(
    row(
        "000",
        "rods' longitudinal and transverse vibration both needed (concl. 1)",
        "both",
        "partly",
        "the rods' lateral inertia matters: the lowest lateral modes fall "
        "{bend:robots.prototype.fig10.bending.lowest_mode_shift.0:+.1%} (prototype), "
        "{bend:robots.paper000 robot.fig10.bending.lowest_mode_shift.0:+.1%} "
        "(`data/paper000.toml`); the tubes' bending flexibility does not: "
        "{bend:EI_scan.4.shift_from_rigid_rods.0:+.3%}",
        "the axial model fitted to bending-model data biases C by "
        "{bend:robots.prototype.identification.bending.C_bias:+.2%}, c_h by "
        "{bend:robots.prototype.identification.bending.c_h_bias:+.1%} (prototype); first "
        "bending mode {bend:robots.prototype.fig10.first_bending_mode_hz.0:.0f} Hz",
    )
)

ROWS_ROBOT = [
    row(
        "000",
        "all of Fig. 10 at once, on `data/paper000.toml`",
        "ratio 1.4…1.7, soft axis, 0.6…0.7, fading spiral",
        "calibrated",
        "ratio {robot:fig10.ratio:.3f}, {robot:fig10.angle_deg:.1f}° from the soft axis, "
        "velocity ratio {robot:fig10.velocity_ratio:.3f}, median openness "
        "{robot:fig10.spiral.median_openness:.2f}, fades to "
        "{robot:fig10.spiral.final_over_peak:.1%} in {robot:duration_s:.0f} s",
        "an existence proof: {robot:design_variables_count:d} design variables (layout, mass "
        "spread, rod stiffness, packet spacing) fitted by `paper000_design.py` to the paper's "
        "ranges; a round base instead of the found stretch gives ratio "
        "{derived:robot_round_ratio:.0f}, velocity ratio {derived:robot_round_velocity:.2f}",
    ),
    row(
        "000",
        "Fig. 11 on `data/paper000.toml`: near-circle, then a fading elliptic spiral",
        "yes",
        "calibrated",
        "at the fitted {robot:fig11_found_spacing_s*1e3:.1f} ms: packet ratio "
        "{robot:fig11_found.packet_ratio:.2f}, then {robot:fig11_found.fading_ratio:.2f} "
        "(median openness {robot:fig11_found.fading_median_openness:.2f})",
        "the spacing is one of the fitted variables: Fig. 11 holds at "
        "{derived:robot_spacings_holding:d} of the {derived:robot_spacings:d} spacings "
        "scanned ({robot:spacing_scan.0.spacing_s*1e3:.0f}…"
        "{robot:spacing_scan.-1.spacing_s*1e3:.0f} ms); at 60 ms the later phase gives "
        "{derived:robot_60ms_fading:.2f}; with the base stretch scaled by λ, Fig. 10 holds "
        "for λ in {derived:robot_lambda_fig10}, Fig. 11 for {derived:robot_lambda_fig11} "
        "(plotted: `docs/figures/paper000/paper000_robot_sensitivity.png`)",
    ),
]

ROWS_001 = [
    row(
        "001",
        "drive oscillation on the stop fades in",
        "0.008…0.01 s",
        "calibrated",
        "{stop:drive.fade_envelope_2pct_s*1e3:.2f} ms (2 % envelope), "
        "{stop:drive.fade_envelope_1pct_s*1e3:.2f} ms (1 %)",
        "b_e (ξ = {stop:drive.xi:.2f}) was set from this very number; the 2 % time lies "
        "outside 8…10 ms",
    ),
    row(
        "001",
        "braking devices / hydrostatic hinges: an aperiodic stop (recommended)",
        "reduces the shock loads, raises the dynamic accuracy",
        "partly",
        "the stop's shock falls: at ξ = {brk:damping_scan.3.xi:.0f} the stop settles in "
        "{brk:damping_scan.3.settling_2pct_s*1e3:.2f} ms (from "
        "{brk:damping_scan.0.settling_2pct_s*1e3:.2f}), peak stop force "
        "{brk:damping_scan.3.peak_stop_force_over_F_c:.2f} F_c (from "
        "{brk:damping_scan.0.peak_stop_force_over_F_c:.2f})",
        "the platform's accuracy does not: largest deviation "
        "{derived:braking_deviation:+.1%}, settling {brk:damping_scan.3.translation_settling_s:.3f}"
        " s unchanged; the impact speed drives it (V₀ × 0.5: {derived:braking_speed:+.0%})",
    ),
    row(
        "001",
        "Table 1, Prt1: the mechanical part's frequency band",
        "1…20 Hz",
        "no",
        "every platform mode above it: octahedron {derived:octa_modes_min:.1f}…"
        "{derived:octa_modes_max:.1f} Hz, prototype {derived:proto_modes_min:.1f}…"
        "{derived:proto_modes_max:.1f} Hz",
        "the lowest mode scales as √(k/M): a softer load path or a heavier platform",
    ),
    row(
        "001",
        "Table 1, Prt1: the mechanical part's transient time",
        "50…500 ms",
        "yes",
        "translation settles in {derived:settling_min:.3f}…{derived:settling_max:.3f} s (z, x)",
    ),
    row(
        "001",
        "impact hinge velocity V_U",
        "(0.7, −0.5, −0.85) V₀",
        "no",
        "({stop:kinematics.V_U_drive_frame_over_V0.0:.3f}, "
        "{stop:kinematics.V_U_drive_frame_over_V0.1:.3f}, "
        "{stop:kinematics.V_U_drive_frame_over_V0.2:.3f}) V₀ in the master drive's frame; "
        "{stop:kinematics.angle_to_paper_deg_drive_frame:.1f}° apart",
        "x and z miss by {derived:vu_miss_x:.0%} and {derived:vu_miss_z:.0%} (y agrees); "
        "rigid kinematics fix V_U",
    ),
    row(
        "001",
        "final static pose (eq. 5) as the model's statics",
        "printed column",
        "self-consistency",
        "pose −δ_m J[:, master]: the static solve equals it to "
        "{stop:static.linear_static_vs_eq5_max_abs:.0e} m, the simulation's end to "
        "{stop:static.simulation_end_vs_eq5_max_rel:.1e} (relative)",
        "the model against itself, not against the paper's numbers (next row)",
    ),
    row(
        "001",
        "final static pose (eq. 5) as printed",
        "δ_m (2√3, −2/√3, −√(3/2), 0, −√(3/2), 2)",
        "no",
        "signs agree in {derived:eq5_signs:d} of its {derived:eq5_nonzero:d} non-zero "
        "entries, its zero entry is {derived:eq5_model_4:.2f} δ_m in the model; the printed "
        "translation {derived:eq5_paper_translation:.2f} δ_m exceeds "
        "the fastest joint's {derived:fastest_hinge:.2f} δ_m",
        "the paper reads its column 4 (drive A₀A) of a matrix printed with ∞ entries; the "
        "printed vector cannot be a Jacobian column of the octahedron",
    ),
    row(
        "001",
        "platform translation settles in",
        "≈ 0.1 s",
        "no",
        "x, y {stop:coupled.metrics.x.settling_time_s:.3f} s; z "
        "{stop:coupled.metrics.z.settling_time_s:.3f} s",
        "slowest mode {derived:octa_modes_min:.1f} Hz at ξ "
        "{ts:parameter_changes.lowest_modes_damping_ratio.0:.1%}; drive damping b_r × "
        "{ts:parameter_changes.drive_damping_for_0p1s.factor:.2f} gives 0.1 s",
    ),
    row(
        "001",
        "ψ oscillations",
        "≈ 2.5 in ≈ 1 s",
        "no",
        "{stop:coupled.metrics.psi.oscillations:.1f} in its "
        "{stop:coupled.metrics.psi.settling_time_s:.3f} s transient (period "
        "{stop:coupled.metrics.psi.period_s*1e3:.1f} ms)",
        "a rotation slower than the translation needs ι = I/(M r²) ≫ 1 (`docs/rotations.md`)",
    ),
    row(
        "001",
        "ψ overshoot",
        "≈ 60 %",
        "no",
        "{stop:coupled.metrics.psi.overshoot_pct:.0f} %",
        "V₀ = {ts:parameter_changes.V_0_for_overshoot.psi.V_0_m_per_s*1e3:.2f} mm/s gives "
        "{ts:parameter_changes.V_0_for_overshoot.psi.overshoot_pct:.0f} % (massless-rod model)",
    ),
    row(
        "001",
        "φ overshoot",
        "≈ 25 %",
        "no",
        "{stop:coupled.metrics.phi.overshoot_pct:.0f} %",
        "≥ {ts:parameter_changes.V_0_for_overshoot.phi.overshoot_range_pct.0:.0f} % for any V₀",
    ),
    row(
        "001",
        "φ oscillations",
        "≈ 1.2",
        "no",
        "{stop:coupled.metrics.phi.oscillations:.1f} in its own "
        "{stop:coupled.metrics.phi.settling_time_s:.3f} s transient (period "
        "{stop:coupled.metrics.phi.period_s*1e3:.1f} ms)",
    ),
    row(
        "001",
        "φ transient vs ψ",
        "3…4× shorter",
        "no",
        "{stop:coupled.psi_over_phi_settling:.1f}× shorter",
    ),
    row(
        "001",
        "time scales drive : translation : rotation",
        "≈ 0.01 : 0.1 : 1 s",
        "partly",
        "{stop:drive.fade_envelope_2pct_s:.3f} : {ts:time_scales.jaxhex.translation_settling_s:.2f}"
        " : {ts:time_scales.jaxhex.rotation_settling_s:.2f} s",
        "the drive separates from the platform (×{derived:drive_separation:.0f}); translation "
        "and rotation do not (`docs/rotations.md`)",
    ),
    row(
        "001",
        "sequential method (drive → translation → rotation)",
        "each process calculated alone",
        "no",
        "finals from eq. 5: largest deviation {derived:seq_dev_xy:.2f} (x, y) and "
        "{derived:seq_dev_rot:.2f} (ψ, θ) of the peak; ψ period "
        "{ts:sequential_vs_massless.psi.period_s:+.0%}",
        "finals from split statics: {ts:sequential_split_vs_massless.x.final:+.0%} (x), "
        "{ts:sequential_split_vs_massless.psi.final:+.0%} (ψ)",
    ),
    row(
        "001",
        "hinge path in y–z (Fig. 12)",
        "spiral, ends in position",
        "no",
        "{stop:shapes.hinge_yz_spiral.open_loops:d} open loop window, then "
        "{stop:shapes.hinge_yz_spiral.flat_windows:d} flat ones (median openness "
        "{stop:shapes.hinge_yz_spiral.median_openness:.3f}); excursion "
        "{stop:coupled.hinge_U_max_yz_excursion_m*1e6:.1f} µm",
        "the octahedron's 30 Hz y–ψ pair moves hinge A along one line; it does end at eq. 5's "
        "point",
    ),
    row(
        "001",
        "pole path (Fig. 9)",
        "O₁ → O₂ within an ellipsoidal region",
        "no",
        "almost a straight segment: covariance middle/major "
        "{stop:shapes.pole_covariance_ellipsoid.middle_over_major:.3f}, minor/major "
        "{stop:shapes.pole_covariance_ellipsoid.minor_over_major:.4f}",
        "the isotropic octahedron moves the pole along the impact twist",
    ),
    row(
        "001",
        "model vs experiment",
        "amplitudes ±10 %, periods ±15 %",
        "no",
        "nothing compared",
        "no measured positioning record exists",
    ),
    row(
        "both",
        "sensor",
        "laser, 2 mm, 0.2 µm, 0.5 ms",
        "input",
        "the records in `data/records/` use exactly this",
    ),
]

ROWS_ROTATION_FITS = [
    row(
        "001",
        "ψ and φ claims on the nearest robot within plausible bounds (fitted)",
        "8 claims (ψ 2.5 oscillations, 1 s, 60 %; φ 25 %, 1.2, 3…4×; rotation slower; 0.1 s)",
        "calibrated",
        "met {derived:rot_bounded_met:d} of {derived:rot_claims:d}: ψ "
        "{rot:coupled.bounded.metrics.psi.oscillations:.1f} oscillations in "
        "{rot:coupled.bounded.metrics.psi.settling_time_s:.3f} s, overshoot "
        "{rot:coupled.bounded.metrics.psi.overshoot_pct:.0f} %; φ overshoot "
        "{rot:coupled.bounded.metrics.phi.overshoot_pct:.0f} %",
        "mass spread and rod stiffness fitted to the claims (`paper001_rotations.py`), "
        "parameters at their bounds: {derived:rot_bounded_at_bound}",
    ),
    row(
        "001",
        "the same with inertia and rod stiffness unbounded (fitted)",
        "8 claims",
        "calibrated",
        "met {derived:rot_free_met:d} of {derived:rot_claims:d}: ψ transient "
        "{rot:coupled.inertia_and_stiffness_free.metrics.psi.settling_time_s:.2f} s, overshoot "
        "{rot:coupled.inertia_and_stiffness_free.metrics.psi.overshoot_pct:.0f} %",
        "needs C = {rot:fits.inertia_and_stiffness_free.parameters.C:.3g} N/m "
        "({derived:rot_free_softer:.0f}× softer than the octahedron's) and a "
        "{rot:fits.inertia_and_stiffness_free.parameters.extent_z:.2f} m mass spread",
    ),
]

DERIVED["rot_claims"] = lambda r: (
    len(r["paper001_rotations"]["coupled"]["bounded"]["met"])
    + len(r["paper001_rotations"]["coupled"]["bounded"]["missed"])
)
DERIVED["rot_bounded_met"] = lambda r: len(r["paper001_rotations"]["coupled"]["bounded"]["met"])
DERIVED["rot_free_met"] = lambda r: len(
    r["paper001_rotations"]["coupled"]["inertia_and_stiffness_free"]["met"]
)
DERIVED["rot_bounded_at_bound"] = lambda r: ", ".join(
    r["paper001_rotations"]["fits"]["bounded"]["at_bound"]
)


def _config(name: str) -> dict:
    path = Path(__file__).resolve().parents[1] / "data" / name
    return tomllib.loads(path.read_text(encoding="utf-8"))


DERIVED["prototype_xi"] = lambda r: float(_config("prototype.toml")["rods"]["modal_damping"])


def _octahedron_C() -> float:
    """The octahedron's rod stiffness `C` (N/m), read from `data/octahedron.toml`."""
    path = Path(__file__).resolve().parents[1] / "data" / "octahedron.toml"
    return float(tomllib.loads(path.read_text(encoding="utf-8"))["rods"]["stiffness"]["C"])


DERIVED["rot_free_softer"] = lambda r: (
    _octahedron_C()
    / r["paper001_rotations"]["fits"]["inertia_and_stiffness_free"]["parameters"]["C"]
)


def _layouts(r, study):
    rows = r[study]["configurations"]
    return {k: v for k, v in rows.items() if k != "no damper"}, rows["no damper"]


def _settle_gain(r, study, fn):
    lay, none = _layouts(r, study)
    return fn(none["settling_translation_s"] / v["settling_translation_s"] for v in lay.values())


def _settle(r, study, fn):
    lay, _ = _layouts(r, study)
    return fn(v["settling_translation_s"] for v in lay.values())


def _peak_change(r, study, fn):
    lay, none = _layouts(r, study)
    return fn(v["peak_translation_um"] / none["peak_translation_um"] - 1.0 for v in lay.values())


for _name, _study in (("damp", "paper001_dampers"), ("dstop", "paper001_dampers_stop")):
    DERIVED[f"{_name}_gain_min"] = lambda r, s=_study: _settle_gain(r, s, min)
    DERIVED[f"{_name}_gain_max"] = lambda r, s=_study: _settle_gain(r, s, max)
    DERIVED[f"{_name}_settle_min"] = lambda r, s=_study: _settle(r, s, min)
    DERIVED[f"{_name}_settle_max"] = lambda r, s=_study: _settle(r, s, max)
    DERIVED[f"{_name}_peak_min"] = lambda r, s=_study: _peak_change(r, s, min)
    DERIVED[f"{_name}_peak_max"] = lambda r, s=_study: _peak_change(r, s, max)
DERIVED["tuning_xi_change"] = lambda r: (
    r["paper001_dampers"]["gradient"]["gradient_optimum"]["xi"]
    / r["paper001_dampers"]["gradient"]["den_hartog"]["xi"]
    - 1.0
)
ALIASES["dstop"] = "paper001_dampers_stop"

ROWS_DAMPERS = [
    row(
        "001",
        "inertial dampers (D_xyz, D_ψθφ, three, six) smooth the platform's oscillations",
        "recommended (no number)",
        "partly",
        "on the prototype under a rod impulse (not paper 001's case): translation settles in "
        "{derived:damp_settle_min:.2f}…{derived:damp_settle_max:.2f} s instead of "
        "{damp:configurations.no damper.settling_translation_s:.2f} s "
        "({derived:damp_gain_min:.1f}…{derived:damp_gain_max:.1f}× faster); the peak changes by "
        "{derived:damp_peak_min:+.1%}…{derived:damp_peak_max:+.1%}",
        "dampers of {damp:mass_ratio_total:.0%} of the platform mass, Den Hartog-tuned to the "
        "least damped mode ({damp:dominant_mode.frequency_hz:.1f} Hz); the paper gives no "
        "damper numbers",
    ),
    row(
        "001",
        "the same dampers on paper 001's stop-positioning case (octahedron)",
        "recommended (no number)",
        "partly",
        "translation settles in {derived:dstop_settle_min:.3f}…{derived:dstop_settle_max:.3f} s "
        "instead of {dstop:configurations.no damper.settling_translation_s:.3f} s "
        "({derived:dstop_gain_min:.2f}…{derived:dstop_gain_max:.2f}× faster); the peak changes by "
        "{derived:dstop_peak_min:+.1%}…{derived:dstop_peak_max:+.1%}",
        "the oscillation is shortened, the first excursion is not (the impact sets it), so "
        "the path is not smoothed where it is largest; damper masses and tuning are "
        "assumptions (as above), least damped mode {dstop:dominant_mode.frequency_hz:.1f} Hz",
    ),
    row(
        "—",
        "damper tuning by gradient through the simulation vs Den Hartog",
        "—",
        "self-consistency",
        "frequency ratio {damp:gradient.gradient_optimum.f:.3f} vs "
        "{damp:gradient.den_hartog.f:.3f}; damping {derived:tuning_xi_change:+.0%} on a flat "
        "criterion (log J "
        "{damp:gradient.gradient_optimum.log_J:.3f} vs {damp:gradient.den_hartog.log_J:.3f})",
    ),
]

ROWS_MODEL = [
    row(
        "—",
        "rod modes N = 1…16 against the FE reference (impulse in rod 1, 30 ms)",
        "—",
        "self-consistency",
        "largest relative error N = 1, 2, 4, 8: {conv:variants.consistent.0.error_max:.1e}, "
        "{conv:variants.consistent.1.error_max:.1e}, {conv:variants.consistent.2.error_max:.1e}, "
        "{conv:variants.consistent.3.error_max:.1e} (FE floor {conv:fe_floor:.1e})",
        "static correction at N = 4: {conv:variants.static_correction.2.error_max:.1e} for "
        "{conv:variants.static_correction.2.steps:d} solver steps against plain N = 4's "
        "{conv:variants.consistent.2.steps:d}; plain N = 4 stays the default",
    ),
]

ROWS = ROWS_000 + ROWS_ROBOT + ROWS_001 + ROWS_ROTATION_FITS + ROWS_DAMPERS + ROWS_MODEL

BOUNDS = """\
**Bounds computed, not reached.** Loops at the rod's first frequency: the loops run at the
lowest platform mode, which by Rayleigh's principle lies below the rods' own modes for any
platform mass (platform mass × 10⁻⁴: {imp:platform_mass_scan.4.lowest_hz:.0f} Hz, against
{imp:rod_first_frequency.fixed_fixed_hz.0:.1f} Hz). On the octahedron with damping in the
legs and hinges (`D = βK`), ψ's 60 % overshoot with the 3…4× transient ratio implies a φ
overshoot of {rot:bound.phi_overshoot_implied_by_ratio_3_to_4_pct.1:.0f}…\
{rot:bound.phi_overshoot_implied_by_ratio_3_to_4_pct.0:.0f} %, not 25 %. A rotation four
times slower than the translation needs `ι = I/(M r²) ≥ {rot:bound.iota_for_period_ratio_4:.1f}`
(a {rot:bound.gyration_radius_for_period_ratio_4_m:.2f} m radius of gyration); the shipped
octahedron's tilt pairs have ι = {derived:iota_psi:.3f} (y–ψ, `I_xx`) and
{derived:iota_theta:.3f} (x–θ, `I_yy`): the rotation is {derived:tilt_faster:.1f}× *faster*
(`docs/rotations.md`)."""


DERIVED["iota_psi"] = lambda r: r["paper001_rotations"]["bound"]["iota_tilt"]["psi (I_xx)"]
DERIVED["iota_theta"] = lambda r: r["paper001_rotations"]["bound"]["iota_tilt"]["theta (I_yy)"]
DERIVED["tilt_faster"] = lambda r: (
    1.0 / max(r["paper001_rotations"]["bound"]["period_ratio_tilt"].values())
)


def _fit_max_se(r, name):
    return max(abs(e["error_in_se"]) for e in r[name]["parameters"].values())


DERIVED["fit5_max_se"] = lambda r: _fit_max_se(r, "identify_fuzzy_5param")
DERIVED["fitxi_C_ch_max_se"] = lambda r: max(
    abs(r["identify_C_ch_xi"]["parameters"][k]["error_in_se"]) for k in ("C", "c_h")
)


def _start_ratio(r, name, lab):
    e = r[name]["parameters"][lab]
    return e["start"] / e["truth"]


for _lab in ("C_m", "C_a", "c_h"):
    DERIVED[f"fit5_s_{_lab}"] = lambda r, k=_lab: _start_ratio(r, "identify_fuzzy_5param", k)
    DERIVED[f"fitw_s_{_lab}"] = lambda r, k=_lab: _start_ratio(r, "identify_fuzzy_5param_window", k)
for _lab in ("C", "c_h"):
    DERIVED[f"fitxi_s_{_lab}"] = lambda r, k=_lab: _start_ratio(r, "identify_C_ch_xi", k)
DERIVED["fitw_max_se"] = lambda r: _fit_max_se(r, "identify_fuzzy_5param_window")
ALIASES["fitw"] = "identify_fuzzy_5param_window"

DERIVED["fitxi_xi_rel_se"] = lambda r: (
    r["identify_C_ch_xi"]["parameters"]["xi"]["standard_error"]
    / r["identify_C_ch_xi"]["parameters"]["xi"]["estimate"]
)


def _coverage_row(label, lab):
    d = f"cov:diagnostics.{lab}"
    return row(
        "—",
        f"95 % interval coverage of {label}, `impulse_linear`",
        "95 % (nominal)",
        "self-consistency",
        f"**{{cov:summary.{lab}.coverage:.0%}}** of {{cov:n:d}} realisations "
        f"(Clopper–Pearson 95 %: {{{d}.coverage_clopper_pearson_95.0:.0%}}…"
        f"{{{d}.coverage_clopper_pearson_95.1:.0%}}; P(≤ {{{d}.covered:d}} | 95 %) = "
        f"{{{d}.p_value_at_most_k_if_95:.2f}}); scatter {{{d}.scatter_over_se:.2f}}× the SE "
        f"(95 %: {{{d}.scatter_over_se_95.0:.2f}}…{{{d}.scatter_over_se_95.1:.2f}}); 200 "
        f"realisations: {{cov200:summary.{lab}.coverage:.1%}}, scatter "
        f"{{cov200:diagnostics.{lab}.scatter_over_se:.2f}}× the SE",
        f"from the start C × {{derived:cov_start_C:.1f}}, c_h × {{derived:cov_start_ch:.1f}}; "
        f"the model error (noise-free FE readings fitted) moves it "
        f"{{{d}.noise_free_error_in_se:+.2f}} SE; the interval scaled by the scatter ratio "
        f"fitted on the other half of the realisations covers {{{d}.scaled_interval.coverage:.0%}}",
    )


DERIVED["cov_start_C"] = lambda r: (
    r["coverage_impulse_linear_50"]["start"]["C"] / r["coverage_impulse_linear_50"]["truth"]["C"]
)
DERIVED["cov_start_ch"] = lambda r: (
    r["coverage_impulse_linear_50"]["start"]["c_h"]
    / r["coverage_impulse_linear_50"]["truth"]["c_h"]
)
ALIASES["cov200"] = "coverage_impulse_linear_200"

ID_ROWS = [
    _coverage_row("C", "C"),
    _coverage_row("c_h", "c_h"),
    row(
        "—",
        "five parameters on `decay_fuzzy` (C_m, C_a, A_1, A_2, c_h)",
        "—",
        "self-consistency",
        "errors {fit5:parameters.C_m.relative_error:+.2%}, "
        "{fit5:parameters.C_a.relative_error:+.2%}, "
        "{fit5:parameters.A_1.relative_error:+.2%}, {fit5:parameters.A_2.relative_error:+.2%}, "
        "{fit5:parameters.c_h.relative_error:+.2%}; at most {derived:fit5_max_se:.1f} SE",
        "given start C_m × {fit5:start_factors.C_m:.1f}, C_a × {fit5:start_factors.C_a:.1f}, "
        "A_1 × {fit5:start_factors.A_1:.1f}, A_2 × {fit5:start_factors.A_2:.1f}, c_h × "
        "{fit5:start_factors.c_h:.1f}; the default strategy's spectrum stage moved the "
        "stiffnesses to × {derived:fit5_s_C_m:.2f}, {derived:fit5_s_C_a:.2f}, "
        "{derived:fit5_s_c_h:.2f} before the fit; {fit5:steps:d} steps, "
        "{fit5:wall_time_s:.0f} s",
    ),
    row(
        "—",
        "the same five parameters without the spectrum stage",
        "—",
        "self-consistency",
        "errors {fitw:parameters.C_m.relative_error:+.2%}, "
        "{fitw:parameters.C_a.relative_error:+.2%}, "
        "{fitw:parameters.A_1.relative_error:+.2%}, {fitw:parameters.A_2.relative_error:+.2%}, "
        "{fitw:parameters.c_h.relative_error:+.2%}; at most {derived:fitw_max_se:.1f} SE; "
        "outcome {fitw:outcome}",
        "every parameter starts where it was given (stiffness × {derived:fitw_s_C_m:.2f}, "
        "{derived:fitw_s_C_a:.2f}, {derived:fitw_s_c_h:.2f}); {fitw:steps:d} steps, "
        "{fitw:wall_time_s:.0f} s",
    ),
    row(
        "—",
        "C, c_h, ξ on `impulse_linear`",
        "—",
        "self-consistency",
        "C {fitxi:parameters.C.relative_error:+.2%}, "
        "c_h {fitxi:parameters.c_h.relative_error:+.2%} "
        "(≤ {derived:fitxi_C_ch_max_se:.1f} SE); ξ = {fitxi:parameters.xi.estimate:.4f} "
        "({fitxi:parameters.xi.relative_error:+.0%}, standard error "
        "{derived:fitxi_xi_rel_se:.0%}): platform sensors do not determine ξ",
        "given start C × {fitxi:start_factors.C:.1f}, c_h × {fitxi:start_factors.c_h:.1f}, ξ × "
        "{fitxi:start_factors.xi:.1f} (after the spectrum stage C × {derived:fitxi_s_C:.2f}, "
        "c_h × {derived:fitxi_s_c_h:.2f}); {fitxi:steps:d} steps, {fitxi:wall_time_s:.0f} s",
    ),
    row(
        "—",
        "random starts within ±50 % (C, c_h), `impulse_linear`",
        "—",
        "self-consistency",
        "{starts:starts_at_global_minimum:d} of {starts:starts:d} reach the global minimum",
        "{starts:wall_time_s:.0f} s",
    ),
]
