"""A reduced robustness benchmark (experiments/robustness.py) for CI: a fit of a
finite-element record on a robot jaxhex's generator did not make, with
`jaxhex.identify`'s defaults from the manifest's start.

`r02` is the hard linear case: stiff rods (first mode 2.1 kHz, above the 1 kHz Nyquist
rate, so ξ cannot be determined), a six-pulse packet whose spectrum start leads into a
basin where `C → 0` (only a restart from the given start leaves it), and a robot TOML
with finite kinematics whose small-angle twin is predicted to shift the estimates by
< 0.1 SE at the estimate (so the fit runs on the exact path).

`r06` is the one linear record that determines ξ, `r07` a harmonic record whose
uncapped first step left for a basin without response, `r13` a fuzzy decay through all
three regimes started a third off.

The benchmark runs in a fresh process, as `make robustness` does, with a timeout, so a
hang is a failure instead of a hung CI. (This fit is the one that exposed the hang of
batched LAPACK calls on jaxlib 0.10, `tests/test_runtime.py`.)
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _benchmark_rows(
    tmp_path, record: str, free_set: str, *extra: str, criteria: bool = True
) -> list[dict]:
    """The benchmark's rows for `record`'s `free_set`, run in a fresh process; with
    `criteria`, the run must meet the benchmark's criteria (exit code 0), else only
    finish (1: a row not within tolerance, as a fit that says what it did not
    determine)."""
    out = tmp_path / f"{record}.json"
    cmd = [sys.executable, "-m", "experiments.robustness", "--only", record]
    cmd += ["--sets", free_set, "--out", str(out), *extra]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert res.returncode in ((0,) if criteria else (0, 1)), res.stderr[-3000:] + res.stdout[-3000:]
    return json.loads(out.read_text())["rows"]


def _benchmark_row(tmp_path, record: str, free_set: str = "default") -> dict:
    """The benchmark's row for `record`'s `free_set` from the manifest's start."""
    (row,) = _benchmark_rows(tmp_path, record, free_set)
    return row


@pytest.mark.slow
def test_stiff_rod_packet_record_converges_within_tolerance(tmp_path):
    row = _benchmark_row(tmp_path, "r02")
    print(f"\n{row['outcome']} in {row['wall_s']:.0f} s: {row['parameters']}")
    assert row["outcome"] == "converged", row["message"]
    assert row["held"] == ["xi"]  # every rod mode above Nyquist
    assert row["path"] == "exact"  # finite kinematics, small angles within 0.1 SE
    assert row["success"] and not row["dishonest"]
    for lab in ("C", "c_h"):
        assert abs(row["parameters"][lab]["error_in_se"]) < 3


@pytest.mark.slow
def test_far_starts_in_opposite_directions_reach_the_truth(tmp_path):
    """`r02` from C ×2 with c_h ×½ and from C ×½ with c_h ×2: the single start walks
    along the series-stiffness valley, far from the noise on the first window, and the
    restarts over the box (the best four of 16 screened on that window) reach the
    truth."""
    args = ("--patterns", "x2", "--reduced", "--no-manifest-start")
    rows = _benchmark_rows(tmp_path, "r02", "held_xi", *args)
    assert sorted(r["start_name"] for r in rows) == ["x2:C+,c_h-", "x2:C-,c_h+"]
    for row in rows:
        assert row["outcome"] == "converged", (row["start_name"], row["message"])
        assert row["success"] and not row["dishonest"], row["parameters"]


@pytest.mark.slow
def test_a_far_start_with_a_rough_small_angle_shift_fits_on_the_exact_path(tmp_path):
    """`r02`'s three-parameter set from C, c_h and ξ all ×2. At that start the
    small-angle model is predicted to shift the estimates by 0.108 SE, just above the
    0.1 SE the estimate must meet: kept on the adaptive path with the finite
    kinematics, the fit and its batched restarts took 842 s on 2 cores. The start's
    test now allows 1 SE (`FitOptions.kinematic_bias_start`) and the estimate's
    (0.017 SE) confirms the exact path."""
    args = ("--patterns", "x2", "--no-manifest-start", "--start", "x2:C+,c_h+,xi+")
    (row,) = _benchmark_rows(tmp_path, "r02", "default", *args)
    assert row["outcome"] == "converged", row["message"]
    assert row["path"] == "exact"
    angle = row["small_angle"]
    assert angle["tolerance"] < angle["bias_se_start"] < angle["tolerance_start"], angle
    assert angle["bias_se_estimate"] < angle["tolerance"] and not angle["refit"], angle
    assert row["success"] and not row["dishonest"], row["parameters"]


@pytest.mark.slow
def test_a_harmonic_record_does_not_jump_into_the_no_response_basin(tmp_path):
    """`r07`: round robot, stiff rods (2.1 kHz), harmonic drive at 39 Hz, started at
    C −25 %, c_h −46 %. An uncapped first Gauss–Newton step jumped to C ≈ 1e10 and
    c_h ≈ 45 N/m, where the platform barely moves (less wrong than a misplaced
    resonance) and the cost is flat: every restart ended at the step limit, χ²/dof 65.
    With the trust region in the unconstrained coordinates the fit reaches the truth."""
    row = _benchmark_row(tmp_path, "r07")
    assert row["outcome"] == "converged", row["message"]
    assert row["held"] == ["xi"]
    assert row["success"] and not row["dishonest"]
    for lab, tol in (("C", 1.0), ("c_h", 5.0)):
        p = row["parameters"][lab]
        assert abs(p["error_in_se"]) < 3 and abs(p["error_percent"]) < tol, p


@pytest.mark.slow
def test_a_fuzzy_decay_from_a_third_off_reaches_the_truth(tmp_path):
    """`r13`: prototype, fuzzy rods, an impulse whose decay passes through all three
    regimes, started at C_m −36 %, C_a −37 %, A_1 −27 %, A_2 −14 %. The breakpoint grid
    evaluated at those peaks chose A_1 0.42 µm, A_2 2.5 µm (below the record's
    amplitudes, so that C_a played C_m) and the fit crawled at RMS/σ 7.8 for over 30 min.
    Fitting the peaks first with the breakpoints held makes the grid meaningful."""
    row = _benchmark_row(tmp_path, "r13", "fuzzy")
    assert row["outcome"] == "converged", row["message"]
    assert row["success"] and not row["dishonest"]
    for lab, tol in (("C_m", 5.0), ("C_a", 5.0), ("A_1", 25.0), ("A_2", 25.0)):
        p = row["parameters"][lab]
        assert abs(p["error_in_se"]) < 3 and abs(p["error_percent"]) < tol, p


@pytest.mark.slow
def test_a_stiffness_that_rests_on_held_breakpoints_is_not_determined(tmp_path):
    """`r15`: prototype, fuzzy rods, a harmonic drive whose rods stay below the true
    `A_1` (the record determines `C_m` alone). The start puts `A_1` below the largest
    elongation; both breakpoints are held as not determined there, and the fit
    flattens the ramp (`C_a ≈ C_m`, −49 % from the truth) with a conditional error that
    put it 6.6 SE off. The held check refits with the breakpoints ×2 and ÷2: at ×2 the
    record no longer sees `C_a`, so it is reported as not determined."""
    row = _benchmark_row(tmp_path, "r15", "fuzzy")
    assert row["outcome"] == "converged", row["message"]
    assert row["held"] == ["A_1", "A_2"]
    assert not row["dishonest"]
    assert "C_a" in row["undetermined"]
    c_a = row["parameters"]["C_a"]
    assert c_a["standard_error"] is None and c_a["covered"]  # JSON: an infinite error is null
    assert any(w.startswith("C_a: not determined") and "A_1, A_2" in w for w in row["warnings"])
    c_m = row["parameters"]["C_m"]
    assert abs(c_m["error_in_se"]) < 3 and abs(c_m["error_percent"]) < 5.0, c_m


@pytest.mark.slow
def test_a_breakpoint_interval_covers_the_equally_good_refit_of_the_reach_test(tmp_path):
    """`r14` from C_m, C_a, A_1 ×2 and A_2 ×½: the rods reach 20.5 µm, below the true
    `A_2`, so only the ramp acts and `A_2` is bounded only from below. The reach test's
    refit with `A_2` pinned at 30.8 µm fits as well (Δχ² 0.85) and puts `A_1` 4 SE away:
    `A_1` had been reported converged +39 %, 4.4 SE from the truth. Its interval now
    covers both fits."""
    (row,) = _benchmark_rows(
        tmp_path, "r14", "fuzzy", "--patterns", "x2", "--no-manifest-start",
        "--start", "x2:C_m+,C_a+,A_1+,A_2-", criteria=False,
    )  # fmt: skip
    assert row["outcome"] == "converged", row["message"]
    assert not row["dishonest"]
    assert {"C_a", "A_2"} <= set(row["undetermined"])
    a_1 = row["parameters"]["A_1"]
    assert a_1["covered"] and abs(a_1["error_in_se"]) < 3, a_1
    assert any(w.startswith("A_1: with A_2 pinned") and "widened" in w for w in row["warnings"])
    c_m = row["parameters"]["C_m"]
    assert abs(c_m["error_in_se"]) < 3 and abs(c_m["error_percent"]) < 5.0, c_m


@pytest.mark.slow
def test_the_damping_of_a_record_with_aliased_overtones_is_within_its_interval(tmp_path):
    """`r06`: round robot, rods' first mode 411 Hz with overtones at 0.8–1.7 kHz aliased
    below Nyquist, the one linear record that determines ξ (predicted SE 2.7 %). On FE
    records with 24 elements per rod (overtones up to 1.2 % stiff) ξ converged +8.5 %,
    3.1 SE from the truth, with the residuals in the noise band; the reference was
    wrong, not the fit (`tests/test_robustness_records.py`)."""
    row = _benchmark_row(tmp_path, "r06")
    assert row["outcome"] == "converged", row["message"]
    assert row["held"] == []
    assert row["success"] and not row["dishonest"]
    for lab in ("C", "c_h", "xi"):
        assert abs(row["parameters"][lab]["error_in_se"]) < 3, row["parameters"][lab]


@pytest.mark.slow
def test_far_starts_where_the_small_angle_choice_changes_refit_with_finite_kinematics(tmp_path):
    """`r03` (prototype, harmonic drive, finite kinematics) from C ×1.5 with c_h ×½ and
    from C ×½ with c_h ×1.5: at the second start the small-angle model is predicted to
    shift the estimates by 0.04 SE, so the fit runs on the exact path, but at its
    optimum by 3.6 SE (it converged 4.9 SE from the truth with a warning). The check at
    the estimate now refits from there with the finite kinematics."""
    args = ("--patterns", "pm50", "--reduced", "--no-manifest-start")
    rows = _benchmark_rows(tmp_path, "r03", "held_xi", *args)
    assert sorted(r["start_name"] for r in rows) == ["pm50:C+,c_h-", "pm50:C-,c_h+"]
    refits = []
    for row in rows:
        assert row["outcome"] == "converged", (row["start_name"], row["message"])
        assert row["success"] and not row["dishonest"], row["parameters"]
        for lab in ("C", "c_h"):
            assert abs(row["parameters"][lab]["error_in_se"]) < 3, row["parameters"][lab]
        angle = row["small_angle"]
        if angle is not None and angle.get("refit"):
            assert row["path"] == "adaptive" and angle["bias_se_estimate"] > angle["tolerance"]
            refits.append(row["start_name"])
    assert "pm50:C-,c_h+" in refits
