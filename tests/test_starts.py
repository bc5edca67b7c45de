"""The spectrum start (`_identification._starts.spectrum_start`) on synthetic signals
whose frequency is known in closed form."""

import numpy as np

import jaxhex
from jaxhex._identification._starts import spectrum_start

TS = np.arange(2000) * 5e-4  # 1 s at 0.5 ms
C_M = 2.0e6  # N/m: the "truth" of the synthetic model below


def _decay(f_hz: float) -> np.ndarray:
    return np.exp(-2.0 * TS) * np.cos(2.0 * np.pi * f_hz * TS)


def _predict(values):
    """A model whose one frequency follows `C_m` alone (60 Hz at `C_M`): `C_a` acts
    nowhere, as where a start's breakpoints keep the rods in the small regime."""
    return (0.01 * _decay(60.0 * np.sqrt(values[0] / C_M)))[:, None]


def test_a_fuzzy_peak_that_does_not_act_keeps_its_start():
    record = jaxhex.Record.from_arrays(TS, {"x": 0.01 * _decay(60.0)}, pose_noise={"x": 1e-6})
    model = jaxhex.load_config(jaxhex.example_config("jaxhex:prototype_fuzzy"))
    assert isinstance(model.rods.stiffness, jaxhex.FuzzyStiffness)
    free = jaxhex.parse_free("C_m,C_a")
    start = [0.5 * C_M, 3.0e6]
    values = spectrum_start(_predict, model, free, record, start, None, False)
    # C_m corrected by the measured frequency: (60 Hz / 42.4 Hz)² = 2, to a bin
    assert abs(values[0] / C_M - 1.0) < 0.1, values
    # C_a's early factor does not lower the misfit, so it is not kept; scaled together
    # with C_m's, it had been kept with it (here ×2)
    assert values[1] == start[1], values
