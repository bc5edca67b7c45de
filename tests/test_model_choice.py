"""Which model `identify` fits: the band-reduced rods on the adaptive path, chosen at
the start (`reduced_rods`) and checked at the estimate against every rod mode."""

import types
from pathlib import Path

import numpy as np
import pytest

import jaxhex
from jaxhex._identification._model_choice import reduced_rods

DATA = Path(__file__).resolve().parents[1] / "data"


def _setting(path="adaptive", reduction=None, dt=5e-4, n=101):
    """A stand-in for `identify`'s `Setting`: what `reduced_rods` reads."""
    options = jaxhex.FitOptions() if reduction is None else jaxhex.FitOptions(reduction=reduction)
    said = []
    records = (
        types.SimpleNamespace(ts=np.arange(n) * dt),
        types.SimpleNamespace(ts=np.arange(n) * 2 * dt),
    )
    return types.SimpleNamespace(path=path, options=options, records=records, say=said.append), said


def test_stiff_rods_are_condensed_on_the_adaptive_path_with_the_reason_said():
    """The stiff-rod robot (first rod mode ≈ 2.9 kHz, twelve modes) at 0.5 ms: the
    default keeps the fewest modes whose condensed rest errs by ≤ 1e-3 of the rods'
    end stiffness at 1 kHz, the finest record's Nyquist frequency, and says so."""
    model = jaxhex.load_config(DATA / "stiff_rods.toml")
    setting, said = _setting()
    reduced, full, info = reduced_rods(setting, model)
    assert full is model
    assert isinstance(reduced.variant, jaxhex.BandReducedRodModel)
    assert 0 < info["n_dynamic"] == reduced.variant.n_dynamic < info["n_modes"] == model.n_modes
    assert info["band_hz"] == pytest.approx(1000.0)
    assert info["cutoff_hz"] > 5 * info["band_hz"] and info["stiffness_error"] <= 1e-3
    assert said == [f"  rod modes: {info['reason']}"] and "condensed" in info["reason"]
    # A second record sampled twice as coarsely does not widen the band.
    setting.records = setting.records[::-1]
    assert reduced_rods(setting, model)[2]["band_hz"] == pytest.approx(1000.0)


def test_the_exact_path_the_full_model_and_soft_rods_keep_every_mode():
    stiff = jaxhex.load_config(DATA / "stiff_rods.toml")
    assert reduced_rods(_setting(path="exact")[0], stiff) == (stiff, None, None)
    kept, full, info = reduced_rods(_setting(reduction=jaxhex.FullModel())[0], stiff)
    assert kept is stiff and full is None and info["n_dynamic"] == info["n_modes"]
    soft = jaxhex.load_config(DATA / "prototype.toml")  # first rod mode 1.5 kHz: in reach
    kept, full, info = reduced_rods(_setting()[0], soft)
    assert kept is soft and full is None and info["reason"].startswith("all 4 kept")
    # A model reduced already (an inner fit's) is taken as it is, silently.
    reduced = reduced_rods(_setting()[0], stiff)[0]
    setting, said = _setting()
    assert reduced_rods(setting, reduced) == (reduced, None, None) and said == []


def test_a_reduction_must_be_an_object():
    with pytest.raises(ValueError, match="reduction must be a rod-mode reduction"):
        jaxhex.FitOptions(reduction="band")


class _CondenseAll(jaxhex.AbstractModalReduction):
    """Every rod mode condensed: a reduction whose bias a fit must notice."""

    def choose(self, model, ts):
        n = int(model.n_modes)
        reduced = model.with_options(variant=jaxhex.BandReducedRodModel(0))
        return reduced, jaxhex.ReductionChoice(0, n, 1000.0, 1500.0, 1.0, "all condensed")


@pytest.mark.slow  # two adaptive fits of the prototype
def test_a_reduction_that_moves_the_estimate_is_refitted_with_every_mode():
    """The prototype's rods (first mode 1.5 kHz, inside 1.5× the 1 kHz band) with every
    mode condensed: at the estimate the full model's residuals predict a shift of more
    than 0.1 SE, so the fit goes on from there with every mode and ends where the
    full model's own fit ends (within 0.1 of its standard error)."""
    record = jaxhex.load_record(jaxhex.example_record("impulse_linear"))
    model = jaxhex.record_model(record)
    free = jaxhex.parse_free("C")
    start = {"C": 1.1 * float(model.rods.stiffness.C[0])}

    def fit(reduction):
        options = jaxhex.FitOptions(path="adaptive", reduction=reduction)
        return jaxhex.identify([record], free, model=model, start=start, options=options)

    refitted, full = fit(_CondenseAll()), fit(jaxhex.FullModel())
    check = refitted.reduction
    print(f"\nshift {check['shift_se']:.3g} SE; estimates {refitted.estimate} {full.estimate}")
    assert check["n_dynamic"] == 0 and check["shift_se"] > 0.1 and check["refit"]
    assert refitted.outcome == jaxhex.Outcome.CONVERGED, refitted.message
    assert full.outcome == jaxhex.Outcome.CONVERGED and full.reduction["n_dynamic"] == 4
    assert abs(refitted.estimate[0] - full.estimate[0]) < 0.1 * full.standard_error[0]
    assert "refitted from there with every mode" in refitted.summary()
    assert refitted.to_dict()["rod_reduction"]["refit"] is True
