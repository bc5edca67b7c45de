"""A reduced robustness benchmark (experiments/robustness.py) for CI: a fit of a
finite-element record on a robot jaxhex's generator did not make, with
`jaxhex.identify`'s defaults from the manifest's start.

`r02` is the hard linear case: stiff rods (first mode 2.1 kHz, above the 1 kHz Nyquist
rate, so ξ cannot be determined), a six-pulse packet whose spectrum start leads into a
basin where `C → 0` (only a restart from the given start leaves it), and a robot TOML
with finite kinematics whose small-angle twin is predicted to shift the estimates by
< 0.1 SE (so the fit runs on the exact path).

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


def _benchmark_row(tmp_path, record: str) -> dict:
    """The benchmark's row for `record`'s default free set, run in a fresh process."""
    out = tmp_path / f"{record}.json"
    cmd = [sys.executable, "-m", "experiments.robustness", "--only", record]
    cmd += ["--sets", "default", "--out", str(out)]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:] + res.stdout[-3000:]
    (row,) = json.loads(out.read_text())["rows"]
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
