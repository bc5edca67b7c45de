"""Results print as tables with units, not as arrays (`summary()` and `repr`); the
identification's own summary is tested with it (tests/test_identify.py)."""

import numpy as np

import jaxhex


def test_ensemble_and_sweep_and_modes_summaries():
    ens = jaxhex.EnsembleIdentification(
        labels=("C_m", "C_a"),
        names=("e01", "e02"),
        estimate=np.array([[6.0e5, 1.5e6], [6.1e5, 1.45e6]]),
        standard_error=np.array([[1e3, 2e3], [1e3, 2e3]]),
        interval=np.zeros((2, 2, 2)),
        correlation=np.tile(np.eye(2), (2, 1, 1)),
        cost=np.array([1800.0, 1790.0]),
        outcomes=(jaxhex.Outcome.CONVERGED, jaxhex.Outcome.STALLED),
        messages=("", ""),
        steps=np.array([7, 60]),
        path="exact",
        wall_time=12.0,
    )
    text = repr(ens)
    assert "C_m (N/m)" in text and "6e+05 ± 1e+03" in text and "False" in text
    n, k = 5, 6
    sweep = jaxhex.SweepResult(
        alphas=np.array([0.0, 1.0]),
        ts=np.linspace(0.0, 0.01, n),
        channels=("x", "y", "z", "psi", "theta", "phi"),
        labels=("C",),
        lower=np.zeros((2, n, k)),
        upper=np.full((2, n, k), 2e-6) * np.array([1.0, 0.0])[:, None, None],
        influence=np.ones((2, 1, k)),
        members=np.zeros((3, 1)),
        n_evaluated=3,
        wall_time=1.0,
    )
    text = sweep.summary()
    assert "2 α-levels" in text and "      2 µm" in text and "µrad" in text and "C 100" in text
    assert repr(sweep).startswith("SweepResult(")
    modes = jaxhex.modes(jaxhex.load_prototype())
    assert "f_n (Hz)" in modes.summary(3) and len(modes.summary(3).splitlines()) == 4
