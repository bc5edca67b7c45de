"""Which rod modes a simulation keeps: the full model, or the modes below a cutoff set
by the band of the output times (the rest condensed, `BandReducedRodModel`).

A reduction is an object passed like a diffrax solver: `reduction.apply(model, ts)`
returns the model to simulate and a `ReductionChoice` that says what was chosen and
why. `FullModel()` keeps every mode; `BandReduction(tolerance=…)` keeps the fewest
modes such that the condensed ones, each at its lowest frequency (the smallest stiffness
the rods' law takes over all amplitudes), err by at most `tolerance` of the rods' end
stiffness at the band's edge — the Nyquist frequency of the output times, or a band
the caller states.
"""

from __future__ import annotations

import abc
import dataclasses
import math

import equinox as eqx
import jax
import numpy as np
from jaxtyping import ArrayLike

from .._base._errors import InputError
from .._physics._model import Hexapod
from .._physics._rods._band_reduced import BandReducedRodModel
from .._physics._rods._rod_models import ConsistentRodModel

# Amplitudes (m) at which a stiffness law is evaluated for its smallest secant value:
# 1 nm to 10 mm, beyond any rod elongation a hexapod sees; a piecewise-linear law such
# as the fuzzy one is extreme at its ends or breakpoints, which this grid brackets.
_AMPLITUDES = np.concatenate([[0.0], np.logspace(-9, -2, 701)])


@dataclasses.dataclass(frozen=True)
class ReductionChoice:
    """What a reduction chose for a model.

    - `n_dynamic`: rod modes kept dynamic (of `n_modes`).
    - `n_modes`: the model's modes per rod N.
    - `band_hz`: the band's edge (Hz): the Nyquist frequency of the output times, or
      the stated band; `None` for `FullModel`.
    - `cutoff_hz`: the lowest frequency (Hz) of the first condensed mode; `None` when
      every mode is kept.
    - `stiffness_error`: the largest predicted relative error of a rod's top-end
      dynamic stiffness at the band's edge from the condensed modes,
      `Σ 2 (ω/p_i)⁴ / (1 − (ω/p_i)²)` at the smallest stiffness (1); 0 if none.
    - `reason`: one sentence saying why.
    """

    n_dynamic: int
    n_modes: int
    band_hz: float | None
    cutoff_hz: float | None
    stiffness_error: float
    reason: str

    @property
    def reduced(self) -> bool:
        """Whether any mode was condensed."""
        return self.n_dynamic < self.n_modes


class AbstractModalReduction(eqx.Module):
    """How a simulation treats the rod modes above the band of its output times."""

    @abc.abstractmethod
    def choose(self, model, ts: ArrayLike) -> tuple[object, ReductionChoice]:
        """`(model to simulate, choice)` for `model` sampled at the times `ts` (s)."""

    def apply(self, model, ts: ArrayLike, *, verbose: bool = True):
        """`choose`, printing the choice's reason when `verbose`."""
        reduced, choice = self.choose(model, ts)
        if verbose:
            print(f"rod modes: {choice.reason}")
        return reduced, choice


class FullModel(AbstractModalReduction):
    """Keep every rod mode: the model as given."""

    def choose(self, model, ts):
        n = int(model.n_modes)
        return model, ReductionChoice(n, n, None, None, 0.0, f"all {n} kept (FullModel)")


def _concrete(x, who: str) -> np.ndarray:
    if isinstance(x, jax.core.Tracer):
        raise InputError(f"{who}: the model's parameters must be concrete (choose outside jit)")
    return np.asarray(x, dtype=float)


def lowest_frequencies(model: Hexapod) -> np.ndarray:
    """Each rod's fixed–fixed mode frequencies (Hz), shape `(6, N)`, at the smallest
    secant stiffness its law takes over the amplitudes 0…10 mm: the lowest each mode
    goes while the fuzzy stiffness moves with the amplitude."""
    law = model.rods.stiffness
    c = np.min(
        [_concrete(law.secant(np.full(6, a)), "lowest_frequencies") for a in _AMPLITUDES], axis=0
    )
    m_r = _concrete(model.rod_masses, "lowest_frequencies")
    i = np.arange(1, model.n_modes + 1)
    return 0.5 * i[None, :] * np.sqrt(c / m_r)[:, None]


def band_edge(ts: ArrayLike) -> float:
    """The Nyquist frequency `1/(2 Δt)` (Hz) of the output times `ts` (s): `Δt` is the
    smallest spacing, so a non-uniform record's band is its finest sampling's."""
    ts = _concrete(ts, "band_edge").reshape(-1)
    if ts.size < 2 or not np.all(np.diff(ts) > 0):
        raise InputError("band_edge: need at least two increasing output times")
    return float(0.5 / np.min(np.diff(ts)))


def stiffness_error(frequencies: np.ndarray, n_dynamic: int, band_hz: float) -> float:
    """`max_k Σ_{i > n_dynamic} 2 r⁴/(1 − r²)`, `r = f_band/f_ki`: the condensed modes'
    share of rod k's top-end dynamic stiffness at the band's edge, relative to `C`
    (`BandReducedRodModel`); `inf` if a condensed mode lies inside the band."""
    r = band_hz / frequencies[:, n_dynamic:]
    if np.any(r >= 1.0):
        return math.inf
    return float(np.max(np.sum(2.0 * r**4 / (1.0 - r**2), axis=-1), initial=0.0))


class BandReduction(AbstractModalReduction):
    """Keep the fewest rod modes whose condensed rest errs by at most `tolerance` of the
    rod stiffness at the band's edge; condense the others.

    **Arguments:**

    - `tolerance`: the largest predicted relative error of a rod's top-end dynamic
      stiffness at the band's edge, `Σ_{condensed} 2 r⁴/(1 − r²)`, `r = f_edge/f_i`
      with each mode at its lowest frequency (`stiffness_error`); default 1e-3. A mode
      inside the band is never condensed (its error is infinite). At a frequency `f`
      inside the band the error is smaller by `(f/f_edge)⁴`. On the stiff-rod robot's
      0.25 s impulse record one mode kept of 12 (error 1.8e-3) shifted a four-parameter
      fuzzy fit by up to 0.13 of its standard errors from the full model's
      (experiments/bench/RESULTS.md).
    - `band_hz`: the band's edge (Hz); default the Nyquist frequency of the output
      times (`band_edge`).

    Only the consistent rod model is reduced; another variant is kept whole, with the
    reason.
    """

    tolerance: float = eqx.field(static=True, default=1e-3)
    band_hz: float | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        if not (0 < self.tolerance < 1):
            raise InputError(f"BandReduction: tolerance must be in (0, 1), got {self.tolerance}")
        if self.band_hz is not None and not self.band_hz > 0:
            raise InputError(f"BandReduction: band_hz must be > 0, got {self.band_hz}")

    def choose(self, model, ts):
        n = int(model.n_modes)
        if not isinstance(model, Hexapod) or not isinstance(model.variant, ConsistentRodModel):
            what = type(model).__name__ if not isinstance(model, Hexapod) else model.variant.name
            reason = (
                f"all {n} kept: only a Hexapod with the consistent rod model is reduced ({what})"
            )
            return model, ReductionChoice(n, n, None, None, 0.0, reason)
        band = band_edge(ts) if self.band_hz is None else float(self.band_hz)
        freq = lowest_frequencies(model)
        errors = [stiffness_error(freq, k, band) for k in range(n + 1)]
        n_dyn = next(k for k in range(n + 1) if errors[k] <= self.tolerance)
        source = "stated band" if self.band_hz is not None else "Nyquist of the output times"
        edge = f"{band:.0f} Hz ({source})"
        if n_dyn == n:
            reason = (
                f"all {n} kept: condensing mode {n} (lowest {freq[:, -1].min():.0f} Hz) would "
                f"err by {errors[n - 1]:.1e} of the rods' end stiffness at {edge}, above the "
                f"tolerance {self.tolerance:g}"
            )
            return model, ReductionChoice(n, n, band, None, 0.0, reason)
        lowest = float(freq[:, n_dyn].min())
        kept = f"modes 1–{n_dyn} kept" if n_dyn else "no mode kept"
        reason = (
            f"{kept}, {n_dyn + 1}–{n} condensed (mode {n_dyn + 1} from {lowest:.0f} Hz, "
            f"{lowest / band:.1f} × the band's edge {edge}): predicted error of the rods' end "
            f"stiffness at the edge {errors[n_dyn]:.1e} ≤ tolerance {self.tolerance:g}"
        )
        reduced = model.with_options(variant=BandReducedRodModel(n_dyn))
        return reduced, ReductionChoice(n_dyn, n, band, lowest, errors[n_dyn], reason)
