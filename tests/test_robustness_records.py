"""The shipped robustness benchmark records (data/records/robustness/): every record
loads with its own robot, its readings stay in the sensors' range, its truth is its
robot's TOML, the set covers the design, and the manifest's starts lie within ±50 %
of the truth. The slow test regenerates one record and compares the bytes."""

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import jaxhex

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "data" / "records" / "robustness"
MANIFEST = tomllib.loads((BENCH / "manifest.toml").read_text(encoding="utf-8"))
ENTRIES = MANIFEST["record"]
NAMES = [e["name"] for e in ENTRIES]
# Robot-schema keys of [truth] and where the robot TOML states them.
ROBOT_KEYS = {
    "rods": ("density", "area", "joint_mass", "hinge_stiffness", "hinge_damping", "drive_damping"),
    "rods.stiffness": ("C", "C_m", "C_a", "A_1", "A_2"),
    "platform": ("mass", "inertia"),
}


@pytest.fixture(scope="module")
def loaded():
    out = {}
    for e in ENTRIES:
        record = jaxhex.load_record(BENCH / e["csv"])
        robot = tomllib.loads((BENCH / e["robot"]).read_text(encoding="utf-8"))
        out[e["name"]] = (record, jaxhex.record_model(record), robot)
    return out


def _table(data: dict, dotted: str) -> dict:
    for part in dotted.split("."):
        data = data[part]
    return data


def test_manifest_lists_every_shipped_record():
    assert len(ENTRIES) >= 24 and len(set(NAMES)) == len(NAMES)
    on_disk = sorted(p.stem for p in BENCH.glob("*.csv"))
    assert on_disk == sorted(NAMES)
    for e in ENTRIES:
        assert (BENCH / e["sidecar"]).is_file() and (BENCH / e["robot"]).is_file()
    robots = [(BENCH / e["robot"]).read_text(encoding="utf-8") for e in ENTRIES]
    assert len(set(robots)) == len(robots)  # each record on a robot of its own


def test_records_load_with_their_robot(loaded):
    for e in ENTRIES:
        record, model, robot = loaded[e["name"]]
        assert model is not None, e["name"]
        assert record.config.resolve() == (BENCH / e["robot"]).resolve()
        assert model.n_modes == 4 and robot["model"]["n_modes"] == 4
        assert model.geometry is not None
        assert robot["geometry"]["kind"] == {
            "prototype": "six_six",
            "round": "six_six",
            "wide": "six_six",
        }.get(e["geometry"], e["geometry"])
        assert abs(record.dt - 0.5e-3) < 1e-12
        assert 0.2 - 1e-9 <= float(record.ts[-1] - record.ts[0]) <= 0.5 + 1e-9
        sidecar = tomllib.loads((BENCH / e["sidecar"]).read_text(encoding="utf-8"))
        assert [t["kind"] for t in sidecar["excitation"]] == [e["excitation"]]
        assert sidecar["meta"]["seed"] and sidecar["meta"]["robot_seed"]
        if e["excitation"] == "sampled":  # the drive is the CSV's d columns, nothing else
            assert sidecar["excitation"] == [{"kind": "sampled", "target": "drive"}]
            assert record.inputs and all(c.startswith("d") for c in record.inputs)
            assert e["drive_shape"] == sidecar["meta"]["sampled_drive"]["shape"]
        else:
            assert not record.inputs


def test_six_sensors_in_range_observing_all_coordinates(loaded):
    for e in ENTRIES:
        record, _, _ = loaded[e["name"]]
        sensors = record.sensors
        assert len(sensors) == 6
        values = np.asarray(record.values)
        for j, s in enumerate(sensors):
            assert float(s.range) == 2e-3 and float(s.noise) == 0.2e-6
            assert float(s.resolution) == 0.05e-6
            assert np.max(np.abs(values[:, j])) <= float(s.range) / 2, (e["name"], j)
        # Linearised readings s = [e, b × e]·X: all six coordinates observed, rotations
        # counted as displacements at the platform's radius (0.1 m here).
        rows = [
            np.concatenate([np.asarray(s.direction), np.cross(s.point, s.direction)])
            for s in sensors
        ]
        matrix = np.array(rows) @ np.diag([1, 1, 1, 0.1, 0.1, 0.1])
        assert np.linalg.cond(matrix) < 1e3, e["name"]
        # The readings carry signal: peak ≥ 10 σ of the noise on some sensor.
        assert np.max(np.abs(values)) >= 10 * 0.2e-6, e["name"]


def test_truth_is_the_robot_toml(loaded):
    for e in ENTRIES:
        record, model, robot = loaded[e["name"]]
        truth = record.truth
        for table, keys in ROBOT_KEYS.items():
            for key in keys:
                stated = _table(robot, table).get(key)
                if stated is None:
                    assert key not in truth or table != "rods.stiffness", (e["name"], key)
                    continue
                np.testing.assert_array_equal(
                    np.broadcast_to(truth[key], np.shape(stated) or (1,)),
                    np.broadcast_to(stated, np.shape(stated) or (1,)),
                    err_msg=f"{e['name']}: {key}",
                )
        xi = robot["rods"]["modal_damping"]
        assert truth["modal_damping"] == [xi] * 4
        # jaxhex reads the same values from the TOML.
        for name in ("c_h", "xi", *(("C",) if e["rods"] == "linear" else ("C_m", "A_2"))):
            assert math.isclose(
                jaxhex.parameter_value(model, name), jaxhex.truth_value(truth, name), rel_tol=1e-12
            ), (e["name"], name)
        np.testing.assert_allclose(np.asarray(model.rod_lengths), truth["rod_lengths"], rtol=1e-12)


def test_design_covers_the_benchmark():
    assert {e["geometry"] for e in ENTRIES} == {"prototype", "round", "octahedron", "wide"}
    kinds = {"impulse", "packet", "harmonic", "step", "sampled"}
    assert {e["excitation"] for e in ENTRIES} == kinds
    shapes = {e["drive_shape"] for e in ENTRIES if e["excitation"] == "sampled"}
    assert shapes == {"harmonic", "chirp", "packet", "noise"}
    # Sampled drives on both sides of Nyquist, on the wide robot and the octahedron.
    sampled = {
        (e["geometry"], e["rod_first_mode_vs_nyquist"]) for e in ENTRIES if e.get("drive_shape")
    }
    assert {("wide", "below"), ("wide", "above"), ("octahedron", "below")} <= sampled
    assert {e["rods"] for e in ENTRIES} == {"linear", "fuzzy"}
    sides = {e["rod_first_mode_vs_nyquist"] for e in ENTRIES}
    assert {"below", "above"} <= sides
    for e in ENTRIES:
        modes = e.get("rod_first_mode") or e["rod_first_mode_small"] + e["rod_first_mode_large"]
        side = e["rod_first_mode_vs_nyquist"]
        if side == "below":
            assert max(modes) < MANIFEST["nyquist"]
        elif side == "above":
            assert min(modes) > MANIFEST["nyquist"]
    fuzzy = [e for e in ENTRIES if e["rods"] == "fuzzy"]
    visited = [set(e["regimes_visited"]) for e in fuzzy]
    assert {"small", "transition", "large"} in visited  # breakpoints inside the range
    assert {"small"} in visited  # breakpoints above the whole range
    for e in fuzzy:
        assert set(e["regimes_visited"]) == {k for k, v in e["regime_fraction"].items() if v > 0}
        assert math.isclose(sum(e["regime_fraction"].values()), 1.0, rel_tol=1e-2)


def test_parameter_ranges(loaded):
    ratios = []
    for e in ENTRIES:
        record, _, robot = loaded[e["name"]]
        rods, law = robot["rods"], robot["rods"]["stiffness"]
        for key in ("C", "C_m", "C_a"):
            if key in law:
                assert 0.5e6 <= law[key] <= 3e7, (e["name"], key)
        assert 1e6 <= rods["hinge_stiffness"] <= 5e7
        assert 0.0 <= rods["hinge_damping"] <= 2500.0
        assert 0.001 <= rods["modal_damping"] <= 0.01
        if law["kind"] == "fuzzy":
            assert 4e-6 <= law["A_1"] <= 6e-6 and 30e-6 <= law["A_2"] <= 40e-6
        else:
            ratios.append(law["C"] / rods["hinge_stiffness"])
    assert max(ratios) > 10.0  # a record whose hinges are far softer than its rods


def test_manifest_starts_within_half_of_the_truth(loaded):
    for e in ENTRIES:
        record, _, _ = loaded[e["name"]]
        sets = e["free"]
        assert len(sets) == 2
        first = sets[0]["parameters"]
        assert first == (
            ["C", "c_h", "xi"] if e["rods"] == "linear" else ["C_m", "C_a", "A_1", "A_2"]
        )
        for s in sets:
            assert list(s["start"]) == s["parameters"] == list(s["truth"])
            assert set(s["determined"]) <= set(s["parameters"])
            for name in s["parameters"]:
                truth = s["truth"][name]
                assert math.isclose(truth, jaxhex.truth_value(record.truth, name), rel_tol=1e-12)
                assert 0.5 * truth <= s["start"][name] <= 1.5 * truth, (e["name"], name)
            if "A_1" in s["start"]:
                assert s["start"]["A_1"] < s["start"]["A_2"]
            if "xi" in s["start"]:
                assert 0.0 < s["start"]["xi"] < 1.0


@pytest.mark.slow
def test_regenerating_a_record_reproduces_its_bytes(tmp_path):
    from experiments import robustness_records as rr

    i = 16  # a fuzzy step record: pilot iterations, ramp kinks, five sensitivities
    entry = rr.generate(i, tmp_path)["entry"]
    name = rr.record_name(i)
    for rel in (f"{name}.csv", f"{name}.toml", f"robots/r{i:02d}.toml"):
        assert (tmp_path / rel).read_bytes() == (BENCH / rel).read_bytes(), rel
    shipped = next(e for e in ENTRIES if e["name"] == name)
    assert tomllib.loads(rr.mr.to_toml({"record": [entry]}))["record"][0] == shipped


def test_fe_rods_resolve_the_overtones_a_fit_sees():
    """The benchmark's FE rods carry the continuum's fixed–fixed frequencies `i·ω_1` to
    within 0.1 % up to mode 4. Consistent-mass bar elements are too stiff by
    ≈ (iπ/n_e)²/24: with 24 elements mode 4 was 1.1 % high, and on `r06` (overtones at
    0.8–1.7 kHz, aliased below the 1 kHz Nyquist rate) a fit of C, c_h, ξ absorbed that
    into ξ (+8.5 %, 3.1 SE) with the residuals inside the noise band."""
    from experiments import make_records as mr
    from experiments import robustness_records as rr

    mass, stiff = mr.bar_chain(1.0, 0.3, rr.N_ELEMENTS)  # ω̂ scales out of the ratios
    _, omega = mr.chain_modal_damping(mass, stiff, np.array([0.01]))
    ratio = omega[:4] / (omega[0] * np.arange(1, 5))  # continuum: ω_i = i ω_1
    assert np.all(np.abs(ratio - 1.0) < 1e-3), ratio
    # The error is the element's: 24 elements miss the same bound at mode 4.
    mass, stiff = mr.bar_chain(1.0, 0.3, 24)
    _, coarse = mr.chain_modal_damping(mass, stiff, np.array([0.01]))
    assert abs(coarse[3] / (4 * coarse[0]) - 1.0) > 5e-3
