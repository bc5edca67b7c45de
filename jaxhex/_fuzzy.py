"""Fuzzy-set primitives: triangular membership and the amplitude rule of DESIGN.md §4.

References: paper 000, Fig. 7 and eq. 3–4 (membership functions `μ_m`, `μ_a`).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float


def triangular(
    x: ArrayLike, left: ArrayLike, peak: ArrayLike, right: ArrayLike
) -> Float[Array, "..."]:
    """Triangular membership `tri(left, peak, right)` evaluated at `x` (in [0, 1])."""
    x = jnp.asarray(x)
    up = (x - left) / (peak - left)
    down = (right - x) / (right - peak)
    return jnp.clip(jnp.minimum(up, down), 0.0, 1.0)


def _smootherstep(s: Float[Array, "..."]) -> Float[Array, "..."]:
    # C² ramp with the same end values as clip(s, 0, 1).
    s = jnp.clip(s, 0.0, 1.0)
    return s * s * s * (s * (6.0 * s - 15.0) + 10.0)


def small_amplitude_weight(
    amplitude: ArrayLike, a1: ArrayLike, a2: ArrayLike, smooth: bool = False
) -> Float[Array, "..."]:
    """Weight `w_m(A)` of the small-amplitude stiffness (DESIGN.md §4).

    `w_m = clip((A_2 − A)/(A_2 − A_1), 0, 1)`: 1 below `A_1`, 0 above `A_2`, linear in
    between. With `smooth=True` the ramp is the C² polynomial `6s⁵ − 15s⁴ + 10s³` of the
    same argument: same limits and same value at the midpoint, no kinks at `A_1`, `A_2`.
    `smooth` is a Python bool (static).
    """
    s = (jnp.asarray(amplitude) - a1) / (a2 - a1)
    ramp = _smootherstep(s) if smooth else jnp.clip(s, 0.0, 1.0)
    return 1.0 - ramp
