"""The robustness benchmark of identification: records jaxhex's model did not make.

Usage: python -m experiments.robustness [--only r01,r13] [--sets default,held_xi]
       [--patterns pm50,x2] [--start x2:C+,c_h+] [--reduced] [--out out/robustness.json]
       [--markdown out/robustness.md]

Every record of `data/records/robustness/` (finite-element reference, each on a robot of
its own: three geometries, rods on both sides of the Nyquist rate, linear and fuzzy,
all four excitation kinds; `experiments/robustness_records.py`) is identified with each
free-parameter set of its manifest entry, from the manifest's seeded start within
±50 % of the truth, with `jaxhex.identify`'s defaults. One row per fit: the outcome,
for every parameter the error in % and in standard errors and whether the 95 %
interval covers the truth, what was held, and the wall time.

`--patterns` adds starts far from the truth in every sign pattern per free parameter
(ξ included): `pm50` multiplies each truth by 1.5 or 0.5, `x2` by 2 or 1/2 (C high and
c_h low, C low and c_h high, …), so a set of p parameters gets 2^p starts per pattern
kind besides the manifest's. Each such row is classified: converged within tolerance,
said undetermined (a parameter or combination reported as not determined), said not
reached (`not_reached`, `max_steps`, `stalled`), misfit, or exception.
`--reduced` (for CI) keeps the linear records' two-parameter sets and, of the patterns,
the two in which the parameters move in opposite directions.

The criteria (the benchmark's "done"):

- no fit reported `converged` with a parameter more than 3 standard errors from the
  truth, or with a misfit (a misfit is its own outcome);
- no parameter at a bound reported as converged;
- at least 90 % of the fits converge with every parameter the record determines (the
  manifest's `determined`: its predicted relative standard error is at most a third of
  the tolerance) within C 1 %, c_h 5 %, C_m/C_a 5 %, A_1/A_2 25 %;
- no traceback for any start: an exception in a fit is a row with outcome "exception"
  and fails the benchmark.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
import tomllib
import traceback
from pathlib import Path

import numpy as np

import jaxhex

ROOT = Path(__file__).resolve().parents[1]
RECORDS = ROOT / "data" / "records" / "robustness"


def load_manifest(directory: Path = RECORDS) -> dict:
    return tomllib.loads((directory / "manifest.toml").read_text(encoding="utf-8"))


PATTERNS = {"pm50": (1.5, 0.5), "x2": (2.0, 0.5)}


def pattern_starts(free_set: dict, kinds, reduced: bool = False) -> list[tuple[str, dict]]:
    """`(name, start)` for every sign pattern of each kind in `kinds` (`PATTERNS`): each
    free parameter's truth times the kind's high or low factor. `reduced`: only the
    patterns whose first two parameters move in opposite directions."""
    labels = list(free_set["parameters"])
    truth = {k: float(v) for k, v in free_set["truth"].items()}
    out = []
    for kind in kinds:
        high, low = PATTERNS[kind]
        for signs in itertools.product((True, False), repeat=len(labels)):
            if reduced and (len(signs) < 2 or signs[0] == signs[1]):
                continue
            start = {lab: truth[lab] * (high if up else low) for lab, up in zip(labels, signs)}
            name = (
                kind
                + ":"
                + ",".join(f"{lab}{'+' if up else '-'}" for lab, up in zip(labels, signs))
            )
            out.append((name, start))
    return out


def verdict(row: dict) -> str:
    """The benchmark's classes of a pattern start's row."""
    if row["outcome"] == "exception":
        return "exception"
    if row.get("success"):
        return "converged within tolerance"
    if row["outcome"] in ("not_reached", "max_steps", "stalled"):
        return "said not reached"
    if row.get("undetermined"):
        return "said undetermined"
    if row["outcome"] == "misfit":
        return "misfit"
    return row["outcome"] + " (not within tolerance)"


def run_one(
    entry: dict,
    free_set: dict,
    tolerance: dict,
    directory: Path = RECORDS,
    start: dict | None = None,
    start_name: str = "manifest",
    strategy: tuple[str, ...] | None = None,
) -> dict:
    """One fit of the benchmark: a row of the table (from `start`, default the
    manifest's; `strategy`: `identify`'s, default its own)."""
    row = {"record": entry["name"], "set": free_set["set"], "rods": entry["rods"]}
    row["start_name"] = start_name
    row |= {"excitation": entry["excitation"], "geometry": entry["geometry"]}
    t0 = time.perf_counter()
    try:
        record = jaxhex.load_record(directory / entry["csv"])
        model = jaxhex.load_config(directory / entry["robot"])
        free = jaxhex.parse_free(",".join(free_set["parameters"]))
        if start is None:
            start = {k: float(v) for k, v in free_set["start"].items()}
        kw = {} if strategy is None else {"strategy": strategy}
        res = jaxhex.identify([record], free, model=model, start=start, progress=False, **kw)
    except Exception as e:  # noqa: BLE001 — a benchmark row, never a crash of the study
        row.update(outcome="exception", message=f"{type(e).__name__}: {e}")
        row["traceback"] = traceback.format_exc()
        row["wall_s"] = time.perf_counter() - t0
        row["verdict"] = "exception"
        return row
    row["wall_s"] = time.perf_counter() - t0
    row["outcome"] = res.outcome.value
    row["message"] = res.message
    row["held"] = sorted(res.held)
    row["path"] = res.path
    row["small_angle"] = res.small_angle
    row["steps"] = res.steps
    row["start_stage"] = res.start_stage
    row["rod_reduction"] = res.reduction
    row["chi2_per_dof"] = res.chi2 / res.dof
    row["combinations"] = list(getattr(res, "combinations", ()))
    row["undetermined"] = sorted(
        lab for j, lab in enumerate(res.labels) if not np.isfinite(res.standard_error[j])
    ) + sorted(res.held)
    row["tolerance_check"] = res.tolerance
    row["truncation_check"] = res.truncation
    row["warnings"] = list(res.warnings)
    truth = free_set["truth"]
    params = {}
    for lab, value in res.values().items():
        t = float(truth[lab])
        entry_p = {"estimate": value, "truth": t, "error_percent": 100 * (value - t) / t}
        if lab in res.labels:
            j = res.labels.index(lab)
            se = float(res.standard_error[j])
            lo, hi = (float(v) for v in res.interval[j])
            entry_p |= {
                "standard_error": se,
                "error_in_se": (value - t) / se if se > 0 else None,
                "covered": bool(lo <= t <= hi),
            }
        else:
            entry_p["held"] = True
        params[lab] = entry_p
    row["parameters"] = params
    determined = free_set.get("determined", [])
    within = all(abs(params[lab]["error_percent"]) <= 100 * tolerance[lab] for lab in determined)
    row["determined_within_tolerance"] = bool(within)
    row["success"] = bool(row["outcome"] == "converged" and within)
    row["verdict"] = verdict(row)
    row["dishonest"] = bool(
        row["outcome"] == "converged"
        and any(
            p.get("error_in_se") is not None and abs(p["error_in_se"]) > 3 for p in params.values()
        )
    )
    return row


def summarise(rows: list[dict]) -> dict:
    n = len(rows)
    outcomes: dict[str, int] = {}
    for r in rows:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    covered = [
        p["covered"] for r in rows for p in r.get("parameters", {}).values() if "covered" in p
    ]
    success = sum(r.get("success", False) for r in rows)
    checks = [r["tolerance_check"] for r in rows if r.get("tolerance_check")]
    shifts = [
        c["shift_se"] for c in checks if c["shift_se"] is not None and np.isfinite(c["shift_se"])
    ]
    truncations = [r["truncation_check"] for r in rows if r.get("truncation_check")]
    truncation_shifts = [
        t["shift_se"]
        for t in truncations
        if t["shift_se"] is not None and np.isfinite(t["shift_se"])
    ]
    verdicts: dict[str, int] = {}
    for r in rows:
        verdicts[r.get("verdict", "?")] = verdicts.get(r.get("verdict", "?"), 0) + 1
    return {
        "fits": n,
        "outcomes": outcomes,
        "verdicts": verdicts,
        "wall_s_per_fit": sum(r["wall_s"] for r in rows) / n if n else None,
        "converged_within_tolerance": success,
        "fraction_converged_within_tolerance": success / n if n else None,
        "converged_but_more_than_3_se_off": sum(r.get("dishonest", False) for r in rows),
        "exceptions": outcomes.get("exception", 0),
        "interval_coverage": float(np.mean(covered)) if covered else None,
        "wall_s_total": sum(r["wall_s"] for r in rows),
        "tolerance_checks": len(checks),
        "tolerance_refits": sum(bool(c["refit"]) for c in checks),
        "tolerance_shift_se_max": max(shifts) if shifts else None,
        "truncation_checks": len(truncation_shifts),
        "truncation_warned": sum(bool(t["warned"]) for t in truncations),
        "truncation_shift_se_max": max(truncation_shifts) if truncation_shifts else None,
        "criteria_met": bool(
            n
            and success / n >= 0.9
            and not any(r.get("dishonest") for r in rows)
            and outcomes.get("exception", 0) == 0
        ),
    }


def _se(x) -> str:
    return "—" if x is None else f"{x:.2g} SE"


def markdown(rows: list[dict], summary: dict) -> str:
    lines = [
        "| record | set | start | rods | excitation | outcome | verdict | held | "
        "errors (% / SE) | covered | s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        cells = []
        for lab, p in r.get("parameters", {}).items():
            if p.get("held"):
                cells.append(f"{lab} held ({p['error_percent']:+.1f} %)")
            elif p.get("standard_error") is None or not np.isfinite(p["standard_error"]):
                # infinite (JSON null): a direction the record does not determine
                cells.append(f"{lab} {p['error_percent']:+.2f} % / SE ∞")
            else:
                se = p.get("error_in_se")
                cells.append(
                    f"{lab} {p['error_percent']:+.2f} % / {se:+.1f}" if se is not None else lab
                )
        cov = [p["covered"] for p in r.get("parameters", {}).values() if "covered" in p]
        lines.append(
            f"| {r['record']} | {r['set']} | {r.get('start_name', 'manifest')} | {r['rods']} | "
            f"{r['excitation']} | **{r['outcome']}** | {r.get('verdict', '')} | "
            f"{', '.join(r.get('held', [])) or '—'} | "
            f"{'; '.join(cells) or r.get('message', '')[:80]} | "
            f"{sum(cov)}/{len(cov)} | {r['wall_s']:.0f} |"
        )
    s = summary
    lines += [
        "",
        f"{s['fits']} fits: outcomes {s['outcomes']}; converged with every determined parameter "
        f"within tolerance: {s['converged_within_tolerance']} "
        f"({100 * (s['fraction_converged_within_tolerance'] or 0):.0f} %); converged but > 3 SE "
        f"off: {s['converged_but_more_than_3_se_off']}; exceptions: {s['exceptions']}; "
        f"interval coverage {100 * (s['interval_coverage'] or 0):.0f} %; "
        f"{s['wall_s_total']:.0f} s in all. Criteria met: {s['criteria_met']}.",
        "",
        f"Verdicts: {s['verdicts']}; {s['wall_s_per_fit'] or 0:.1f} s per fit.",
        "",
        f"Tolerance check of the {s['tolerance_checks']} adaptive fits: largest predicted "
        f"shift of an estimate by the solver tolerances {_se(s['tolerance_shift_se_max'])}; "
        f"{s['tolerance_refits']} fitted again at 1/100 of them.",
        "",
        f"Truncation check of {s['truncation_checks']} fits: largest predicted shift of an "
        f"estimate from N to 2N modes per rod {_se(s['truncation_shift_se_max'])}; "
        f"{s['truncation_warned']} warned (above 0.1 SE).",
    ]
    return "\n".join(lines) + "\n"


def _round(x, digits: int = 4):
    return x if not isinstance(x, float) or not math.isfinite(x) else float(f"{x:.{digits}g}")


def compact(report: dict) -> dict:
    """`report` (the `--out` JSON) with each row cut to what the tables need (outcome,
    verdict, held, path, the model choices, χ²/dof, wall time, truncation shift, and per
    parameter the estimate, error and coverage) and the truths under `truth`: small
    enough to commit."""
    rows, truth = [], {}
    for r in report["rows"]:
        small = {k: r.get(k) for k in ("record", "set", "start_name", "outcome", "verdict")}
        small |= {k: r.get(k) for k in ("held", "path", "success", "dishonest")}
        small["small_angle_refit"] = bool((r.get("small_angle") or {}).get("refit"))
        small["rod_modes_kept"] = (r.get("rod_reduction") or {}).get("n_dynamic")
        small["chi2_per_dof"] = _round(r.get("chi2_per_dof"))
        small["steps"] = r.get("steps")
        small["start_stage"] = (r.get("start_stage") or {}).get("used")
        small["wall_s"] = _round(r.get("wall_s"), 3)
        small["truncation_shift_se"] = _round((r.get("truncation_check") or {}).get("shift_se"), 3)
        params = {}
        for lab, p in (r.get("parameters") or {}).items():
            truth.setdefault(r["record"], {})[lab] = p["truth"]
            q = {"held": True} if p.get("held") else {}
            q["estimate"] = _round(p["estimate"], 7)
            q["error_percent"] = _round(p["error_percent"])
            if not p.get("held"):
                q["error_in_se"] = _round(p.get("error_in_se"), 3)
                q["covered"] = p.get("covered")
            params[lab] = q
        small["parameters"] = params
        rows.append(small)
    out = {"rows": rows, "summary": report.get("summary")}
    return out | {"machine_load": report.get("machine_load"), "truth": truth}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="record names or prefixes, comma-separated (e.g. r01,r13)")
    ap.add_argument("--sets", help="free-parameter sets, comma-separated (default all)")
    ap.add_argument(
        "--patterns",
        help="also start from every sign pattern of these kinds: pm50 (×1.5/×0.5), x2 (×2/×½)",
    )
    ap.add_argument(
        "--no-manifest-start",
        action="store_true",
        help="with --patterns, skip the manifest's own start",
    )
    ap.add_argument(
        "--reduced",
        action="store_true",
        help="CI: linear records' two-parameter sets, opposite-direction patterns only",
    )
    ap.add_argument(
        "--start",
        action="append",
        default=[],
        help="with --patterns, only the pattern starts of this name (repeatable), e.g. x2:C+,c_h+",
    )
    ap.add_argument(
        "--strategy",
        help="identify's strategy, comma-separated (default its own), e.g. modal,spectrum,"
        "peaks,window,restart",
    )
    ap.add_argument("--out", default="out/robustness.json")
    ap.add_argument("--markdown", help="also write the table as Markdown")
    ap.add_argument("--compact", help="also write the rows cut to the tables' columns (JSON)")
    args = ap.parse_args(argv)
    manifest = load_manifest()
    only = [s for s in (args.only or "").split(",") if s]
    sets = [s for s in (args.sets or "").split(",") if s]
    kinds = [k for k in (args.patterns or "").split(",") if k]
    bad = sorted(set(kinds) - set(PATTERNS))
    if bad:
        ap.error(f"--patterns: unknown {bad}; choose from {sorted(PATTERNS)}")
    strategy = tuple(s for s in args.strategy.split(",") if s) if args.strategy else None
    rows = []
    for entry in manifest["record"]:
        if only and not any(entry["name"].startswith(o) for o in only):
            continue
        if args.reduced and entry["rods"] != "linear":
            continue
        for free_set in entry["free"]:
            if sets and free_set["set"] not in sets:
                continue
            if args.reduced and len(free_set["parameters"]) != 2:
                continue
            starts = [] if (kinds and args.no_manifest_start) else [("manifest", None)]
            starts += [
                (name, start)
                for name, start in pattern_starts(free_set, kinds, reduced=args.reduced)
                if not args.start or name in args.start
            ]
            for name, start in starts:
                print(f"{entry['name']} [{free_set['set']}] {name} …", file=sys.stderr, flush=True)
                row = run_one(
                    entry,
                    free_set,
                    manifest["tolerance"],
                    start=start,
                    start_name=name,
                    strategy=strategy,
                )
                print(
                    f"  {row['outcome']} in {row['wall_s']:.0f} s"
                    + ("" if "parameters" not in row else f"; {row['verdict']}"),
                    file=sys.stderr,
                    flush=True,
                )
                rows.append(row)
                # the rows so far, so that a long run stopped half-way keeps what it measured
                jaxhex.write_json(args.out, {"rows": rows, "partial": True})
    summary = summarise(rows)
    report = {"rows": rows, "summary": summary, "machine_load": _load()}
    jaxhex.write_json(args.out, report)
    if args.compact:
        jaxhex.write_json(args.compact, compact(report), indent=None)
    text = markdown(rows, summary)
    if args.markdown:
        with jaxhex.atomic_path(args.markdown) as tmp:
            tmp.write_text(text, encoding="utf-8")
    print(text)
    return 0 if summary["criteria_met"] else 1


def _load():
    try:
        import os

        return list(os.getloadavg())
    except OSError:
        return None


if __name__ == "__main__":
    raise SystemExit(main())
