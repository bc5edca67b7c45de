"""The rod test: the modulus `E` and the modal damping `ξ_i` of a rod from its own
oscillation on the test rig.

The dynamic counterpart of the static stiffness tests (`_static_test.py`): paper 000
takes `ξ_i = 0.01…0.001` "from experimental measurements of the proper oscillation of
the rod" and `E` from its stiffness. A rig record (`[rig]` in the sidecar) holds one rod
with both ends fixed — the top clamped at a static stretch `s`, the base end tapped or
shaken — and measures its axial field with rod channels (lasers on targets clamped to
the rod, strain gauges, accelerometers). The rod then rings in its fixed–fixed modes,
`p_i = iπ a/l`, `a = √(E/ρ)` (paper 000 eq. 2), each decaying at `ξ_i p_i`: the
frequencies give `E` (with `ρ` known), the decays the `ξ_i`, mode by mode, and neither
is mixed with the platform, the hinges or the drives.

Each stretch is one *level*: the rod's stiffness at the amplitude `A = |s|` (for fuzzy
rods the secant `C(A)`, hence `E(A) = C(A) l/s_e`). `rodtest` fits every level with
`identify` (exact path, noise from the sidecar), free `E@k` and `xi_1@k … xi_N@k`;
modes a level does not determine (a node of the mode at every sensor, too little
excitation) are held and reported. `RodTest.config_toml()` writes the result as the
`[rods]` and `[rods.stiffness]` tables of a robot configuration: per-mode
`modal_damping` (the levels' inverse-variance mean) and `C` — or `C_m`, `C_a` from
levels in the small- and the large-amplitude regime of a fuzzy configuration.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Mapping, Sequence

import jax.numpy as jnp
import numpy as np

from .._data._records import Record
from .._physics._model import Hexapod
from .._physics._rods._rod import stiffness_from_modulus
from .._physics._stiffness import FuzzyStiffness, LinearStiffness
from .._solution._rig import RigSetup
from ._free import FreeParameter
from ._identify import identify
from ._outcome import Outcome
from ._result import FitOptions, Identification


@dataclasses.dataclass(frozen=True)
class RodTestLevel:
    """One stretch of one rod: its fit and what it gives.

    - `rod` (1…6), `stretch` `s` (m), `amplitude` `A = |s|` (m), `records` (paths).
    - `identification`: the `Identification` of `E@rod`, `xi_1@rod`, ….
    - `modulus`, `modulus_se` (Pa); `stiffness`, `stiffness_se` (N/m, `C = E s_e/l`).
    - `damping`, `damping_se` (N,): `ξ_i` and their standard errors (NaN where held);
      `held` (N,): the modes the level does not determine (their start value kept).
    - `regime`: for a fuzzy configuration `"small"` (`A ≤ A_1`), `"large"` (`A ≥ A_2`)
      or `"transition"`; else `"linear"`.
    """

    rod: int
    stretch: float
    amplitude: float
    records: tuple[str, ...]
    identification: Identification
    modulus: float
    modulus_se: float
    stiffness: float
    stiffness_se: float
    damping: np.ndarray
    damping_se: np.ndarray
    held: np.ndarray
    regime: str

    def to_dict(self, truth: Mapping | None = None) -> dict:
        out = {
            "rod": self.rod,
            "stretch": self.stretch,
            "amplitude": self.amplitude,
            "regime": self.regime,
            "records": list(self.records),
            "outcome": self.identification.outcome.value,
            "message": self.identification.message,
            "E": self.modulus,
            "E_standard_error": self.modulus_se,
            "C": self.stiffness,
            "C_standard_error": self.stiffness_se,
            "modal_damping": [float(x) for x in self.damping],
            "modal_damping_standard_error": [float(x) for x in self.damping_se],
            "modal_damping_held": [bool(h) for h in self.held],
            "identification": self.identification.to_dict(truth),
        }
        return out


@dataclasses.dataclass(frozen=True)
class RodTest:
    """The result of `rodtest`: one `RodTestLevel` per (rod, stretch), and what they
    give for the robot configuration.

    - `damping`, `damping_se` (N,): `ξ_i` over the levels (inverse-variance mean of the
      determined ones; a mode no level determines keeps its start value, SE NaN).
    - `law`: the configuration's stiffness law (the values the test does not give).
    """

    levels: tuple[RodTestLevel, ...]
    damping: np.ndarray
    damping_se: np.ndarray
    law: object

    @property
    def outcome(self) -> Outcome:
        """The worst outcome over the levels."""
        return max((lv.identification.outcome for lv in self.levels), key=lambda o: o.exit_code)

    def _per_rod(self, values: dict[int, float | np.ndarray]) -> np.ndarray:
        """Per-rod values from the tested rods' (`rod → value`): the rods are alike, so
        an untested rod takes the mean of the tested ones."""
        mean = np.mean([np.asarray(v, dtype=float) for v in values.values()], axis=0)
        return np.stack([np.asarray(values.get(k, mean), dtype=float) for k in range(1, 7)])

    def stiffness_for_config(self) -> dict:
        """`[rods.stiffness]` values from the tested rods (untested rods: their mean) —
        `C` (a linear configuration: each rod's level of the smallest amplitude), or, for
        a fuzzy configuration, `C_m` from small-amplitude and `C_a` from large-amplitude
        levels (a regime no level reaches, and `dC_m`, `dC_a`, `A_1`, `A_2`, as
        configured)."""
        rods = sorted({lv.rod for lv in self.levels})
        if isinstance(self.law, FuzzyStiffness):
            out = {"kind": "fuzzy"}
            for key in ("C_m", "C_a", "dC_m", "dC_a", "A_1", "A_2"):
                out[key] = np.array(getattr(self.law, key), dtype=float)
            for regime, key, pick in (("small", "C_m", min), ("large", "C_a", max)):
                found = {}
                for rod in rods:
                    levels = [lv for lv in self.levels if lv.rod == rod and lv.regime == regime]
                    if levels:
                        found[rod] = pick(levels, key=lambda lv: lv.amplitude).stiffness
                if found:
                    out[key] = self._per_rod(found)
            return out
        found = {
            rod: min(
                (lv for lv in self.levels if lv.rod == rod), key=lambda lv: lv.amplitude
            ).stiffness
            for rod in rods
        }
        return {"kind": "linear", "C": self._per_rod(found)}

    def config_toml(self) -> str:
        """The `[rods]` `modal_damping` and `[rods.stiffness]` tables for the robot
        configuration, with comments giving each value's origin and standard error."""
        lines = [
            "# From jaxhex rodtest: "
            + "; ".join(
                f"rod {lv.rod} at stretch {lv.stretch:.3g} m "
                f"({lv.regime}, {lv.identification.outcome.value})"
                for lv in self.levels
            ),
            "# Merge into the robot configuration: these keys replace its own.",
            "",
            "[rods]",
        ]
        xi = ", ".join(_num(x) for x in self.damping)
        lines.append(f"modal_damping = [{xi}]")
        for i, (x, se) in enumerate(zip(self.damping, self.damping_se), start=1):
            note = "held: no level determines it" if not np.isfinite(se) else f"± {se:.2g}"
            lines.append(f"# xi_{i} = {x:.6g} {note}")
        lines += ["", "[rods.stiffness]"]
        stiff = self.stiffness_for_config()
        for key, value in stiff.items():
            if key == "kind":
                lines.append(f'kind = "{value}"')
                continue
            arr = np.atleast_1d(np.asarray(value, dtype=float))
            text = _num(arr[0]) if np.all(arr == arr[0]) else "[" + ", ".join(map(_num, arr)) + "]"
            lines.append(f"{key} = {text}")
        for lv in self.levels:
            lines.append(
                f"# rod {lv.rod}, A = {lv.amplitude:.3g} m: E = {lv.modulus:.6g} ± "
                f"{lv.modulus_se:.2g} Pa, C = {lv.stiffness:.6g} ± {lv.stiffness_se:.2g} N/m"
            )
        tested = sorted({lv.rod for lv in self.levels})
        lines.append(
            f"# tested rods {tested}: the rods are alike, an untested rod takes their mean; "
            "modal_damping is the levels' inverse-variance mean"
        )
        if stiff["kind"] == "fuzzy":
            lines.append("# a regime no level reaches, dC_m, dC_a, A_1, A_2: as configured")
        return "\n".join(lines) + "\n"

    def to_dict(self, truths: Sequence[Mapping] | None = None) -> dict:
        truths = list(truths) if truths is not None else [None] * len(self.levels)
        return {
            "outcome": self.outcome.value,
            "exit_code": self.outcome.exit_code,
            "levels": [lv.to_dict(t) for lv, t in zip(self.levels, truths)],
            "modal_damping": [float(x) for x in self.damping],
            "modal_damping_standard_error": [
                float(x) if np.isfinite(x) else None for x in self.damping_se
            ],
            "config_toml": self.config_toml(),
        }

    def summary(self, truths: Sequence[Mapping] | None = None) -> str:
        truths = list(truths) if truths is not None else [None] * len(self.levels)
        rows = [f"rod test: {self.outcome.value}"]
        for lv, truth in zip(self.levels, truths):
            rows.append(
                f"  rod {lv.rod}, stretch {lv.stretch * 1e6:.3g} µm ({lv.regime}): "
                f"{lv.identification.outcome.value} — {', '.join(lv.records)}"
            )
            rows.append("    " + lv.identification.summary(truth).replace("\n", "\n    "))
        xi = ", ".join(
            f"{x:.4g}" + (f" ± {se:.2g}" if np.isfinite(se) else " (held)")
            for x, se in zip(self.damping, self.damping_se)
        )
        rows.append(f"  modal damping over the levels: {xi}")
        return "\n".join(rows)


def _num(x) -> str:
    text = repr(float(x))
    return text if ("." in text or "e" in text) else text + ".0"


def _tested_rod(record: Record) -> int:
    rods = {s.rod for s in record.rod_sensors}
    if not isinstance(record.setup, RigSetup):
        raise ValueError(f"{record.path}: not a rod-test record (its sidecar has no [rig] table)")
    if len(rods) != 1:
        raise ValueError(
            f"{record.path}: a rod-test record measures one rod; its rod sensors are on rods "
            f"{sorted(rods)}"
        )
    return rods.pop()


def _level_model(model: Hexapod, amplitude: float) -> Hexapod:
    """The model's rods linear at the secant stiffness of `amplitude` (m)."""
    c = model.rods.stiffness.secant(jnp.full(6, amplitude))
    return dataclasses.replace(
        model, rods=dataclasses.replace(model.rods, stiffness=LinearStiffness(c))
    )


def _regime(law, amplitude: float, rod: int) -> str:
    if not isinstance(law, FuzzyStiffness):
        return "linear"
    a1, a2 = float(law.A_1[rod - 1]), float(law.A_2[rod - 1])
    return "small" if amplitude <= a1 else ("large" if amplitude >= a2 else "transition")


def rodtest(
    records: Sequence[Record],
    *,
    model: Hexapod,
    start: Mapping[str, float] | None = None,
    options: FitOptions | None = None,
    progress: bool = False,
    stream=None,
) -> RodTest:
    """Fit `E` and `ξ_1 … ξ_N` of the tested rod from rod-test records (module docstring).

    **Arguments:**

    - `records`: rig records (`[rig]` table), each measuring one rod; records of the same
      rod and stretch are fitted together.
    - `model`: the robot (its rods' density, section, length and stiffness law; the
      `E`, `ξ` it holds are the starts).
    - `start`: starting values by parameter name, `E` (Pa) and `xi` (all modes) or
      `xi_<i>` (default: the model's; for a fuzzy law, `E` at each level's amplitude).
    - `options`: `FitOptions` of each level's `identify`.

    **Returns:** a `RodTest`; read its `outcome` (nothing is raised for a fit that does not
    converge). Raises `ValueError` for records that are not rod-test records.
    """
    stream = sys.stderr if stream is None else stream
    if not records:
        raise ValueError("rodtest: no records")
    start = dict(start or {})
    unknown = set(start) - {"E", "xi"} - {f"xi_{i}" for i in range(1, model.n_modes + 1)}
    if unknown:
        raise ValueError(f"rodtest: unknown start value(s) {sorted(unknown)}; use E, xi, xi_<i>")
    groups: dict[tuple[int, float], list[Record]] = {}
    for r in records:
        rod = _tested_rod(r)
        stretch = float(np.asarray(r.setup.stretch)[rod - 1])
        groups.setdefault((rod, stretch), []).append(r)
    law = model.rods.stiffness
    n = model.n_modes
    levels = []
    for (rod, stretch), recs in sorted(groups.items()):
        amplitude = abs(stretch)
        level_model = _level_model(model, amplitude)
        if "E" in start:
            level_model = FreeParameter("E", rods=[rod]).apply(level_model, start["E"])
        free = [FreeParameter("E", rods=[rod])] + [
            FreeParameter(f"xi_{i}", rods=[rod]) for i in range(1, n + 1)
        ]
        values = {f"xi_{i}@{rod}": start.get(f"xi_{i}", start.get("xi")) for i in range(1, n + 1)}
        values = {k: v for k, v in values.items() if v is not None}
        if progress:
            names = ", ".join(r.path.name for r in recs)
            print(f"rod test: rod {rod}, stretch {stretch:.4g} m — {names}", file=stream)
        result = identify(
            recs,
            free,
            model=level_model,
            start=values,
            options=options,
            progress=progress,
            stream=stream,
        )
        est = result.values()
        se = dict(zip(result.labels, result.standard_error))
        length = float(level_model.rod_lengths[rod - 1])
        area = float(level_model.rods.area[rod - 1])
        e_label = f"E@{rod}"
        modulus = est[e_label]
        modulus_se = float(se.get(e_label, math.nan))
        xi_labels = [f"xi_{i}@{rod}" for i in range(1, n + 1)]
        levels.append(
            RodTestLevel(
                rod=rod,
                stretch=stretch,
                amplitude=amplitude,
                records=tuple(str(r.path) for r in recs),
                identification=result,
                modulus=modulus,
                modulus_se=modulus_se,
                stiffness=float(stiffness_from_modulus(modulus, length, area)),
                stiffness_se=float(stiffness_from_modulus(modulus_se, length, area)),
                damping=np.array([est[lab] for lab in xi_labels]),
                damping_se=np.array([float(se.get(lab, math.nan)) for lab in xi_labels]),
                held=np.array([lab in result.held for lab in xi_labels]),
                regime=_regime(law, amplitude, rod),
            )
        )
    xi, xi_se = _combine_damping(levels, n)
    return RodTest(
        levels=tuple(levels),
        damping=xi,
        damping_se=xi_se,
        law=law,
    )


def _combine_damping(levels, n):
    xi, xi_se = np.empty(n), np.full(n, math.nan)
    for i in range(n):
        vals = [(lv.damping[i], lv.damping_se[i]) for lv in levels if np.isfinite(lv.damping_se[i])]
        vals = [(v, s) for v, s in vals if s > 0]
        if vals:
            w = np.array([1.0 / s**2 for _, s in vals])
            xi[i] = float(np.sum(w * np.array([v for v, _ in vals])) / np.sum(w))
            xi_se[i] = float(1.0 / math.sqrt(np.sum(w)))
        else:
            xi[i] = float(levels[0].damping[i])
    return xi, xi_se


def rodtest_truths(records: Sequence[Record], result: RodTest) -> list[dict | None]:
    """Each level's `[truth]` (from its first record), for `to_dict`/`summary`."""
    by_path = {str(r.path): r for r in records}
    return [by_path[lv.records[0]].truth or None for lv in result.levels]
