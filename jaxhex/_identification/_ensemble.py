"""An ensemble of records, each identified on its own, and the fuzzy numbers from it.

`identify_ensemble` fits the same free parameters to every record separately (no shared
values): the records' residual problems are stacked into one PyTree and the
Levenberg–Marquardt solves run together under `jax.vmap`, so the ensemble costs one
compilation. Uses: many noise realisations of one experiment (interval coverage), or
one test series of a machine (scatter of the identified stiffness).

`ensemble_fuzzy_numbers` is paper 000's static-test procedure (Fig. 7) driven by
dynamic records: each record of an ensemble of impulse responses at different
amplitudes is identified with the fuzzy stiffness law (`C_m`, `C_a` free), the
records are grouped by the amplitude class their data determine, and a triangular
membership function is fitted to each class's values.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._data._records import Record
from .._physics._fuzzy import MembershipFit, fit_membership
from .._physics._model import Hexapod
from .._physics._parameters import parameter_unit, truth_value
from .._solution._discrete import choose_path
from ._assessment import assess
from ._free import FreeParameter
from ._least_squares import LevenbergMarquardt, solve_members
from ._outcome import Outcome
from ._problem import Problem, make_problem
from ._reach import reach_tests
from ._result import FitOptions
from ._starts import start_point
from ._tolerance import tolerance_shift, tolerance_warnings


class EnsembleIdentification(eqx.Module):
    """Result of `identify_ensemble`: one row per record (NumPy arrays).

    - `labels`: the free parameters; `names`: the records' file stems.
    - `estimate`, `standard_error` `(m, p)`; `interval` `(m, p, 2)` (95 %).
    - `correlation` `(m, p, p)`; `cost` `(m,)`, ½χ² on the whole record.
    - `outcomes`, `messages` `(m,)`: each record's `Outcome` and what happened;
      `converged` `(m,)` is `outcome == Outcome.CONVERGED`; `steps` `(m,)`.
    - `path`: "exact" or "adaptive"; `wall_time`: seconds, compile included.
    - `reach`, `warnings` `(m,)`: each record's reach tests of free fuzzy breakpoints
      (as `Identification.reach`) and the reasons the tests gave (a breakpoint the
      record bounds only from below has an infinite standard error, and so do the
      parameters that act only beyond it; a member whose solver tolerances shift its
      estimate by more than 0.05 standard errors).
    - `tolerance` `(m,)`: on the adaptive path each record's tolerance check (as
      `Identification.tolerance`, with `refit` always false: members are not fitted
      again, their warning says so); empty on the exact path.
    """

    labels: tuple[str, ...]
    names: tuple[str, ...]
    estimate: np.ndarray
    standard_error: np.ndarray
    interval: np.ndarray
    correlation: np.ndarray
    cost: np.ndarray
    outcomes: tuple[Outcome, ...]
    messages: tuple[str, ...]
    steps: np.ndarray
    path: str
    wall_time: float
    reach: tuple[tuple[dict, ...], ...] = ()
    warnings: tuple[tuple[str, ...], ...] = ()
    tolerance: tuple[dict | None, ...] = ()

    @property
    def converged(self) -> np.ndarray:
        """Per record: the outcome is `converged`."""
        return np.array([o is Outcome.CONVERGED for o in self.outcomes])

    def relative_standard_error(self) -> np.ndarray:
        """`standard_error / |estimate|`, `(m, p)`."""
        return self.standard_error / np.maximum(np.abs(self.estimate), 1e-300)

    def summary(self) -> str:
        """One row per record: each parameter's estimate ± standard error (with units),
        the cost ½χ² and whether the fit converged."""
        units = [parameter_unit(lab) for lab in self.labels]
        head = "".join(f" {f'{lab} ({u})' if u else lab:>24}" for lab, u in zip(self.labels, units))
        rows = [f"  {'record':<14}{head} {'cost':>10} converged"]
        for i, name in enumerate(self.names):
            cells = "".join(
                f" {f'{self.estimate[i, j]:.5g} ± {self.standard_error[i, j]:.2g}':>24}"
                for j in range(len(self.labels))
            )
            rows.append(f"  {name:<14}{cells} {self.cost[i]:>10.4g} {bool(self.converged[i])}")
            rows.extend(f"    {name}: {w}" for w in (self.warnings[i] if self.warnings else ()))
        rows.append(f"  {len(self.names)} records in {self.wall_time:.1f} s")
        return "\n".join(rows)

    def __repr__(self) -> str:
        return f"EnsembleIdentification(\n{self.summary()}\n)"

    def to_dict(self, truths: Sequence[dict] | None = None) -> dict:
        """JSON-ready rows; with `truths` (one `[truth]` table per record) each entry
        also has the truth, the relative error and whether the interval covers it."""
        rows = []
        for i, name in enumerate(self.names):
            row = {
                "record": name,
                "cost": float(self.cost[i]),
                "outcome": self.outcomes[i].value,
                "message": self.messages[i],
                "converged": bool(self.converged[i]),
                "steps": int(self.steps[i]),
                "parameters": {},
                "reach_tests": [dict(t) for t in (self.reach[i] if self.reach else ())],
                "warnings": list(self.warnings[i] if self.warnings else ()),
                "tolerance_check": self.tolerance[i] if self.tolerance else None,
            }
            for j, lab in enumerate(self.labels):
                lo, hi = self.interval[i, j]
                entry = {
                    "estimate": float(self.estimate[i, j]),
                    "standard_error": float(self.standard_error[i, j]),
                    "interval_95": [float(lo), float(hi)],
                }
                t = truth_value(truths[i], lab) if truths else None
                if t is not None:
                    entry["truth"] = t
                    entry["relative_error"] = (entry["estimate"] - t) / t if t else None
                    entry["truth_in_interval"] = bool(lo <= t <= hi)
                row["parameters"][lab] = entry
            rows.append(row)
        return {
            "labels": list(self.labels),
            "records": rows,
            "path": self.path,
            "wall_time_s": self.wall_time,
        }


def _split(problems: Sequence[Problem], names: Sequence[str]):
    """Stack the array leaves of `problems`; the rest must agree between them."""
    dyn0, static = eqx.partition(problems[0], eqx.is_array)
    tree0 = jax.tree.structure(dyn0)
    shapes0 = [np.shape(x) for x in jax.tree.leaves(dyn0)]
    dyns = [dyn0]
    for problem, name in zip(problems[1:], names[1:]):
        dyn, st = eqx.partition(problem, eqx.is_array)
        same = jax.tree.structure(dyn) == tree0 and jax.tree.structure(st) == jax.tree.structure(
            static
        )
        same = same and [np.shape(x) for x in jax.tree.leaves(dyn)] == shapes0
        if not same:
            raise ValueError(
                f"identify_ensemble: record {name!r} differs in structure from "
                f"{names[0]!r}: the records of an ensemble need the same channels, number "
                "of samples, sensors, kind of excitation and robot model structure"
            )
        dyns.append(dyn)
    stacked = jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *dyns)
    return stacked, static


def _checked_members(records, free, model):
    """The records' names (file stems), one model per record and the free parameters'
    labels, after the checks `identify_ensemble` documents (`ValueError`)."""
    if not records:
        raise ValueError("identify_ensemble: no records")
    names = tuple(r.path.stem for r in records)
    for p in free:
        if p.record != 0:
            raise ValueError(
                f"{p.label}: in an ensemble each record is fitted alone; nuisance "
                "parameters refer to record 0, the record itself"
            )
        if p.name == "offset" and p.channel not in records[0].channels:
            raise ValueError(f"{p.label}: the records have no channel {p.channel!r}")
    models = list(model) if isinstance(model, list | tuple) else [model] * len(records)
    if len(models) != len(records):
        raise ValueError(
            f"identify_ensemble: {len(models)} models for {len(records)} records; give one "
            "model, or one per record"
        )
    for r, m in zip(records, models):
        if m is None:
            raise ValueError(f"{r.path}: no robot model for this record; pass one")
    labels = [p.label for p in free]
    if len(set(labels)) != len(labels):
        raise ValueError(f"identify_ensemble: duplicate free parameters {tuple(labels)}")
    return names, models, labels


def _member(dyn, static, k: int) -> Problem:
    """Member `k`'s problem from the stacked array leaves `dyn` and the shared rest."""
    return eqx.combine(jax.tree.map(lambda x: x[k], dyn), static)


def _solve_windows(records, free, models, points, names, windows, path, options, progress, stream):
    """The members' solves over the windows, all records at once, from the starts
    `points` (`start_point` per record): `(state, dyn, static, steps, z)`, the last
    stage's solver state (the whole record), its stacked problems, each record's total
    steps and the end points."""

    def problem(k, frac):
        return make_problem(
            models[k],
            free,
            points[k][0],
            [records[k]],
            window=(0.0, frac),
            path=path,
            rtol=options.rtol,
            atol=options.atol,
            max_steps=options.sim_max_steps,
        )

    z = jnp.asarray(np.stack([z0 for _, z0 in points]))
    solver = LevenbergMarquardt(options.gain_tol, options.patience)
    steps = np.zeros(len(records), int)
    state = None
    windows = tuple(windows)
    if not windows or windows[-1] != 1.0:
        windows = (*windows, 1.0)
    for frac in windows:
        dyn, static = _split([problem(k, frac) for k in range(len(records))], names)
        t0 = time.perf_counter()
        state = solve_members(solver, z, dyn, static, int(options.max_steps))
        z, steps = jnp.asarray(state.z), steps + np.asarray(state.steps)
        if progress:
            c = np.asarray(state.cost)
            ok = state.converged(options.gain_tol)
            print(
                f"  stage {frac:.0%} of each record ({path} path): {int(ok.sum())}/"
                f"{len(records)} pass the first-order test, ½χ² median {np.nanmedian(c):.6g} "
                f"(max {np.nanmax(c):.6g}), {time.perf_counter() - t0:.1f} s",
                file=stream,
                flush=True,
            )
    return state, dyn, static, steps, z


def _reach_members(rows, dyn, static, free, z, res, jac, unc, models, options, stream):
    """Each member's reach tests (`reach_tests`; failed fits skipped): `(unc, reach,
    warns)`, the uncertainties with what a record does not bound made infinite, and
    per record the tests and their reasons."""
    unc = list(unc)
    reach, warns = [()] * len(rows), [()] * len(rows)
    for k, row in enumerate(rows):
        if row["outcome"] is Outcome.FAILED:
            continue
        unc[k], reasons, tests = reach_tests(
            _member(dyn, static, k),
            free,
            z[k],
            res[k],
            jac[k],
            unc[k],
            models[k],
            options,
            stream,
        )
        reach[k], warns[k] = tuple(tests), tuple(reasons.values())
    return unc, reach, warns


def _tolerance_members(rows, dyn, static, z, res, jac, unc, warns, options):
    """Each member's tolerance check (failed fits skipped, none refitted): `(tolerance,
    warns)`, per record the check (None where skipped) and the warnings with its own."""
    tolerance, warns = [None] * len(rows), list(warns)
    for k, row in enumerate(rows):
        if row["outcome"] is Outcome.FAILED:
            continue
        member = _member(dyn, static, k)
        check = tolerance_shift(member, z[k], res[k], jac[k], unc[k], int(options.max_steps))
        tolerance[k] = check | {"refit": False}
        warns[k] = (*warns[k], *tolerance_warnings(check, refits=False))
    return tolerance, warns


def identify_ensemble(
    records: Sequence[Record],
    free: Sequence[FreeParameter],
    *,
    model: Hexapod | Sequence[Hexapod],
    start: dict[str, float] | None = None,
    windows: Sequence[float] = (0.25, 0.5, 1.0),
    options: FitOptions | None = None,
    progress: bool = False,
    stream=None,
) -> EnsembleIdentification:
    """Identify `free` on each record of `records` separately, all records at once.

    **Arguments:**

    - `records`: loaded `Record`s with the same channels, number of samples, sensors
      and kind of excitation (their values, amplitudes and timing may differ).
    - `free`: `FreeParameter`s (see `parse_free`); offsets and delays refer to each
      record's own channels.
    - `model`: the starting model of every record, or one model per record (e.g.
      `[jaxhex.record_model(r) for r in records]`).
    - `start`: starting values by label (default: the model's values), the same for
      every record.
    - `windows`: window continuation — fractions of the record fitted in turn, each
      stage starting from the last (`(1.0,)` fits the whole record at once).
    - `options`: `FitOptions` (solver and simulation settings, the path).
    - `progress`: print one line per stage to `stream` (default stderr); off by default.

    **Returns:** an `EnsembleIdentification` with each record's outcome. Raises
    `ValueError` for an empty ensemble, records of different structure, a record without
    a model, or a parameter that refers to a record index other than 0.
    """
    stream = sys.stderr if stream is None else stream
    t_start = time.perf_counter()
    options = FitOptions() if options is None else options
    records, free = list(records), tuple(free)
    names, models, labels = _checked_members(records, free, model)
    start = dict(start or {})
    path = choose_path(options.path, models[0])
    points = [
        start_point(free, [float(start.get(p.label, p.value_in(m))) for p in free]) for m in models
    ]
    state, dyn, static, steps, z = _solve_windows(
        records, free, models, points, names, windows, path, options, progress, stream
    )
    # The last stage is the whole record: its end state carries residuals and Jacobians.
    jac, res, z = np.asarray(state.jacobian), np.asarray(state.residuals), np.asarray(z)
    rows = []
    for k in range(len(records)):
        rows.append(
            assess(
                _member(dyn, static, k),
                free,
                res[k],
                jac[k],
                z[k],
                max_steps_reached=bool(np.asarray(state.max_steps_reached)[k]),
                rejected=int(np.asarray(state.rejected_in_a_row)[k]),
                options=options,
                check=False,  # members are vmapped runs: no compiled single run to probe
            )
        )
    unc = [row["uncertainty"] for row in rows]
    reach, warns = [()] * len(records), [()] * len(records)
    if options.reach_check:  # a no-op without free breakpoints
        unc, reach, warns = _reach_members(
            rows, dyn, static, free, z, res, jac, unc, models, options, stream if progress else None
        )
    tolerance = [None] * len(records)
    if path == "adaptive" and options.tolerance_check:
        tolerance, warns = _tolerance_members(rows, dyn, static, z, res, jac, unc, warns, options)
    return EnsembleIdentification(
        labels=tuple(labels),
        names=names,
        estimate=np.stack([u.estimate for u in unc]),
        standard_error=np.stack([u.standard_error for u in unc]),
        interval=np.stack([u.interval for u in unc]),
        correlation=np.stack([u.correlation for u in unc]),
        cost=0.5 * np.sum(res**2, axis=1),
        outcomes=tuple(row["outcome"] for row in rows),
        messages=tuple(row["message"] for row in rows),
        steps=steps,
        path=path,
        wall_time=time.perf_counter() - t_start,
        reach=tuple(reach),
        warnings=tuple(warns),
        tolerance=tuple(tolerance) if path == "adaptive" else (),
    )


class EnsembleFuzzyNumbers(eqx.Module):
    """Fuzzy numbers of the stiffness fitted to an ensemble (`ensemble_fuzzy_numbers`).

    - `fits`: parameter label → `MembershipFit` (triangle and histogram).
    - `members`: label → indices of the records in that parameter's amplitude class.
    - `identification`: the per-record `EnsembleIdentification`.
    """

    fits: dict[str, MembershipFit]
    members: dict[str, tuple[int, ...]]
    identification: EnsembleIdentification

    def to_dict(self) -> dict:
        out = {}
        for lab, fit in self.fits.items():
            tri = fit.fuzzy_number()
            out[lab] = {
                "peak": float(fit.centre),
                "half_width": float(fit.half_width),
                "support": [float(tri.left), float(tri.right)],
                "records": [self.identification.names[i] for i in self.members[lab]],
                "values": [
                    float(self.identification.estimate[i, self._j(lab)]) for i in self.members[lab]
                ],
                "sample_mean": float(fit.mean),
                "sample_std": float(fit.std),
                "histogram_heights": np.asarray(fit.heights).tolist(),
                "bin_edges": np.asarray(fit.bin_edges).tolist(),
            }
        return out

    def _j(self, lab: str) -> int:
        return self.identification.labels.index(lab)


def ensemble_fuzzy_numbers(
    identification: EnsembleIdentification,
    *,
    parameters: Sequence[str] = ("C_m", "C_a"),
    max_relative_error: float = 0.02,
    bins: int | None = None,
) -> EnsembleFuzzyNumbers:
    """Group an identified ensemble by amplitude class and fit a triangle to each.

    A record's data determine `C_m` only if it spends long enough in the small-amplitude
    regime, and `C_a` only in the large-amplitude one; the amplitude class of a
    parameter is therefore the set of records that determine it to within
    `max_relative_error` (relative standard error). A triangular membership function is
    fitted to each class's estimates by `fit_membership` (paper 000 Fig. 7: histogram
    normalised to its fullest bin, `bins` as there).

    Raises `ValueError` for a parameter that was not identified or a class with fewer
    than two records.
    """
    ident = identification
    rel = ident.relative_standard_error()
    fits, members = {}, {}
    for lab in parameters:
        if lab not in ident.labels:
            raise ValueError(f"ensemble_fuzzy_numbers: {lab!r} was not identified")
        j = ident.labels.index(lab)
        idx = tuple(
            int(i) for i in np.flatnonzero((rel[:, j] <= max_relative_error) & ident.converged)
        )
        if len(idx) < 2:
            raise ValueError(
                f"ensemble_fuzzy_numbers: only {len(idx)} record(s) determine {lab} to "
                f"{max_relative_error:.0%}; need at least two"
            )
        fits[lab] = fit_membership(ident.estimate[list(idx), j], bins=bins)
        members[lab] = idx
    return EnsembleFuzzyNumbers(fits, members, ident)
