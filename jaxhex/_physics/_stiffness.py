"""Axial stiffness laws of the rods: linear, and amplitude-dependent fuzzy (§4).

A stiffness law maps the rod's amplitude `A = |δ|` (m) to the secant stiffness
`C(A)` (N/m); the rod force is `F(δ) = C(|δ|) δ` and the equivalent modulus
`E(A) = C(A) l / s_e` also sets the modal frequencies (docs/model.md: Rods, Rod
stiffness).
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._base._validation import check_stiffness, per_rod
from ._fuzzy import small_amplitude_weight


class AbstractStiffness(eqx.Module):
    """A rod stiffness law: `secant(A) -> C(A)` (N/m), for all six rods at once."""

    @abc.abstractmethod
    def secant(self, amplitude: Float[Array, "6"]) -> Float[Array, "6"]:
        """Secant stiffness `C(A)` (N/m) at amplitudes `A` (m), shape `(6,)`."""

    def nominal(self) -> Float[Array, "6"]:
        """Stiffness at zero amplitude (N/m): the linearised rod stiffness."""
        return self.secant(jnp.zeros(6))

    def linear_below(self) -> Float[Array, "6"]:
        """Amplitude (m) up to which `secant(A)` equals `nominal()` exactly, per rod: the
        rod force is linear while `|δ|` stays below it. 0 unless a law knows better."""
        return jnp.zeros(6)


class LinearStiffness(AbstractStiffness):
    """Constant rod stiffness `C` (N/m), shape `(6,)`."""

    C: Float[Array, "6"]

    def __init__(self, C: ArrayLike):
        self.C = per_rod(C, "LinearStiffness: C")

    def __check_init__(self):
        check_stiffness(self, "LinearStiffness")

    def secant(self, amplitude):
        return self.C + 0.0 * amplitude

    def linear_below(self):
        return jnp.full(6, jnp.inf)


class FuzzyStiffness(AbstractStiffness):
    """Amplitude-dependent rod stiffness from two triangular fuzzy numbers (§4).

    `C̃_m = tri(C_m − ΔC_m, C_m, C_m + ΔC_m)` holds at small amplitude, `C̃_a` at large;
    between the breakpoints `A_1 < A_2` the weights `w_m(A)`, `w_a = 1 − w_m` blend them.

    **Arguments** (each broadcast to shape `(6,)`, one value per rod):

    - `C_m`, `C_a`: peaks of the small- and large-amplitude stiffness (N/m).
    - `dC_m`, `dC_a`: half-widths `ΔC_m`, `ΔC_a` of the triangles (N/m).
    - `A_1`, `A_2`: amplitude breakpoints (m).
    - `shift`: where in the α-cut the simulated stiffness sits, in units of the spread
      `ΔC(A)`: `C = C(A) + shift·ΔC(A)`; 0 (default) is the crisp peak, `±(1 − α)` the
      ends of the α-cut.
    - `smooth`: static; use the C² ramp instead of the clipped linear one (for gradients).
    """

    C_m: Float[Array, "6"]
    C_a: Float[Array, "6"]
    dC_m: Float[Array, "6"]
    dC_a: Float[Array, "6"]
    A_1: Float[Array, "6"]
    A_2: Float[Array, "6"]
    shift: Float[Array, "6"]
    smooth: bool = eqx.field(static=True)

    def __init__(self, C_m, C_a, dC_m, dC_a, A_1, A_2, shift=0.0, smooth=False):
        def vec(x, name):  # numbers first; the rules between them in __check_init__
            return per_rod(x, f"FuzzyStiffness: {name}")

        self.C_m, self.C_a = vec(C_m, "C_m"), vec(C_a, "C_a")
        self.dC_m, self.dC_a = vec(dC_m, "dC_m"), vec(dC_a, "dC_a")
        self.A_1, self.A_2 = vec(A_1, "A_1"), vec(A_2, "A_2")
        self.shift = vec(shift, "shift")
        self.smooth = bool(smooth)

    def __check_init__(self):
        check_stiffness(self, "FuzzyStiffness")

    def weights(self, amplitude: Float[Array, "6"]) -> Float[Array, "6"]:
        """`w_m(A)`, the weight of the small-amplitude stiffness."""
        return small_amplitude_weight(amplitude, self.A_1, self.A_2, self.smooth)

    def crisp(self, amplitude: Float[Array, "6"]) -> Float[Array, "6"]:
        """`C(A) = w_m C_m + w_a C_a` (N/m)."""
        w = self.weights(amplitude)
        return w * self.C_m + (1.0 - w) * self.C_a

    def spread(self, amplitude: Float[Array, "6"]) -> Float[Array, "6"]:
        """`ΔC(A) = w_m ΔC_m + w_a ΔC_a` (N/m)."""
        w = self.weights(amplitude)
        return w * self.dC_m + (1.0 - w) * self.dC_a

    def interval(self, amplitude, alpha):
        """α-cut of the stiffness at amplitude `A`: `C(A) ∓ (1 − α) ΔC(A)` (N/m)."""
        c, dc = self.crisp(amplitude), self.spread(amplitude)
        return c - (1.0 - alpha) * dc, c + (1.0 - alpha) * dc

    def secant(self, amplitude):
        return self.crisp(amplitude) + self.shift * self.spread(amplitude)

    def linear_below(self):
        # Both ramps (clipped and C²) are flat at w_m = 1 for A ≤ A_1.
        return self.A_1
