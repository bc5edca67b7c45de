"""The consistent modal rod with its modes above a cutoff condensed to their
quasi-static response: the rod model of a simulation that resolves a band far below
the rods' upper modes.

The consistent rod (`ConsistentRodModel`) is a Craig–Bampton reduction: the end
displacements carry the rod's exact static shape (linear in `x`), and the fixed–fixed
modes are driven only by the end accelerations,

    q̈_i + 2 ξ_i p_i q̇_i + p_i² q_i = −g^R_i ü_R − g^0_i ü_0,   p_i² = (iπ)² C(|δ|)/m_r.

The fuzzy stiffness `C(|δ|)` is uniform along the rod, so the linear shape stays the
static solution at every amplitude: the rod's static end force `C(|δ|) δ` is in the
end equation whatever the modes do. Where a mode's frequency lies far above the band,
`ω ≪ p_i` for every frequency `ω` that the motion holds, its equation is singularly
perturbed (small parameter `1/p_i²`, which the fuzzy law makes time-dependent,
`∝ 1/C(|δ(t)|)`) and the mode follows its slow manifold

    q_i = −(g^R_i ü_R + g^0_i ü_0) / p_i(t)²  +  O(ω⁴/p_i⁴),

instantaneously. Put into the end equation, `Σ g^R_i q̈_i` is of order `ω⁴/p_i²`: at
the leading order a condensed mode leaves the end equations with its whole mass share
in the top-end mass (`m_j + m_r/3 − Σ_{kept} g^R²`), which is what dropping its
coordinate does in the Schur complement of `AbstractModalRodModel`. What this neglects
is the ω⁴ term of the top end's dynamic stiffness,

    K(ω) = C − ω² (m_r/3 + m_j) − ω⁴ Σ_i g_i² / (p_i² − ω²),

a relative error `Σ_{condensed} 2 (ω/p_i)⁴ / (1 − (ω/p_i)²)` of `C` at `ω`
(`g_i² = 2 m_r/(iπ)²`), which `jaxhex.BandReduction` reports at the band's edge. The
condensed modes' share of the rod's own field, of order `ω²/p_i²`, is recovered from
the end accelerations by the slow manifold above (the mode-acceleration method) in
`field`, the rod channels' prediction; `midsection` (the `midsection` output of
`simulate`, which has the state but not its rates) gives the retained modes' share
only.

What the condensation buys: an explicit solver's step is bound by the highest retained
frequency, which the fuzzy law raises by `√(C_a/C_m)` at large amplitude; with the modes
above the cutoff condensed it is bound by the retained ones and the hinges.
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from ._rod import coupling_constants, modal_frequencies, mode_numbers, rod_mass
from ._rod_models import AbstractModalRodModel


class BandReducedRodModel(AbstractModalRodModel):
    """The consistent modal rod of N modes with modes `n_dynamic + 1 … N` condensed to
    their quasi-static response (module docstring): `min(n_dynamic, N)` modal
    coordinates per rod, the lowest modes, with their damping ratios `ξ_1…`; the
    condensed modes leave the equations of motion (their mass share stays in the top
    end) and come back in the rod's field (`field`) as
    `q_i = −(g^R_i ü_R + g^0_i ü_0)/p_i(C(|δ|))²`.

    **Arguments:** `n_dynamic` (static, ≥ 0): the number of modes kept dynamic. With
    `n_dynamic ≥ N` the model is the consistent one. `jaxhex.BandReduction` chooses it
    from a record's band.
    """

    n_dynamic: int = eqx.field(static=True)
    name: ClassVar[str] = "band_reduced"

    def __check_init__(self):
        if isinstance(self.n_dynamic, bool) or not isinstance(self.n_dynamic, int):
            raise ValueError(
                f"BandReducedRodModel: n_dynamic must be an int, got {self.n_dynamic!r}"
            )
        if self.n_dynamic < 0:
            raise ValueError(f"BandReducedRodModel: n_dynamic must be >= 0, got {self.n_dynamic}")

    def n_coordinates(self, n_modes: int) -> int:
        return min(self.n_dynamic, int(n_modes))

    def constants(self, m_r, stiffness, n_modes):
        n = self.n_coordinates(n_modes)
        g_top, g_base, shape_mid = coupling_constants(m_r, n_modes)
        p = modal_frequencies(stiffness, m_r, n_modes)
        return g_top[:, :n], g_base[:, :n], shape_mid[:, :n], p[:, :n]

    def damping(self, modal_damping):
        return modal_damping[:, : self.n_coordinates(modal_damping.shape[-1])]

    def mode_shapes(self, n_modes, position):
        n = self.n_coordinates(n_modes)
        i = mode_numbers(n_modes)[:n]
        arg = jnp.pi * jnp.asarray(position, dtype=float)[..., None] * i
        return jnp.sin(arg), i * jnp.pi * jnp.cos(arg)

    def condensed_modal(self, rods, lengths, state, inputs, top_accel):
        """The condensed modes' quasi-static coordinates `q_i`, `i = n_dynamic + 1 … N`
        (√kg·m), shape `(6, N − n_dynamic)`, from the top-end acceleration `ü_R`
        (m/s², `(6,)`) and the stiffness at the current elongation."""
        n_modes, n = rods.n_modes, self.n_coordinates(rods.n_modes)
        m_r = rod_mass(rods, lengths)
        elong = state.top - inputs.base - inputs.drive
        c = rods.stiffness.secant(jnp.abs(elong))
        g_top, g_base, _ = coupling_constants(m_r, n_modes)
        p = modal_frequencies(c, m_r, n_modes)
        load = g_top * top_accel[:, None] + g_base * inputs.base_accel[:, None]
        return (-load / (p * p))[:, n:]

    def field(self, rods, lengths, state, inputs, rates, rod, position):
        """As `AbstractModalRodModel.field`, with the condensed modes' quasi-static
        share added to the displacement and the strain (their accelerations are of the
        neglected order and left out of `ü`)."""
        disp, strain, accel = super().field(rods, lengths, state, inputs, rates, rod, position)
        n_modes, n = rods.n_modes, self.n_coordinates(rods.n_modes)
        if n == n_modes:
            return disp, strain, accel
        rod = jnp.asarray(rod)
        xi = jnp.asarray(position, dtype=float)
        q = self.condensed_modal(rods, lengths, state, inputs, rates.top_rate)[rod]
        i = mode_numbers(n_modes)[n:]
        root = jnp.sqrt(2.0 / rod_mass(rods, lengths)[rod])[:, None]
        arg = jnp.pi * xi[..., None] * i
        disp = disp + jnp.sum(q * root * jnp.sin(arg), -1)
        strain = strain + jnp.sum(q * root * i * jnp.pi * jnp.cos(arg), -1) / lengths[rod]
        return disp, strain, accel
