"""The figures: every `plot_*` builds a `matplotlib.figure.Figure` with the object API
and returns it. None touches pyplot's state or the backend (a notebook's inline backend
stays as it was); a figure is saved only when a `path` is given, atomically, in the
format its extension names (`.png`, `.pdf`, `.svg`). Figures of one panel draw into a
given `ax`; the others fill a given `fig`. Every axis and title states its unit.
"""

from __future__ import annotations

import os

import numpy as np

from .._physics._parameters import parameter_unit
from ._io import save_figure

_ROTATIONS = ("psi", "theta", "phi")
_SYMBOLS = {"psi": "ψ", "theta": "θ", "phi": "φ"}


def _figure(fig, figsize):
    """`fig`, or a new object-API figure (no pyplot: it is not registered anywhere, so
    it neither shows up in a notebook twice nor needs closing)."""
    if fig is not None:
        return fig
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


def _axes(ax, figsize):
    """`ax`, or the one axes of a new figure."""
    if ax is not None:
        return ax
    return _figure(None, figsize).add_subplot()


def _finish(fig, path, dpi):
    if path is not None:
        save_figure(fig, path, dpi=dpi, close=False)
    return fig


def _unit(name: str) -> str:
    return "µrad" if name in _ROTATIONS else "µm"


def plot_trajectory(
    ts, X, *, title: str = "", axes=None, fig=None, path: str | os.PathLike | None = None
):
    """A trajectory's figure: the pole's path in the x–y plane and the six time histories.

    **Arguments:** `ts` (s), `X` (n, 6) in m and rad; `axes`: optional principal
    stiffness directions (3×3, columns) drawn as lines through the origin of the x–y
    plot; `fig`: a figure to draw into (default: a new one); `path`: if given, the
    figure is also saved there (format from the extension), atomically.

    **Returns:** the `matplotlib.figure.Figure`.
    """
    ts = np.asarray(ts)
    X = np.asarray(X)
    fig = _figure(fig, (12, 6))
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
    return _finish(fig, path, 120)


def plot_sweep(result, params, *, channels=(0, 1), fig=None, path=None):
    """A fuzzy sweep's figure: nested α-level envelopes of the chosen channels over time
    (µm / µrad) and the membership functions of the fuzzy parameters (in their units).

    **Arguments:** `result`: a `SweepResult`; `params`: its `FuzzyParameter`s;
    `channels`: indices into `result.channels`; `fig`: a figure to draw into (default:
    a new one); `path`: if given, also saved there, atomically.

    **Returns:** the `matplotlib.figure.Figure`.
    """
    from matplotlib import colormaps

    alphas = np.asarray(result.alphas)
    ts = np.asarray(result.ts) * 1e3
    n_par = len(params)
    fig = _figure(fig, (13, 3.2 * max(len(channels), 1) + 0.5))
    grid = fig.add_gridspec(max(len(channels), n_par), 2, width_ratios=[2.6, 1.0])
    cmap = colormaps["viridis"]
    rows = max(len(channels), n_par)
    span = rows // max(len(channels), 1)
    for i, ch in enumerate(channels):
        ax = fig.add_subplot(grid[i * span : (i + 1) * span, 0])
        name = result.channels[ch]
        for j in np.argsort(alphas):  # widest (α = 0) first, nested inside
            colour = cmap(0.15 + 0.75 * alphas[j])
            lo, hi = result.lower[j, :, ch] * 1e6, result.upper[j, :, ch] * 1e6
            if np.allclose(lo, hi):
                ax.plot(ts, lo, color=colour, lw=1.0, label=f"α = {alphas[j]:g}")
            else:
                ax.fill_between(
                    ts, lo, hi, color=colour, alpha=0.85, lw=0, label=f"α = {alphas[j]:g}"
                )
        ax.set_ylabel(f"{name} ({_unit(name)})")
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
    return _finish(fig, path, 110)


def residual_spectrum(ts, residual) -> tuple[np.ndarray, np.ndarray]:
    """Welch's estimate of a residual's one-sided amplitude spectral density.

    **Arguments:** `ts` (s, uniform), `residual` `(n,)` in its unit.

    **Returns:** `(f, asd)`: frequencies (Hz) and the amplitude spectral density (unit
    per √Hz), from `scipy.signal.welch` with Hann windows of up to 256 samples, half
    overlapping (averaging the segments is what makes white noise a flat line, where a
    raw periodogram scatters by 100 % at every frequency). White noise of standard
    deviation σ lies at `σ·√(2·dt)`.
    """
    from scipy.signal import welch

    ts = np.asarray(ts, dtype=float)
    residual = np.asarray(residual, dtype=float)
    dt = float((ts[-1] - ts[0]) / (ts.size - 1))
    f, psd = welch(residual, fs=1.0 / dt, nperseg=min(residual.size, 256))
    return f, np.sqrt(psd)


def plot_spectrum(ts, residual, *, sigma=None, name: str = "x", ax=None, path=None):
    """One residual's Welch amplitude spectral density (µm/√Hz or µrad/√Hz, see
    `residual_spectrum`) over frequency (Hz), with the noise floor `σ·√(2·dt)` of white
    noise when the noise σ (m or rad) is given.

    **Arguments:** `ts` (s), `residual` `(n,)` (m or rad); `name`: the channel (its unit
    follows); `ax`: axes to draw into (default: a new figure); `path`: if given, the
    figure is also saved there, atomically.

    **Returns:** the `matplotlib.figure.Figure` holding the axes.
    """
    ax = _axes(ax, (6, 4))
    _draw_spectrum(ax, ts, residual, sigma, name)
    ax.set_xlabel("f (Hz)")
    return _finish(ax.figure, path, 110)


def _draw_spectrum(ax, ts, residual, sigma, name):
    unit = _unit(name)
    f, asd = residual_spectrum(ts, np.asarray(residual) * 1e6)
    ax.semilogy(f[1:], np.maximum(asd[1:], 1e-300), lw=0.8, color="tab:red", label="Welch")
    if sigma is not None:
        dt = float((ts[-1] - ts[0]) / (len(ts) - 1))
        floor = float(sigma) * 1e6 * np.sqrt(2 * dt)
        ax.axhline(floor, color="black", ls="--", lw=0.8, label="noise floor σ√(2·dt)")
    ax.set_ylabel(f"ASD ({unit}/√Hz)")


def plot_fit(ts, channels, measured, fitted, *, sigma=None, title: str = "", fig=None, path=None):
    """A fit's figure, one row per channel: measured and fitted (µm, µrad); the residual
    with a ±σ band of the noise (so residuals that are noise stay inside it about 68 %
    of the time); the residual's Welch amplitude spectral density with the white-noise
    floor (`plot_spectrum`).

    **Arguments:** `ts` (s), `channels` (names), `measured` and `fitted` `(n, k)` (m,
    rad); `sigma`: the noise σ of each channel `(k,)` (m, rad), e.g. a record's
    `observation().sigma` — without it there is no band and no floor; `fig`: a figure
    to draw into; `path`: if given, also saved there, atomically.

    **Returns:** the `matplotlib.figure.Figure`.
    """
    ts = np.asarray(ts)
    measured, fitted = np.asarray(measured), np.asarray(fitted)
    k = len(channels)
    sig = [None] * k if sigma is None else [float(s) for s in np.broadcast_to(sigma, (k,))]
    fig = _figure(fig, (14, 1.9 * k + 1))
    axes = fig.subplots(k, 3, squeeze=False, gridspec_kw={"width_ratios": [2.2, 2.2, 1.3]})
    t_ms = ts * 1e3
    for i, name in enumerate(channels):
        unit = _unit(name)
        ax = axes[i, 0]
        ax.plot(t_ms, measured[:, i] * 1e6, ".", ms=1.5, color="grey", label="measured")
        ax.plot(t_ms, fitted[:, i] * 1e6, lw=0.9, color="tab:blue", label="fitted")
        ax.set_ylabel(f"{name} ({unit})")
        res = measured[:, i] - fitted[:, i]
        if sig[i] is not None:
            band = sig[i] * 1e6
            axes[i, 1].fill_between(
                t_ms, -band, band, color="tab:grey", alpha=0.3, lw=0, label="±σ noise"
            )
        axes[i, 1].plot(t_ms, res * 1e6, lw=0.6, color="tab:red")
        axes[i, 1].set_ylabel(f"residual ({unit})")
        _draw_spectrum(axes[i, 2], ts, res, sig[i], name)
        if i == 0:
            ax.legend(loc="upper right", fontsize=7, markerscale=4)
            ax.set_title("measured and fitted (µm)")
            axes[i, 1].set_title("residual = measured − fitted (µm)")
            axes[i, 2].set_title("residual spectral density (Welch)")
            if sig[i] is not None:
                axes[i, 1].legend(loc="upper right", fontsize=7)
                axes[i, 2].legend(loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("t (ms)")
    axes[-1, 1].set_xlabel("t (ms)")
    axes[-1, 2].set_xlabel("f (Hz)")
    if title:
        fig.suptitle(title)
    return _finish(fig, path, 100)


def plot_modes(modes, *, max_modes: int = 18, title: str = "", fig=None, path=None):
    """A `Modes`' figure: natural frequency (Hz) against damping ratio (%) of each mode,
    coloured by the platform's share of its kinetic energy (%), and, for the six modes
    with the largest platform share, how their kinetic energy divides over the platform
    coordinates (%). `fig`: a figure to draw into; `path`: if given, also saved there,
    atomically.

    **Returns:** the `matplotlib.figure.Figure`.
    """
    f = np.asarray(modes.frequency)[:max_modes]
    zeta = 100 * np.asarray(modes.damping_ratio)[:max_modes]
    share = 100 * np.asarray(modes.platform_share)[:max_modes]
    fig = _figure(fig, (13, 4.8))
    ax_f, ax_s = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.3]})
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
    platform = np.sort(np.argsort(-np.asarray(modes.platform_share))[:6])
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
    return _finish(fig, path, 110)


def plot_profile(profile, *, ax=None, path=None):
    """A `Profile`'s figure: `Δχ²` against the parameter's value, the 95 % level and the
    interval it gives. `ax`: axes to draw into (default: a new figure); `path`: if
    given, also saved there, atomically.

    **Returns:** the `matplotlib.figure.Figure` holding the axes.
    """
    from .._physics._parameters import PARAMETERS

    name = profile.label.partition("@")[0]
    unit = PARAMETERS[name].unit if name in PARAMETERS else ""
    ax = _axes(ax, (6, 4))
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
    return _finish(ax.figure, path, 120)
