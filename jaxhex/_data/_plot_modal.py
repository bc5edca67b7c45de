"""The stabilization diagram of a modal identification (matplotlib's object API: a
`Figure` of its own, no pyplot state, no backend switch)."""

from __future__ import annotations

import os

import numpy as np

from ._io import save_figure


def plot_stabilization(modes, path: str | os.PathLike | None = None, ax=None):
    """The stabilization diagram of a `MeasuredModes` (`jaxhex.modal_identify`): every
    pole of every model order scanned, frequency (Hz) against model order, stable poles
    (frequency, damping and MAC within the tolerances of the previous order) filled,
    the others as small open marks; the identified modes as vertical lines labelled
    with `f_n` (Hz) and `ζ` (%).

    **Arguments:** `modes`: a `MeasuredModes`; `path`: where to save it (format from the
    extension: `.png`, `.pdf`, `.svg`; written atomically), or None to only return it;
    `ax`: a matplotlib `Axes` to draw in (its figure is returned), default a new figure.

    **Returns:** the `matplotlib.figure.Figure`.
    """
    from matplotlib.figure import Figure

    if ax is None:
        fig = Figure(figsize=(10, 5.5), constrained_layout=True)
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    f, order = np.asarray(modes.pole_frequency), np.asarray(modes.pole_order)
    stable = np.asarray(modes.pole_stable, dtype=bool)
    ax.scatter(f[~stable], order[~stable], s=8, marker="o", facecolors="none",
               edgecolors="0.6", linewidths=0.6, label="pole")  # fmt: skip
    ax.scatter(f[stable], order[stable], s=14, marker="o", color="C0",
               label="stable pole (f, ζ, MAC)")  # fmt: skip
    top = int(np.max(modes.orders)) if len(modes.orders) else 1
    for j, (fn, zeta) in enumerate(zip(modes.frequency, modes.damping_ratio)):
        ax.axvline(fn, color="C3", lw=0.8, alpha=0.7, label="mode" if j == 0 else None)
        ax.annotate(f"{fn:.2f} Hz, ζ {100 * zeta:.2f} %", (fn, top), xytext=(1, 4),
                    textcoords="offset points", fontsize=7, rotation=90, va="bottom",
                    color="C3")  # fmt: skip
    ax.set_xscale("log")
    lo = max(float(np.min(f)) / 1.3, 1e-3) if f.size else 1.0
    hi = float(modes.nyquist)
    ax.set_xlim(lo, hi)
    ticks = [m * 10**e for e in range(-3, 7) for m in (1, 2, 5) if lo <= m * 10**e <= hi]
    ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
    ax.set_xticks([], minor=True)
    ax.set_ylim(0, top * 1.4 + 2)
    ax.set_xlabel("natural frequency f_n (Hz)")
    ax.set_ylabel("model order (state dimension)")
    tol = modes.tolerances
    ax.set_title(
        f"{os.path.basename(str(modes.source)) or 'record'}: {modes.method} stabilization "
        f"diagram (Δf ≤ {100 * tol['frequency']:g} %, Δζ ≤ {100 * tol['damping']:g} %, "
        f"MAC ≥ {tol['mac']:g}; free decay from t = {1e3 * modes.t_start:.3g} ms)",
        fontsize=9,
    )
    ax.legend(fontsize=8, loc="lower right")
    if path is not None:
        save_figure(fig, path, dpi=120, close=False)
    return fig
