"""Fuzzy sets: membership functions, triangular fuzzy numbers, α-cuts and centroids,
the amplitude rule of the rod stiffness, and the fit of a triangular membership
function to a histogram of values (paper 000 Fig. 7).

All functions are pure `jax.numpy`: they broadcast over their arguments and work under
`jit`, `vmap` and `grad`. Shapes that are degenerate on one side (`left == peak`, a
vertical edge) are allowed and give finite values and gradients.

References: paper 000, Fig. 7 and eq. 3–4 (membership functions `μ_m`, `μ_a`).
"""

from __future__ import annotations

import math
from typing import Self

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from .._base._errors import FitError


def _rise(x: Float[Array, "..."], a: ArrayLike, b: ArrayLike) -> Float[Array, "..."]:
    # (x − a)/(b − a), unclipped. A vertical edge (a == b) is a step that is 1 from b on;
    # the inner `where` keeps the unused branch free of 0/0 for the gradient.
    width = b - a
    safe = jnp.where(width > 0, width, 1.0)
    return jnp.where(width > 0, (x - a) / safe, jnp.where(x >= b, 1.0, 0.0))


def _fall(x: Float[Array, "..."], c: ArrayLike, d: ArrayLike) -> Float[Array, "..."]:
    # (d − x)/(d − c), unclipped; a vertical edge (c == d) is 1 up to and including c.
    width = d - c
    safe = jnp.where(width > 0, width, 1.0)
    return jnp.where(width > 0, (d - x) / safe, jnp.where(x <= c, 1.0, 0.0))


def triangular(
    x: ArrayLike, left: ArrayLike, peak: ArrayLike, right: ArrayLike
) -> Float[Array, "..."]:
    """Triangular membership `tri(left, peak, right)` evaluated at `x` (in [0, 1]).

    `min((x − left)/(peak − left), (right − x)/(right − peak))` clipped to [0, 1]:
    0 outside `(left, right)`, 1 at `peak`. Requires `left ≤ peak ≤ right`; a vertical
    side (`left == peak` or `peak == right`) is allowed, the peak then keeps value 1
    (the convention of `skfuzzy.trimf`). `x` and the parameters share the unit of the
    universe (e.g. N/m for a stiffness).
    """
    x = jnp.asarray(x, dtype=float)
    return jnp.clip(jnp.minimum(_rise(x, left, peak), _fall(x, peak, right)), 0.0, 1.0)


def trapezoidal(
    x: ArrayLike, a: ArrayLike, b: ArrayLike, c: ArrayLike, d: ArrayLike
) -> Float[Array, "..."]:
    """Trapezoidal membership: 0 outside `(a, d)`, linear on `[a, b]` and `[c, d]`, 1 on
    `[b, c]`. Requires `a ≤ b ≤ c ≤ d`; vertical sides are allowed (as `skfuzzy.trapmf`).
    `b == c` is the triangle `triangular(x, a, b, d)`.
    """
    x = jnp.asarray(x, dtype=float)
    return jnp.clip(jnp.minimum(_rise(x, a, b), _fall(x, c, d)), 0.0, 1.0)


def _smootherstep(s: Float[Array, "..."]) -> Float[Array, "..."]:
    # C² ramp with the same end values as clip(s, 0, 1).
    s = jnp.clip(s, 0.0, 1.0)
    return s * s * s * (s * (6.0 * s - 15.0) + 10.0)


def smooth_triangular(
    x: ArrayLike, left: ArrayLike, peak: ArrayLike, right: ArrayLike
) -> Float[Array, "..."]:
    """A C² bell with the support and peak of `tri(left, peak, right)`.

    Each side of the triangle is passed through the smootherstep `S(s) = 6s⁵ − 15s⁴ +
    10s³`: `μ(x) = S((x − left)/(peak − left))` on the rising side and
    `S((right − x)/(right − peak))` on the falling side. `S` has zero first and second
    derivatives at both ends, so `μ` is C² everywhere — at `left`, `peak` and `right`
    too, not only inside the support — and has the triangle's values 0 outside
    `(left, right)`, 1 at `peak` and ½ half-way up each side. Monotone on each side.
    Its α-cuts differ from the triangle's except at α ∈ {0, ½, 1}. A vertical side
    (`left == peak`) stays a step, as in `triangular`.
    """
    x = jnp.asarray(x, dtype=float)
    # On each side the other factor is exactly 1 (clipped), so the product is one S;
    # the minimum removes the 1e-15 overshoot of the polynomial's rounding near s = 1.
    bell = _smootherstep(_rise(x, left, peak)) * _smootherstep(_fall(x, peak, right))
    return jnp.minimum(bell, 1.0)


def _is_concrete(*xs) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in xs)


class TriangularFuzzyNumber(eqx.Module):
    """The triangular fuzzy number `tri(left, peak, right)` (docs/model.md).

    **Arguments** (converted to float arrays and broadcast to one shape, so a batch —
    e.g. one number per rod — is built by passing arrays):

    - `left`, `peak`, `right`: support ends and peak, `left ≤ peak ≤ right`, in the
      unit of the quantity (N/m for the rod stiffness `C̃_m`, `C̃_a`).

    Raises `ValueError` (when the values are concrete) if the order is violated.
    """

    left: Float[Array, "..."]
    peak: Float[Array, "..."]
    right: Float[Array, "..."]

    def __init__(self, left: ArrayLike, peak: ArrayLike, right: ArrayLike):
        left, peak, right = jnp.broadcast_arrays(
            *(jnp.asarray(v, dtype=float) for v in (left, peak, right))
        )
        self.left, self.peak, self.right = left, peak, right

    def __check_init__(self):
        if _is_concrete(self.left, self.peak, self.right):
            left, peak, right = (np.asarray(v) for v in (self.left, self.peak, self.right))
            if not np.all((left <= peak) & (peak <= right)):
                raise ValueError(
                    "TriangularFuzzyNumber: need left ≤ peak ≤ right, got "
                    f"left={left}, peak={peak}, right={right}"
                )

    @classmethod
    def from_peak_width(cls, peak: ArrayLike, half_width: ArrayLike) -> Self:
        """The symmetric number `tri(peak − half_width, peak, peak + half_width)`.

        `half_width ≥ 0` is the paper's `ΔC` (same unit as `peak`).
        """
        peak = jnp.asarray(peak, dtype=float)
        half_width = jnp.asarray(half_width, dtype=float)
        return cls(peak - half_width, peak, peak + half_width)

    def membership(self, x: ArrayLike) -> Float[Array, "..."]:
        """`μ(x)` in [0, 1]; broadcasts `x` against the number's shape."""
        return triangular(x, self.left, self.peak, self.right)

    def alpha_cut(self, alpha: ArrayLike) -> tuple[Float[Array, "..."], Float[Array, "..."]]:
        """The α-cut `[lo, hi] = [peak − (1 − α)(peak − left), peak + (1 − α)(right − peak)]`.

        `alpha` in [0, 1] broadcasts against the number's shape (for a scalar number an
        array of levels gives arrays of ends; for a batch use `alpha[..., None]`). The
        0-cut is the closure of the support `[left, right]`, the 1-cut is `[peak, peak]`.
        Written about the peak (as `FuzzyStiffness.interval`) so that `lo ≤ peak ≤ hi`
        holds in floating point and the 1-cut is exactly the peak.
        """
        spread = 1.0 - jnp.asarray(alpha, dtype=float)
        return (
            self.peak - spread * (self.peak - self.left),
            self.peak + spread * (self.right - self.peak),
        )

    def centroid(self) -> Float[Array, "..."]:
        """Centre of gravity `∫x μ dx / ∫μ dx = (left + peak + right)/3` (exact)."""
        return (self.left + self.peak + self.right) / 3.0


def alpha_cut_of_samples(
    x: Float[ArrayLike, " n"], mu: Float[ArrayLike, " n"], alpha: ArrayLike
) -> tuple[Float[Array, "..."], Float[Array, "..."]]:
    """α-cut `[lo, hi]` of a membership sampled at increasing points `x`.

    The membership between samples is the linear interpolant of `mu`; `lo` and `hi` are
    the ends of the closure of `{x : μ(x) ≥ α}` for `α > 0`, and of the support
    `{x : μ(x) > 0}` for `α = 0` (the usual 0-cut of a fuzzy number). An end that falls
    between two samples is found by linear interpolation; `alpha` may be an array (the
    result has its shape). For a membership that is not convex this is the hull
    `[min, max]` of the cut. If no sample reaches `α`, both ends are NaN.

    **Comparison with `skfuzzy.lambda_cut_boundaries(x, mu, α)`:** for a convex
    membership whose cut lies strictly inside the grid the two agree (to rounding), α =
    0 and α = 1 included. They differ in two edge cases: (1) when the cut reaches the
    first or last sample, skfuzzy reports no boundary there (it extends `mu` as
    constant beyond the grid) while this function returns `x[0]` or `x[-1]`; (2) for
    0 < α < 1 skfuzzy cuts with `μ > α`, so a plateau at exactly `μ = α` is dropped,
    while it is kept here.
    """
    x = jnp.asarray(x, dtype=float)
    mu = jnp.asarray(mu, dtype=float)
    alpha = jnp.asarray(alpha, dtype=float)

    def one(a):
        inside = jnp.where(a > 0, mu >= a, mu > a)
        x0, x1, m0, m1 = x[:-1], x[1:], mu[:-1], mu[1:]
        rising = ~inside[:-1] & inside[1:]
        falling = inside[:-1] & ~inside[1:]
        crossing = rising | falling
        # Slope form of the interpolation (as skfuzzy) so both agree to the last bit.
        slope = jnp.where(crossing, (m1 - m0) / (x1 - x0), 1.0)
        x_cross = x0 + (a - m0) / slope
        lo = jnp.minimum(
            jnp.min(jnp.where(inside, x, jnp.inf)), jnp.min(jnp.where(rising, x_cross, jnp.inf))
        )
        hi = jnp.maximum(
            jnp.max(jnp.where(inside, x, -jnp.inf)),
            jnp.max(jnp.where(falling, x_cross, -jnp.inf)),
        )
        empty = ~jnp.any(inside)
        return jnp.where(empty, jnp.nan, lo), jnp.where(empty, jnp.nan, hi)

    lo, hi = jax.vmap(one)(alpha.reshape(-1))
    return lo.reshape(alpha.shape), hi.reshape(alpha.shape)


def centroid_of_samples(x: Float[ArrayLike, " n"], mu: Float[ArrayLike, " n"]) -> Float[Array, ""]:
    """Centroid `∫x μ dx / ∫μ dx` of the linear interpolant of `mu` sampled at `x`.

    Exact for the piecewise-linear membership (each segment is a trapezoid), the same
    definition as `skfuzzy.defuzz(x, mu, "centroid")`. NaN if the area is zero.
    """
    x = jnp.asarray(x, dtype=float)
    mu = jnp.asarray(mu, dtype=float)
    h = x[1:] - x[:-1]
    m0, m1 = mu[:-1], mu[1:]
    area = jnp.sum(0.5 * h * (m0 + m1))
    moment = jnp.sum(h * (x[:-1] * (2.0 * m0 + m1) + x[1:] * (m0 + 2.0 * m1)) / 6.0)
    safe = jnp.where(area > 0, area, 1.0)
    return jnp.where(area > 0, moment / safe, jnp.nan)


def small_amplitude_weight(
    amplitude: ArrayLike, a1: ArrayLike, a2: ArrayLike, smooth: bool = False
) -> Float[Array, "..."]:
    """Weight `w_m(A)` of the small-amplitude stiffness (paper 000, Fig. 7 and eq. 3–4).

    `w_m = clip((A_2 − A)/(A_2 − A_1), 0, 1)`: 1 below `A_1`, 0 above `A_2`, linear in
    between. With `smooth=True` the ramp is the C² polynomial `6s⁵ − 15s⁴ + 10s³` of the
    same argument: same limits and same value at the midpoint, no kinks at `A_1`, `A_2`.
    `smooth` is a Python bool (static).
    """
    s = (jnp.asarray(amplitude) - a1) / (a2 - a1)
    ramp = _smootherstep(s) if smooth else jnp.clip(s, 0.0, 1.0)
    return 1.0 - ramp


# --- Membership functions fitted to data --------------------------------------------


class MembershipFit(eqx.Module):
    """A triangle `tri(C − ΔC, C, C + ΔC)` fitted to a normalised histogram.

    - `centre`, `half_width`: `C` and `ΔC` (units of the data, N/m for stiffness).
    - `bin_edges`: histogram bin edges, `heights`: counts divided by the largest count
      (the paper's relative frequency `N`), `counts`: the counts.
    - `residual_rms`: root-mean-square misfit of the triangle to `heights` (1).
    - `n`: number of values, `mean`, `std`: their sample mean and standard deviation.
    """

    centre: Float[Array, ""]
    half_width: Float[Array, ""]
    bin_edges: Float[Array, " bins+1"]
    heights: Float[Array, " bins"]
    counts: Int[Array, " bins"]
    residual_rms: Float[Array, ""]
    n: int = eqx.field(static=True)
    mean: Float[Array, ""]
    std: Float[Array, ""]

    @property
    def bin_centres(self) -> Float[Array, " bins"]:
        return 0.5 * (self.bin_edges[:-1] + self.bin_edges[1:])

    def fuzzy_number(self) -> TriangularFuzzyNumber:
        """The fitted fuzzy number (`μ_m` or `μ_a` of paper 000 Fig. 7)."""
        return TriangularFuzzyNumber.from_peak_width(self.centre, self.half_width)


def _misfit(u, heights, c, s):
    """Sum of squares of `tri(c − 1/s, c, c + 1/s)(u) − heights`, for arrays `c`, `s`."""
    model = np.maximum(0.0, 1.0 - s[..., None] * np.abs(u - c[..., None]))
    return np.sum((model - heights) ** 2, axis=-1)


def _best_slope(u, heights, c):
    """For each peak position `c`, the exact best inverse half-width `s = 1/ΔC`.

    Write `d_j = |u_j − c|`. For a given `s` the bins with `s d_j < 1` lie inside the
    triangle, with residual `1 − h_j − s d_j`; the others have residual `−h_j`. With the
    `d_j` sorted, the bins inside are the first `k`, for `s` in `[1/d_(k+1), 1/d_k)`; on
    that interval the misfit is a quadratic in `s`. Minimising each quadratic on its
    interval and keeping the best gives the global minimum over `s` — the misfit is
    continuous in `s`, so the closed intervals are enough.
    """
    d = np.abs(u[None, :] - c[:, None])
    order = np.argsort(d, axis=1)
    d = np.take_along_axis(d, order, axis=1)
    h = heights[order]
    a = np.cumsum(d * d, axis=1)
    b = np.cumsum(d * (1.0 - h), axis=1)
    inside = np.cumsum((1.0 - h) ** 2, axis=1)
    outside = np.sum(h * h, axis=1, keepdims=True) - np.cumsum(h * h, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        hi = np.where(d > 0, 1.0 / d, np.inf)
        lo = np.concatenate([hi[:, 1:], np.zeros((c.size, 1))], axis=1)
        s = np.clip(np.where(a > 0, b / a, lo), lo, hi)
    s = np.where(np.isfinite(s), s, lo)
    f = inside - 2.0 * s * b + s * s * a + outside
    k = np.argmin(f, axis=1)
    return s[np.arange(c.size), k]


def _fit_triangle(u, heights):
    """Least-squares peak `c` and inverse half-width `s` of a unit triangle (normalised u).

    The misfit is continuous but has kinks (where a bin centre meets the peak or an end
    of the support), and its minimum may sit on one, which defeats Gauss–Newton-type
    solvers. So: exact minimisation over `s` for each `c` (`_best_slope`), a scan of `c`
    over the bin centres, golden-section refinement, then a polish that solves the fit
    exactly on the smooth piece containing the optimum — there the model
    `1 − s·sign(u_j − c)(u_j − c)` is linear in `(s, s c)` — kept only if it lowers the
    misfit.
    """
    step = (u[-1] - u[0]) / (u.size - 1)
    grid = np.linspace(u[0] - step, u[-1] + step, 40 * u.size + 1)
    f = _misfit(u, heights, grid, _best_slope(u, heights, grid))
    i = int(np.argmin(f))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    ratio = (math.sqrt(5.0) - 1.0) / 2.0

    def profile(c):
        c = np.array([c])
        return float(_misfit(u, heights, c, _best_slope(u, heights, c))[0])

    x1, x2 = b - ratio * (b - a), a + ratio * (b - a)
    f1, f2 = profile(x1), profile(x2)
    while b - a > 1e-13 * max(1.0, abs(a)):
        if f1 <= f2:
            b, x2, f2 = x2, x1, f1
            x1 = b - ratio * (b - a)
            f1 = profile(x1)
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + ratio * (b - a)
            f2 = profile(x2)
    c = 0.5 * (a + b)
    s = float(_best_slope(u, heights, np.array([c]))[0])
    best = float(_misfit(u, heights, np.array(c), np.array(s)))
    for _ in range(20):
        sign = np.sign(u - c)
        active = s * np.abs(u - c) < 1.0
        design = np.column_stack([-sign * u, sign])[active]
        if np.linalg.matrix_rank(design) < 2:
            break
        (s_new, q), *_ = np.linalg.lstsq(design, heights[active] - 1.0, rcond=None)
        if not s_new > 0:
            break
        c_new = q / s_new
        f_new = float(_misfit(u, heights, np.array(c_new), np.array(s_new)))
        if not f_new < best:
            break
        c, s, best = c_new, s_new, f_new
    return c, s


def fit_membership(
    stiffness_values: ArrayLike, bins: int | ArrayLike | None = None
) -> MembershipFit:
    """Fit a triangular membership function to a histogram of values (paper 000 Fig. 7).

    The values are binned (`bins`: a number of equal bins over their range, or the bin
    edges; default `max(5, round(√n))`), the counts are divided by the largest one (the
    paper's relative frequency `N`, so the fullest bin has height 1), and the triangle
    `tri(C − ΔC, C, C + ΔC)` of peak height 1 is fitted to the heights at the bin centres
    by least squares. The search needs no starting guess: the half-width is solved
    exactly for each peak position and the peak is scanned over all bins, then refined
    (see `_fit_triangle`). It works in the units `(C − mean)/ΔC₀` with the scale
    `ΔC₀ = max(√6·std, range/2)` from the sample — a symmetric triangle has standard
    deviation `ΔC/√6`.

    **Arguments:** `stiffness_values` (N/m; any quantity works), `bins`.

    **Returns:** a `MembershipFit`. Raises `FitError` for fewer than two
    distinct finite values, fewer than three bins, or a flat histogram.
    """
    values = np.asarray(stiffness_values, dtype=float).reshape(-1)
    if not np.all(np.isfinite(values)):
        raise FitError("fit_membership: values must be finite")
    if values.size < 2 or values.min() == values.max():
        raise FitError(
            f"fit_membership: need at least two distinct values, got {values.size} value(s)"
        )
    if bins is None:
        bins = max(5, round(math.sqrt(values.size)))
    counts, edges = np.histogram(values, bins=bins)
    if counts.size < 3:
        raise FitError(f"fit_membership: need at least 3 bins, got {counts.size}")
    if counts.max() == 0:
        raise FitError("fit_membership: no value falls inside the given bin edges")
    heights = counts / counts.max()
    centres = 0.5 * (edges[:-1] + edges[1:])
    mean, std = float(values.mean()), float(values.std(ddof=1))
    scale = max(math.sqrt(6.0) * std, 0.5 * (values.max() - values.min()))
    c, s = _fit_triangle((centres - mean) / scale, heights)
    if not (s > 0 and math.isfinite(s)):
        raise FitError("fit_membership: the histogram is flat; no triangle fits it")
    centre, half_width = mean + scale * c, scale / s
    model = np.asarray(triangular(centres, centre - half_width, centre, centre + half_width))
    return MembershipFit(
        centre=jnp.asarray(centre),
        half_width=jnp.asarray(half_width),
        bin_edges=jnp.asarray(edges, dtype=float),
        heights=jnp.asarray(heights, dtype=float),
        counts=jnp.asarray(counts),
        residual_rms=jnp.asarray(float(np.sqrt(np.mean((model - heights) ** 2)))),
        n=int(values.size),
        mean=jnp.asarray(mean),
        std=jnp.asarray(std),
    )
