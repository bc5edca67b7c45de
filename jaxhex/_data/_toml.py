"""TOML output and TOML line positions (Python's `tomllib` reads, but neither writes
nor keeps positions)."""

from __future__ import annotations

import datetime
import math
import re
from collections.abc import Mapping

import jax
import numpy as np


class TomlLines:
    """Best-effort line numbers of a TOML document's table headers and keys, for the
    messages of errors found after parsing (tomllib keeps no positions)."""

    _KEY = re.compile(r"\s*([A-Za-z0-9_-]+|\"[^\"]*\"|'[^']*')\s*[.=]")

    def __init__(self, text: str):
        self.headers: dict[tuple, int] = {}
        self.keys: dict[tuple, int] = {}
        counts: dict[str, int] = {}
        table: tuple = ("", None)
        depth, multiline = 0, None
        for lineno, line in enumerate(text.split("\n"), start=1):
            pos = 0
            if multiline is not None:
                end = line.find(multiline)
                if end < 0:
                    continue
                pos, multiline = end + 3, None
            elif depth == 0:
                header = _header(line)
                if header is not None:
                    double, name = header
                    if double:
                        table = (name, counts.get(name, 0))
                        counts[name] = table[1] + 1
                    else:
                        table = (name, None)
                    self.headers.setdefault(table, lineno)
                    continue
                m = self._KEY.match(line)
                if m:
                    self.keys.setdefault((table, m.group(1).strip("\"'")), lineno)
                    pos = m.end()
            depth, multiline = self._scan(line, pos, depth)

    @staticmethod
    def _scan(line: str, pos: int, depth: int):
        i = pos
        while i < len(line):
            ch = line[i]
            if line.startswith(('"""', "'''"), i):
                end = line.find(line[i : i + 3], i + 3)
                if end < 0:
                    return depth, line[i : i + 3]
                i = end + 3
                continue
            if ch in "\"'":
                j = i + 1
                while j < len(line) and line[j] != ch:
                    j += 2 if (ch == '"' and line[j] == "\\") else 1
                i = j + 1
                continue
            if ch == "#":
                break
            if ch in "[{":
                depth += 1
            elif ch in "]}":
                depth = max(depth - 1, 0)
            i += 1
        return depth, None

    def find(self, table: tuple = ("", None), key: str | None = None) -> int | None:
        if key is not None and (table, key) in self.keys:
            return self.keys[(table, key)]
        if table in self.headers:
            return self.headers[table]
        name = table[0]
        if table[1] is not None and (("", None), name) in self.keys:
            return self.keys[(("", None), name)]  # an inline array of tables
        return None


def _header(line: str) -> tuple[bool, str] | None:
    """`(is an array-of-tables header, dotted name)` if `line` is a table header
    (`[a.b]`, `[[a]]`, an optional comment after it), else None. Plain string scanning,
    linear in the line's length (a regular expression here backtracked quadratically
    on long lines of spaces)."""
    s = line.strip()
    double = s.startswith("[[")
    if not s.startswith("["):
        return None
    opening = 2 if double else 1
    close = s.find("]", opening)
    if close < 0:
        return None
    name = s[opening:close]
    if any(c in name for c in "[#=,"):
        return None
    rest = s[close:]
    closing = 2 if rest.startswith("]]") else 1
    if (closing == 2) != double:
        return None
    tail = rest[closing:].strip()
    if tail and not tail.startswith("#"):
        return None
    parts = [p.strip() for p in name.split(".")]
    if not all(parts):
        return None
    return double, ".".join(parts)


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_ESCAPES = {
    '"': '\\"',
    "\\": "\\\\",
    "\b": "\\b",
    "\t": "\\t",
    "\n": "\\n",
    "\f": "\\f",
    "\r": "\\r",
}


def _plain(value):
    if isinstance(value, np.ndarray | jax.Array):
        return np.asarray(value).tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    return value


def _toml_string(s: str) -> str:
    out = []
    for ch in s:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_key(key) -> str:
    if not isinstance(key, str):
        raise TypeError(f"TOML keys must be strings, got {key!r}")
    return key if _BARE_KEY.fullmatch(key) else _toml_string(key)


def _toml_value(value) -> str:
    value = _plain(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        if not -(2**63) <= value < 2**63:
            raise ValueError(f"TOML integers are 64-bit, got {value}")
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)  # shortest round-trip form, always with '.' or 'e'
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, datetime.date | datetime.time):  # datetime is a date
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        items = ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items())
        return "{" + items + "}" if items else "{}"
    raise TypeError(f"cannot write {type(value).__name__} {value!r} to TOML")


def _emit_table(out: list[str], table: Mapping, prefix: tuple[str, ...]) -> None:
    tables, arrays = [], []
    for key, value in table.items():
        value = _plain(value)
        if isinstance(value, Mapping):
            tables.append((key, value))
        elif isinstance(value, list) and value and all(isinstance(v, Mapping) for v in value):
            arrays.append((key, value))
        else:
            out.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for key, value in tables:
        path = prefix + (key,)
        out += ["", "[" + ".".join(_toml_key(k) for k in path) + "]"]
        _emit_table(out, value, path)
    for key, items in arrays:
        path = prefix + (key,)
        for item in items:
            out += ["", "[[" + ".".join(_toml_key(k) for k in path) + "]]"]
            _emit_table(out, item, path)


def toml_dumps(data: Mapping) -> str:
    """TOML text of `data`: str, int, float (exact, shortest form; nan/inf), bool,
    dates/times, lists (NumPy/JAX arrays become lists), nested tables and arrays of
    tables. `tomllib.loads(toml_dumps(d)) == d` for such data."""
    if not isinstance(data, Mapping):
        raise TypeError(f"toml_dumps: need a mapping, got {type(data).__name__}")
    out: list[str] = []
    _emit_table(out, data, ())
    return "\n".join(out).lstrip("\n") + "\n"
