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

Paper 001 recommends braking devices and hydrostatic hinges that turn the stop
"from the oscillating to the aperiodic or near-aperiodic", i.e. `ξ ≥ 1`. With
`y = δ − K`, `y(0) = −K`, `ẏ(0) = V_e`, `σ = ξ/T`:

- critically damped (`ξ = 1`): `y = (−K + (V_e − K/T) t) e^{−t/T}`;
- overdamped (`ξ > 1`), `ω = sqrt(ξ² − 1)/T`:
  `y = e^{−σt} [−K cosh ωt + (V_e − σK) sinh(ωt)/ω]`, evaluated as
  `e^{(ω−σ)t} [−K (1 + e^{−2ωt})/2 + (V_e − σK) (1 − e^{−2ωt})/(2ω)]` so that it
  neither overflows for large `ωt` nor loses digits as `ξ → 1⁺` (`expm1`).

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
    not positive or the damping is negative. Every damping ratio `ξ ≥ 0` is allowed:
    underdamped, critically damped and overdamped stops each have their closed form.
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
        """`ω_d = sqrt(1 − ξ²)/T` (rad/s), the damped natural frequency; 0 for `ξ ≥ 1`
        (no oscillation)."""
        return jnp.sqrt(jnp.maximum(1.0 - self.damping_ratio**2, 0.0)) / self.time_constant


def _validate(drive: StopDrive) -> None:
    """Raise `ValueError` for unphysical parameters, if concrete."""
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


def _require_underdamped(drive: StopDrive, who: str) -> None:
    """Raise `ValueError` for `ξ ≥ 1` (if concrete): `who` has no meaning there."""
    if not _is_concrete(drive.m1, drive.m2, drive.b_e, drive.c_e):
        return
    xi = drive.damping_ratio
    if not bool(jnp.all(xi < 1.0)):
        raise ValueError(
            f"{who}: needs an underdamped stop, damping ratio ξ = b_e/(2 sqrt(m_e c_e)) "
            f"< 1; got max ξ = {float(jnp.max(xi)):.6g}"
        )


def _underdamped_xi(xi):
    # Branch inputs kept inside their domain, so that the unselected branches of
    # `jnp.where` are finite and give zero (not NaN) gradients.
    return jnp.where(xi < 1.0, xi, 0.5)


def _overdamped_xi(xi):
    return jnp.where(xi > 1.0, xi, 2.0)


def _amplitude(drive: StopDrive, xi=None) -> Float[Array, "..."]:
    """`R = sqrt(T²V_e² − 2ξTV_eK + K²)/sqrt(1 − ξ²)` (m), underdamped."""
    K, T, V_e = drive.gain, drive.time_constant, drive.entry_speed
    xi = drive.damping_ratio if xi is None else xi
    TV = T * V_e
    return jnp.sqrt(TV**2 - 2.0 * xi * TV * K + K**2) / jnp.sqrt(1.0 - xi**2)


def _oscillation(drive: StopDrive, t: ArrayLike, phase, xi=None) -> Float[Array, "..."]:
    """`K + R e^{−ξt/T} sin(ω_d t + phase)` (m), underdamped."""
    t = jnp.asarray(t, dtype=float)
    K, T = drive.gain, drive.time_constant
    xi = drive.damping_ratio if xi is None else xi
    envelope = _amplitude(drive, xi) * jnp.exp(-xi * t / T)
    return K + envelope * jnp.sin(jnp.sqrt(1.0 - xi**2) / T * t + phase)


def _underdamped(drive: StopDrive, t, xi) -> Float[Array, "..."]:
    K, T, V_e = drive.gain, drive.time_constant, drive.entry_speed
    phase = jnp.arctan2(-K * jnp.sqrt(1.0 - xi**2), T * V_e - xi * K)
    return _oscillation(drive, t, phase, xi)


def _critical(drive: StopDrive, t) -> Float[Array, "..."]:
    """`K + (−K + (V_e − K/T) t) e^{−t/T}` (m), written as the series in
    `w = (1 − ξ²)/T²` of `e^{−σt} [y_0 cos(√w t) + (ẏ_0 + σ y_0) sin(√w t)/√w]` to
    second order, so that at `ξ = 1` (where `w = 0`) the derivatives with respect to the
    parameters are those of the analytic solution too."""
    K, T, V_e, xi = drive.gain, drive.time_constant, drive.entry_speed, drive.damping_ratio
    sigma = xi / T
    x = (1.0 - xi**2) / T**2 * t**2
    cos_part = 1.0 - x / 2.0 + x**2 / 24.0
    sin_part = t * (1.0 - x / 6.0 + x**2 / 120.0)
    return K + jnp.exp(-sigma * t) * (-K * cos_part + (V_e - sigma * K) * sin_part)


def _overdamped(drive: StopDrive, t, xi) -> Float[Array, "..."]:
    K, T, V_e = drive.gain, drive.time_constant, drive.entry_speed
    sigma, omega = xi / T, jnp.sqrt(xi**2 - 1.0) / T
    fast = -jnp.expm1(-2.0 * omega * t)  # 1 − e^{−2ωt}, exact as ωt → 0
    return K + jnp.exp((omega - sigma) * t) * (
        -K * (1.0 - 0.5 * fast) + (V_e - sigma * K) * fast / (2.0 * omega)
    )


def stop_response(drive: StopDrive, t: ArrayLike) -> Float[Array, "..."]:
    """Deformation `δ(t)` (m) of the stop: paper 001 eq. 4, corrected, for every `ξ ≥ 0`.

    The exact solution of `m_e δ̈ + b_e δ̇ + c_e δ = F_c`, `δ(0) = 0`, `δ̇(0) = V_e`:
    for `0 ≤ ξ < 1`, `δ = K + R e^{−ξt/T} sin(ω_d t + φ)` with
    `φ = atan2(−K sqrt(1 − ξ²), T V_e − ξK)`; for `ξ = 1` and `ξ > 1` the critically
    damped and overdamped forms of the module notes (docs/model.md, The drive on the
    stop). The branch is chosen per element with `jnp.where`, so a batch may mix them
    and gradients are finite in each.

    **Arguments:**

    - `drive`: a `StopDrive`.
    - `t`: time(s) since the drive met the stop (s), `t ≥ 0`; any shape, broadcast
      against the drive's parameters.

    **Returns:** `δ(t)` (m), of the broadcast shape of `t` and the parameters.
    """
    _validate(drive)
    t = jnp.asarray(t, dtype=float)
    xi = drive.damping_ratio
    under = _underdamped(drive, t, _underdamped_xi(xi))
    over = _overdamped(drive, t, _overdamped_xi(xi))
    return jnp.where(xi < 1.0, under, jnp.where(xi > 1.0, over, _critical(drive, t)))


def stop_response_printed(drive: StopDrive, t: ArrayLike) -> Float[Array, "..."]:
    """`δ(t)` (m) with paper 001's printed phase (eq. 4), the missing `sin` restored.

    `δ = K + R e^{−ξt/T} sin(ω_d t + arctan(sqrt(1 − ξ²)/(ξ − T V_e/K)))`.

    The principal-branch `arctan` gives the correct phase `φ` only when
    `T V_e − ξK > 0`. Otherwise it returns `φ + π`, so the oscillating part has the
    wrong sign: `δ(0) = 2K` instead of `0`, and `δ̇(0) ≠ V_e`. Kept to demonstrate the
    branch error; use `stop_response`. Arguments and returns as for `stop_response`
    (needs `K ≠ 0`); the printed form is underdamped only (`ValueError` for `ξ ≥ 1`).
    """
    _validate(drive)
    _require_underdamped(drive, "stop_response_printed")
    K, T, xi, V_e = (
        drive.gain,
        drive.time_constant,
        drive.damping_ratio,
        drive.entry_speed,
    )
    phase = jnp.arctan(jnp.sqrt(1.0 - xi**2) / (xi - T * V_e / K))
    return _oscillation(drive, t, phase)


def stop_settling_time(drive: StopDrive, tol: ArrayLike = 0.02) -> Float[Array, "..."]:
    """A time (s) after which `|δ(t) − K| ≤ tol·|K|` for good.

    - Underdamped (`ξ < 1`): the envelope bound `t_s = T/ξ · ln(R/(tol·|K|))`, after
      which the envelope `R e^{−ξt/T}` is below `tol·|K|` (`δ` itself may enter the band
      earlier). Since `R ≥ |K|`, `t_s ≥ T/ξ · ln(1/tol) > 0`; it is `inf` for `ξ = 0`.
    - Critically damped and overdamped (`ξ ≥ 1`): `y = δ − K` is a sum of two decaying
      exponentials (or `(a + bt) e^{−t/T}`), which has at most one extremum; after it
      `|y|` decreases monotonically. `t_s` is the exact last time `|y| = tol·|K|`,
      found by bisection (80 halvings) on the monotone tail; its derivative is the
      implicit one, `−(∂|y|/∂θ)/(∂|y|/∂t)`.

    **Arguments:**

    - `drive`: a `StopDrive`.
    - `tol`: relative half-width of the band around `K` (dimensionless), default 2 %.

    **Returns:** `t_s` (s), of the drive's parameter shape.
    """
    _validate(drive)
    K, T, xi = drive.gain, drive.time_constant, drive.damping_ratio
    tol = jnp.asarray(tol, dtype=float)
    xi_u = _underdamped_xi(xi)
    envelope = T / xi_u * jnp.log(_amplitude(drive, xi_u) / (tol * jnp.abs(K)))
    aperiodic = _aperiodic_settling(drive, tol)
    return jnp.where(xi < 1.0, envelope, aperiodic)


def _aperiodic_deviation(drive: StopDrive, t) -> Float[Array, "..."]:
    """`|δ(t) − K|` (m) for `ξ ≥ 1` (overdamped form with `ξ` kept above 1, critical
    form at `ξ = 1`)."""
    xi = drive.damping_ratio
    over = _overdamped(drive, t, _overdamped_xi(xi))
    return jnp.abs(jnp.where(xi > 1.0, over, _critical(drive, t)) - drive.gain)


def _aperiodic_settling(drive: StopDrive, tol) -> Float[Array, "..."]:
    K, T, V_e = drive.gain, drive.time_constant, drive.entry_speed
    xi = jnp.maximum(drive.damping_ratio, 1.0)
    sigma, omega = xi / T, jnp.sqrt(xi**2 - 1.0) / T
    slow, fast = sigma - omega, sigma + omega  # decay rates of the two exponentials
    y0, v0 = -K, V_e
    target = tol * jnp.abs(K)
    # The one extremum of y = A e^{−slow t} + B e^{−fast t}: e^{2ωt} = 1 + 2ω q with
    # q = v0/(slow (v0 + fast y0)); as ω → 0 (critical damping) t → q.
    q = v0 / (slow * (v0 + fast * y0))
    arg = 2.0 * omega * q
    safe = jnp.where(arg > -1.0, arg, 0.0)
    small = jnp.abs(safe) < 1e-8
    t_ext = jnp.where(
        small, q * (1.0 - 0.5 * safe), jnp.log1p(safe) / jnp.where(small, 1.0, 2.0 * omega)
    )
    t_ext = jnp.where((arg > -1.0) & (t_ext > 0.0), t_ext, 0.0)
    # Upper end: |y| ≤ (|y0| + |v0 + σ y0| t) e^{−slow t}
    #              ≤ (|y0| + 2|v0 + σ y0|/(e·slow)) e^{−slow t/2}, below `target` there.
    b = jnp.abs(v0 + sigma * y0)
    bound = (jnp.abs(y0) + 2.0 * b / (jnp.e * slow)) / target
    hi = jnp.maximum(2.0 / slow * jnp.log(jnp.maximum(bound, 1.0)), t_ext)
    d = jax.lax.stop_gradient(drive)
    peak_above = _aperiodic_deviation(d, t_ext) > jax.lax.stop_gradient(target)
    # |y| falls monotonically on [t_ext, hi] if the extremum is above the band; else the
    # last crossing is the first one, on the monotone start [0, t_ext].
    lo0 = jax.lax.stop_gradient(jnp.where(peak_above, t_ext, 0.0))
    up0 = jax.lax.stop_gradient(jnp.where(peak_above, hi, t_ext))
    up0 = jnp.where(t_ext > 0.0, up0, jax.lax.stop_gradient(hi))

    def body(_, bounds):
        lo, up = bounds
        mid = 0.5 * (lo + up)
        above = _aperiodic_deviation(d, mid) > jax.lax.stop_gradient(target)
        return jnp.where(above, mid, lo), jnp.where(above, up, mid)

    _, up = jax.lax.fori_loop(0, 80, body, (lo0, up0))
    t_s = jax.lax.stop_gradient(up)
    # Implicit derivative of |y(t_s; θ)| = tol |K(θ)|.
    g = _aperiodic_deviation(drive, t_s) - target
    g_t = jax.grad(lambda tt: jnp.sum(_aperiodic_deviation(d, tt)))(t_s)
    return t_s - (g - jax.lax.stop_gradient(g)) / jax.lax.stop_gradient(g_t)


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
