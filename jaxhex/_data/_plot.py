"""The figures of the command line (matplotlib, headless Agg backend).

Every figure is written by `save_figure`: the format is the one the file's extension
names (`.png`, `.pdf`, `.svg`), atomically. Every axis and title states its unit.
"""

from __future__ import annotations

import os

import numpy as np

from .._physics._parameters import parameter_unit
from ._io import save_figure

_ROTATIONS = ("psi", "theta", "phi")
_SYMBOLS = {"psi": "ψ", "theta": "θ", "phi": "φ"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_trajectory(path: str | os.PathLike, ts, X, *, title: str = "", axes=None) -> None:
    """Save a figure (format from `path`'s extension): the pole's path in the x–y plane
    and the six time histories.

    **Arguments:** `ts` (s), `X` (n, 6) in m and rad; `axes`: optional principal
    stiffness directions (3×3, columns) drawn as lines through the origin of the x–y
    plot. Written atomically.
    """
    plt = _pyplot()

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
    ax_xy.set_title("pole trajectory in the x–y plane (µm)")
    ax_xy.legend(loc="best", fontsize=8)
    ax_t = fig.add_subplot(grid[0, 1])
    for k, name in enumerate("xyz"):
        ax_t.plot(ts * 1e3, X[:, k] * um, lw=0.8, label=name)
    ax_t.set_ylabel("displacement (µm)")
    ax_t.set_title("pole displacement (µm) and platform rotation (µrad)")
    ax_t.legend(loc="upper right", fontsize=8)
    ax_r = fig.add_subplot(grid[1, 1], sharex=ax_t)
    for k, name in enumerate(("ψ", "θ", "φ")):
        ax_r.plot(ts * 1e3, X[:, 3 + k] * um, lw=0.8, label=name)
    ax_r.set_ylabel("rotation (µrad)")
    ax_r.set_xlabel("t (ms)")
    ax_r.legend(loc="upper right", fontsize=8)
    if title:
        fig.suptitle(title)
    save_figure(fig, path, dpi=120)


def plot_sweep(path: str | os.PathLike, result, params, *, channels=(0, 1)) -> None:
    """Save a figure of a fuzzy sweep (format from `path`'s extension): nested α-level
    envelopes of the chosen channels over time (µm / µrad) and the membership functions
    of the fuzzy parameters (in their units)."""
    plt = _pyplot()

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
        unit = "µrad" if name in _ROTATIONS else "µm"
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
            ax.set_title("response envelopes per α-level (µm, µrad)")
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
        ax.set_ylabel("membership μ (1)")
        unit = parameter_unit(p.label)
        ax.set_xlabel(f"{p.label} ({unit})" if unit else p.label)
        ax.set_title(f"fuzzy {p.label}: α-cuts", fontsize=9)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4))
    save_figure(fig, path, dpi=110)


def plot_fit(path: str | os.PathLike, ts, channels, measured, fitted, *, title: str = "") -> None:
    """Save a figure (format from `path`'s extension) comparing a record with the
    identified model: measured and fitted channels (µm, µrad), the residuals, and the
    residuals' one-sided amplitude spectrum (µm, µrad) over frequency (Hz)."""
    plt = _pyplot()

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
        unit = "µrad" if name in _ROTATIONS else "µm"
        ax = axes[i, 0]
        ax.plot(ts * 1e3, measured[:, i] * scale, ".", ms=1.5, color="grey", label="measured")
        ax.plot(ts * 1e3, fitted[:, i] * scale, lw=0.9, color="tab:blue", label="fitted")
        ax.set_ylabel(f"{name} ({unit})")
        res = (measured[:, i] - fitted[:, i]) * scale
        axes[i, 1].plot(ts * 1e3, res, lw=0.6, color="tab:red")
        axes[i, 1].set_ylabel(f"residual ({unit})")
        spec = np.abs(np.fft.rfft(res)) * 2 / ts.size
        axes[i, 2].semilogy(freqs, np.maximum(spec, 1e-12), lw=0.7, color="tab:red")
        axes[i, 2].set_ylabel(f"|R(f)| ({unit})")
        if i == 0:
            ax.legend(loc="upper right", fontsize=7, markerscale=4)
            ax.set_title("measured and fitted (µm)")
            axes[i, 1].set_title("residual = measured − fitted (µm)")
            axes[i, 2].set_title("residual amplitude spectrum (µm)")
    axes[-1, 0].set_xlabel("t (ms)")
    axes[-1, 1].set_xlabel("t (ms)")
    axes[-1, 2].set_xlabel("f (Hz)")
    if title:
        fig.suptitle(title)
    save_figure(fig, path, dpi=100)


def plot_modes(path: str | os.PathLike, modes, *, max_modes: int = 18, title: str = "") -> None:
    """Save a figure of a `Modes` (format from `path`'s extension): natural frequency
    (Hz) against damping ratio (%) of each mode, coloured by the platform's share of its
    kinetic energy (%), and, for the six modes with the largest platform share, how
    their kinetic energy divides over the platform coordinates (%)."""
    plt = _pyplot()

    f = np.asarray(modes.frequency)[:max_modes]
    zeta = 100 * np.asarray(modes.damping_ratio)[:max_modes]
    share = 100 * np.asarray(modes.platform_share)[:max_modes]
    fig, (ax_f, ax_s) = plt.subplots(
        1, 2, figsize=(13, 4.8), constrained_layout=True, gridspec_kw={"width_ratios": [1, 1.3]}
    )
    points = ax_f.scatter(f, zeta, c=share, cmap="viridis", vmin=0, vmax=100, s=36)
    # One label per cluster of (nearly) coincident modes, e.g. "1, 2".
    done = np.zeros(len(f), dtype=bool)
    for j in range(len(f)):
        if done[j]:
            continue
        near = np.flatnonzero(
            ~done & (np.abs(f - f[j]) <= 0.02 * f[j]) & (np.abs(zeta - zeta[j]) <= 0.3)
        )
        done[near] = True
        label = ", ".join(str(i + 1) for i in near)
        ax_f.annotate(label, (f[j], zeta[j]), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax_f.set_xscale("log")
    ticks = [m * 10**e for e in range(-1, 6) for m in (1, 2, 5)]
    lo, hi = f.min() / 1.2, f.max() * 1.2
    ax_f.set_xlim(lo, hi)
    ax_f.set_xticks([t for t in ticks if lo <= t <= hi], [f"{t:g}" for t in ticks if lo <= t <= hi])
    ax_f.set_xticks([], minor=True)
    ax_f.set_xlabel("natural frequency f_n (Hz)")
    ax_f.set_ylabel("damping ratio ζ (%)")
    ax_f.set_title(f"modes 1–{len(f)}: f_n (Hz) and ζ (%)")
    fig.colorbar(points, ax=ax_f, label="platform share of kinetic energy (%)")

    energy = np.asarray(modes.energy)
    platform = np.argsort(-np.asarray(modes.platform_share))[:6]
    platform = np.sort(platform)
    width = 0.8 / max(len(platform), 1)
    coords = [_SYMBOLS.get(c, c) for c in modes.labels[:6]]
    for k, j in enumerate(platform):
        parts = 100 * energy[:6, j] / max(energy[:, j].sum(), 1e-300)
        ax_s.bar(
            np.arange(6) + (k - (len(platform) - 1) / 2) * width,
            parts,
            width,
            label=f"mode {j + 1}: {float(modes.frequency[j]):.1f} Hz",
        )
    ax_s.set_xticks(np.arange(6), coords)
    ax_s.set_xlabel("platform coordinate")
    ax_s.set_ylabel("share of the mode's kinetic energy (%)")
    ax_s.set_title("platform modes: kinetic energy by coordinate (%)")
    ax_s.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    if title:
        fig.suptitle(title)
    save_figure(fig, path, dpi=110)


def plot_profile(path: str | os.PathLike, profile) -> None:
    """The profile likelihood of one parameter: `Δχ²` against its value, the 95 % level
    and the interval it gives. Written atomically in the format of `path`'s extension."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .._physics._parameters import PARAMETERS
    from ._io import save_figure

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
