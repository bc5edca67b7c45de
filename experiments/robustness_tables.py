"""The pattern-start tables of experiments/README.md from a robustness run's JSON.

One row per record and free set, one column per pattern start (in the run's order): ✓
for a fit converged with every determined parameter within tolerance (else its
verdict), its wall time, "(refit)" where the small-angle choice changed at the
estimate; the last column the largest error of the stiffnesses the set determines.
Reads a run's `--out` or `--compact` file.

Usage: python -m experiments.robustness_tables RESULT.json [--compare OTHER.json]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

STIFFNESSES = ("C", "c_h", "C_m", "C_a")


def _refit(row: dict) -> bool:
    if "small_angle_refit" in row:
        return bool(row["small_angle_refit"])
    return bool((row.get("small_angle") or {}).get("refit"))


def _cell(row: dict) -> str:
    mark = "✓" if row.get("success") else f"**{row.get('verdict', row.get('outcome'))}**"
    return f"{mark} {row['wall_s']:.0f} s" + (" (refit)" if _refit(row) else "")


def _pattern_label(name: str) -> str:
    """`x2:C+,c_h-,xi+` → `C×2 c_h×½ ξ×2` (pm50: ×1.5 / ×½)."""
    kind, _, signs = name.partition(":")
    high = {"x2": "×2", "pm50": "×1.5"}.get(kind, "+")
    parts = []
    for s in signs.split(","):
        lab, up = s[:-1], s.endswith("+")
        parts.append(f"{'ξ' if lab == 'xi' else lab}{high if up else '×½'}")
    return " ".join(parts)


def _largest(rows: list[dict]) -> str:
    best, text = -1.0, "—"
    for r in rows:
        for lab, p in (r.get("parameters") or {}).items():
            if lab not in STIFFNESSES or p.get("held") or p.get("error_in_se") is None:
                continue
            if abs(p["error_percent"]) > best:
                best = abs(p["error_percent"])
                text = f"{lab} {p['error_percent']:+.2f} % / {p['error_in_se']:+.1f}"
    return text


def pattern_table(rows: list[dict]) -> str:
    """The Markdown table of `rows` (a run's rows, pattern starts)."""
    order: list[str] = []
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        if r["start_name"] not in order:
            order.append(r["start_name"])
        groups.setdefault((r["record"], r["set"]), []).append(r)
    head = ["record", "set", *(_pattern_label(n) for n in order), "largest error (% / SE)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (record, free_set), group in groups.items():
        by = {r["start_name"]: r for r in group}
        cells = [_cell(by[n]) if n in by else "—" for n in order]
        lines.append(f"| {record} | {free_set} | " + " | ".join(cells) + f" | {_largest(group)} |")
    return "\n".join(lines)


def summary_line(rows: list[dict]) -> str:
    n = len(rows)
    ok = sum(bool(r.get("success")) for r in rows)
    dishonest = sum(bool(r.get("dishonest")) for r in rows)
    total = sum(r["wall_s"] for r in rows)
    slowest = max(rows, key=lambda r: r["wall_s"])
    return (
        f"{n} fits: {ok} converged within tolerance ({100 * ok / n:.1f} %), {dishonest} "
        f"converged more than 3 SE off; {total:.0f} s in all, the slowest "
        f"{slowest['wall_s']:.0f} s ({slowest['record']}, {slowest['start_name']})"
    )


def compare(rows: list[dict], other: list[dict]) -> str:
    """Per record and set: the slowest fit and the total time of `rows` against `other`
    (the same starts), and the fits whose success differs."""
    by = {(r["record"], r["set"], r["start_name"]): r for r in other}
    lines = ["| record | set | slowest (s) | other's slowest (s) | total (s) | other's total (s) |"]
    lines.append("|---|---|---|---|---|---|")
    groups: dict[tuple, list] = {}
    for r in rows:
        o = by.get((r["record"], r["set"], r["start_name"]))
        if o is not None:
            groups.setdefault((r["record"], r["set"]), []).append((r, o))
    differ = []
    for (record, free_set), pairs in groups.items():
        mine = [r["wall_s"] for r, _ in pairs]
        theirs = [o["wall_s"] for _, o in pairs]
        lines.append(
            f"| {record} | {free_set} | {max(mine):.0f} | {max(theirs):.0f} | "
            f"{sum(mine):.0f} | {sum(theirs):.0f} |"
        )
        differ += [r["start_name"] for r, o in pairs if bool(r["success"]) != bool(o["success"])]
    lines.append(f"fits whose success differs: {differ or 'none'}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("result", type=Path)
    ap.add_argument("--compare", type=Path, help="another run of the same starts")
    args = ap.parse_args(argv)
    rows = json.loads(args.result.read_text())["rows"]
    rows = [r for r in rows if r.get("wall_s") is not None and math.isfinite(r["wall_s"])]
    print(pattern_table(rows))
    print()
    print(summary_line(rows))
    if args.compare:
        print()
        print(compare(rows, json.loads(args.compare.read_text())["rows"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
