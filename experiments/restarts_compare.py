"""Restarts over the plausible box against restarts around the start, at equal cost.

Usage: python -m experiments.restarts_compare [--only r02] [--patterns x2,pm50]
       [--kinds box,local] [--count 8] [--out out/restarts_compare.json]

For each linear robustness record's two-parameter set (`C`, `c_h`) and each sign-pattern
start far from the truth (`experiments.robustness.pattern_starts`), `jaxhex.identify`
is run with `FitOptions(restart_kind=kind, restart_count=count)` for each kind: `box`
(log-uniform over a factor 3 each way of the start, scrambled Sobol) and `local`
(±50 % around the start). Both solve `count` restarts in one batch, so a restart costs
the same either way; the wall time of each fit is measured as well. One row per fit:
the verdict (as the robustness benchmark's), the outcome, the errors and the time.
"""

from __future__ import annotations

import argparse
import os
import sys

import jaxhex
from experiments import robustness


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="record names or prefixes, comma-separated")
    ap.add_argument("--patterns", default="x2")
    ap.add_argument("--kinds", default="box,local")
    ap.add_argument("--count", type=int, default=8)
    ap.add_argument("--reduced", action="store_true", help="opposite-direction patterns only")
    ap.add_argument("--out", default="out/restarts_compare.json")
    args = ap.parse_args(argv)
    manifest = robustness.load_manifest()
    only = [s for s in (args.only or "").split(",") if s]
    kinds = [k for k in args.kinds.split(",") if k]
    rows = []
    original = jaxhex.identify
    for entry in manifest["record"]:
        if entry["rods"] != "linear":
            continue
        if only and not any(entry["name"].startswith(o) for o in only):
            continue
        free_set = next(f for f in entry["free"] if len(f["parameters"]) == 2)
        for name, start in robustness.pattern_starts(
            free_set, args.patterns.split(","), reduced=args.reduced
        ):
            for kind in kinds:
                options = jaxhex.FitOptions(restart_kind=kind, restart_count=args.count)

                def identify(*a, _options=options, **kw):
                    return original(*a, **{**kw, "options": _options})

                robustness.jaxhex = _Patched(identify)
                print(f"{entry['name']} {name} [{kind}] …", file=sys.stderr, flush=True)
                row = robustness.run_one(
                    entry, free_set, manifest["tolerance"], start=start, start_name=name
                )
                robustness.jaxhex = jaxhex
                row["restart_kind"] = kind
                print(
                    f"  {row['outcome']} in {row['wall_s']:.0f} s; {row.get('verdict')}",
                    file=sys.stderr,
                    flush=True,
                )
                rows.append(row)
                jaxhex.write_json(args.out, {"rows": rows, "partial": True})
    summary = {}
    for kind in kinds:
        mine = [r for r in rows if r["restart_kind"] == kind]
        summary[kind] = {
            "fits": len(mine),
            "converged_within_tolerance": sum(bool(r.get("success")) for r in mine),
            "verdicts": robustness.summarise(mine)["verdicts"] if mine else {},
            "wall_s_total": sum(r["wall_s"] for r in mine),
        }
    jaxhex.write_json(args.out, {"rows": rows, "summary": summary, "load": os.getloadavg()})
    for r in rows:
        print(
            f"| {r['record']} | {r['start_name']} | {r['restart_kind']} | {r['outcome']} | "
            f"{r.get('verdict')} | {r['wall_s']:.0f} |"
        )
    print(summary)
    return 0


class _Patched:
    """`jaxhex` with `identify` replaced (the benchmark's rows call `jaxhex.identify`)."""

    def __init__(self, identify):
        self.identify = identify

    def __getattr__(self, name):
        return getattr(jaxhex, name)


if __name__ == "__main__":
    raise SystemExit(main())
