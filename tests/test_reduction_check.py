"""The truncation-bias check of a fit on a reduced rod model against the real shift:
the fit repeated with the full model."""

import numpy as np
import pytest

import jaxhex


@pytest.mark.slow  # two fits and the check: ≈ 75 s at load 10
def test_predicted_shift_matches_the_full_models_fit():
    """The prototype with 8 modes per rod fitted (`C`) to the shipped linear impulse
    record with only mode 1 dynamic (modes from 0.98 kHz condensed, inside the 1 kHz
    band: a bias worth checking) and with all 8: the first-order prediction of the
    shift from the first estimate to the second, in standard errors, agrees with the
    shift the two fits give to 25 % (measured 0.092 against 0.103 SE)."""
    record = jaxhex.load_record(jaxhex.example_record("impulse_linear"))
    full = jaxhex.record_model(record).with_options(n_modes=8)
    reduced = full.with_options(variant=jaxhex.BandReducedRodModel(1))
    free = jaxhex.parse_free("C")
    fit = jaxhex.identify([record], free, model=reduced, progress=False)
    fit_full = jaxhex.identify([record], free, model=full, progress=False)
    assert fit.outcome == jaxhex.Outcome.CONVERGED and fit_full.outcome == jaxhex.Outcome.CONVERGED
    check = jaxhex.reduction_shift(fit, [record], free, reduced=reduced, full=full)
    actual = float(np.abs(fit_full.estimate - fit.estimate)[0] / fit.standard_error[0])
    print(f"\npredicted {check['shift_se']:.4f} SE, fits {actual:.4f} SE")
    assert actual > 0.05
    assert abs(check["shift_se"] - actual) < 0.25 * actual
    assert check["per_parameter"]["C"] == check["shift_se"]
    assert check["refit"] == (check["shift_se"] > 0.1)
