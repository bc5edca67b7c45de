"""The committed results of the papers' studies: `experiments/results/<study>.json`.

Each study's full run writes its result dict here as well as under `--out-dir`; long
arrays (time series, histories, traces) are left out so the committed file stays small,
and the table in `experiments/README.md` (`experiments/papers_table.py`) is generated
from these files only. A `--quick` run writes nothing here unless a directory is passed:
the smoke tests must never overwrite the committed numbers.
"""

from __future__ import annotations

from pathlib import Path

import jaxhex

RESULTS_DIR = Path(__file__).resolve().parent / "results"
ROOT = Path(__file__).resolve().parents[1]
MAX_LIST = 40  # longer lists are series (histories, traces), not headline numbers


def prune(value):
    """`value` (after `jaxhex.json_ready`) without lists longer than `MAX_LIST`: a
    dropped list leaves `{"omitted_list_of": n}` so a reader sees it was there; a path
    inside the repository becomes relative to it."""
    if isinstance(value, dict):
        return {k: prune(v) for k, v in value.items()}
    if isinstance(value, list):
        if len(value) > MAX_LIST:
            return {"omitted_list_of": len(value)}
        return [prune(v) for v in value]
    if isinstance(value, str) and value.startswith(str(ROOT) + "/"):
        return value[len(str(ROOT)) + 1 :]  # a path inside the repository, not this machine's
    return value


def write_result(study: str, result: dict, quick: bool, results_dir=None) -> Path | None:
    """Write `result` (pruned, strict JSON, atomically) to `<results_dir>/<study>.json`;
    `results_dir` defaults to `experiments/results` for a full run and to nothing (no
    file) for a quick run."""
    if results_dir is None:
        if quick:
            return None
        results_dir = RESULTS_DIR
    path = Path(results_dir) / f"{study}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    return jaxhex.write_json(path, prune(jaxhex.json_ready(result)))
