"""Smoke tests of the model-extension experiment scripts at reduced length."""

import importlib
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load(name):
    return importlib.import_module(f"experiments.{name}")


@pytest.mark.slow
def test_convergence_modes_quick(tmp_path):
    result = _load("convergence_modes").main(quick=True, out_dir=tmp_path)
    saved = json.loads((tmp_path / "convergence_modes.json").read_text(encoding="utf-8"))
    assert saved["n_modes"] == result["n_modes"] == [1, 2]
    assert (tmp_path / "convergence_modes.png").stat().st_size > 1000
    for variant in ("consistent", "static_correction"):
        rows = saved["variants"][variant]
        errors = [r["error_max"] for r in rows]
        assert np.all(np.isfinite(errors)) and errors[1] < errors[0]  # N = 2 beats N = 1
    # The residual modes help at N = 1 (the tail is largest there).
    sc, plain = (saved["variants"][v][0]["error_max"] for v in ("static_correction", "consistent"))
    assert sc < plain


@pytest.mark.slow
def test_paper001_dampers_quick(tmp_path):
    result = _load("paper001_dampers").main(quick=True, out_dir=tmp_path)
    saved = json.loads((tmp_path / "paper001_dampers.json").read_text(encoding="utf-8"))
    assert (tmp_path / "paper001_dampers.png").stat().st_size > 1000
    assert set(saved["configurations"]) == set(result["configurations"])
    assert len(saved["configurations"]) == 5
    none = saved["configurations"]["no damper"]
    assert none["peak_translation_um"] > 0
    for row in saved["configurations"].values():
        assert np.isfinite(row["peak_translation_um"]) and np.isfinite(
            row["settling_translation_s"]
        )
    grad = saved["gradient"]
    assert len(grad["history"]) == 2
    # Den Hartog's formulas as documented, for the damper's own modal mass ratio.
    mu = grad["mu"]
    assert grad["den_hartog"]["f"] == pytest.approx(1 / (1 + mu))
    assert grad["den_hartog"]["xi"] == pytest.approx(np.sqrt(3 * mu / (8 * (1 + mu) ** 3)))
