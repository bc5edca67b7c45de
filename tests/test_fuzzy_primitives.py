"""Fuzzy-set primitives (docs/model.md) against scikit-fuzzy, used only as a test oracle."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxhex
from jaxhex._physics._fuzzy import (
    TriangularFuzzyNumber,
    alpha_cut_of_samples,
    centroid_of_samples,
    small_amplitude_weight,
    smooth_triangular,
    trapezoidal,
    triangular,
)

skfuzzy = pytest.importorskip("skfuzzy")

TOL = 1e-12
# A shared grid with parameters both on and off its points (spacing 0.01).
GRID = np.linspace(-1.0, 5.0, 601)
TRIANGLES = [
    (0.0, 1.0, 2.0),  # symmetric, on the grid
    (0.3, 0.7, 3.9),  # asymmetric
    (0.05, 1.234, 4.321),  # off the grid points
    (1.0, 1.0, 3.0),  # vertical left side
    (1.0, 3.0, 3.0),  # vertical right side
    (2.0, 2.0, 2.0),  # a singleton
]
TRAPEZOIDS = [
    (0.0, 1.0, 2.0, 4.0),
    (0.123, 0.456, 2.789, 3.001),
    (1.0, 1.0, 2.0, 3.5),  # vertical left side
    (0.5, 2.0, 3.0, 3.0),  # vertical right side
    (0.5, 2.0, 2.0, 3.0),  # b == c: a triangle
    (1.0, 1.0, 3.0, 3.0),  # a crisp interval
]
ALPHAS = [0.0, 0.1, 0.25, 0.5, 0.77, 0.9, 1.0]


@pytest.mark.parametrize("abc", TRIANGLES)
def test_triangular_matches_trimf(abc):
    ours = np.asarray(triangular(GRID, *abc))
    np.testing.assert_allclose(ours, skfuzzy.trimf(GRID, list(abc)), rtol=0, atol=TOL)
    # The fuzzy number's membership is the same function.
    number = TriangularFuzzyNumber(*abc)
    np.testing.assert_array_equal(np.asarray(number.membership(GRID)), ours)


@pytest.mark.parametrize("abcd", TRAPEZOIDS)
def test_trapezoidal_matches_trapmf(abcd):
    ours = np.asarray(trapezoidal(GRID, *abcd))
    np.testing.assert_allclose(ours, skfuzzy.trapmf(GRID, list(abcd)), rtol=0, atol=TOL)


def test_trapezoid_with_b_equal_c_is_the_triangle():
    np.testing.assert_array_equal(
        np.asarray(trapezoidal(GRID, 0.3, 0.7, 0.7, 3.9)),
        np.asarray(triangular(GRID, 0.3, 0.7, 3.9)),
    )


def _memberships():
    """Sampled memberships on GRID: triangles, trapezoids, smooth bells, a non-convex sum."""
    cases = [(f"tri{abc}", skfuzzy.trimf(GRID, list(abc))) for abc in TRIANGLES]
    cases += [(f"trap{abcd}", skfuzzy.trapmf(GRID, list(abcd))) for abcd in TRAPEZOIDS]
    cases += [("smooth", np.asarray(smooth_triangular(GRID, 0.3, 0.7, 3.9)))]
    two_humps = np.maximum(
        skfuzzy.trimf(GRID, [0.0, 0.5, 1.0]), 0.6 * skfuzzy.trimf(GRID, [2.0, 3.0, 4.5])
    )
    cases += [("two humps", two_humps)]
    return cases


@pytest.mark.parametrize("name, mu", _memberships(), ids=[c[0] for c in _memberships()])
def test_centroid_of_samples_matches_defuzz(name, mu):
    ours = float(centroid_of_samples(GRID, mu))
    assert abs(ours - skfuzzy.defuzz(GRID, mu, "centroid")) <= TOL


def test_centroid_of_samples_on_an_uneven_grid():
    x = np.sort(np.random.default_rng(3).uniform(-1.0, 5.0, 200))
    mu = skfuzzy.trimf(x, [0.3, 0.7, 3.9])
    assert abs(float(centroid_of_samples(x, mu)) - skfuzzy.defuzz(x, mu, "centroid")) <= TOL


def _skfuzzy_cut(mu, alpha):
    """skfuzzy's boundaries as (lo, hi): one boundary is a point, none is empty (NaN)."""
    b = skfuzzy.lambda_cut_boundaries(GRID, mu, alpha)
    if b.size == 0:
        return np.nan, np.nan
    assert b.size <= 2, b
    return b[0], b[-1]


@pytest.mark.parametrize(
    "name, mu", _memberships()[:-1], ids=[c[0] for c in _memberships()[:-1]]
)  # the convex ones: all have their support strictly inside the grid
def test_alpha_cut_of_samples_matches_lambda_cut_boundaries(name, mu):
    lo, hi = alpha_cut_of_samples(GRID, mu, jnp.array(ALPHAS))
    for k, alpha in enumerate(ALPHAS):
        want = _skfuzzy_cut(mu, alpha)
        np.testing.assert_allclose([lo[k], hi[k]], want, rtol=0, atol=TOL, err_msg=f"α={alpha}")


def test_alpha_cut_of_samples_documented_differences_from_skfuzzy():
    # (1) A cut that reaches the end of the grid: skfuzzy reports only the inner end.
    mu = skfuzzy.trimf(GRID, [-2.0, -1.0, 2.0])  # falls from 2/3 at x = −1
    b = skfuzzy.lambda_cut_boundaries(GRID, mu, 0.5)
    lo, hi = alpha_cut_of_samples(GRID, mu, 0.5)
    assert b.size == 1 and abs(float(hi) - b[0]) <= TOL
    assert float(lo) == GRID[0]
    # (2) A plateau at exactly μ = α (0 < α < 1): skfuzzy cuts with μ > α and drops it.
    mu = np.minimum(skfuzzy.trimf(GRID, [0.0, 2.0, 4.0]), 0.5)
    assert skfuzzy.lambda_cut_boundaries(GRID, mu, 0.5).size == 0
    lo, hi = alpha_cut_of_samples(GRID, mu, 0.5)
    np.testing.assert_allclose([lo, hi], [1.0, 3.0], rtol=0, atol=TOL)


def test_alpha_cut_of_samples_shapes_and_empty_cut():
    mu = skfuzzy.trimf(GRID, [0.3, 0.7, 3.9])
    alpha = jnp.linspace(0.0, 1.0, 12).reshape(3, 4)
    lo, hi = jax.jit(alpha_cut_of_samples)(GRID, mu, alpha)
    assert lo.shape == hi.shape == (3, 4)
    assert np.all(np.diff(np.asarray(lo).ravel()) > 0) and np.all(
        np.diff(np.asarray(hi).ravel()) < 0
    )
    lo, hi = alpha_cut_of_samples(GRID, 0.8 * mu, 0.9)  # nothing reaches 0.9
    assert np.isnan(lo) and np.isnan(hi)
    assert np.isnan(centroid_of_samples(GRID, np.zeros_like(GRID)))


def test_alpha_cut_of_samples_of_a_non_convex_set_is_its_hull():
    mu = np.maximum(
        skfuzzy.trimf(GRID, [0.0, 0.5, 1.0]), 0.6 * skfuzzy.trimf(GRID, [2.0, 3.0, 4.5])
    )
    lo, hi = alpha_cut_of_samples(GRID, mu, 0.3)
    np.testing.assert_allclose([lo, hi], [0.15, 4.5 - 1.5 * 0.5], rtol=0, atol=TOL)


@pytest.mark.parametrize("abc", TRIANGLES)
def test_triangle_alpha_cut_closed_form(abc):
    number = TriangularFuzzyNumber(*abc)
    alpha = jnp.array(ALPHAS)
    lo, hi = number.alpha_cut(alpha)
    left, peak, right = abc
    np.testing.assert_allclose(lo, left + alpha * (peak - left), rtol=0, atol=TOL)
    np.testing.assert_allclose(hi, right - alpha * (right - peak), rtol=0, atol=TOL)
    assert np.all(np.asarray(lo) <= peak) and np.all(np.asarray(hi) >= peak)
    assert float(lo[-1]) == float(hi[-1]) == peak  # the 1-cut is exactly the peak
    # The membership really is ≥ α on the cut and the ends are where it equals α.
    if left < peak < right:
        np.testing.assert_allclose(number.membership(lo), alpha, rtol=0, atol=TOL)
        np.testing.assert_allclose(number.membership(hi), alpha, rtol=0, atol=TOL)


def test_triangle_alpha_cut_equals_sampled_cut_and_centroid():
    # On a grid through left, peak and right the interpolant is the triangle itself, so
    # the sampled cut and centroid are exact.
    number = TriangularFuzzyNumber(0.25, 0.75, 3.875)
    x = np.arange(-64, 321) / 64  # dyadic: the grid holds left, peak and right exactly
    mu = number.membership(x)
    alpha = jnp.array(ALPHAS)
    for a, b in zip(number.alpha_cut(alpha), alpha_cut_of_samples(x, mu, alpha), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=TOL)
    np.testing.assert_allclose(number.centroid(), (0.25 + 0.75 + 3.875) / 3, rtol=0, atol=TOL)
    np.testing.assert_allclose(number.centroid(), centroid_of_samples(x, mu), rtol=0, atol=TOL)
    assert abs(float(number.centroid()) - skfuzzy.defuzz(x, np.asarray(mu), "centroid")) <= TOL


def test_alpha_cut_vmaps_over_alpha_and_over_numbers():
    number = TriangularFuzzyNumber.from_peak_width(0.6e6, 0.1e6)
    np.testing.assert_array_equal([number.left, number.peak, number.right], [0.5e6, 0.6e6, 0.7e6])
    alpha = jnp.linspace(0.0, 1.0, 11)
    lo_v, hi_v = jax.vmap(number.alpha_cut)(alpha)
    lo, hi = number.alpha_cut(alpha)
    np.testing.assert_array_equal(lo_v, lo)
    np.testing.assert_array_equal(hi_v, hi)
    np.testing.assert_allclose(hi - lo, 2 * (1 - alpha) * 0.1e6, rtol=1e-14)
    # A batch of numbers (one per rod) under vmap, and an explicit broadcast.
    batch = TriangularFuzzyNumber.from_peak_width(jnp.linspace(0.5e6, 1.5e6, 6), 0.1e6)
    lo_b, hi_b = jax.vmap(lambda n: n.alpha_cut(alpha))(batch)
    assert lo_b.shape == (6, 11)
    np.testing.assert_array_equal(lo_b.T, batch.alpha_cut(alpha[:, None])[0])
    c = eqx.filter_jit(lambda n: n.centroid())(batch)
    np.testing.assert_allclose(c, batch.peak, rtol=1e-15)


def test_fuzzy_number_rejects_bad_order():
    with pytest.raises(ValueError, match="left ≤ peak ≤ right"):
        TriangularFuzzyNumber(1.0, 0.5, 2.0)
    with pytest.raises(ValueError, match="left ≤ peak ≤ right"):
        TriangularFuzzyNumber.from_peak_width(1.0, -0.1)


def test_smooth_triangular_shape():
    left, peak, right = 0.3, 0.7, 3.9
    mu = np.asarray(smooth_triangular(GRID, left, peak, right))
    outside = (GRID <= left) | (GRID >= right)
    assert np.all(mu[outside] == 0.0) and np.all((mu >= 0) & (mu <= 1))
    assert float(smooth_triangular(peak, left, peak, right)) == 1.0
    # Same support, peak and half-height points as the triangle; monotone on each side.
    np.testing.assert_allclose(
        smooth_triangular(jnp.array([0.5, 2.3]), left, peak, right), [0.5, 0.5], atol=1e-15
    )
    assert np.all(np.diff(mu[GRID <= peak]) >= 0) and np.all(np.diff(mu[GRID >= peak]) <= 0)


def test_smooth_triangular_gradient_is_finite_and_continuous():
    left, peak, right = 0.3, 0.7, 3.9
    dmu = jax.jit(jax.vmap(jax.grad(smooth_triangular), in_axes=(0, None, None, None)))
    d2mu = jax.jit(jax.vmap(jax.grad(jax.grad(smooth_triangular)), in_axes=(0, None, None, None)))
    # At the support ends and the peak themselves, and from both sides of them.
    ends = jnp.array([left, peak, right])
    eps = 1e-9
    for x in (ends, ends - eps, ends + eps):
        g = np.asarray(dmu(x, left, peak, right))
        assert np.all(np.isfinite(g)) and np.max(np.abs(g)) < 1e-6  # flat at the joins
        g2 = np.asarray(d2mu(x, left, peak, right))
        assert np.all(np.isfinite(g2)) and np.max(np.abs(g2)) < 1e-6  # and C² across them
    # Continuity on a fine grid: neighbouring slopes differ by at most max|μ''|·h, with
    # |S''| ≤ 10/√3 for the smootherstep S and the steeper (left) side's width.
    x = jnp.linspace(-1.0, 5.0, 60001)
    g = np.asarray(dmu(x, left, peak, right))
    h = float(x[1] - x[0])
    assert np.all(np.isfinite(g))
    assert np.max(np.abs(np.diff(g))) <= 10 / np.sqrt(3) / (peak - left) ** 2 * h * 1.01
    # And it is the derivative: central differences at ε = √eps·scale.
    xs = jnp.array([0.4, 0.55, 1.0, 2.3, 3.5])
    step = np.sqrt(np.finfo(float).eps)
    fd = (
        smooth_triangular(xs + step, left, peak, right)
        - smooth_triangular(xs - step, left, peak, right)
    ) / (2 * step)
    np.testing.assert_allclose(dmu(xs, left, peak, right), fd, rtol=1e-6, atol=1e-7)
    # Gradients with respect to the parameters are finite too (for fitting them).
    gp = jax.grad(lambda p: jnp.sum(smooth_triangular(x, p[0], p[1], p[2])))(
        jnp.array([left, peak, right])
    )
    assert np.all(np.isfinite(np.asarray(gp)))


def test_degenerate_sides_give_finite_values_and_gradients():
    for fn, args in (
        (triangular, (1.0, 1.0, 3.0)),
        (triangular, (1.0, 3.0, 3.0)),
        (smooth_triangular, (1.0, 1.0, 3.0)),
        (trapezoidal, (1.0, 1.0, 2.0, 2.0)),
    ):
        x = jnp.array([0.5, 1.0, 1.5, 2.0, 3.0, 3.5])
        assert np.all(np.isfinite(np.asarray(fn(x, *args))))
        g = jax.vmap(
            jax.grad(fn, argnums=tuple(range(1 + len(args)))), in_axes=(0,) + (None,) * len(args)
        )
        assert all(np.all(np.isfinite(np.asarray(gi))) for gi in g(x, *args))
    assert float(triangular(1.0, 1.0, 1.0, 3.0)) == 1.0  # the peak of a vertical side


def test_small_amplitude_weight_unchanged():
    a = jnp.array([0.0, 2e-6, 5e-6, 8e-6, 1e-3])
    np.testing.assert_allclose(small_amplitude_weight(a, 2e-6, 8e-6), [1, 1, 0.5, 0, 0], atol=1e-15)
    np.testing.assert_allclose(
        small_amplitude_weight(a, 2e-6, 8e-6, smooth=True), [1, 1, 0.5, 0, 0], atol=1e-15
    )


def test_fit_membership_rejects_unfittable_input():
    with pytest.raises(jaxhex.FitError, match="two distinct values"):
        jaxhex.fit_membership([1.0, 1.0, 1.0])
    with pytest.raises(jaxhex.FitError, match="finite"):
        jaxhex.fit_membership([1.0, np.nan, 2.0])
    with pytest.raises(jaxhex.FitError, match="flat"):
        jaxhex.fit_membership(np.repeat(np.arange(5.0), 3), bins=np.arange(-0.5, 5.0))
    with pytest.raises(jaxhex.FitError, match="3 bins"):
        jaxhex.fit_membership([1.0, 2.0], bins=2)
