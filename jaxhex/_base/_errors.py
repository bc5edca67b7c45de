"""The errors a user's input can cause. Each is a `ValueError` whose message names the
file (or argument), the field and the value, and says what is wrong with it."""

from __future__ import annotations


class ConfigError(ValueError):
    """A robot configuration is missing a field, has an unknown one, or a bad value."""


class RecordError(ValueError):
    """A record (CSV or sidecar) is malformed; the message names file, line and column."""


class FitError(ValueError):
    """The data cannot support the requested fit (too few distinct values, an empty
    amplitude class, a flat histogram, …)."""


class InputError(ValueError):
    """A value given by the user (a flag, an argument, a table entry) is invalid; the
    message names it, shows the value and says what a valid one looks like."""


class OutputError(ValueError):
    """An output cannot be written where asked (it is an input, a directory, or its
    place is not writable); raised before any computation."""
