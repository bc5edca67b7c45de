"""The arguments of `identify`, checked at its entry with the command line's rules:
the records, the free parameters (a string is read with the command line's `--free`
grammar), the window fractions. Raises `InputError` naming the argument."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from .._base import _validation as check
from .._base._errors import InputError
from .._base._validation import shorten
from .._data._records import Record
from ._free import free_parameters


def records_list(records) -> list[Record]:
    """`records` as a list of distinct `Record`s (a single `Record` is a list of one).
    The same record twice is refused: its samples would count twice and every standard
    error would shrink by √2 with no new information."""
    if isinstance(records, Record):
        return [records]
    if isinstance(records, str | bytes) or not isinstance(records, Sequence):
        raise InputError(
            f"identify: records = {shorten(records)}: give a list of Records (jaxhex.load_record)"
        )
    records = list(records)
    for i, r in enumerate(records):
        if not isinstance(r, Record):
            raise InputError(
                f"identify: records[{i}] = {shorten(r)}: not a Record; load it with "
                "jaxhex.load_record or build it with Record.from_arrays"
            )
    for i, r in enumerate(records):
        for j in range(i):
            if same_record(records[j], r):
                raise InputError(
                    f"identify: records[{j}] and records[{i}] are the same record ({r.path}); "
                    "a record given twice counts its samples twice (standard errors ÷ √2) "
                    "with no new information: give each record once"
                )
    return records


def same_record(a: Record, b: Record) -> bool:
    """The same measurement: the same channels, times and values."""
    if a is b:
        return True
    return (
        a.channels == b.channels
        and a.ts.shape == b.ts.shape
        and a.values.shape == b.values.shape
        and bool(np.array_equal(np.asarray(a.ts), np.asarray(b.ts)))
        and bool(np.array_equal(np.asarray(a.values), np.asarray(b.values)))
    )


def window_fractions(windows) -> tuple[float, ...]:
    """The window continuation's fractions of the record: numbers in (0, 1], strictly
    increasing."""
    if isinstance(windows, str) or not isinstance(windows, Sequence):
        raise InputError(
            f"identify: windows = {shorten(windows)}: give fractions of the record such as "
            "(0.25, 0.5, 1.0)"
        )
    out = []
    for w in windows:
        x = check.real(w, "identify: windows", "positive", "fractions in (0, 1], e.g. 0.25")
        if x > 1:
            raise InputError(f"identify: windows = {shorten(windows)}: {x!r} exceeds 1")
        if out and not x > out[-1]:
            raise InputError(f"identify: windows = {shorten(windows)}: must increase")
        out.append(x)
    return tuple(out)


def start_values(start) -> dict[str, float]:
    """Starting values by label: a mapping of names to numbers (None: none)."""
    if start is None:
        return {}
    if not isinstance(start, Mapping):
        raise InputError(f"identify: start = {shorten(start)}: give a mapping such as {{'C': 1e6}}")
    return {str(k): check.real(v, f"identify: start[{k!r}]") for k, v in start.items()}


def strategy_names(strategy) -> tuple[str, ...]:
    """The strategy as a tuple of names; a string is the command line's
    comma-separated list (`"window,restart"`; `"none"` for none)."""
    if isinstance(strategy, str):
        return () if strategy.strip() == "none" else tuple(strategy.split(","))
    if not isinstance(strategy, Sequence):
        raise InputError(
            f"identify: strategy = {shorten(strategy)}: give names such as ('window',)"
        )
    return tuple(strategy)


def identify_arguments(records, free, windows, starts, start_spread, start=None, strategy=()):
    """`(records, (free, named starts), windows, start, strategy)` checked (see the
    functions above and `free_parameters`), after `starts` (a positive integer) and
    `start_spread` (> 0)."""
    check.integer(starts, "identify: starts", 1, 100_000, "the number of starts, e.g. 8")
    check.real(start_spread, "identify: start_spread", "positive", "a share such as 0.5")
    return (
        records_list(records),
        free_parameters(free),
        window_fractions(windows),
        start_values(start),
        strategy_names(strategy),
    )
