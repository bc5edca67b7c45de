"""Excitations: drive length changes `d_k(t)` and base-end motions `u_0k(t)`.

Every signal is an `equinox.Module` returning the six rods' values at time `t`; its
first and second time derivatives come from forward-mode differentiation of that one
function, so there is a single source of truth for each signal and the derivatives
are exact. Signals are PyTrees: their amplitudes, times and samples can be vmapped
and differentiated.

References: paper 000 eq. 1 (harmonic end motions with phase ψ0), Fig. 10 (impulse in
one rod) and Fig. 11 (sequential packet over rods 1…6); paper 001 (step force on the
stop).
"""

from __future__ import annotations

import abc
from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._base import _validation as check
from ._rods._rod import RodInputs


def _vec(x, what: str | None = None, domain: str = "any") -> Array:
    """`x` broadcast to `(6,)`; with `what`, first checked to be numbers in `domain`
    (`_validation.per_rod`: concrete values only, a traced one passes as it is)."""
    if what is not None:
        return check.per_rod(x, what, domain)
    return jnp.broadcast_to(jnp.asarray(x, dtype=float), (6,))


class AbstractSignal(eqx.Module):
    """A signal for the six rods: `signal(t)` has shape `(6,)` (m)."""

    @abc.abstractmethod
    def __call__(self, t: Float[ArrayLike, ""]) -> Float[Array, "6"]:
        """Value at time `t` (s)."""

    def derivatives(self, t) -> tuple[Float[Array, "6"], Float[Array, "6"], Float[Array, "6"]]:
        """`(value, first, second)` time derivatives at `t` (m, m/s, m/s²)."""
        t = jnp.asarray(t, dtype=float)

        def first(tt):
            return jax.jvp(self, (tt,), (jnp.ones_like(tt),))

        (value, rate), (_, accel) = jax.jvp(first, (t,), (jnp.ones_like(t),))
        return value, rate, accel

    def breakpoints(self) -> Array:
        """Times (s) where the signal or its derivatives jump (for the step controller)."""
        return jnp.zeros((0,))


class Zero(AbstractSignal):
    """No input."""

    def __call__(self, t):
        return jnp.zeros(6) + 0.0 * t


class AbstractPulse(AbstractSignal):
    """One pulse per rod, `A_k f((t − t_k)/τ_k)` for `t_k ≤ t ≤ t_k + τ_k`, else 0, with
    the pulse's shape `f` on the phase `[0, 1]` given by the subclass.

    **Arguments:** `amplitude` (m), `start` `t_k` (s), `duration` `τ_k` (s), each
    broadcast to `(6,)`.
    """

    amplitude: Float[Array, "6"]
    start: Float[Array, "6"]
    duration: Float[Array, "6"]

    def __init__(self, amplitude, start, duration):
        self.amplitude, self.start, self.duration = (
            _vec(amplitude, f"{type(self).__name__}: amplitude"),
            _vec(start, f"{type(self).__name__}: start", "nonnegative"),
            _vec(duration, f"{type(self).__name__}: duration", "positive"),
        )

    @abc.abstractmethod
    def shape(self, phase: Float[Array, "6"]) -> Float[Array, "6"]:
        """The pulse's shape `f(phase)` on `0 ≤ phase ≤ 1` (dimensionless)."""

    def __call__(self, t):
        phase = (t - self.start) / self.duration
        inside = (phase >= 0.0) & (phase <= 1.0)
        return jnp.where(inside, self.amplitude * self.shape(phase), 0.0)

    def breakpoints(self):
        return jnp.concatenate([self.start, self.start + self.duration])


class HalfSine(AbstractPulse):
    """Half-sine pulses: `A_k sin(π (t − t_k)/τ_k)` for `t_k ≤ t ≤ t_k + τ_k`, else 0.

    **Arguments:** `amplitude` (m), `start` `t_k` (s), `duration` `τ_k` (s), each
    broadcast to `(6,)`. One pulse per rod; a packet is a set of staggered starts.
    """

    def shape(self, phase):
        return jnp.sin(jnp.pi * phase)


class Tap(AbstractPulse):
    """Smooth taps: `A_k sin⁴(π (t − t_k)/τ_k)` for `t_k ≤ t ≤ t_k + τ_k`, else 0.

    The pulse and its first three derivatives vanish at both ends, so the acceleration
    is continuous and its spectrum falls as `1/ω³`: a tap that excites a rod's first
    modes and hardly the ones above `≈ 2/τ` (a soft-tipped hammer on a fixture, a
    shaker's single pulse). **Arguments:** `amplitude` (m), `start` `t_k` (s),
    `duration` `τ_k` (s), each broadcast to `(6,)`.
    """

    def shape(self, phase):
        return jnp.sin(jnp.pi * phase) ** 4


class Harmonic(AbstractSignal):
    """`A_k sin(ω_k t + ψ_k)` (paper 000 eq. 1). `omega` in rad/s, `phase` in rad."""

    amplitude: Float[Array, "6"]
    omega: Float[Array, "6"]
    phase: Float[Array, "6"]

    def __init__(self, amplitude, omega, phase=0.0):
        self.amplitude, self.omega, self.phase = (
            _vec(amplitude, "Harmonic: amplitude"),
            _vec(omega, "Harmonic: omega", "positive"),
            _vec(phase, "Harmonic: phase"),
        )

    def __call__(self, t):
        return self.amplitude * jnp.sin(self.omega * t + self.phase)


class Step(AbstractSignal):
    """Step of height `A_k` at `t_k`, reached through a raised-cosine ramp of length
    `rise_time` (s); `rise_time = 0` is the ideal step (derivatives zero)."""

    amplitude: Float[Array, "6"]
    start: Float[Array, "6"]
    rise_time: Float[Array, "6"]

    def __init__(self, amplitude, start=0.0, rise_time=0.0):
        self.amplitude, self.start, self.rise_time = (
            _vec(amplitude, "Step: amplitude"),
            _vec(start, "Step: start", "nonnegative"),
            _vec(rise_time, "Step: rise_time", "nonnegative"),
        )

    def __call__(self, t):
        ramped = self.rise_time > 0
        rise = jnp.where(ramped, self.rise_time, 1.0)
        s = jnp.clip((t - self.start) / rise, 0.0, 1.0)
        frac = jnp.where(ramped, 0.5 * (1.0 - jnp.cos(jnp.pi * s)), (t >= self.start) * 1.0)
        return self.amplitude * frac

    def breakpoints(self):
        return jnp.concatenate([self.start, self.start + self.rise_time])


class Sampled(AbstractSignal):
    """A sampled signal through a natural cubic spline (C², so `ü` is continuous).

    **Arguments:** `times` (s), shape `(n,)`, strictly increasing; `values` (m),
    shape `(n, 6)`. Outside `[times[0], times[-1]]` the end values are held.
    """

    times: Float[Array, " n"]
    values: Float[Array, "n 6"]
    curvature: Float[Array, "n 6"]

    def __init__(self, times, values):
        check.array(values, "Sampled: values")
        if not isinstance(times, jax.core.Tracer):
            t_np = check.array(times, "Sampled: times")
            if t_np.ndim != 1 or t_np.shape[0] < 2:
                raise ValueError(f"Sampled: need at least 2 sample times, got shape {t_np.shape}")
            if not np.all(np.isfinite(t_np)) or not np.all(np.diff(t_np) > 0):
                raise ValueError("Sampled: times must be finite and strictly increasing")
        times = jnp.asarray(times, dtype=float)
        values = jnp.asarray(values, dtype=float)
        if values.shape != (times.shape[0], 6):
            raise ValueError(
                f"Sampled: values must have shape ({times.shape[0]}, 6), got {values.shape}"
            )
        self.times, self.values = times, values
        self.curvature = _natural_spline_curvature(times, values)

    def __call__(self, t):
        # `where`, not `clip`: clip's derivative is ½ at its bounds, which would halve
        # the rate at the first and last sample.
        tt = jnp.where(
            t < self.times[0], self.times[0], jnp.where(t > self.times[-1], self.times[-1], t)
        )
        i = jnp.clip(jnp.searchsorted(self.times, tt) - 1, 0, self.times.shape[0] - 2)
        t0, t1 = self.times[i], self.times[i + 1]
        h = t1 - t0
        a = (t1 - tt) / h
        b = 1.0 - a
        y0, y1 = self.values[i], self.values[i + 1]
        m0, m1 = self.curvature[i], self.curvature[i + 1]
        return a * y0 + b * y1 + ((a**3 - a) * m0 + (b**3 - b) * m1) * h * h / 6.0


def _natural_spline_curvature(times, values):
    # Second derivatives at the knots, natural ends (M_0 = M_n = 0).
    h = jnp.diff(times)
    n = times.shape[0]
    if n == 2:
        return jnp.zeros_like(values)
    slope = jnp.diff(values, axis=0) / h[:, None]
    rhs = 6.0 * (slope[1:] - slope[:-1])
    diag = 2.0 * (h[:-1] + h[1:])
    off = h[1:-1]
    operator = lx.TridiagonalLinearOperator(diag, off, off)

    def solve(col):
        return lx.linear_solve(operator, col, lx.Tridiagonal()).value

    inner = jax.vmap(solve, in_axes=1, out_axes=1)(rhs)
    zero = jnp.zeros((1, values.shape[1]))
    return jnp.concatenate([zero, inner, zero], axis=0)


class Sum(AbstractSignal):
    """The sum of several signals."""

    terms: tuple[AbstractSignal, ...]

    def __init__(self, *terms: AbstractSignal):
        self.terms = tuple(terms)

    def __call__(self, t):
        return sum((term(t) for term in self.terms), jnp.zeros(6))

    def breakpoints(self):
        return jnp.concatenate([jnp.zeros((0,))] + [s.breakpoints() for s in self.terms])


class Delayed(AbstractSignal):
    """`signal(t − delay)`: an input that reaches the measurement `delay` (s) late."""

    signal: AbstractSignal
    delay: Float[Array, ""]

    def __call__(self, t):
        return self.signal(t - self.delay)

    def breakpoints(self):
        return self.signal.breakpoints() + self.delay


class Excitation(eqx.Module):
    """Inputs to the hexapod: the drives' length changes and the base-end motions.

    **Arguments:** `drive`: signal of `d_k(t)` (m); `base`: signal of `u_0k(t)` (m), the
    axial displacement of each rod's base end (base vibration). Either defaults to
    `Zero()`.
    """

    drive: AbstractSignal
    base: AbstractSignal

    def __init__(self, drive: AbstractSignal | None = None, base: AbstractSignal | None = None):
        for name, signal in (("drive", drive), ("base", base)):
            if signal is not None and not isinstance(signal, AbstractSignal):
                raise check.InputError(
                    f"Excitation: {name} = {check.shorten(signal)}: must be a signal "
                    "(jaxhex.HalfSine, Harmonic, …) or None"
                )
        self.drive = Zero() if drive is None else drive
        self.base = Zero() if base is None else base

    def inputs(self, t) -> RodInputs:
        """Rod inputs at time `t`: `d, ḋ, u_0, u̇_0, ü_0`."""
        d, d_rate, _ = self.drive.derivatives(t)
        u0, u0_rate, u0_accel = self.base.derivatives(t)
        return RodInputs(d, d_rate, u0, u0_rate, u0_accel)

    def breakpoints(self) -> Array:
        return jnp.concatenate([self.drive.breakpoints(), self.base.breakpoints()])


def _rod_mask(rod: int) -> np.ndarray:
    check.integer(rod, "rod", 1, 6, "rods are numbered 1…6")
    mask = np.zeros(6)
    mask[int(rod) - 1] = 1.0
    return mask


def impulse(rod: int, amplitude: float, duration: float, start: float = 0.0) -> HalfSine:
    """A half-sine pulse of `amplitude` (m) and `duration` (s) in one rod (1…6)."""
    return HalfSine(_rod_mask(rod) * amplitude, start, duration)


def packet(
    amplitude: float,
    duration: float,
    spacing: float,
    start: float = 0.0,
    rods: Sequence[int] = (1, 2, 3, 4, 5, 6),
) -> HalfSine:
    """Sequential half-sine pulses in `rods`, the j-th starting at `start + j·spacing`
    (paper 000 Fig. 11). Rods not listed get no pulse."""
    check.real(amplitude, "packet: amplitude")
    check.real(duration, "packet: duration", "positive")
    check.real(spacing, "packet: spacing", "positive")
    check.real(start, "packet: start", "nonnegative")
    rods = check.rods(rods, "packet: rods")  # integers 1…6, each once
    amp = np.zeros(6)
    starts = np.zeros(6)
    for j, rod in enumerate(rods):
        amp += _rod_mask(rod) * amplitude
        starts[int(rod) - 1] = start + j * spacing
    return HalfSine(amp, starts, duration)


_KINDS = {
    "impulse": {"rod", "amplitude", "duration", "start", "target"},
    "packet": {"amplitude", "duration", "spacing", "start", "rods", "target"},
    "harmonic": {"rod", "amplitude", "frequency", "phase", "target"},
    "step": {"rod", "amplitude", "start", "rise_time", "target"},
    "tap": {"rod", "amplitude", "duration", "start", "target"},
}
_DEFAULTS = {
    "impulse": {"rod": 1, "amplitude": 10e-6, "duration": 0.5e-3, "start": 0.0},
    "packet": {"amplitude": 10e-6, "duration": 0.5e-3, "spacing": 20e-3, "start": 0.0},
    "harmonic": {"rod": 1, "amplitude": 1e-6, "frequency": 50.0, "phase": 0.0},
    "step": {"rod": 1, "amplitude": 10e-6, "start": 0.0, "rise_time": 0.0},
    "tap": {"rod": 1, "amplitude": 1e-6, "duration": 0.5e-3, "start": 0.0},
}


def signal_from_dict(spec: Mapping) -> tuple[str, AbstractSignal]:
    """Build one signal from a table such as `{"kind": "impulse", "rod": 1, ...}`.

    Kinds and keys (SI units; `frequency` in Hz, `phase` in rad, rods numbered 1…6):
    `impulse` (rod, amplitude, duration, start), `packet` (amplitude, duration, spacing,
    start, rods), `harmonic` (rod, amplitude, frequency, phase; rod = 0 for all rods),
    `step` (rod, amplitude, start, rise_time), `tap` (rod, amplitude, duration, start: a
    smooth `sin⁴` pulse, `Tap`). `target` is `"drive"` (default) or
    `"base"`. Returns `(target, signal)`; raises `ValueError` naming a bad key or value.
    """
    spec = dict(spec)
    kind = spec.pop("kind", None)
    if kind not in _KINDS:
        raise ValueError(f"excitation kind must be one of {sorted(_KINDS)}, got {kind!r}")
    unknown = set(spec) - _KINDS[kind]
    if unknown:
        raise ValueError(
            f"excitation '{kind}': unknown key(s) {sorted(unknown)}; allowed: "
            f"{sorted(_KINDS[kind])}"
        )
    target = spec.pop("target", "drive")
    if target not in ("drive", "base"):
        raise ValueError(f"excitation '{kind}': target must be 'drive' or 'base', got {target!r}")
    p = {**_DEFAULTS[kind], **spec}

    def num(key):
        value = p[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"excitation '{kind}': {key} = {value!r}: must be a number")
        if not np.isfinite(float(value)):
            raise ValueError(f"excitation '{kind}': {key} = {value!r}: must be finite")
        return float(value)

    def rod_number(value, key="rod", allow_all=False):
        low = 0 if allow_all else 1
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= 6:
            raise ValueError(
                f"excitation '{kind}': {key} = {value!r}: rod must be an integer "
                f"{low}…6{' (0 = all rods)' if allow_all else ''}"
            )
        return value

    for key in ("duration", "spacing", "frequency"):
        if key in p and not num(key) > 0:
            raise ValueError(f"excitation '{kind}': {key} = {p[key]!r}: must be > 0")
    if "start" in p and not num("start") >= 0:
        raise ValueError(
            f"excitation '{kind}': start = {p['start']!r}: must be >= 0 (s): the model starts "
            "at rest at t = 0, so an input before it is never seen"
        )
    if "rise_time" in p and not num("rise_time") >= 0:
        raise ValueError(f"excitation '{kind}': rise_time = {p['rise_time']!r}: must be >= 0")
    if kind == "impulse":
        sig = impulse(rod_number(p["rod"]), num("amplitude"), num("duration"), num("start"))
    elif kind == "packet":
        rods = p.get("rods", [1, 2, 3, 4, 5, 6])
        if not isinstance(rods, list | tuple) or not rods:
            raise ValueError(f"excitation 'packet': rods = {rods!r}: must be a list of rods")
        rods = [rod_number(r, "rods") for r in rods]
        sig = packet(num("amplitude"), num("duration"), num("spacing"), num("start"), rods)
    elif kind == "harmonic":
        rod = rod_number(p["rod"], allow_all=True)
        mask = np.ones(6) if rod == 0 else _rod_mask(rod)
        sig = Harmonic(mask * num("amplitude"), 2 * np.pi * num("frequency"), num("phase"))
    elif kind == "tap":
        mask = _rod_mask(rod_number(p["rod"]))
        sig = Tap(mask * num("amplitude"), num("start"), num("duration"))
    else:
        sig = Step(
            _rod_mask(rod_number(p["rod"])) * num("amplitude"), num("start"), num("rise_time")
        )
    return target, sig


def excitation_from_dicts(specs: Sequence[Mapping]) -> Excitation:
    """An `Excitation` from a list of tables (see `signal_from_dict`); signals with
    the same target are summed."""
    drive, base = [], []
    for spec in specs:
        target, sig = signal_from_dict(spec)
        (drive if target == "drive" else base).append(sig)

    def combine(sigs):
        if not sigs:
            return Zero()
        return sigs[0] if len(sigs) == 1 else Sum(*sigs)

    return Excitation(combine(drive), combine(base))
