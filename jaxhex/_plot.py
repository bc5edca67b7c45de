"""Plots of platform trajectories (matplotlib, headless Agg backend)."""

from __future__ import annotations

import os

import numpy as np

from ._io import atomic_path


def plot_trajectory(path: str | os.PathLike, ts, X, *, title: str = "", axes=None) -> None:
    """Save a PNG: the pole's path in the x–y plane and the six time histories.

    **Arguments:** `ts` (s), `X` (n, 6) in m and rad; `axes`: optional principal
    stiffness directions (3×3, columns) drawn as lines through the origin of the x–y
    plot. Written atomically.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ts = np.asarray(ts)
    X = np.asarray(X)
    fig = plt.figure(figsize=(12, 6), constrained_layout=True)
    grid = fig.add_gridspec(2, 2, width_ratios=[1.0, 1.3])
    ax_xy = fig.add_subplot(grid[:, 0])
    um = 1e6
    ax_xy.plot(X[:, 0] * um, X[:, 1] * um, lw=0.8, color="tab:blue")
    ax_xy.plot(X[0, 0] * um, X[0, 1] * um, "o", color="tab:green", label="start")
    ax_xy.plot(X[-1, 0] * um, X[-1, 1] * um, "s", color="tab:red", label="end")
    if axes is not None:
        r = np.max(np.abs(X[:, :2])) * um
        for k, name in ((0, "soft"), (1, "stiff")):
            v = np.asarray(axes)[:2, k]
            v = v / max(np.linalg.norm(v), 1e-300)
            ax_xy.plot(
                [-r * v[0], r * v[0]],
                [-r * v[1], r * v[1]],
                "--",
                lw=0.8,
                color="grey" if k == 0 else "black",
                label=f"{name} stiffness axis",
            )
    ax_xy.set_xlabel("x (µm)")
    ax_xy.set_ylabel("y (µm)")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.set_title("pole trajectory in the x–y plane")
    ax_xy.legend(loc="best", fontsize=8)
    ax_t = fig.add_subplot(grid[0, 1])
    for k, name in enumerate("xyz"):
        ax_t.plot(ts * 1e3, X[:, k] * um, lw=0.8, label=name)
    ax_t.set_ylabel("displacement (µm)")
    ax_t.legend(loc="upper right", fontsize=8)
    ax_r = fig.add_subplot(grid[1, 1], sharex=ax_t)
    for k, name in enumerate(("ψ", "θ", "φ")):
        ax_r.plot(ts * 1e3, X[:, 3 + k] * um, lw=0.8, label=name)
    ax_r.set_ylabel("rotation (µrad)")
    ax_r.set_xlabel("t (ms)")
    ax_r.legend(loc="upper right", fontsize=8)
    if title:
        fig.suptitle(title)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)


def plot_sweep(path: str | os.PathLike, result, params, *, channels=(0, 1)) -> None:
    """Save a PNG of a fuzzy sweep: nested α-level envelopes of the chosen channels over
    time (µm / µrad) and the membership functions of the fuzzy parameters."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    alphas = np.asarray(result.alphas)
    ts = np.asarray(result.ts) * 1e3
    n_par = len(params)
    fig = plt.figure(figsize=(13, 3.2 * max(len(channels), 1) + 0.5), constrained_layout=True)
    grid = fig.add_gridspec(max(len(channels), n_par), 2, width_ratios=[2.6, 1.0])
    cmap = plt.get_cmap("viridis")
    rows = max(len(channels), n_par)
    span = rows // max(len(channels), 1)
    for i, ch in enumerate(channels):
        ax = fig.add_subplot(grid[i * span : (i + 1) * span, 0])
        name = result.channels[ch]
        unit = "µrad" if name in ("psi", "theta", "phi") else "µm"
        for j in np.argsort(alphas):  # widest (α = 0) first, nested inside
            colour = cmap(0.15 + 0.75 * alphas[j])
            lo, hi = result.lower[j, :, ch] * 1e6, result.upper[j, :, ch] * 1e6
            if np.allclose(lo, hi):
                ax.plot(ts, lo, color=colour, lw=1.0, label=f"α = {alphas[j]:g}")
            else:
                ax.fill_between(
                    ts, lo, hi, color=colour, alpha=0.85, lw=0, label=f"α = {alphas[j]:g}"
                )
        ax.set_ylabel(f"{name} ({unit})")
        ax.legend(loc="upper right", fontsize=8)
        if i == len(channels) - 1:
            ax.set_xlabel("t (ms)")
        if i == 0:
            ax.set_title("response envelopes per α-level")
    pspan = rows // max(n_par, 1)
    for k, p in enumerate(params):
        ax = fig.add_subplot(grid[k * pspan : (k + 1) * pspan, 1])
        n = p.number
        left, right = float(n.left), float(n.right)
        pad = 0.1 * (right - left)
        x = np.linspace(left - pad, right + pad, 400)
        ax.plot(x, np.asarray(n.membership(x)), color="black", lw=1.2)
        for a in alphas:
            lo, hi = (float(v) for v in p.alpha_cut(a))
            ax.hlines(a, lo, hi, color=cmap(0.15 + 0.75 * a), lw=3)
        ax.set_ylim(-0.05, 1.05)
        ax.set_ylabel("μ")
        ax.set_title(f"{p.label}", fontsize=9)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def plot_fit(path: str | os.PathLike, ts, channels, measured, fitted, *, title: str = "") -> None:
    """Save a PNG comparing a record with the identified model: measured and fitted
    channels (µm), the residuals, and the residuals' amplitude spectrum."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ts = np.asarray(ts)
    measured, fitted = np.asarray(measured), np.asarray(fitted)
    k = len(channels)
    fig, axes = plt.subplots(
        k,
        3,
        figsize=(14, 1.9 * k + 1),
        squeeze=False,
        constrained_layout=True,
        gridspec_kw={"width_ratios": [2.2, 2.2, 1.3]},
    )
    dt = float(ts[1] - ts[0])
    freqs = np.fft.rfftfreq(ts.size, dt)
    for i, name in enumerate(channels):
        scale = 1e6
        unit = "µrad" if name in ("psi", "theta", "phi") else "µm"
        ax = axes[i, 0]
        ax.plot(ts * 1e3, measured[:, i] * scale, ".", ms=1.5, color="grey", label="measured")
        ax.plot(ts * 1e3, fitted[:, i] * scale, lw=0.9, color="tab:blue", label="fitted")
        ax.set_ylabel(f"{name} ({unit})")
        res = (measured[:, i] - fitted[:, i]) * scale
        axes[i, 1].plot(ts * 1e3, res, lw=0.6, color="tab:red")
        axes[i, 1].set_ylabel(f"residual ({unit})")
        spec = np.abs(np.fft.rfft(res)) * 2 / ts.size
        axes[i, 2].semilogy(freqs, np.maximum(spec, 1e-12), lw=0.7, color="tab:red")
        axes[i, 2].set_ylabel("|R(f)|")
        if i == 0:
            ax.legend(loc="upper right", fontsize=7, markerscale=4)
            ax.set_title("measured and fitted")
            axes[i, 1].set_title("residual")
            axes[i, 2].set_title("residual spectrum")
    axes[-1, 0].set_xlabel("t (ms)")
    axes[-1, 1].set_xlabel("t (ms)")
    axes[-1, 2].set_xlabel("f (Hz)")
    if title:
        fig.suptitle(title)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def plot_profile(path: str | os.PathLike, profile) -> None:
    """The profile likelihood of one parameter: `Δχ²` against its value, the 95 % level
    and the interval it gives. Written atomically in the format of `path`'s extension."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ._io import save_figure
    from ._parameters import PARAMETERS

    name = profile.label.partition("@")[0]
    unit = PARAMETERS[name].unit if name in PARAMETERS else ""
    fig, ax = plt.subplots(figsize=(6, 4))
    d = np.where(np.isfinite(profile.delta_chi2), profile.delta_chi2, np.nan)
    ax.plot(profile.values, d, "o-", ms=3)
    ax.axhline(profile.threshold, color="tab:red", lw=0.8, label="95 % level")
    for v in profile.interval:
        if v is not None:
            ax.axvline(v, color="tab:red", ls="--", lw=0.8)
    lo, hi = (f"{v:.4g}" if v is not None else "open" for v in profile.interval)
    ax.set_xlabel(f"{profile.label} ({unit})")
    ax.set_ylabel("Δχ² (re-fitted)")
    if np.all(profile.values > 0) and profile.values.max() / profile.values.min() > 20:
        ax.set_xscale("log")
    ax.set_title(f"profile likelihood of {profile.label}: 95 % interval [{lo}, {hi}] {unit}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
