"""Rod models: how the six rods move, one final class per variant.

A `Hexapod` holds its rod model as the static field `variant` and asks it for
everything rod-specific: the rest state, the rates, the top-end motion that the hinge
sees, the midsection displacement and, for the linear model, the modal blocks. No code
outside these classes tests which variant it holds.

- `AbstractRodModel` — the interface.
- `AbstractModalRodModel` — second-order modal rods: the top end `u_R` plus modal
  coordinates, with the mass matrix eliminated in closed form. Its final subclasses
  differ only in their modal constants:
  - `ConsistentRodModel` — the N fixed–fixed modes (the default);
  - `StaticCorrectionRodModel` (`_static_correction.py`) — the N modes plus two
    residual modes for the truncated ones.
- `PrintedRodModel` (`_printed.py`) — paper 000's structural variant as printed.

The consistent model (paper 000's rod with distributed mass, written as a
Craig–Bampton reduction): displacement field `u(x,t) = u_0 (1 − x/l) + u_R x/l +
Σ_i q_i φ_i(x)`, `φ_i = √(2/m_r) sin(iπx/l)`, and

    (m_r/3 + m_j) ü_R + Σ g^R_i q̈_i = −(m_r/6) ü_0 − F(δ) − b_r δ̇ − T
    q̈_i + g^R_i ü_R               = −g^0_i ü_0 − 2 ξ_i p_i q̇_i − p_i² q_i

with `δ = u_R − u_0 − d` the rod elongation, `F(δ) = C(|δ|) δ` and `T` the hinge force.
"""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float, Int

from .._platform import platform_rates
from ._rod import (
    RodInputs,
    Rods,
    RodState,
    coupling_constants,
    modal_frequencies,
    mode_numbers,
    rod_mass,
)


class ModalBlocks(eqx.Module):
    """Constants of the modal coordinates of a second-order rod model, shape `(6, m)`
    with `m` modal coordinates per rod.

    - `g_top`, `g_base`: couplings `g^R`, `g^0` to the end accelerations (√kg).
    - `shape_mid`: mode shapes at the midsection `φ(l/2)` (1/√kg).
    - `frequency`: natural frequencies `p` (rad/s).
    - `damping`: modal damping ratios `ξ` (1).
    """

    g_top: Float[Array, "6 m"]
    g_base: Float[Array, "6 m"]
    shape_mid: Float[Array, "6 m"]
    frequency: Float[Array, "6 m"]
    damping: Float[Array, "6 m"]


class AbstractRodModel(eqx.Module):
    """How the six rods move. Every method acts on all six rods at once.

    `rods` holds the physical parameters (`Rods`), `lengths` the nominal rod lengths
    (m, shape `(6,)`), `inputs` the `RodInputs` at the current time.
    """

    name: ClassVar[str]

    @abc.abstractmethod
    def n_coordinates(self, n_modes: int) -> int:
        """Modal coordinates per rod for `n_modes` retained modes (static)."""

    @abc.abstractmethod
    def rest_state(self, rods: Rods) -> eqx.Module:
        """The rods at rest."""

    @abc.abstractmethod
    def top_motion(
        self, rods: Rods, lengths: Float[Array, "6"], state, inputs: RodInputs
    ) -> tuple[Float[Array, "6"], Float[Array, "6"]]:
        """Top-end displacement `u_R` (m) and velocity `u̇_R` (m/s) that the hinge sees."""

    @abc.abstractmethod
    def rates(
        self,
        rods: Rods,
        lengths: Float[Array, "6"],
        state,
        inputs: RodInputs,
        force: Float[Array, "6"],
    ):
        """Time derivative of the rod state under the hinge forces `force` (N)."""

    @abc.abstractmethod
    def midsection(
        self, rods: Rods, lengths: Float[Array, "6"], state, inputs: RodInputs
    ) -> Float[Array, "6"]:
        """Axial displacement of each rod's midsection `u(l/2)` (m)."""

    def coupled_rates(self, hexapod, state, inputs: RodInputs, force, wrench):
        """Time derivatives of the platform and of the rods together: `(d_platform,
        d_rods)`. `hexapod` is the `Hexapod` (platform, geometry, kinematics), `state` its
        `State`, `force` the hinge forces (N), `wrench = (f, moment)` their resultant on
        the platform with any external wrench added.

        By default the rods act on the platform only through the hinge forces, so the two
        are independent given `force`: Euler's equations for the platform and `rates` for
        the rods. A rod model whose rods move with the platform joints (bending) adds
        inertia to the platform and overrides this to eliminate the accelerations
        together."""
        d_platform = platform_rates(
            hexapod.platform, state.platform, wrench[0], wrench[1], hexapod.kinematics
        )
        d_rods = self.rates(hexapod.rods, hexapod.rod_lengths, state.rods, inputs, force)
        return d_platform, d_rods

    def modal_blocks(self, rods: Rods, lengths: Float[Array, "6"]) -> ModalBlocks:
        """The modal constants of the linear model (stiffness at zero amplitude).

        Raises `ValueError` for a model without a second-order form."""
        raise ValueError(
            f"variant={self.name!r}: the rods have no second-order (mass, damping, stiffness) form"
        )


class AbstractModalRodModel(AbstractRodModel):
    """Second-order modal rods: state `RodState` (`u_R`, `u̇_R` and `m` modal
    coordinates per rod), equations of the module docstring over the coordinates of
    `constants`. The `1 + m` mass matrix of each rod is eliminated in closed form: a
    Schur complement on `ü_R` with the effective top-end mass
    `m_j + m_r/3 − Σ g^R²` (> 0, the truncated modes' share of the rod mass)."""

    @abc.abstractmethod
    def constants(
        self, m_r: Float[Array, "6"], stiffness: Float[Array, "6"], n_modes: int
    ) -> tuple[Float[Array, "6 m"], Float[Array, "6 m"], Float[Array, "6 m"], Float[Array, "6 m"]]:
        """`(g^R, g^0, φ(l/2), p)` of the modal coordinates for rod mass `m_r` (kg) and
        stiffness `C` (N/m), shape `(6, m)`."""

    @abc.abstractmethod
    def damping(self, modal_damping: Float[Array, "6 n"]) -> Float[Array, "6 m"]:
        """Damping ratios of the modal coordinates from the N modal damping ratios."""

    @abc.abstractmethod
    def mode_shapes(
        self, n_modes: int, position: Float[ArrayLike, "*k"]
    ) -> tuple[Float[Array, "*k m"], Float[Array, "*k m"]]:
        """`(s, s')`: the modal coordinates' shapes along the rod at `position` `ξ = x/l`
        (0 at the base end, 1 at the top), `φ(x) = √(2/m_r)·s(ξ)`, and their slopes
        `∂φ/∂x = √(2/m_r)·s'(ξ)/l` (dimensionless `s`, `s' = ds/dξ`)."""

    def field(
        self,
        rods: Rods,
        lengths: Float[Array, "6"],
        state: RodState,
        inputs: RodInputs,
        rates: RodState,
        rod: Int[ArrayLike, " k"],
        position: Float[ArrayLike, " k"],
    ) -> tuple[Float[Array, " k"], Float[Array, " k"], Float[Array, " k"]]:
        """The axial field of rod `rod[j]` (0-based) at `position[j]` (`x/l`):
        displacement `u = u_0 (1 − ξ) + u_R ξ + Σ q φ(x)` (m), elastic strain
        `ε = ∂u/∂x − d/l` (1; the drive's length change acts as a uniform eigenstrain,
        as in the elastic force `C (u_R − u_0 − d)`) and acceleration
        `ü = ü_0 (1 − ξ) + ü_R ξ + Σ q̈ φ(x)` (m/s²). `rates` is the time derivative of
        `state` (its `top_rate` is `ü_R`, its `modal_rate` `q̈`)."""
        rod = jnp.asarray(rod)
        xi = jnp.asarray(position, dtype=float)
        m_r = rod_mass(rods, lengths)[rod]
        length = lengths[rod]
        shape, slope = self.mode_shapes(rods.n_modes, xi)
        root = jnp.sqrt(2.0 / m_r)[:, None]
        base, top = inputs.base[rod], state.top[rod]
        modal = state.modal[rod]
        disp = base * (1 - xi) + top * xi + jnp.sum(modal * root * shape, -1)
        strain = (top - base - inputs.drive[rod]) / length + jnp.sum(
            modal * root * slope, -1
        ) / length
        accel = (
            inputs.base_accel[rod] * (1 - xi)
            + rates.top_rate[rod] * xi
            + jnp.sum(rates.modal_rate[rod] * root * shape, -1)
        )
        return disp, strain, accel

    def rest_state(self, rods: Rods) -> RodState:
        zero6 = jnp.zeros(6)
        zero = jnp.zeros((6, self.n_coordinates(rods.n_modes)))
        return RodState(zero6, zero6, zero, zero)

    def top_motion(self, rods, lengths, state: RodState, inputs):
        return state.top, state.top_rate

    def _forcing(self, p, g_base, xi, state: RodState, base_accel):
        # Right-hand side of the modal equations without the top-end acceleration.
        return -g_base * base_accel[:, None] - 2.0 * xi * p * state.modal_rate - p * p * state.modal

    def rates(self, rods, lengths, state: RodState, inputs, force) -> RodState:
        m_r = rod_mass(rods, lengths)
        elong = state.top - inputs.base - inputs.drive
        elong_rate = state.top_rate - inputs.base_rate - inputs.drive_rate
        c = rods.stiffness.secant(jnp.abs(elong))  # also sets E(A), hence p(A)
        g_top, g_base, _, p = self.constants(m_r, c, rods.n_modes)
        xi = self.damping(rods.modal_damping)
        rhs_top = (
            -(m_r / 6.0) * inputs.base_accel - c * elong - rods.drive_damping * elong_rate - force
        )
        rhs_modal = self._forcing(p, g_base, xi, state, inputs.base_accel)
        top_mass = rods.joint_mass + m_r / 3.0 - jnp.sum(g_top * g_top, axis=-1)
        top_accel = (rhs_top - jnp.sum(g_top * rhs_modal, axis=-1)) / top_mass
        modal_accel = rhs_modal - g_top * top_accel[:, None]
        return RodState(state.top_rate, top_accel, state.modal_rate, modal_accel)

    def modal_accelerations(
        self,
        rods: Rods,
        lengths: Float[Array, "6"],
        state: RodState,
        top_accel: Float[Array, "6"],
        base_accel: Float[Array, "6"],
        amplitude: Float[Array, "6"] | None = None,
    ) -> Float[Array, "6 m"]:
        """`q̈ = −g^R ü_R − g^0 ü_0 − 2 ξ p q̇ − p² q` with the end accelerations
        prescribed (the modal equations alone; stiffness at `amplitude`, default 0)."""
        m_r = rod_mass(rods, lengths)
        amplitude = jnp.zeros(6) if amplitude is None else amplitude
        g_top, g_base, _, p = self.constants(m_r, rods.stiffness.secant(amplitude), rods.n_modes)
        xi = self.damping(rods.modal_damping)
        return self._forcing(p, g_base, xi, state, base_accel) - g_top * top_accel[:, None]

    def midsection(self, rods, lengths, state: RodState, inputs) -> Float[Array, "6"]:
        """`u_mid = (u_0 + u_R)/2 + Σ_j q_j φ_j(l/2)` (m)."""
        m_r = rod_mass(rods, lengths)
        _, _, shape_mid, _ = self.constants(m_r, rods.stiffness.nominal(), rods.n_modes)
        return 0.5 * (inputs.base + state.top) + jnp.sum(state.modal * shape_mid, axis=-1)

    def modal_blocks(self, rods, lengths) -> ModalBlocks:
        m_r = rod_mass(rods, lengths)
        g_top, g_base, shape_mid, p = self.constants(m_r, rods.stiffness.nominal(), rods.n_modes)
        return ModalBlocks(g_top, g_base, shape_mid, p, self.damping(rods.modal_damping))


class ConsistentRodModel(AbstractModalRodModel):
    """The consistent modal rod (the default): the top end `u_R` and the N fixed–fixed
    modes `q_i`, `g^R_i = √(2 m_r)(−1)^{i+1}/(iπ)`, `g^0_i = √(2 m_r)/(iπ)`,
    `p_i = iπ √(C/m_r)`, `φ_i(l/2) = √(2/m_r) sin(iπ/2)`. Held at the top end, its
    transfer `u_R → u_mid` is exactly the corrected `W1(s)` of paper 000 eq. 9."""

    name: ClassVar[str] = "consistent"

    def n_coordinates(self, n_modes: int) -> int:
        return int(n_modes)

    def constants(self, m_r, stiffness, n_modes):
        g_top, g_base, shape_mid = coupling_constants(m_r, n_modes)
        return g_top, g_base, shape_mid, modal_frequencies(stiffness, m_r, n_modes)

    def damping(self, modal_damping):
        return modal_damping

    def mode_shapes(self, n_modes, position):
        i = mode_numbers(n_modes)
        arg = jnp.pi * jnp.asarray(position, dtype=float)[..., None] * i
        return jnp.sin(arg), i * jnp.pi * jnp.cos(arg)


# The rod models a configuration can name (`[model] variant` in a robot TOML), by their
# `name`. Each variant's module registers its class; the base names none of them.
ROD_MODELS: dict[str, type[AbstractRodModel]] = {}


def register_rod_model(cls: type[AbstractRodModel]) -> type[AbstractRodModel]:
    """Make `cls` selectable by its `name` (a class decorator for rod variants)."""
    ROD_MODELS[cls.name] = cls
    return cls


def variant_names() -> tuple[str, ...]:
    """The names of the registered rod models, in registration order."""
    return tuple(ROD_MODELS)


def rod_model(variant: str | AbstractRodModel) -> AbstractRodModel:
    """The rod model named `variant` (`"consistent"`, `"printed"`,
    `"static_correction"`), or `variant` itself if it is one. Raises `ValueError` for an
    unknown name."""
    if isinstance(variant, AbstractRodModel):
        return variant
    if variant not in ROD_MODELS:
        raise ValueError(f"variant must be one of {variant_names()}, got {variant!r}")
    return ROD_MODELS[variant]()


register_rod_model(ConsistentRodModel)
