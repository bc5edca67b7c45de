"""Static stiffness tests of a rod: the fuzzy stiffness `C̃_m`, `C̃_a` from measurements.

Each test loads the rod with a force increment `ΔF_k` (N) and measures the length
change `Δl_k` (m) at a load amplitude `A_k` (m); its stiffness is `C_k = ΔF_k/Δl_k`
(paper 000 eq. 3). The tests fall into a small- and a large-amplitude class; in each
class the histogram of `C_k`, normalised by its fullest bin (the paper's relative
frequency `N`), is fitted by a triangular membership function — `μ_m` and `μ_a` of
paper 000 Fig. 7 — whose peak and half-width are `C_m, ΔC_m` and `C_a, ΔC_a`
(docs/model.md, Rod stiffness). The equivalent modulus is `E = C l/s_e` (paper 000
eq. 4).

This is data processing, in NumPy: loading, histograms and the triangle fit (a
two-parameter least-squares problem with kinks, solved globally).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from .._base._errors import FitError
from .._data._io import atomic_path
from .._physics._fuzzy import MembershipFit, fit_membership
from .._physics._rods._rod import modulus_from_stiffness
from .._physics._stiffness import FuzzyStiffness

COLUMNS = ("amplitude", "force_change", "length_change")
_UNITS = {"amplitude": "m", "force_change": "N", "length_change": "m"}
FORMAT = "jaxhex.static_fit/1"


class StaticTestsError(FitError):
    """A static-test file or a fit of it is unusable (bad file, empty class, …)."""


class StaticTests(eqx.Module):
    """Static stiffness measurements, one entry per test (paper 000 eq. 3).

    - `amplitude`: load amplitude `A_k` of the test (m), `> 0`.
    - `force_change`: force increment `ΔF_k` (N), `> 0`.
    - `length_change`: measured length change `Δl_k` of the rod (m), `> 0`.
    """

    amplitude: Float[Array, " n"]
    force_change: Float[Array, " n"]
    length_change: Float[Array, " n"]

    def __init__(self, amplitude: ArrayLike, force_change: ArrayLike, length_change: ArrayLike):
        self.amplitude = jnp.asarray(amplitude, dtype=float)
        self.force_change = jnp.asarray(force_change, dtype=float)
        self.length_change = jnp.asarray(length_change, dtype=float)

    def __check_init__(self):
        shapes = {a.shape for a in (self.amplitude, self.force_change, self.length_change)}
        if len(shapes) != 1 or len(next(iter(shapes))) != 1:
            raise ValueError(f"StaticTests: need three 1-D arrays of one length, got {shapes}")

    @property
    def stiffness(self) -> Float[Array, " n"]:
        """`C_k = ΔF_k/Δl_k` (N/m), paper 000 eq. 3."""
        return self.force_change / self.length_change

    def __len__(self) -> int:
        return int(self.amplitude.shape[0])


def load_static_tests(path: str | os.PathLike) -> StaticTests:
    """Read a CSV of static tests: header `amplitude,force_change,length_change` (m, N, m).

    The columns may come in any order; blank lines and lines starting with `#` are
    skipped. Raises `StaticTestsError` naming the file, the line and the column for a
    missing, unknown or repeated column, a row with the wrong number of fields, a value
    that is not a number or not finite, a non-positive amplitude, force change or length
    change, and for a file without measurements.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise StaticTestsError(f"{path}: cannot read: {err}") from err
    rows = [
        (n, line.strip())
        for n, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not rows:
        raise StaticTestsError(f"{path}: empty file: expected the header {','.join(COLUMNS)}")
    header_line, header = rows[0]
    names = [name.strip() for name in header.split(",")]
    where = f"{path}, line {header_line}"
    missing = [c for c in COLUMNS if c not in names]
    extra = [c for c in names if c not in COLUMNS]
    repeated = sorted({c for c in names if names.count(c) > 1})
    if missing or extra or repeated:
        problems = []
        if missing:
            problems.append(f"missing column(s) {', '.join(missing)}")
        if extra:
            problems.append(f"unknown column(s) {', '.join(repr(c) for c in extra)}")
        if repeated:
            problems.append(f"repeated column(s) {', '.join(repeated)}")
        raise StaticTestsError(
            f"{where}: header {header!r}: {'; '.join(problems)} (expected {','.join(COLUMNS)})"
        )
    if len(rows) == 1:
        raise StaticTestsError(f"{path}: no measurements after the header (line {header_line})")
    values = np.empty((len(rows) - 1, len(COLUMNS)))
    for i, (line_no, line) in enumerate(rows[1:]):
        fields = [f.strip() for f in line.split(",")]
        if len(fields) != len(names):
            raise StaticTestsError(
                f"{path}, line {line_no}: {len(fields)} fields, expected {len(names)} "
                f"({','.join(names)})"
            )
        for name, field in zip(names, fields, strict=True):
            where = f"{path}, line {line_no}, column {name!r}"
            try:
                v = float(field)
            except ValueError:
                raise StaticTestsError(f"{where}: {field!r} is not a number") from None
            if not math.isfinite(v):
                raise StaticTestsError(f"{where}: {field!r} is not finite")
            if v <= 0.0:
                raise StaticTestsError(f"{where}: must be > 0 {_UNITS[name]}, got {field}")
            values[i, COLUMNS.index(name)] = v
    return StaticTests(*values.T)


class AmplitudeClasses(eqx.Module):
    """Split of tests into the small- and large-amplitude classes.

    - `threshold`: amplitude (m) separating the classes: small is `A < threshold`.
    - `is_small`: per test, whether it belongs to the small-amplitude class.
    - `method`: `"given"` (the user's threshold) or `"2-means log amplitude"`.
    """

    threshold: Float[Array, ""]
    is_small: Bool[Array, " n"]
    method: str = eqx.field(static=True)

    @property
    def n_small(self) -> int:
        return int(np.sum(np.asarray(self.is_small)))

    @property
    def n_large(self) -> int:
        return int(self.is_small.shape[0]) - self.n_small


def classify(amplitude: ArrayLike, threshold: float | None = None) -> AmplitudeClasses:
    """Split amplitudes `A` (m) into the small (`A < threshold`) and large classes.

    With `threshold=None` the split is the exact two-means clustering of `log A` (the
    split of the sorted log amplitudes that minimises the within-class sum of squares;
    in one dimension it is found by trying every split). The threshold is then the
    geometric mean of the two amplitudes either side of the split, i.e. the middle of
    the gap in log amplitude. Logarithms because test amplitudes are chosen by decades
    (µm against tens of µm), not on a linear scale. Raises `StaticTestsError` if all
    amplitudes are equal (nothing to split) or a given threshold is not a positive number.
    """
    a = np.asarray(amplitude, dtype=float).reshape(-1)
    if a.size == 0 or not np.all(np.isfinite(a) & (a > 0)):
        raise StaticTestsError("classify: amplitudes must be a non-empty array of positive numbers")
    if threshold is not None:
        t = float(threshold)
        if not (math.isfinite(t) and t > 0):
            raise StaticTestsError(f"classify: threshold must be > 0 m, got {threshold!r}")
        method = "given"
    else:
        z = np.sort(np.log(a))
        if z[0] == z[-1]:
            raise StaticTestsError(
                f"classify: all {a.size} amplitudes are {a[0]:g} m; give a threshold"
            )
        n = z.size
        k = np.arange(1, n)  # the first k sorted values form the small class
        s1, s2 = np.cumsum(z), np.cumsum(z * z)
        sse_small = s2[:-1] - s1[:-1] ** 2 / k
        sse_large = (s2[-1] - s2[:-1]) - (s1[-1] - s1[:-1]) ** 2 / (n - k)
        sse = np.where(z[:-1] < z[1:], sse_small + sse_large, np.inf)  # split between values
        best = int(np.argmin(sse))
        t = float(np.exp(0.5 * (z[best] + z[best + 1])))
        method = "2-means log amplitude"
    return AmplitudeClasses(jnp.asarray(t), jnp.asarray(a < t), method)


class StaticFit(eqx.Module):
    """The fuzzy rod stiffness identified from static tests (paper 000 Fig. 7, eq. 3–4).

    - `small`, `large`: the fits `μ_m` (small amplitude) and `μ_a` (large amplitude).
    - `threshold` (m) and `method`: how the tests were split (see `classify`).
    - `small_amplitudes`, `large_amplitudes`: `(min, max)` amplitude of each class (m).
    - `length` (m), `area` (m²): the rod's `l` and `s_e` used for `E = C l/s_e`.
    """

    small: MembershipFit
    large: MembershipFit
    threshold: Float[Array, ""]
    method: str = eqx.field(static=True)
    small_amplitudes: Float[Array, "2"]
    large_amplitudes: Float[Array, "2"]
    length: Float[Array, ""]
    area: Float[Array, ""]

    @property
    def C_m(self) -> Float[Array, ""]:
        return self.small.centre

    @property
    def dC_m(self) -> Float[Array, ""]:
        return self.small.half_width

    @property
    def C_a(self) -> Float[Array, ""]:
        return self.large.centre

    @property
    def dC_a(self) -> Float[Array, ""]:
        return self.large.half_width

    @property
    def E_m(self) -> Float[Array, ""]:
        """Small-amplitude modulus `C_m l/s_e` (Pa); its half-width is `ΔC_m l/s_e`."""
        return modulus_from_stiffness(self.C_m, self.length, self.area)

    @property
    def E_a(self) -> Float[Array, ""]:
        """Large-amplitude modulus `C_a l/s_e` (Pa)."""
        return modulus_from_stiffness(self.C_a, self.length, self.area)

    @property
    def dE_m(self) -> Float[Array, ""]:
        return modulus_from_stiffness(self.dC_m, self.length, self.area)

    @property
    def dE_a(self) -> Float[Array, ""]:
        return modulus_from_stiffness(self.dC_a, self.length, self.area)

    def stiffness(
        self, A_1: ArrayLike | None = None, A_2: ArrayLike | None = None, smooth: bool = False
    ) -> FuzzyStiffness:
        """The fitted law as a `FuzzyStiffness` (same for all six rods).

        The breakpoints default to the edges of the gap between the classes: `A_1` the
        largest small-class amplitude, `A_2` the smallest large-class amplitude (m).
        """
        A_1 = self.small_amplitudes[1] if A_1 is None else A_1
        A_2 = self.large_amplitudes[0] if A_2 is None else A_2
        return FuzzyStiffness(self.C_m, self.C_a, self.dC_m, self.dC_a, A_1, A_2, smooth=smooth)


def fit_static_tests(
    tests: StaticTests,
    length: float,
    area: float,
    *,
    threshold: float | None = None,
    bins: int | None = None,
) -> StaticFit:
    """Fit `μ_m` and `μ_a` to static tests (paper 000 Fig. 7) and give `E_m`, `E_a`.

    **Arguments:**

    - `tests`: the measurements (see `load_static_tests`).
    - `length`, `area`: rod length `l` (m) and equivalent section `s_e` (m²) for
      `E = C l/s_e`; e.g. `model.rod_lengths[k]`, `model.rods.area[k]` of a `Hexapod`.
    - `threshold`: amplitude (m) between the classes; default from `classify`.
    - `bins`: passed to `fit_membership` for each class.

    Raises `StaticTestsError` if a class is empty or cannot be fitted.
    """
    length, area = float(length), float(area)
    if not (length > 0 and area > 0 and math.isfinite(length) and math.isfinite(area)):
        raise StaticTestsError(
            f"fit_static_tests: need l > 0 m and s_e > 0 m², got {length}, {area}"
        )
    classes = classify(tests.amplitude, threshold)
    amplitude = np.asarray(tests.amplitude)
    stiffness = np.asarray(tests.stiffness)
    small = np.asarray(classes.is_small)
    t = float(classes.threshold)
    fits = {}
    for name, mask in (("small", small), ("large", ~small)):
        if not mask.any():
            side = "below" if name == "small" else "at or above"
            raise StaticTestsError(
                f"fit_static_tests: the {name}-amplitude class is empty: no test has an "
                f"amplitude {side} the threshold {t:g} m (amplitudes "
                f"{amplitude.min():g}…{amplitude.max():g} m)"
            )
        try:
            fits[name] = fit_membership(stiffness[mask], bins=bins)
        except FitError as err:
            raise StaticTestsError(f"{name}-amplitude class ({mask.sum()} tests): {err}") from None
    return StaticFit(
        small=fits["small"],
        large=fits["large"],
        threshold=jnp.asarray(t),
        method=classes.method,
        small_amplitudes=jnp.array([amplitude[small].min(), amplitude[small].max()]),
        large_amplitudes=jnp.array([amplitude[~small].min(), amplitude[~small].max()]),
        length=jnp.asarray(length),
        area=jnp.asarray(area),
    )


def _membership_dict(fit: MembershipFit, length: float, area: float) -> dict[str, Any]:
    return {
        "n": fit.n,
        "C": float(fit.centre),
        "dC": float(fit.half_width),
        "E": float(fit.centre) * length / area,
        "dE": float(fit.half_width) * length / area,
        "mean": float(fit.mean),
        "std": float(fit.std),
        "residual_rms": float(fit.residual_rms),
        "bin_edges": np.asarray(fit.bin_edges).tolist(),
        "counts": np.asarray(fit.counts).tolist(),
        "heights": np.asarray(fit.heights).tolist(),
    }


def static_fit_to_dict(result: StaticFit, truth: dict | None = None) -> dict[str, Any]:
    """The JSON-ready form of a `StaticFit` (see `write_static_fit_json`)."""
    length, area = float(result.length), float(result.area)
    out: dict[str, Any] = {
        "format": FORMAT,
        "units": {"C": "N/m", "E": "Pa", "amplitude": "m", "length": "m", "area": "m^2"},
        "threshold": float(result.threshold),
        "classification": result.method,
        "rod": {"length": length, "area": area},
        "small": {
            "amplitude_range": np.asarray(result.small_amplitudes).tolist(),
            **_membership_dict(result.small, length, area),
        },
        "large": {
            "amplitude_range": np.asarray(result.large_amplitudes).tolist(),
            **_membership_dict(result.large, length, area),
        },
        "C_a/C_m": float(result.C_a / result.C_m),
    }
    if truth is not None:
        out["truth"] = truth
    return out


def write_static_fit_json(
    path: str | os.PathLike, result: StaticFit, truth: dict | None = None
) -> Path:
    """Write the fit as JSON, atomically: `C`, `ΔC`, `E`, `ΔE` and the histogram (bin
    edges, counts, heights) of each class, the class counts and amplitude ranges, the
    threshold, the rod's `l` and `s_e`, and `truth` (any JSON-able dict) if given."""
    data = static_fit_to_dict(result, truth)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return Path(path)


def _membership_from_dict(d: dict[str, Any]) -> MembershipFit:
    return MembershipFit(
        centre=jnp.asarray(float(d["C"])),
        half_width=jnp.asarray(float(d["dC"])),
        bin_edges=jnp.asarray(d["bin_edges"], dtype=float),
        heights=jnp.asarray(d["heights"], dtype=float),
        counts=jnp.asarray(d["counts"]),
        residual_rms=jnp.asarray(float(d["residual_rms"])),
        n=int(d["n"]),
        mean=jnp.asarray(float(d["mean"])),
        std=jnp.asarray(float(d["std"])),
    )


def read_static_fit_json(path: str | os.PathLike) -> tuple[StaticFit, dict | None]:
    """Read a file written by `write_static_fit_json`: returns `(fit, truth or None)`."""
    path = Path(path)
    data = json.loads(path.read_text(encoding="utf-8"))
    if data.get("format") != FORMAT:
        raise StaticTestsError(f"{path}: not a {FORMAT} file (format = {data.get('format')!r})")
    fit = StaticFit(
        small=_membership_from_dict(data["small"]),
        large=_membership_from_dict(data["large"]),
        threshold=jnp.asarray(float(data["threshold"])),
        method=str(data["classification"]),
        small_amplitudes=jnp.asarray(data["small"]["amplitude_range"], dtype=float),
        large_amplitudes=jnp.asarray(data["large"]["amplitude_range"], dtype=float),
        length=jnp.asarray(float(data["rod"]["length"])),
        area=jnp.asarray(float(data["rod"]["area"])),
    )
    return fit, data.get("truth")
