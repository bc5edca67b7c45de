"""The record CSV, parsed: header, cells, the time column, ranges and sidecar tables.

The format is `docs/records.md`. Every rejection is a `RecordError` whose message
starts with the file and the 1-based line (the header is line 1), then names the column:
`rec.csv: line 7, column 's2': …`. Parsing is linear in the file's size.
"""

from __future__ import annotations

import csv
import io
import math
import re

import numpy as np

from .._base._errors import RecordError
from .._base._validation import shorten
from .._physics._observation import POSE_CHANNELS
from ._sidecar import BASE_CHANNELS, DRIVE_CHANNELS, ROD_SENSOR_NAME, SENSOR_NAME

# Uniform sampling: every step within this fraction of the median step (docs/records.md).
TIME_TOLERANCE = 1e-6

# Unambiguous, so matching is linear in the cell's length (`[0-9]+\.?[0-9]*` was not:
# without the '.' both runs compete for the digits, quadratic on a long failing cell).
_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NON_FINITE = {"nan", "inf", "infinity"}
_ALLOWED = "t, x, y, z, psi, theta, phi, s1…sK, r1…rK, d1…d6, u01…u06"
MEASURED = ("pose", "sensor", "rod")


def _fail(source, line, column, problem) -> RecordError:
    where = f"line {line}" if line is not None else ""
    if column is not None:
        column = shorten(column, 60)
        where += f", column {column}" if where else f"column {column}"
    return RecordError(f"{source}: {where}: {problem}" if where else f"{source}: {problem}")


def decode(raw: bytes, source) -> str:
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise _fail(source, line, None, f"not valid UTF-8 ({e.reason})") from None


def channel_kind(name: str) -> str | None:
    if name in POSE_CHANNELS:
        return "pose"
    if SENSOR_NAME.fullmatch(name):
        return "sensor"
    if ROD_SENSOR_NAME.fullmatch(name):
        return "rod"
    if name in DRIVE_CHANNELS or name in BASE_CHANNELS:
        return "input"
    return None


def _joined(header: list[str], limit: int = 120) -> str:
    text = ",".join(header)
    return text if len(text) <= limit else f"{text[: limit - 1]}… ({len(text)} characters)"


def _parse_header(source, rows) -> list[str]:
    if not rows:
        raise _fail(source, 1, "t", f"the file is empty; expected a header row {_ALLOWED}")
    line, cells = rows[0]
    header = [c.strip() for c in cells]
    for j, name in enumerate(header):
        if not name:
            raise _fail(
                source, line, f"#{j + 1}", f"empty column name in the header {_joined(header)}"
            )
    seen = set()
    for name in header:
        if name in seen:
            raise _fail(source, line, name, "duplicate column name")
        seen.add(name)
    if "t" not in header:
        raise _fail(source, line, "t", f"missing time column 't' (header: {_joined(header)})")
    if header[0] != "t":
        raise _fail(
            source,
            line,
            "t",
            f"must be the first column, found at position {header.index('t') + 1}",
        )
    for name in header[1:]:
        if channel_kind(name) is None:
            raise _fail(source, line, name, f"unknown column; allowed: {_ALLOWED}")
    if not any(channel_kind(n) in MEASURED for n in header[1:]):
        raise _fail(
            source,
            line,
            header[-1],
            "no measured channel: need one of x, y, z, psi, theta, phi, s1…sK or r1…rK "
            f"(header: {_joined(header)})",
        )
    return header


def _parse_cell(source, line, column, cell) -> float:
    s = cell.strip()
    if not s:
        raise _fail(source, line, column, "empty cell")
    if _NUMBER.fullmatch(s):
        value = float(s)
        if not math.isfinite(value):
            raise _fail(source, line, column, f"{shorten(s)} overflows to inf")
        return value
    if s.lower().lstrip("+-") in _NON_FINITE:
        raise _fail(source, line, column, f"{shorten(s)}: NaN and inf are not allowed")
    raise _fail(source, line, column, f"{shorten(s)} is not a number")


def _read_rows(source, text: str) -> list[tuple[int, list[str]]]:
    reader = csv.reader(io.StringIO(text, newline=""), delimiter=",", quoting=csv.QUOTE_NONE)
    rows = []
    try:
        for cells in reader:
            rows.append((reader.line_num, cells))
    except csv.Error as e:
        raise _fail(source, reader.line_num + 1, None, f"unreadable CSV: {e}") from None
    while rows and all(not c.strip() for c in rows[-1][1]):
        rows.pop()  # trailing blank lines
    return rows


def parse_csv(source, text: str):
    rows = _read_rows(source, text)
    header = _parse_header(source, rows)
    width = len(header)
    data = np.empty((len(rows) - 1, width))
    lines = np.empty(len(rows) - 1, dtype=int)
    for i, (line, cells) in enumerate(rows[1:]):
        if all(not c.strip() for c in cells):
            raise _fail(source, line, None, "empty row")
        if len(cells) < width:
            raise _fail(
                source,
                line,
                header[len(cells)],
                f"missing cell: the row has {len(cells)} cells, the header {width}",
            )
        if len(cells) > width:
            raise _fail(
                source,
                line,
                f"#{width + 1}",
                f"extra cell after column {header[-1]!r}: the row has {len(cells)} cells, "
                f"the header {width}",
            )
        lines[i] = line
        for j, cell in enumerate(cells):
            data[i, j] = _parse_cell(source, line, header[j], cell)
    if data.shape[0] < 2:
        line = int(rows[1][0]) + 1 if data.shape[0] == 1 else 2
        raise _fail(source, line, "t", f"need at least 2 samples, got {data.shape[0]}")
    return header, data, lines


def check_time(source, t: np.ndarray, lines: np.ndarray) -> None:
    dts = np.diff(t)
    bad = np.flatnonzero(~(dts > 0))
    if bad.size:
        i = int(bad[0])
        raise _fail(
            source,
            int(lines[i + 1]),
            "t",
            f"time must increase strictly: t = {float(t[i + 1])!r} after t = {float(t[i])!r} "
            f"(line {int(lines[i])})",
        )
    median = float(np.median(dts))
    tol = TIME_TOLERANCE * median
    bad = np.flatnonzero(np.abs(dts - median) > tol)
    if bad.size:
        i = int(bad[0])
        raise _fail(
            source,
            int(lines[i + 1]),
            "t",
            f"non-uniform sampling: step Δt = {float(dts[i])!r} s from line {int(lines[i])} "
            "differs "
            f"from the median step {median!r} s by {abs(dts[i] - median):.3g} s "
            f"> {TIME_TOLERANCE:g}·median",
        )


def check_ranges(source, data, lines, header, ranges, sidecar_path) -> None:
    """Every reading of a channel with a stated range lies in `[−range/2, +range/2]`."""
    if not ranges:
        return
    names = list(ranges)
    idx = [header.index(n) for n in names]
    half = np.array([float(ranges[n][0]) / 2 for n in names])
    outside = np.abs(data[:, idx]) > half
    if outside.any():
        row, col = (int(k) for k in np.argwhere(outside)[0])
        name = names[col]
        _, what, unit = ranges[name]
        unit = "" if unit == "1" else f" {unit}"
        raise _fail(
            source,
            int(lines[row]),
            name,
            f"reading {float(data[row, idx[col]])!r}{unit} is outside the {what}'s range "
            f"±{float(half[col])!r}{unit} (range = {float(2 * half[col])!r}{unit} in "
            f"{sidecar_path})",
        )


def match_tables(source, side, path, header, key, tables, columns, what="a sensor") -> None:
    """Each of `columns` has its `[[key]]` table in `tables` (of the sidecar `side` at
    `path`), and each table its column."""
    for name in columns:
        if name not in tables:
            where = f"no [[{key}]] table named {name!r} in {path}"
            if side is None:
                where = f"{what} channel needs a [[{key}]] table, and there is no {path}"
            raise _fail(source, 1, name, where)
    for name, (_, i) in tables.items():
        if name not in header:
            raise side.fail(
                f"[[{key}]] #{i + 1} ({name}): {source} has no column {name!r}", (key, i), "name"
            )
