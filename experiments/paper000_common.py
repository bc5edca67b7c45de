"""Shared measurements for the paper 000 studies (Figs. 10–11, the fuzzy effect).

Definitions used by `paper000_impulse.py`, `paper000_packets.py`, `paper000_fuzzy.py`:

- **Principal stiffness axes in x–y**: eigenvectors of the in-plane stiffness a static
  horizontal force at the pole meets, the 6×6 `K = αᵀ diag(k) α` (k: rod in series with
  hinge) condensed onto (x, y) with z and the three rotations free. The locked block
  `K[:2, :2]` and the x–y parts of the two lowest platform modes are reported beside it.
- **Bounding ellipse**: the minimum-area ellipse enclosing the x–y trajectory
  (Khachiyan's algorithm); the covariance ellipse (principal axes of the positions) is
  reported beside it.
- **Peak velocity along an axis**: `max_t |v(t)·e|`, `v` the pole velocity from the
  simulated state (exact, no differencing).
- **Loop frequency**: the frequency of the strongest rotating component of
  `x + i y` (Hann window, zero-padded FFT): each loop of the spiral is one period of it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

import jaxhex
from jaxhex import atomic_path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "experiments" / "out" / "paper000"


def line_angle(u, v) -> float:
    """Angle (deg, 0…90) between the undirected lines along 2-vectors `u` and `v`."""
    u, v = np.asarray(u, float), np.asarray(v, float)
    c = abs(float(u @ v)) / (np.linalg.norm(u) * np.linalg.norm(v))
    return math.degrees(math.acos(min(c, 1.0)))


def direction_deg(v) -> float:
    """Direction (deg, in (−90, 90]) of the undirected line along the 2-vector `v`."""
    a = math.degrees(math.atan2(float(v[1]), float(v[0])))
    return a - 180.0 if a > 90.0 else (a + 180.0 if a <= -90.0 else a)


def inplane_stiffness(model) -> dict:
    """Principal stiffness axes of the platform in the x–y plane (see module docstring).

    Returns soft/stiff stiffness (N/m) and unit 2-vectors for the condensed in-plane
    stiffness, the same for the locked block `K[:2, :2]`, and the condensed 3-D axes of
    `jaxhex.principal_stiffness_axes` for reference.
    """
    k = np.asarray(jaxhex.stiffness_matrix(model.geometry, model.series_stiffness()))
    keep, rest = [0, 1], [2, 3, 4, 5]
    cond = k[np.ix_(keep, keep)] - k[np.ix_(keep, rest)] @ np.linalg.solve(
        k[np.ix_(rest, rest)], k[np.ix_(rest, keep)]
    )
    w, u = np.linalg.eigh(0.5 * (cond + cond.T))
    wl, ul = np.linalg.eigh(k[:2, :2])
    w3, u3 = (
        np.asarray(a)
        for a in jaxhex.principal_stiffness_axes(model.geometry, model.series_stiffness())
    )
    return {
        "soft": u[:, 0],
        "stiff": u[:, 1],
        "k_soft": float(w[0]),
        "k_stiff": float(w[1]),
        "soft_locked": ul[:, 0],
        "k_soft_locked": float(wl[0]),
        "k_stiff_locked": float(wl[1]),
        "principal_3d_eigenvalues": w3,
        "principal_3d_axes": u3,
    }


def linear_modes(model) -> list[dict]:
    """Modes of the linearised model (`assemble_linear`), ascending frequency.

    Each: `f` (Hz), `zeta`, `platform_share` (share of the mode's kinetic energy in the
    platform), `xy` (unit in-plane direction of the platform translation), `xy_share`
    (share of the platform translation in x–y).
    """
    ls = jaxhex.assemble_linear(model)
    mass = np.asarray(ls.M)
    lam, vec = np.linalg.eig(np.asarray(ls.state_matrix()))
    n = mass.shape[0]
    out = []
    for i in np.argsort(np.abs(lam.imag)):
        if lam[i].imag <= 0:
            continue
        phi = vec[:n, i]
        phi = np.real(phi * np.exp(-1j * np.angle(phi[np.argmax(np.abs(phi))])))
        total = phi @ mass @ phi
        plat = phi[:6] @ mass[:6, :6] @ phi[:6]
        trans = phi[:3]
        xy = trans[:2] / max(np.linalg.norm(trans[:2]), 1e-300)
        out.append(
            {
                "f": float(abs(lam[i]) * math.sqrt(1 - (lam[i].real / abs(lam[i])) ** 2))
                / (2 * math.pi),
                "zeta": float(-lam[i].real / abs(lam[i])),
                "platform_share": float(plat / total),
                "xy": xy,
                "xy_share": float(np.sum(trans[:2] ** 2) / max(np.sum(trans**2), 1e-300)),
            }
        )
    return out


def lateral_modes(modes: list[dict]) -> list[dict]:
    """The two lowest platform-dominated modes whose translation lies mainly in x–y."""
    lat = [m for m in modes if m["platform_share"] > 0.5 and m["xy_share"] > 0.5]
    return lat[:2]


def rod_first_frequency(model) -> dict:
    """The rods' first modal frequency: fixed–fixed `p_1/2π = (1/2)√(C/m_r)` (Hz, paper
    000 eq. 2) per rod, and the lowest rod-dominated mode of the coupled linear model."""
    p = np.asarray(model.rod_frequencies())
    modes = linear_modes(model)
    rod_modes = [m for m in modes if m["platform_share"] < 0.5]
    return {
        "fixed_fixed_hz": (p[:, 0] / (2 * math.pi)).tolist(),
        "coupled_lowest_rod_mode_hz": rod_modes[0]["f"] if rod_modes else float("nan"),
    }


def covariance_ellipse(xy) -> dict:
    """Principal axes of the positions: semi-axes `2σ` (m), major direction, ratio."""
    xy = np.asarray(xy, float)
    w, u = np.linalg.eigh(np.cov(xy.T, bias=True))
    return {
        "semi_axes": (2 * np.sqrt(w[::-1])).tolist(),
        "major": u[:, 1],
        "ratio": float(math.sqrt(w[1] / w[0])),
    }


def enclosing_ellipse(xy, tol: float = 1e-3, max_iter: int = 100_000) -> dict:
    """Minimum-area ellipse enclosing the points (Khachiyan's barycentric iteration).

    Returns `centre` (m), `semi_axes` (major, minor; m), `major` (unit 2-vector),
    `ratio` (major/minor) and `shape` `A` with `(p − c)ᵀ A (p − c) ≤ 1`.
    """
    raw = np.asarray(xy, float)
    # The ellipse is affine-equivariant and touches only hull points: iterate on the
    # hull of the scaled points (fast and well conditioned), then scale back.
    origin, scale = raw.mean(axis=0), float(np.max(np.abs(raw - raw.mean(axis=0))))
    p = convex_hull((raw - origin) / scale)
    n, d = p.shape
    q = np.vstack([p.T, np.ones(n)])
    u = np.full(n, 1.0 / n)
    for _ in range(max_iter):
        x = (q * u) @ q.T
        g = np.einsum("ij,ij->j", q, np.linalg.inv(x) @ q)
        j = int(np.argmax(g))
        if g[j] <= (d + 1.0) * (1.0 + tol):  # optimality: max_j g_j = d + 1
            break
        step = (g[j] - d - 1.0) / ((d + 1.0) * (g[j] - 1.0))
        u = (1.0 - step) * u
        u[j] += step
    c = p.T @ u
    a = np.linalg.inv((p.T * u) @ p - np.outer(c, c)) / d
    # Scale so that every point is inside (the iteration stops within `tol`).
    r = np.einsum("ni,ij,nj->n", p - c, a, p - c)
    a = a / max(float(r.max()), 1.0)
    w, v = np.linalg.eigh(a)
    semi = scale / np.sqrt(w)
    return {
        "centre": origin + scale * c,
        "semi_axes": [float(semi[0]), float(semi[1])],
        "major": v[:, 0],
        "ratio": float(semi[0] / semi[1]),
        "shape": a / scale**2,
    }


def convex_hull(points) -> np.ndarray:
    """Vertices (m, 2) of the convex hull of 2-D points (Andrew's monotone chain)."""
    p = np.unique(np.asarray(points, float), axis=0)
    if p.shape[0] < 3:
        return p

    def half(rows):
        chain = []
        for r in rows:
            while len(chain) >= 2:
                (ax, ay), (bx, by) = chain[-2], chain[-1]
                if (bx - ax) * (r[1] - ay) - (by - ay) * (r[0] - ax) > 0:
                    break
                chain.pop()
            chain.append(r)
        return chain[:-1]

    rows = [tuple(r) for r in p]  # np.unique sorts by x, then y
    return np.array(half(rows) + half(rows[::-1]))


def ellipse_points(centre, semi_axes, major, n: int = 200) -> np.ndarray:
    """Points (n, 2) on an ellipse given by centre, (major, minor) semi-axes and the
    major direction."""
    t = np.linspace(0, 2 * np.pi, n)
    e1 = np.asarray(major, float) / np.linalg.norm(major)
    e2 = np.array([-e1[1], e1[0]])
    return (
        np.asarray(centre)[None]
        + semi_axes[0] * np.cos(t)[:, None] * e1
        + semi_axes[1] * np.sin(t)[:, None] * e2
    )


def peak_along(v, axis) -> float:
    """`max_t |v(t)·e|` (m/s) for a unit axis `e`."""
    e = np.asarray(axis, float) / np.linalg.norm(axis)
    return float(np.max(np.abs(np.asarray(v)[:, :2] @ e)))


def loop_frequency(ts, xy, pad: int = 8) -> dict:
    """Strongest rotating component of `x + i y` (see module docstring).

    Returns `f` (Hz, > 0), `sense` (+1 counter-clockwise, −1 clockwise) and the
    resolution of the record `1/T` (Hz).
    """
    ts = np.asarray(ts, float)
    z = np.asarray(xy)[:, 0] + 1j * np.asarray(xy)[:, 1]
    z = z - z.mean()
    n = z.size
    spec = np.abs(np.fft.fft(z * np.hanning(n), pad * n))
    f = np.fft.fftfreq(pad * n, ts[1] - ts[0])
    i = int(np.argmax(spec))
    return {
        "f": float(abs(f[i])),
        "sense": int(np.sign(f[i])),
        "resolution": 1.0 / (ts[-1] - ts[0]),
    }


def band_peak(ts, xy, f_lo, f_hi, pad: int = 8) -> dict:
    """The strongest rotating component of `x + i y` with `f_lo < |f| < f_hi` (Hz) and
    its amplitude relative to the strongest component overall."""
    ts = np.asarray(ts, float)
    z = np.asarray(xy)[:, 0] + 1j * np.asarray(xy)[:, 1]
    z = z - z.mean()
    n = z.size
    spec = np.abs(np.fft.fft(z * np.hanning(n), pad * n))
    f = np.fft.fftfreq(pad * n, ts[1] - ts[0])
    band = (np.abs(f) > f_lo) & (np.abs(f) < f_hi)
    i = int(np.argmax(np.where(band, spec, -1.0)))
    return {"f": float(abs(f[i])), "relative_amplitude": float(spec[i] / spec.max())}


def to_jsonable(obj):
    """Arrays → lists, numpy scalars → floats, recursively; raise on non-finite floats."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        if not math.isfinite(float(obj)):
            raise ValueError(f"refusing to write a non-finite number to JSON: {obj}")
        return float(obj)
    return obj


def write_json(path, data) -> Path:
    """Write `data` as indented JSON, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(to_jsonable(data), indent=1) + "\n")
    return Path(path)


def matplotlib_pyplot():
    """`matplotlib.pyplot` on the headless Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path, dpi: int = 100) -> Path:
    """Save a figure as PNG atomically and close it."""
    plt = matplotlib_pyplot()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
    return Path(path)


def crossing_frequencies(ts, s, t_start: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Instantaneous frequency of a signal from its zero crossings after `t_start`.

    Crossings are located by linear interpolation; each pair of consecutive crossings is
    half a period. Returns `(t_mid (s), f (Hz))`, one entry per half period.
    """
    ts, s = np.asarray(ts, float), np.asarray(s, float)
    keep = ts >= t_start
    ts, s = ts[keep], s[keep]
    i = np.nonzero(np.signbit(s[:-1]) != np.signbit(s[1:]))[0]
    tc = ts[i] - s[i] * (ts[i + 1] - ts[i]) / (s[i + 1] - s[i])
    return 0.5 * (tc[1:] + tc[:-1]), 0.5 / np.diff(tc)


def spiral_measures(ts, xy, centre, period, *, open_ratio: float = 0.2, active=0.1) -> dict:
    """Is a planar path a fading spiral? Measures per loop, in windows of one `period`.

    The path `xy` (n, 2) is cut into consecutive windows of length `period` (s) from
    `ts[0]`. In each window: the peak radius `r_w = max |xy − centre|` and the
    *openness* `ρ_w` = minor/major axis ratio of the window's covariance ellipse (about
    the window's mean): 0 for motion along a line, 1 for a circle, b/a for an elliptic
    orbit a × b. Windows with `r_w ≥ active · max r_w` are the *active* ones (the part
    of the record in which the path has not yet faded into the noise floor).

    Returns `open_loops` (active windows with `ρ_w ≥ open_ratio`), `flat_windows`
    (active windows below it), `median_openness` (over active windows), the total
    turning of the radius vector `turns_absolute = Σ|Δangle|/2π` and `turns_net`
    (signed; counter-clockwise positive), the envelope decay time `tau_s` (least squares
    of `log r_w` over active windows; `None` if it does not decay), `final_over_peak`
    (`r` of the last window over the largest) and the per-window arrays. The path is
    called a fading spiral when `median_openness ≥ open_ratio`, it decays (`tau_s` not
    `None`) and `final_over_peak < active`.
    """
    ts, p = np.asarray(ts, float), np.asarray(xy, float) - np.asarray(centre, float)[None]
    edges = np.arange(ts[0], ts[-1] - 0.5 * period + 1e-15, period)
    rad, rho, mid = [], [], []
    for a in edges:
        s = (ts >= a) & (ts < a + period)
        if np.count_nonzero(s) < 4:
            continue
        w = np.linalg.eigvalsh(np.cov(p[s].T, bias=True))
        rho.append(float(np.sqrt(max(w[0], 0.0) / w[1])) if w[1] > 0 else 0.0)
        rad.append(float(np.max(np.linalg.norm(p[s], axis=1))))
        mid.append(a + 0.5 * period)
    rad, rho, mid = np.array(rad), np.array(rho), np.array(mid)
    on = rad >= active * rad.max()
    angle = np.unwrap(np.arctan2(p[:, 1], p[:, 0]))
    tau = None
    if np.count_nonzero(on) >= 3:
        slope = np.polyfit(mid[on], np.log(rad[on]), 1)[0]
        tau = float(-1.0 / slope) if slope < 0 else None
    median = float(np.median(rho[on]))
    return {
        "window_s": float(period),
        "open_ratio": open_ratio,
        "open_loops": int(np.count_nonzero(on & (rho >= open_ratio))),
        "flat_windows": int(np.count_nonzero(on & (rho < open_ratio))),
        "active_windows": int(np.count_nonzero(on)),
        "median_openness": median,
        "turns_absolute": float(np.sum(np.abs(np.diff(angle))) / (2 * np.pi)),
        "turns_net": float((angle[-1] - angle[0]) / (2 * np.pi)),
        "tau_s": tau,
        "final_over_peak": float(rad[-1] / rad.max()),
        "fading_spiral": bool(
            median >= open_ratio and tau is not None and rad[-1] / rad.max() < active
        ),
        "t_s": mid,
        "openness": rho,
        "peak_radius_m": rad,
    }


def covariance_ellipsoid(points) -> dict:
    """Principal semi-axes (2σ, m, descending) and axis ratios of a 3-D point cloud."""
    w = np.linalg.eigvalsh(np.cov(np.asarray(points, float).T, bias=True))[::-1]
    semi = 2 * np.sqrt(np.maximum(w, 0.0))
    return {
        "semi_axes_m": semi.tolist(),
        "middle_over_major": float(semi[1] / semi[0]),
        "minor_over_major": float(semi[2] / semi[0]),
    }
