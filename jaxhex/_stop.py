"""A drive coming to rest on its stop: paper 001's closed form (eq. 3–4), corrected.

When the master drive meets its stop at speed `V_0`, the drive's moving mass `m_1`
and the mass `m_2` it strikes move together (`m_e = m_1 + m_2`) at the entry speed
`V_e = V_0 m_1/(m_1 + m_2)`, pressed by the constant force `F_c = p_0 S` of the supply
pressure on the piston (paper 001 eq. 3; docs/model.md, "The drive on the stop"):

    m_e δ̈ + b_e δ̇ + c_e δ = F_c 1(t),    δ(0) = 0,    δ̇(0) = V_e,

with `δ` (m) the deformation of the stop. With `K = F_c/c_e` (m), `T = sqrt(m_e/c_e)`
(s) and `ξ = b_e/(2 sqrt(m_e c_e))`, the underdamped (`0 ≤ ξ < 1`) solution is

    δ(t) = K + R e^{−ξt/T} sin(ω_d t + φ),    ω_d = sqrt(1 − ξ²)/T,
    R = sqrt(T²V_e² − 2ξTV_eK + K²)/sqrt(1 − ξ²),
    φ = atan2(−K sqrt(1 − ξ²), T V_e − ξK).

Paper 001 prints this as eq. 4 without the `sin`, and with the phase as the principal
branch `arctan(sqrt(1 − ξ²)/(ξ − T V_e/K))`, which loses the quadrant: it is off by `π`
whenever `T V_e − ξK < 0`. `stop_response` is the corrected form;
`stop_response_printed` keeps the printed `arctan` (with the `sin` restored) so the
branch error can be shown.

All functions are pure `jax.numpy` and work under `jit`, `vmap` and `grad`. Parameters
are checked (raising `ValueError`) only when their values are concrete, i.e. outside
`jit`/`vmap`/`grad` tracing.
"""

from typing import Self

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float


def _is_concrete(*xs) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in xs)


class StopDrive(eqx.Module):
    """Parameters of a drive positioning on its stop (paper 001 eq. 3; docs/model.md).

    **Arguments** (each converted to a float array; all are broadcast to one common
    shape, so a batch of drives is built by passing arrays, e.g. for `jax.vmap`):

    - `m1`: moving mass of the drive (kg), `> 0`.
    - `m2`: mass the drive strikes and carries along (kg), `> 0`.
    - `b_e`: equivalent damping of the stop (N·s/m), `≥ 0`.
    - `c_e`: equivalent stiffness of the stop (N/m), `> 0`.
    - `F_c`: constant pressing force `p_0 S` (N); see `StopDrive.from_pressure`.
    - `V_0`: speed of the drive when it meets the stop (m/s).

    Raises `ValueError` (when the values are concrete) if a mass or the stiffness is
    not positive, the damping is negative, or the damping ratio `ξ ≥ 1` (the closed
    form is for the underdamped case only).
    """

    m1: Float[Array, "..."]
    m2: Float[Array, "..."]
    b_e: Float[Array, "..."]
    c_e: Float[Array, "..."]
    F_c: Float[Array, "..."]
    V_0: Float[Array, "..."]

    def __init__(
        self,
        m1: ArrayLike,
        m2: ArrayLike,
        b_e: ArrayLike,
        c_e: ArrayLike,
        F_c: ArrayLike,
        V_0: ArrayLike,
    ):
        fields = [jnp.asarray(x, dtype=float) for x in (m1, m2, b_e, c_e, F_c, V_0)]
        self.m1, self.m2, self.b_e, self.c_e, self.F_c, self.V_0 = jnp.broadcast_arrays(*fields)
        _validate(self)

    @classmethod
    def from_pressure(
        cls,
        m1: ArrayLike,
        m2: ArrayLike,
        b_e: ArrayLike,
        c_e: ArrayLike,
        pressure: ArrayLike,
        area: ArrayLike,
        V_0: ArrayLike,
    ) -> Self:
        """Build from the supply pressure `p_0` (Pa) and piston area `S` (m²).

        The pressing force is `F_c = p_0 S` (N); the other arguments are as for
        `StopDrive`.
        """
        force = jnp.asarray(pressure, dtype=float) * jnp.asarray(area, dtype=float)
        return cls(m1, m2, b_e, c_e, force, V_0)

    @property
    def mass(self) -> Float[Array, "..."]:
        """`m_e = m_1 + m_2` (kg), the mass moving on the stop."""
        return self.m1 + self.m2

    @property
    def entry_speed(self) -> Float[Array, "..."]:
        """`V_e = V_0 m_1/(m_1 + m_2)` (m/s), the common speed after the impact."""
        return self.V_0 * self.m1 / self.mass

    @property
    def gain(self) -> Float[Array, "..."]:
        """`K = F_c/c_e` (m), the static deformation of the stop."""
        return self.F_c / self.c_e

    @property
    def time_constant(self) -> Float[Array, "..."]:
        """`T = sqrt(m_e/c_e)` (s), the inverse undamped natural frequency."""
        return jnp.sqrt(self.mass / self.c_e)

    @property
    def damping_ratio(self) -> Float[Array, "..."]:
        """`ξ = b_e/(2 sqrt(m_e c_e))` (dimensionless)."""
        return self.b_e / (2.0 * jnp.sqrt(self.mass * self.c_e))

    @property
    def damped_frequency(self) -> Float[Array, "..."]:
        """`ω_d = sqrt(1 − ξ²)/T` (rad/s), the damped natural frequency."""
        return jnp.sqrt(1.0 - self.damping_ratio**2) / self.time_constant


def _validate(drive: StopDrive) -> None:
    """Raise `ValueError` for unphysical or non-underdamped parameters, if concrete."""
    if not _is_concrete(drive.m1, drive.m2, drive.b_e, drive.c_e):
        return
    checks = (
        (drive.m1 > 0, "m1 (kg) must be > 0"),
        (drive.m2 > 0, "m2 (kg) must be > 0"),
        (drive.c_e > 0, "c_e (N/m) must be > 0"),
        (drive.b_e >= 0, "b_e (N·s/m) must be >= 0"),
    )
    for ok, message in checks:
        if not bool(jnp.all(ok)):
            raise ValueError(f"StopDrive: {message}")
    xi = drive.damping_ratio
    if not bool(jnp.all(xi < 1.0)):
        raise ValueError(
            "StopDrive: damping ratio ξ = b_e/(2 sqrt(m_e c_e)) must be < 1 (the "
            "closed form is for the underdamped case), got max ξ = "
            f"{float(jnp.max(xi)):.6g}"
        )


def _amplitude(drive: StopDrive) -> Float[Array, "..."]:
    """`R = sqrt(T²V_e² − 2ξTV_eK + K²)/sqrt(1 − ξ²)` (m)."""
    K, T, xi, V_e = (
        drive.gain,
        drive.time_constant,
        drive.damping_ratio,
        drive.entry_speed,
    )
    TV = T * V_e
    return jnp.sqrt(TV**2 - 2.0 * xi * TV * K + K**2) / jnp.sqrt(1.0 - xi**2)


def _oscillation(drive: StopDrive, t: ArrayLike, phase) -> Float[Array, "..."]:
    """`K + R e^{−ξt/T} sin(ω_d t + phase)` (m)."""
    t = jnp.asarray(t, dtype=float)
    K, T, xi = drive.gain, drive.time_constant, drive.damping_ratio
    envelope = _amplitude(drive) * jnp.exp(-xi * t / T)
    return K + envelope * jnp.sin(drive.damped_frequency * t + phase)


def stop_response(drive: StopDrive, t: ArrayLike) -> Float[Array, "..."]:
    """Deformation `δ(t)` (m) of the stop: paper 001 eq. 4, corrected.

    `δ = K + R e^{−ξt/T} sin(ω_d t + φ)` with `φ = atan2(−K sqrt(1 − ξ²), T V_e − ξK)`,
    the exact solution of `m_e δ̈ + b_e δ̇ + c_e δ = F_c`, `δ(0) = 0`, `δ̇(0) = V_e`,
    for `0 ≤ ξ < 1` (docs/model.md, The drive on the stop).

    **Arguments:**

    - `drive`: a `StopDrive`.
    - `t`: time(s) since the drive met the stop (s), `t ≥ 0`; any shape, broadcast
      against the drive's parameters.

    **Returns:** `δ(t)` (m), of the broadcast shape of `t` and the parameters.
    """
    _validate(drive)
    K, T, xi, V_e = (
        drive.gain,
        drive.time_constant,
        drive.damping_ratio,
        drive.entry_speed,
    )
    phase = jnp.arctan2(-K * jnp.sqrt(1.0 - xi**2), T * V_e - xi * K)
    return _oscillation(drive, t, phase)


def stop_response_printed(drive: StopDrive, t: ArrayLike) -> Float[Array, "..."]:
    """`δ(t)` (m) with paper 001's printed phase (eq. 4), the missing `sin` restored.

    `δ = K + R e^{−ξt/T} sin(ω_d t + arctan(sqrt(1 − ξ²)/(ξ − T V_e/K)))`.

    The principal-branch `arctan` gives the correct phase `φ` only when
    `T V_e − ξK > 0`. Otherwise it returns `φ + π`, so the oscillating part has the
    wrong sign: `δ(0) = 2K` instead of `0`, and `δ̇(0) ≠ V_e`. Kept to demonstrate the
    branch error; use `stop_response`. Arguments and returns as for `stop_response`
    (needs `K ≠ 0`).
    """
    _validate(drive)
    K, T, xi, V_e = (
        drive.gain,
        drive.time_constant,
        drive.damping_ratio,
        drive.entry_speed,
    )
    phase = jnp.arctan(jnp.sqrt(1.0 - xi**2) / (xi - T * V_e / K))
    return _oscillation(drive, t, phase)


def stop_settling_time(drive: StopDrive, tol: ArrayLike = 0.02) -> Float[Array, "..."]:
    """Envelope settling time (s): `t_s = T/ξ · ln(R/(tol·|K|))`.

    After `t_s` the envelope `R e^{−ξt/T}` of the closed form is below `tol·|K|`, so
    `|δ − K| ≤ tol·|K|` for all `t ≥ t_s` (a bound: `δ` itself may enter the band
    earlier). Since `R ≥ |K|`, `t_s ≥ T/ξ · ln(1/tol) > 0`; it is `inf` for `ξ = 0`.

    **Arguments:**

    - `drive`: a `StopDrive`.
    - `tol`: relative half-width of the band around `K` (dimensionless), default 2 %.

    **Returns:** `t_s` (s), of the drive's parameter shape.
    """
    _validate(drive)
    K, T, xi = drive.gain, drive.time_constant, drive.damping_ratio
    tol = jnp.asarray(tol, dtype=float)
    return T / xi * jnp.log(_amplitude(drive) / (tol * jnp.abs(K)))


def stop_ode_rhs(t: ArrayLike, y: Float[Array, "2"], drive: StopDrive) -> Float[Array, "2"]:
    """Right-hand side of paper 001 eq. 3, `d/dt (δ, δ̇)`, as a diffrax vector field.

    `δ̈ = (F_c − b_e δ̇ − c_e δ)/m_e`: the force step `F_c 1(t)` is taken as applied
    from the start of the solve (integrate from `t = 0` with `y0 = (0, V_e)`).

    **Arguments:**

    - `t`: time (s), unused (the system is autonomous for `t ≥ 0`).
    - `y`: state `(δ, δ̇)` in (m, m/s), shape `(..., 2)`.
    - `drive`: a `StopDrive` (diffrax's `args`).

    **Returns:** `(δ̇, δ̈)` in (m/s, m/s²), the shape of `y`.
    """
    del t
    y = jnp.asarray(y)
    delta, rate = y[..., 0], y[..., 1]
    accel = (drive.F_c - drive.b_e * rate - drive.c_e * delta) / drive.mass
    return jnp.stack([rate, accel], axis=-1)
