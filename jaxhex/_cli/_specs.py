"""The command line's specification strings: excitations, fuzzy parameters, starts."""

from __future__ import annotations

import tomllib
from pathlib import Path

from .._base import _validation as check
from .._base._errors import InputError
from .._base._validation import shorten
from .._data._config import read_toml_text
from .._physics._excitation import signal_from_dict
from .._physics._parameters import PARAMETERS, checked_value


def _parse_value(key: str, text: str, spec: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    if "/" in text:  # a list of rods, e.g. rods=1/3/5
        try:
            return [int(v) for v in text.split("/")]
        except ValueError:
            raise InputError(
                f"excitation {shorten(spec)}: {key} = {shorten(text)}: must be rod numbers "
                "1…6 separated by '/', e.g. rods=1/3/5"
            ) from None
    return text


def _toml_tables(spec: str, name: str, what: str) -> list[dict]:
    """The `[[name]]` tables of the TOML file `spec` (checked to be tables)."""
    path = Path(spec)
    if not path.exists():
        raise InputError(f"{what} file not found: {spec}")
    text = read_toml_text(path, what)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{spec}: not valid TOML: {e}") from None
    tables = data.get(name)
    if not isinstance(tables, list) or not tables:
        raise InputError(f"{spec}: {name} = {shorten(tables)}: needs one or more [[{name}]] tables")
    for i, t in enumerate(tables):
        if not isinstance(t, dict):
            raise InputError(
                f"{spec}: {name} item #{i + 1} = {shorten(t)}: must be a table; write "
                f"[[{name}]] sections with key = value lines"
            )
    return tables


def parse_excitation(spec: str) -> list[dict]:
    """`KIND[:key=value,...]` (e.g. `impulse:rod=1,amplitude=1e-5`) or a TOML file with
    `[[excitation]]` tables → a list of excitation tables, each checked (kind, keys,
    values) as `signal_from_dict` builds it."""
    if spec.endswith(".toml"):
        tables = _toml_tables(spec, "excitation", "excitation")
        for i, t in enumerate(tables):
            try:
                signal_from_dict(t)
            except (ValueError, TypeError) as e:
                raise InputError(f"{spec}: [[excitation]] #{i + 1}: {e}") from None
        return tables
    kind, _, rest = spec.partition(":")
    table: dict = {"kind": kind.strip()}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq:
            raise InputError(f"excitation {shorten(spec)}: expected key=value, got {shorten(item)}")
        table[key.strip()] = _parse_value(key.strip(), value.strip(), spec)
    try:
        signal_from_dict(table)
    except (ValueError, TypeError) as e:
        raise InputError(f"--excitation {shorten(spec)}: {e}") from None
    return [table]


_FUZZY_KEYS = {"name", "left", "peak", "right", "rods"}


def _fuzzy_table(table: dict, where: str) -> dict:
    unknown = sorted(set(table) - _FUZZY_KEYS)
    if unknown:
        raise InputError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(_FUZZY_KEYS)}")
    missing = sorted({"name", "left", "peak", "right"} - set(table))
    if missing:
        raise InputError(
            f"{where}: missing key(s) {missing}; a [[fuzzy]] table needs "
            "name, left, peak, right and optionally rods"
        )
    name = table["name"]
    if name not in PARAMETERS:
        raise InputError(
            f"{where}: name = {shorten(name)}: unknown parameter; choose from {list(PARAMETERS)}"
        )
    out = {"name": name}
    for key in ("left", "peak", "right"):
        out[key] = check.real(table[key], f"{where}: {key}")
    if "rods" in table:
        out["rods"] = list(check.rods(table["rods"], f"{where}: rods"))
    return out


def parse_fuzzy(spec: str) -> list[dict]:
    """`NAME=left/peak/right[@rods]` (e.g. `C_a=1.3e6/1.5e6/1.7e6@1/2`), `spread` (the
    configuration's own fuzzy stiffness, tri(−1, 0, 1) in units of ΔC), or a TOML file
    of `[[fuzzy]]` tables with keys name, left, peak, right, [rods]."""
    if spec.endswith(".toml"):
        tables = _toml_tables(spec, "fuzzy", "fuzzy specification")
        return [_fuzzy_table(t, f"{spec}: [[fuzzy]] #{i + 1}") for i, t in enumerate(tables)]
    out = []
    for item in filter(None, (s.strip() for s in spec.split(";"))):
        if item == "spread":
            out.append({"name": "spread", "left": -1.0, "peak": 0.0, "right": 1.0})
            continue
        name, eq, rest = item.partition("=")
        body, at, rods = rest.partition("@")
        values = body.split("/")
        where = f"--fuzzy {shorten(item)}"
        if not eq or len(values) != 3:
            raise InputError(
                f"{where}: expected NAME=left/peak/right[@rods], e.g. C=1e6/1.2e6/1.4e6"
            )
        table = {"name": name.strip()}
        for key, v in zip(("left", "peak", "right"), values):
            try:
                table[key] = float(v)
            except ValueError:
                raise InputError(f"{where}: {key} = {shorten(v)}: must be a number") from None
        if at:
            try:
                table["rods"] = [int(r) for r in rods.split("/")]
            except ValueError:
                raise InputError(
                    f"{where}: rods = {shorten(rods)}: must be rod numbers 1…6 separated by "
                    "'/', e.g. @1/2"
                ) from None
        out.append(_fuzzy_table(table, where))
    if not out:
        raise InputError(f"--fuzzy {shorten(spec)}: no fuzzy parameter given")
    return out


def parse_start(spec: str | None) -> dict[str, float]:
    """`NAME=VALUE,...` (e.g. `C=1.3e6,c_h=2.2e6`) → starting values by label, each a
    finite number in its parameter's domain (`C` > 0, `xi` in [0, 1), …)."""
    start = {}
    for item in filter(None, (s.strip() for s in (spec or "").split(","))):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq:
            raise InputError(f"--start expects NAME=VALUE items, got {shorten(item)}")
        try:
            x = float(value)
        except ValueError:
            raise InputError(f"--start {key} = {shorten(value)}: must be a number") from None
        start[key] = checked_value(key.partition("@")[0], x, f"--start {key}")
    return start


def parse_strategy(spec: str) -> tuple[str, ...]:
    """`--strategy`: 'none' or a comma-separated subset of the identification's
    strategies (`spectrum`, `window`, `smooth`, `restart`), each at most once."""
    from .._identification._identify import STRATEGIES

    if spec.strip() == "none":
        return ()
    items = tuple(s.strip() for s in spec.split(","))
    bad = [s for s in items if s not in STRATEGIES]
    if bad or not items or len(set(items)) != len(items):
        raise InputError(
            f"--strategy = {shorten(spec)}: give any of {', '.join(STRATEGIES)} "
            "(comma-separated, each once) or 'none'"
        )
    return items


def parse_alphas(spec: str) -> list[float]:
    """`--alpha`: comma-separated membership levels in [0, 1]."""
    out = []
    for text in spec.split(","):
        try:
            a = float(text)
        except ValueError:
            raise InputError(
                f"--alpha = {shorten(spec)}: {shorten(text.strip())} is not a number; give "
                "levels in [0, 1] such as 0,0.5,1"
            ) from None
        if not 0 <= a <= 1:
            raise InputError(
                f"--alpha = {shorten(spec)}: {shorten(text.strip())} must lie in [0, 1]"
            )
        out.append(a)
    return out


def parse_priors(specs) -> dict[str, tuple[float, float]]:
    """`NAME=MEAN±SD` items (or `MEAN+-SD`), comma-separated or repeated, e.g.
    `xi=0.005±0.003` → `{"xi": (0.005, 0.003)}` (physical units)."""
    out: dict[str, tuple[float, float]] = {}
    for spec in specs or []:
        for item in filter(None, (s.strip() for s in spec.split(","))):
            name, eq, rest = item.partition("=")
            rest = rest.replace("+-", "±")
            mean, pm, sd = rest.partition("±")
            if not eq or not pm:
                raise InputError(f"--prior expects NAME=MEAN±SD (or MEAN+-SD), got {shorten(item)}")
            try:
                out[name.strip()] = (float(mean), float(sd))
            except ValueError:
                raise InputError(
                    f"--prior {name.strip()[:60]}: {shorten(mean)}±{shorten(sd)} are not numbers"
                ) from None
            where = f"--prior {name.strip()[:60]}"
            check.real(out[name.strip()][0], f"{where}: mean")
            check.real(out[name.strip()][1], f"{where}: SD", "positive", "a prior's SD is > 0")
    return out


def solver(name: str):
    """The diffrax solver named `name` (one of `jaxhex.cli.SOLVERS`, the parser's
    choices); `"auto"` is `None`, the choice `simulate` makes for the model."""
    import diffrax

    if name == "auto":
        return None
    return {
        "tsit5": diffrax.Tsit5,
        "dopri5": diffrax.Dopri5,
        "dopri8": diffrax.Dopri8,
        "kvaerno5": diffrax.Kvaerno5,
    }[name]()


def parse_bounds(option: str, spec: str) -> tuple[float, float]:
    """`LOWER:UPPER` → `(lower, upper)` with `0 < lower < upper`, both finite (a design
    bound)."""
    lo, colon, hi = spec.partition(":")
    try:
        bounds = float(lo), float(hi)
    except ValueError:
        bounds = None
    if not colon or bounds is None or not 0 < bounds[0] < bounds[1] < float("inf"):
        raise InputError(
            f"{option} = {shorten(spec)}: expected LOWER:UPPER with 0 < LOWER < UPPER, "
            "e.g. 2e-4:5e-3"
        )
    return bounds


ROD_CHANNEL_KINDS = ("displacement", "strain", "acceleration", "none")
_ROD_CHANNEL_KEYS = {
    "position": "unit_closed",
    "noise": "positive",
    "range": "positive",
    "resolution": "nonnegative",
}


def parse_rod_channel(spec: str) -> dict:
    """`KIND[@ROD][:key=value,...]` (e.g. `displacement`, `acceleration@2:noise=0.01,
    range=200`) → a rod-channel table (`rod` None: the excited rod); keys `position`
    (ξ = x/l in [0, 1]), `noise` (> 0), `range` (> 0), `resolution` (≥ 0), in the unit of
    the kind. KIND `none`: no rod channel."""
    where = f"--rod-channel {shorten(spec)}"
    head, _, rest = spec.partition(":")
    kind, at, rod = (s.strip() for s in head.partition("@"))
    if kind not in ROD_CHANNEL_KINDS:
        raise InputError(f"{where}: kind {shorten(kind)} must be one of {list(ROD_CHANNEL_KINDS)}")
    table: dict = {"kind": kind, "rod": None}
    if at:
        try:
            table["rod"] = int(rod)
        except ValueError:
            raise InputError(f"{where}: rod {shorten(rod)} must be a rod number 1…6") from None
        check.integer(table["rod"], f"{where}: rod", 1, 6, "rods are numbered 1…6")
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, eq, value = (s.strip() for s in item.partition("="))
        if not eq or key not in _ROD_CHANNEL_KEYS or key in table:
            raise InputError(
                f"{where}: expected position=, noise=, range=, resolution= (each once), got "
                f"{shorten(item)}"
            )
        try:
            x = float(value)
        except ValueError:
            raise InputError(f"{where}: {key} = {shorten(value)} must be a number") from None
        if _ROD_CHANNEL_KEYS[key] == "unit_closed":
            if not 0 <= x <= 1:
                raise InputError(f"{where}: position = {shorten(x)} must lie in [0, 1] (x/l)")
        else:
            check.real(x, f"{where}: {key}", _ROD_CHANNEL_KEYS[key])
        table[key] = x
    if kind not in ("displacement", "none") and not {"noise", "range"} <= set(table):
        raise InputError(
            f"{where}: a {kind} channel needs noise= and range= (in its unit: "
            f"{'1' if kind == 'strain' else 'm/s²'})"
        )
    return table
