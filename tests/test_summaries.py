"""Results print as tables with units, not as arrays (`summary()` and `repr`)."""

import numpy as np

import jaxhex


def test_identification_summary_has_units_uncertainty_and_truth():
    res = jaxhex.Identification(
        labels=("C", "c_h", "xi", "offset:s1"),
        estimate=np.array([1.0003e6, 3.01e6, 0.0049, 1e-8]),
        start=np.array([1.3e6, 2.2e6, 0.005, 0.0]),
        standard_error=np.array([1.2e3, 4e4, 1e-4, 2e-9]),
        interval=np.array([[0.998e6, 1.003e6], [2.93e6, 3.09e6], [0.0047, 0.0051], [6e-9, 1.4e-8]]),
        correlation=np.eye(4),
        cost=1234.5,
        cost_history=(2e5, 1234.5),
        residual_rms=np.ones(6),
        n_residuals=3606,
        status="successful",
        steps=9,
        starts=1,
        starts_converged=1,
        starts_at_best=1,
        strategy=("spectrum",),
        warnings=("xi is poorly determined",),
        wall_time=42.0,
        jacobian_singular_values=np.ones(4),
    )
    text = res.summary({"C": 1.0e6, "hinge_stiffness": 3.0e6})
    lines = text.splitlines()
    assert "± std. error" in lines[0] and "unit" in lines[0] and "truth" in lines[0]
    assert lines[1].split()[:3] == ["C", "1.0003e+06", "1.2e+03"] and "N/m" in lines[1]
    assert "+0.03 %" in lines[1] and "+0.33 %" in lines[2]
    assert "m or rad" in lines[4] and "warning: xi is poorly determined" in text
    assert repr(res).startswith("Identification(\n") and "f64[" not in repr(res)


def test_ensemble_and_sweep_and_modes_summaries():
    ens = jaxhex.EnsembleIdentification(
        labels=("C_m", "C_a"),
        names=("e01", "e02"),
        estimate=np.array([[6.0e5, 1.5e6], [6.1e5, 1.45e6]]),
        standard_error=np.array([[1e3, 2e3], [1e3, 2e3]]),
        interval=np.zeros((2, 2, 2)),
        correlation=np.tile(np.eye(2), (2, 1, 1)),
        cost=np.array([1800.0, 1790.0]),
        converged=np.array([True, False]),
        steps=np.array([7, 60]),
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
