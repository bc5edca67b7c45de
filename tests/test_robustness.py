"""A reduced robustness benchmark (experiments/robustness.py) for CI: fits of
finite-element records on robots jaxhex's generator did not make, with
`jaxhex.identify`'s defaults from the manifest's start.

`r02` is the hard linear case: stiff rods (first mode 2.1 kHz, above the 1 kHz Nyquist
rate, so ξ cannot be determined), a six-pulse packet whose spectrum start leads into a
basin where `C → 0` (only a restart from the given start leaves it), and a robot TOML
with finite kinematics whose small-angle twin is predicted to shift the estimates by
< 0.1 SE (so the fit runs on the exact path).
"""

import pytest

from experiments import robustness


@pytest.fixture(scope="module")
def manifest():
    return robustness.load_manifest()


def _entry(manifest, name):
    return next(e for e in manifest["record"] if e["name"].startswith(name))


@pytest.mark.slow
def test_stiff_rod_packet_record_converges_within_tolerance(manifest):
    entry = _entry(manifest, "r02")
    free_set = next(f for f in entry["free"] if f["set"] == "default")
    row = robustness.run_one(entry, free_set, manifest["tolerance"])
    print(f"\n{row['outcome']} in {row['wall_s']:.0f} s: {row['parameters']}")
    assert row["outcome"] == "converged", row["message"]
    assert row["held"] == ["xi"]  # every rod mode above Nyquist
    assert row["path"] == "exact"  # finite kinematics, small angles within 0.1 SE
    assert row["success"] and not row["dishonest"]
    for lab in ("C", "c_h"):
        assert abs(row["parameters"][lab]["error_in_se"]) < 3
