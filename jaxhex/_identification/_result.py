"""What an identification is asked (`FitOptions`) and what it returns (`Identification`)."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import numpy as np

from .._data._io import write_json
from .._physics._parameters import parameter_unit, truth_value
from .._solution._reduction import AbstractModalReduction, BandReduction
from ._combinations import combination_lines
from ._outcome import Outcome


@dataclasses.dataclass(frozen=True)
class FitOptions:
    """Settings of an identification.

    - `max_steps`: Levenberg–Marquardt iterations per stage.
    - `gain_tol`: the first-order test (converged when the predicted reduction of `½χ²`
      is at most `gain_tol · s²`, i.e. within ≈ √(2·gain_tol) standard errors).
    - `patience`: rejected trials in a row that end a run as stalled.
    - `determinacy`: predicted relative standard error above which a parameter is not
      determined by the record (held, unless insisted on or given a prior).
    - `path`: `"auto"` (exact for linear models), `"exact"` or `"adaptive"`.
    - `kinematic_bias`: with `path="auto"`, a model that is linear but for its finite
      kinematics is fitted with small-angle kinematics on the exact path when that
      change is predicted to move every free parameter by less than this many standard
      errors (`0` keeps the finite kinematics on the adaptive path). Checked at the
      estimate; where the shift there is larger, the fit goes on from the estimate with
      the finite kinematics.
    - `kinematic_bias_start`: the same test at the start, with this larger threshold:
      a start far from the optimum predicts the shift roughly, and the check at the
      estimate decides; an exact-path fit that ends a few standard errors off the
      finite-kinematics optimum is a near start for that refit, and its restarts cost a
      fraction of adaptive ones.
    - `reduction`: on `identify`'s adaptive path, which rod modes are simulated
      (`AbstractModalReduction`; the ensembles simulate the model they are given):
      `BandReduction()` (default) condenses the modes far above the records' band —
      their quasi-static share kept — and at the estimate predicts the shift that
      causes from the full model's residuals; above 0.1 standard errors the fit goes
      on from there with every mode
      (`Identification.reduction`). `FullModel()` keeps every mode throughout.
    - `reach_check`: test whether the record bounds a fitted fuzzy breakpoint near the
      largest elongation its rods reach from above (one re-fit per such breakpoint with
      it pinned beyond that elongation; `Identification.reach`).
    - `held_check`: at the estimate, report a fitted parameter that acts on the record
      only together with a parameter held as not determined as not determined too (one
      Jacobian of the whole free set; its warning names the held partner).
    - `rtol`, `atol`, `sim_max_steps`: the adaptive simulation's settings. `atol`
      (1e-10: m for positions, √kg·m for modal coordinates) is far below a laser
      sensor's noise; `tolerance_check` verifies that at every adaptive fit.
    - `tolerance_check`: after an adaptive fit, predict the shift of the estimate when
      the residuals come from a solve at 1/100 of both tolerances; above 0.05 standard
      errors the last stage is fitted again there (`Identification.tolerance`).
    - `truncation_check`: after a fit, predict the shift of the estimate when the rods'
      modal series keeps twice the model's N modes (one residual evaluation of that
      model); above 0.1 standard errors a warning says the N-mode intervals are too
      narrow for the truncation (`Identification.truncation`).
    - `quadratic_check`: at a converged fit, check the quadratic model at ±2 standard
      errors along every direction and widen the errors where the cost rises less
      (2p extra evaluations of the residuals).
    - `restart_kind`: where the restarts of a fit that did not converge (and the starts
      that confirm a misfit) come from: `"box"` (default) — log-uniform over a factor
      `restart_factor` each way of the start, a scrambled Sobol sequence — or
      `"local"` — random within ±`start_spread` of the start. `restart_factor` is also
      the plausible box of the leading windows' search: the free stiffnesses stay
      within that factor of the given and the corrected start there (`window_box`).
    - `restart_count`: how many starts a restart solves together (the start and the
      user's start among them).
    - `restart_keep`: of a restart's starts, how many go on from the first (shortest)
      window to the longer ones — the best by cost there (at least 2, so that two can
      agree on an optimum).
    - `confirm_misfit`: a fit that ends outside the noise band, with no other start at
      the same optimum, is fitted again from `restart_count` box starts; a misfit stands
      only where one of them agrees. `False` skips that search (the outcome is then
      `not_reached`); inner fits whose outcome is not used turn it off.
    """

    max_steps: int = 60
    gain_tol: float = 1e-3
    patience: int = 12
    determinacy: float = 0.5
    path: str = "auto"
    kinematic_bias: float = 0.1
    kinematic_bias_start: float = 1.0
    rtol: float = 1e-8
    atol: float = 1e-10
    sim_max_steps: int = 100_000
    quadratic_check: bool = True
    reach_check: bool = True
    held_check: bool = True
    tolerance_check: bool = True
    truncation_check: bool = True
    reduction: AbstractModalReduction = dataclasses.field(default_factory=BandReduction)
    restart_kind: str = "box"
    restart_count: int = 16
    restart_factor: float = 3.0
    restart_keep: int = 4
    confirm_misfit: bool = True

    def __post_init__(self):
        if self.restart_kind not in ("box", "local"):
            raise ValueError(f"restart_kind must be 'box' or 'local', got {self.restart_kind!r}")
        if not (int(self.restart_count) >= 2 and self.restart_factor > 1):
            raise ValueError("need restart_count >= 2 and restart_factor > 1")
        if not 2 <= int(self.restart_keep):
            raise ValueError(f"need restart_keep >= 2, got {self.restart_keep}")
        if self.path not in ("auto", "exact", "adaptive"):
            raise ValueError(f"path must be 'auto', 'exact' or 'adaptive', got {self.path!r}")
        if not (int(self.max_steps) >= 1 and int(self.patience) >= 1):
            raise ValueError("max_steps and patience must be >= 1")
        if not (self.kinematic_bias >= 0):
            raise ValueError(f"kinematic_bias must be >= 0, got {self.kinematic_bias!r}")
        if not (self.kinematic_bias_start >= self.kinematic_bias):
            raise ValueError(
                f"kinematic_bias_start must be >= kinematic_bias ({self.kinematic_bias!r}), "
                f"got {self.kinematic_bias_start!r}"
            )
        if not isinstance(self.reduction, AbstractModalReduction):
            raise ValueError(
                "reduction must be a rod-mode reduction such as jaxhex.BandReduction() or "
                f"jaxhex.FullModel(), got {self.reduction!r}"
            )
        if not (0 < self.gain_tol < 1 and self.determinacy > 0):
            raise ValueError("need 0 < gain_tol < 1 and determinacy > 0")


class Identification(eqx.Module):
    """Result of `identify` (NumPy arrays; `to_dict` for the JSON report, `summary()`
    for a table).

    - `outcome`: an `Outcome`; `message`: what happened, in words.
    - `labels`, `estimate`, `start`: the fitted parameters (physical units).
    - `standard_error`, `interval` (95 %): from the stated noise σ (`error_basis` says
      which: "nominal" — or "scaled" when the noise is not stated);
      `standard_error_scaled`, `interval_scaled`: scaled by `√(χ²/dof)`.
    - `correlation`, `jacobian_singular_values`.
    - `held`: parameters the record does not determine, held at their start: label →
      `{"value", "reason", "predicted_relative_se"}`.
    - `chi2`, `dof`, `misfit_band` (of `χ²/dof`), `residual_rms` (RMS/σ per record),
      `gain` (the first-order test's predicted gain in units of `s²`), `cost` (`½χ²`
      with priors), `cost_history`.
    - `fitted`: per record, the predicted channels at the end point (n, k) (m, rad).
    - `path` ("exact" or "adaptive"); `small_angle`: None, or when finite kinematics
      were fitted with small-angle ones on the exact path (`FitOptions.kinematic_bias`),
      the predicted largest parameter shift of that change in standard errors,
      `{"bias_se_start", "bias_se_estimate", "tolerance_start", "tolerance", "refit"}`
      (`refit`: the shift
      at the estimate exceeded the tolerance, so the fit went on from there with the
      finite kinematics on the adaptive path); `reach`: the reach tests of
      fuzzy breakpoints near the largest elongation (`FitOptions.reach_check`), one dict
      each: `parameter`, `largest_elongation` (m), `pinned_at` (m), `delta_chi2`,
      `threshold`, `bounded_above` (None: the re-fit failed); `tolerance`: None (exact
      path, or the check is off), else the tolerance check (`FitOptions.tolerance_check`):
      `rtol`, `atol` of the fit, `rtol_check`, `atol_check`, `shift_se` (the predicted
      largest shift at the check's tolerances, standard errors), `refit` (the last stage
      was fitted again at the check's tolerances, which the estimate then belongs to);
      `reduction`: None (not on the adaptive path, or a model reduced already), else
      the rod modes `FitOptions.reduction` chose — `n_dynamic` of `n_modes` kept,
      `band_hz`, `cutoff_hz`, `stiffness_error`, `reason` — and, where it condensed
      some, the check at the estimate: `shift_se` (the predicted largest shift to the
      full model, standard errors), `per_parameter`, `refit` (above 0.1 SE: the fit went
      on from the estimate with every mode, which the estimate then belongs to);
      `truncation`: None (the check is off, or the fit failed), else the truncation
      check (`FitOptions.truncation_check`): `n_modes` (N), `n_modes_check` (2N),
      `shift_se` (the predicted largest shift from N to 2N modes per rod, standard
      errors; None when skipped, inf when its simulation failed), `per_parameter`,
      `warned` (above 0.1 SE: a warning), `skipped` (None, or why the check did not
      run), `seconds` (its wall time);
      `start_stage`: which start the fit used and why (strategy `"modal"`): `used`
      (the modal start), `reason`, `pairs` (measured and model `f_n` (Hz), `ζ`, MAC),
      `fallback` (`"spectrum"` when the spectrum start followed, else None); `steps`,
      `starts`, `starts_converged`,
      `starts_at_best`, `restarts`, `strategy`, `priors`, `warnings`, `wall_time`.
    - `combinations`: what the record determines where it does not determine every
      parameter (a direction of the information matrix it does not resolve, or a pair
      correlated beyond |ρ| 0.99): one dict per determined combination — `name` (e.g.
      "series stiffness C·c_h/(C + c_h)", or a product of powers "C^0.83·c_h^0.17"),
      `parameters`, `exponents`, `value`, `relative_standard_error`, `interval_95` — and
      last, when some direction is not resolved, `{"name": "undetermined",
      "parameters", "directions", "relative_standard_error"}`; the parameters in it
      have infinite standard errors and their domain as interval.
    """

    outcome: Outcome
    message: str
    labels: tuple[str, ...]
    estimate: np.ndarray
    start: np.ndarray
    standard_error: np.ndarray
    interval: np.ndarray
    standard_error_scaled: np.ndarray
    interval_scaled: np.ndarray
    error_basis: str
    correlation: np.ndarray
    jacobian_singular_values: np.ndarray
    held: dict
    chi2: float
    dof: int
    misfit_band: tuple[float, float]
    residual_rms: np.ndarray
    gain: float
    cost: float
    cost_history: tuple[float, ...]
    n_residuals: int
    fitted: tuple[np.ndarray, ...]
    path: str
    steps: int
    starts: int
    starts_converged: int
    starts_at_best: int
    restarts: int
    strategy: tuple[str, ...]
    priors: dict
    warnings: tuple[str, ...]
    wall_time: float
    small_angle: dict | None = None
    reduction: dict | None = None
    reach: tuple[dict, ...] = ()
    tolerance: dict | None = None
    truncation: dict | None = None
    start_stage: dict | None = None
    combinations: tuple[dict, ...] = ()

    @property
    def converged(self) -> bool:
        """The outcome is `converged` (first-order test, no bound, residuals are noise)."""
        return self.outcome is Outcome.CONVERGED

    def values(self) -> dict[str, float]:
        """Every parameter's value: the fitted estimates and the held start values."""
        out = {lab: float(v) for lab, v in zip(self.labels, self.estimate)}
        out.update({lab: float(h["value"]) for lab, h in self.held.items()})
        return out

    def to_dataframe(self):
        """The estimates as a `pandas.DataFrame` (the `frames` extra), one row per fitted
        parameter (index `parameter`, its label): `estimate`, `standard_error`, the 95 %
        interval `lower`, `upper` (nominal), their σ-scaled twins (`*_scaled`), `start`
        and `unit`; held parameters follow with `held` True and their start as estimate.
        `attrs`: `outcome`, `chi2_per_dof`, `error_basis`, `units`."""
        from .._base._frames import pandas

        pd = pandas()
        rows = {
            "estimate": np.asarray(self.estimate, dtype=float),
            "standard_error": np.asarray(self.standard_error, dtype=float),
            "lower": np.asarray(self.interval, dtype=float)[:, 0],
            "upper": np.asarray(self.interval, dtype=float)[:, 1],
            "standard_error_scaled": np.asarray(self.standard_error_scaled, dtype=float),
            "lower_scaled": np.asarray(self.interval_scaled, dtype=float)[:, 0],
            "upper_scaled": np.asarray(self.interval_scaled, dtype=float)[:, 1],
            "start": np.asarray(self.start, dtype=float),
            "unit": [parameter_unit(lab) for lab in self.labels],
            "held": [False] * len(self.labels),
        }
        frame = pd.DataFrame(rows, index=pd.Index(list(self.labels), name="parameter"))
        if self.held:
            held = pd.DataFrame(
                {
                    "estimate": [float(h["value"]) for h in self.held.values()],
                    "start": [float(h["value"]) for h in self.held.values()],
                    "unit": [parameter_unit(lab) for lab in self.held],
                    "held": [True] * len(self.held),
                },
                index=pd.Index(list(self.held), name="parameter"),
            )
            frame = pd.concat([frame, held])
        frame.attrs.update(
            outcome=self.outcome.value,
            chi2_per_dof=float(self.chi2 / self.dof) if self.dof else float("nan"),
            error_basis=self.error_basis,
            units=dict(zip(frame.index, frame["unit"])),
        )
        return frame

    def to_dict(self, truth: dict | None = None) -> dict:
        """The JSON report (strict JSON once written with `write_identification_json`);
        with `truth` (a record's `[truth]` table) each parameter also has its truth, the
        relative error, the error in standard errors and whether each interval covers it."""
        params = {}
        for j, lab in enumerate(self.labels):
            entry = {
                "estimate": float(self.estimate[j]),
                "start": float(self.start[j]),
                "standard_error": float(self.standard_error[j]),
                "interval_95": [float(v) for v in self.interval[j]],
                "standard_error_scaled": float(self.standard_error_scaled[j]),
                "interval_95_scaled": [float(v) for v in self.interval_scaled[j]],
                "held": False,
            }
            if lab in self.priors:
                entry["prior"] = {"mean": self.priors[lab][0], "sd": self.priors[lab][1]}
            params[lab] = entry
        for lab, h in self.held.items():
            params[lab] = {"estimate": float(h["value"]), "held": True, **h}
        if truth:
            for lab, entry in params.items():
                t = truth_value(truth, lab)
                if t is None:
                    continue
                entry["truth"] = t
                entry["relative_error"] = (entry["estimate"] - t) / t if t else None
                if not entry["held"]:
                    se = entry["standard_error"]
                    entry["error_in_se"] = (entry["estimate"] - t) / se if se > 0 else None
                    lo, hi = entry["interval_95"]
                    entry["truth_in_interval"] = bool(lo <= t <= hi)
                    lo, hi = entry["interval_95_scaled"]
                    entry["truth_in_interval_scaled"] = bool(lo <= t <= hi)
        return {
            "outcome": self.outcome.value,
            "message": self.message,
            "exit_code": self.outcome.exit_code,
            "parameters": params,
            "error_basis": self.error_basis,
            "correlation": np.asarray(self.correlation).tolist(),
            "chi2": self.chi2,
            "dof": self.dof,
            "chi2_per_dof": self.chi2 / self.dof,
            "misfit_band": list(self.misfit_band),
            "residual_rms_per_sigma": np.asarray(self.residual_rms).tolist(),
            "predicted_gain_in_se2": self.gain,
            "cost": self.cost,
            "cost_history": list(self.cost_history),
            "n_residuals": self.n_residuals,
            "path": self.path,
            "small_angle_kinematics": self.small_angle,
            "rod_reduction": self.reduction,
            "reach_tests": list(self.reach),
            "tolerance_check": self.tolerance,
            "truncation_check": self.truncation,
            "start_stage": self.start_stage,
            "steps": self.steps,
            "starts": self.starts,
            "starts_converged": self.starts_converged,
            "starts_at_best": self.starts_at_best,
            "restarts": self.restarts,
            "strategy": list(self.strategy),
            "warnings": list(self.warnings),
            "wall_time_s": self.wall_time,
            "jacobian_singular_values": np.asarray(self.jacobian_singular_values).tolist(),
            "combinations": [dict(c) for c in self.combinations],
        }

    def summary(self, truth: dict | None = None) -> str:
        """A readable table: the outcome first, then each parameter with its unit,
        interval and (given `truth`) error."""
        rows = [f"outcome: {self.outcome.value} — {self.message}"]
        scaled = self.outcome is Outcome.MISFIT and self.error_basis == "nominal"
        head = f"  {'parameter':<12} {'estimate':>13} {'unit':<6} {'95 % interval':>29}"
        if scaled:
            head += f" {'95 % scaled by √(χ²/dof)':>29}"
        head += f" {'truth':>12} {'error':>9}"
        rows.append(head)
        for j, lab in enumerate(self.labels):
            lo, hi = self.interval[j]
            unit = parameter_unit(lab)
            line = f"  {lab:<12} {self.estimate[j]:>13.6g} {unit:<6} [{lo:>12.6g}, {hi:>12.6g}]"
            if scaled:
                lo, hi = self.interval_scaled[j]
                line += f" [{lo:>12.6g}, {hi:>12.6g}]"
            rows.append(line + _truth_cells(truth, lab, self.estimate[j]))
        for lab, h in self.held.items():
            unit, note = parameter_unit(lab), "held: not determined"
            rows.append(
                f"  {lab:<12} {h['value']:>13.6g} {unit:<6} {note:>29}"
                + _truth_cells(truth, lab, h["value"])
            )
        rows += combination_lines(self.combinations)
        rows.append(
            f"  χ²/dof {self.chi2 / self.dof:.4f} (noise alone: {self.misfit_band[0]:.3f}…"
            f"{self.misfit_band[1]:.3f}), RMS/σ per record "
            f"{np.round(np.asarray(self.residual_rms), 3).tolist()}; {self.steps} LM steps on "
            f"the {self.path} path, {self.wall_time:.1f} s; intervals {self.error_basis}"
        )
        if self.small_angle is not None:
            a = self.small_angle
            rows.append(
                "  finite kinematics fitted with small angles (exact path): predicted shift "
                f"≤ {a['bias_se_start']:.3g} SE at the start (threshold "
                f"{a['tolerance_start']:g} SE), {a['bias_se_estimate']:.3g} SE at the estimate "
                f"(tolerance {a['tolerance']:g} SE)"
                + ("; refitted from there with the finite kinematics" if a.get("refit") else "")
            )
        if self.reduction is not None and "shift_se" in self.reduction:
            a = self.reduction
            rows.append(
                f"  rod modes: {a['n_dynamic']} of {a['n_modes']} per rod simulated, the rest "
                f"condensed (above {a['cutoff_hz']:.0f} Hz): predicted shift ≤ "
                f"{a['shift_se']:.3g} SE against every mode"
                + ("; refitted from there with every mode" if a.get("refit") else "")
            )
        if self.tolerance is not None and self.tolerance["refit"]:
            t = self.tolerance
            rows.append(
                f"  solver tolerances: rtol {t['rtol']:g}, atol {t['atol']:g} would shift the "
                f"estimate by {t['shift_se']:.3g} SE; fitted again at rtol "
                f"{t['rtol_check']:g}, atol {t['atol_check']:g}"
            )
        rows += [f"  warning: {w}" for w in self.warnings]
        return "\n".join(rows)

    def __repr__(self) -> str:
        values = ", ".join(
            f"{lab}={v:.6g}±{se:.2g}"
            for lab, v, se in zip(self.labels, self.estimate, self.standard_error)
        )
        return f"Identification({self.outcome.value}: {values})"


def _truth_cells(truth, label, value) -> str:
    t = truth_value(truth, label) if truth else None
    if t is None:
        return f" {'—':>12} {'':>9}"
    err = f"{100 * (value - t) / t:+.2f} %" if t else ""
    return f" {t:>12.6g} {err:>9}"


def write_identification_json(path, result: Identification, *, truth=None, extra=None):
    """Write the JSON report atomically, as strict JSON (non-finite numbers are `null`)."""
    report = result.to_dict(truth)
    if extra:
        report.update(extra)
    return write_json(path, report)
