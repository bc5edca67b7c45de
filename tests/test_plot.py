"""The figures as objects: built with matplotlib's object API, returned, drawn into a
given `ax`/`fig`, saved only when given a path; the fit figure's ±σ band and Welch
spectrum with its white-noise floor."""

from types import SimpleNamespace

import matplotlib
import numpy as np
import pytest
from matplotlib.figure import Figure

import jaxhex


def _profile():
    return SimpleNamespace(
        label="C",
        values=np.linspace(1e6, 1.2e6, 5),
        delta_chi2=np.array([4.0, 1.0, 0.0, 1.0, 4.0]),
        threshold=3.84,
        interval=(1.02e6, 1.18e6),
    )


def test_a_notebook_keeps_its_backend_and_gets_figures(tmp_path):
    """As in a notebook: a backend chosen first (here SVG), pyplot's own figure and
    axes; jaxhex draws into them, switches nothing and registers no figure."""
    before = matplotlib.get_backend()
    matplotlib.use("svg")
    try:
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots()
        figures = plt.get_fignums()
        out = jaxhex.plot_profile(_profile(), ax=ax)
        assert out is fig and len(ax.lines) >= 2  # the profile and the 95 % level
        assert matplotlib.get_backend().lower() == "svg"
        ts = np.arange(512) * 1e-3
        new = jaxhex.plot_spectrum(ts, np.sin(ts), sigma=1e-6)
        assert isinstance(new, Figure) and new is not fig
        assert plt.get_fignums() == figures  # no pyplot figure made behind the user's back
        assert matplotlib.get_backend().lower() == "svg"
        assert not list(tmp_path.iterdir())  # nothing saved without a path
        plt.close(fig)
    finally:
        matplotlib.use(before)


def test_fit_figure_band_and_welch_floor(tmp_path):
    rng = np.random.default_rng(0)
    n, dt, sigma = 4096, 5e-4, 2e-7
    ts = np.arange(n) * dt
    fitted = 1e-5 * np.sin(2 * np.pi * 40 * ts)[:, None] * np.ones((1, 2))
    measured = fitted + sigma * rng.standard_normal((n, 2))
    path = tmp_path / "fit.svg"
    fig = jaxhex.plot_fit(
        ts, ("x", "psi"), measured, fitted, sigma=np.array([sigma, sigma]), path=path
    )
    assert isinstance(fig, Figure) and len(fig.axes) == 6
    assert path.read_text().lstrip().startswith("<?xml")
    assert not list(tmp_path.glob(".*.tmp"))
    residual_ax, spectrum_ax = fig.axes[1], fig.axes[2]
    band = residual_ax.collections[0].get_paths()[0].vertices[:, 1]
    np.testing.assert_allclose([band.min(), band.max()], [-0.2, 0.2], rtol=1e-12)  # ±σ in µm
    floor = [ln for ln in spectrum_ax.lines if "floor" in ln.get_label()][0]
    np.testing.assert_allclose(floor.get_ydata(), sigma * 1e6 * np.sqrt(2 * dt), rtol=1e-12)
    # Welch's estimate of white noise: its mean PSD over the interior bins is 2σ²·dt
    # (one-sided density); 31 half-overlapping segments × 127 bins average it to ~1 %.
    f, asd = jaxhex.residual_spectrum(ts, measured[:, 0] - fitted[:, 0])
    assert f[1] == pytest.approx(1 / (256 * dt))
    assert np.mean(asd[1:-1] ** 2) == pytest.approx(2 * sigma**2 * dt, rel=0.05)


def test_fit_figure_without_sigma_has_no_band():
    ts = np.arange(64) * 1e-3
    X = np.zeros((64, 1))
    fig = jaxhex.plot_fit(ts, ("x",), X + 1e-6, X)
    assert not fig.axes[1].collections
    assert not [ln for ln in fig.axes[2].lines if "floor" in ln.get_label()]


def test_trajectory_fills_a_given_figure(tmp_path):
    ts = np.linspace(0, 0.01, 50)
    X = 1e-6 * np.column_stack([np.sin(100 * ts + k) for k in range(6)])
    fig = Figure()
    out = jaxhex.plot_trajectory(ts, X, title="t", fig=fig, path=tmp_path / "t.png")
    assert out is fig and len(fig.axes) == 3
    assert (tmp_path / "t.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="must end in"):
        jaxhex.plot_trajectory(ts, X, path=tmp_path / "t.jpg")
