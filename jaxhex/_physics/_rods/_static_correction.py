"""Static correction of the truncated modal rod: two residual modes per rod.

The consistent rod model (`ConsistentRodModel`) is a Craig–Bampton reduction: the end
displacements with the exact static (linear) shape, plus fixed–fixed modes. Its static
compliance at the ends is therefore exact for every N; the truncated modes `i > N` enter
only through their quasi-static response to the end accelerations,
`q_i ≈ −(g^R_i ü_R + g^0_i ü_0)/p_i²` (mode acceleration). That response is what the
plain truncation loses: the slope of `W1` (`u_R → u_mid`, order ω²) and the order-ω⁴
term of the top end's dynamic stiffness,

    K(ω) = C − ω² (m_r/3 + m_j) − ω⁴ Σ_i g_i² / (p_i² − ω²),

whose tail `Σ_{i>N} g_i²/p_i²` is the residual flexibility of the truncated modes
(continuum: all i, `m_r²/(45 C)`).

The `"static_correction"` variant keeps modes 1…N and lumps the tail into two residual
pseudo-modes, one for the odd (symmetric, `g^R = g^0`) and one for the even
(antisymmetric, `g^R = −g^0`) truncated modes, so that every tail coupling (top–top,
top–base, base–base) is represented. Each is written like a true mode, with a
non-integer "mode number" κ, a coupling factor γ (a true mode: `1/i`) and a midsection
shape σ (a true mode: `sin(iπ/2)`):

    g^R = ±√(2 m_r) γ/π,  g^0 = √(2 m_r) γ/π,  p = κ π √(C/m_r),  φ(l/2) = √(2/m_r) σ,

with the tail sums `T_k = Σ_{i>N, i in the group} i^−k` and

    κ² = T_4/T_6,   γ = T_4/√T_6,   σ = κ² T_3'/γ   (odd group; even: σ = 0),

`T_3' = Σ_{odd i>N} sin(iπ/2)/i³`. Then `g²/p² = Σ g_i²/p_i²` and `g²/p⁴ = Σ g_i²/p_i⁴`
over the group (the residual flexibility and the next term, a [1/1] Padé fit of the
tail), and `φ g^R/p² = Σ φ_i g^R_i/p_i²`: the slope of `W1` is the continuum's for
every N. A true mode (one term in the group) gives back κ = i, γ = 1/i, σ = sin(iπ/2).
By Cauchy–Schwarz `γ² ≤ Σ 1/i²` over the group, so the top end's effective mass stays
`≥ m_j > 0`. The residual modes take the modal damping `ξ_N` of the last retained mode.

State: `RodState` with `N + 2` modal coordinates (the N retained, then the odd and the
even residual mode); `Rods.modal_damping` keeps its N values. The rates, midsection and
linear blocks are those of every second-order modal rod (`AbstractModalRodModel`) over
these constants.
"""

from __future__ import annotations

import functools
from typing import ClassVar

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._rod_models import AbstractModalRodModel, register_rod_model

N_RESIDUAL = 2  # residual pseudo-modes per rod: odd and even truncated modes
_TAIL_TERMS = 400_000  # terms summed per tail; the remainder is added as an integral


def _tail(n_modes: int, parity: int, power: int, alternating: bool = False) -> float:
    """`Σ i^−power` over `i > N` with `i % 2 == parity` (times `sin(iπ/2)` if
    `alternating`), summed directly then closed with the integral of the rest."""
    first = n_modes + 1 if (n_modes + 1) % 2 == parity else n_modes + 2
    i = first + 2.0 * np.arange(_TAIL_TERMS)
    terms = i**-power
    if alternating:
        terms = terms * np.round(np.sin(i * np.pi / 2))
        return float(np.sum(terms[::-1]))  # alternating: the remainder is below 1e-20
    last = i[-1] + 1.0  # Σ_{j ≥ last, step 2} j^−k ≈ ∫ x^−k dx / 2
    return float(np.sum(terms[::-1]) + last ** (1 - power) / (2 * (power - 1)))


@functools.lru_cache(maxsize=64)
def mode_table(n_modes: int, static_correction: bool) -> dict[str, np.ndarray]:
    """Static per-mode constants of the rod model (shape `(N,)` or `(N + 2,)`).

    `kappa` (mode number, `p = κπ√(C/m_r)`), `gamma` (coupling, `g^0 = √(2m_r)γ/π`),
    `sign` (`g^R = sign · g^0`) and `shape` (`φ(l/2) = √(2/m_r)·shape`). Without the
    static correction: `i`, `1/i`, `(−1)^{i+1}`, `sin(iπ/2)` for `i = 1…N`.
    """
    if int(n_modes) < 1:
        raise ValueError(f"mode_table: n_modes must be >= 1, got {n_modes}")
    i = np.arange(1, n_modes + 1, dtype=float)
    kappa, gamma = list(i), list(1.0 / i)
    sign, shape = list((-1.0) ** (i + 1)), list(np.round(np.sin(i * np.pi / 2)))
    if static_correction:
        for parity, sgn in ((1, 1.0), (0, -1.0)):
            t4, t6 = _tail(n_modes, parity, 4), _tail(n_modes, parity, 6)
            k2 = t4 / t6
            g = t4 / np.sqrt(t6)
            kappa.append(np.sqrt(k2))
            gamma.append(g)
            sign.append(sgn)
            shape.append(k2 * _tail(n_modes, 1, 3, alternating=True) / g if parity else 0.0)
    names = ("kappa", "gamma", "sign", "shape")
    return {k: np.asarray(v) for k, v in zip(names, (kappa, gamma, sign, shape))}


def residual_constants(
    m_r: Float[Array, "6"], stiffness: Float[Array, "6"], n_modes: int
) -> tuple[Float[Array, "6 m"], Float[Array, "6 m"], Float[Array, "6 m"], Float[Array, "6 m"]]:
    """`(g_R, g_0, φ_mid, p)` of the N retained modes and the two residual modes,
    shape `(6, N + 2)` (units as in `coupling_constants` and `modal_frequencies`)."""
    t = mode_table(n_modes, True)
    root = jnp.sqrt(2.0 * m_r)[:, None] / np.pi
    g_0 = root * t["gamma"]
    p = np.pi * t["kappa"] * jnp.sqrt(stiffness / m_r)[:, None]
    return t["sign"] * g_0, g_0, jnp.sqrt(2.0 / m_r)[:, None] * t["shape"], p


def _sine_sums(theta):
    """`Σ_k sin(kθ)/k³` and `Σ_k cos(kθ)/k²` for `0 ≤ θ ≤ 2π` (closed forms)."""
    s3 = (2 * np.pi**2 * theta - 3 * np.pi * theta**2 + theta**3) / 12.0
    c2 = (2 * np.pi**2 - 6 * np.pi * theta + 3 * theta**2) / 12.0
    return s3, c2


def residual_shapes(n_modes: int, position: Float[ArrayLike, "*k"]):
    """Shapes `s(ξ)` and slopes `s'(ξ)` (`ξ = x/l`, see `AbstractModalRodModel.mode_shapes`)
    of the N retained modes (`sin(iπξ)`) and the two residual modes. A residual mode's
    shape carries the quasi-static shape of its group's truncated modes,
    `s = κ²/γ · Σ_{i>N in the group} sin(iπξ)/i³` (at `ξ = ½` the constant σ above),
    from the closed forms of the full sums minus the retained terms."""
    t = mode_table(n_modes, True)
    xi = jnp.asarray(position, dtype=float)[..., None]
    i = np.arange(1, n_modes + 1, dtype=float)
    theta = np.pi * xi
    full_s, full_c = _sine_sums(theta)
    even_s, even_c = _sine_sums(2 * theta)
    even_s, even_c = even_s / 8.0, even_c / 4.0  # Σ_j sin(2jθ)/(2j)³, Σ_j cos(2jθ)/(2j)²
    odd_s, odd_c = full_s - even_s, full_c - even_c
    kept_s = jnp.sin(theta * i) / i**3
    kept_c = jnp.cos(theta * i) / i**2
    odd = (i % 2) == 1
    tails = []
    for group_s, group_c, mask, j in (
        (odd_s, odd_c, odd, n_modes),
        (even_s, even_c, ~odd, n_modes + 1),
    ):
        scale = t["kappa"][j] ** 2 / t["gamma"][j]
        rest_s = group_s[..., 0] - jnp.sum(jnp.where(mask, kept_s, 0.0), -1)
        rest_c = group_c[..., 0] - jnp.sum(jnp.where(mask, kept_c, 0.0), -1)
        tails.append((scale * rest_s, scale * np.pi * rest_c))
    shape = jnp.concatenate([jnp.sin(theta * i), jnp.stack([tails[0][0], tails[1][0]], -1)], -1)
    slope = jnp.concatenate(
        [i * np.pi * jnp.cos(theta * i), jnp.stack([tails[0][1], tails[1][1]], -1)], -1
    )
    return shape, slope


def residual_damping(modal_damping: Float[Array, "6 n"]) -> Float[Array, "6 m"]:
    """The N modal damping ratios, then `ξ_N` twice for the residual modes."""
    return jnp.concatenate([modal_damping, jnp.repeat(modal_damping[:, -1:], N_RESIDUAL, 1)], 1)


@register_rod_model
class StaticCorrectionRodModel(AbstractModalRodModel):
    """The consistent modal rod plus two residual modes per rod that keep the
    quasi-static response of the truncated modes `i > N` (this module's docstring):
    `N + 2` modal coordinates per rod, the retained ones first, then the odd and the
    even residual mode. `Rods.modal_damping` keeps its N values; the residual modes
    take `ξ_N`."""

    name: ClassVar[str] = "static_correction"

    def n_coordinates(self, n_modes: int) -> int:
        return int(n_modes) + N_RESIDUAL

    def constants(self, m_r, stiffness, n_modes):
        return residual_constants(m_r, stiffness, n_modes)

    def damping(self, modal_damping):
        return residual_damping(modal_damping)

    def mode_shapes(self, n_modes, position):
        return residual_shapes(n_modes, position)


def w1_static_correction(
    s: ArrayLike, length: float, wave_speed: float, modal_damping: ArrayLike, n_modes: int
) -> Array:
    """`W1(s) = 1/2 − Σ_j K_j s²/(T_j² s² + 2ξ_j T_j s + 1)` over the N retained and the
    two residual modes, `K_j = 2l²/(π³a²)·sign_j γ_j σ_j/κ_j²`, `T_j = l/(κ_j π a)`;
    for the retained modes this is `w1_transfer`'s corrected form."""
    t = mode_table(n_modes, True)
    k = 2.0 * length**2 / (np.pi**3 * wave_speed**2) * t["sign"] * t["gamma"] * t["shape"]
    k = k / t["kappa"] ** 2
    tau = length / (t["kappa"] * np.pi * wave_speed)
    xi = jnp.broadcast_to(jnp.asarray(modal_damping, dtype=float), (n_modes,))
    xi = jnp.concatenate([xi, jnp.repeat(xi[-1:], N_RESIDUAL)])
    s = jnp.asarray(s)[..., None]
    return 0.5 - jnp.sum(k * s**2 / (tau**2 * s**2 + 2 * xi * tau * s + 1), -1)
