"""The command line's specification strings: excitations, fuzzy parameters, starts."""

from __future__ import annotations

import tomllib
from pathlib import Path


def _parse_value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    if "/" in text:  # a list of rods, e.g. rods=1/3/5
        return [int(v) for v in text.split("/")]
    return text


def parse_excitation(spec: str) -> list[dict]:
    """`KIND[:key=value,...]` (e.g. `impulse:rod=1,amplitude=1e-5`) or a TOML file with
    `[[excitation]]` tables → a list of excitation tables."""
    path = Path(spec)
    if spec.endswith(".toml"):
        if not path.is_file():
            raise ValueError(f"excitation file not found: {spec}")
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"{spec}: not valid TOML: {e}") from None
        tables = data.get("excitation")
        if not isinstance(tables, list) or not tables:
            raise ValueError(f"{spec}: needs one or more [[excitation]] tables")
        return tables
    kind, _, rest = spec.partition(":")
    table: dict = {"kind": kind.strip()}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq:
            raise ValueError(f"excitation '{spec}': expected key=value, got '{item}'")
        table[key.strip()] = _parse_value(value.strip())
    return [table]


def parse_fuzzy(spec: str) -> list[dict]:
    """`NAME=left/peak/right[@rods]` (e.g. `C_a=1.3e6/1.5e6/1.7e6@1/2`), `spread` (the
    configuration's own fuzzy stiffness, tri(−1, 0, 1) in units of ΔC), or a TOML file
    of `[[fuzzy]]` tables with keys name, left, peak, right, [rods]."""
    if spec.endswith(".toml"):
        path = Path(spec)
        if not path.is_file():
            raise ValueError(f"fuzzy specification not found: {spec}")
        try:
            tables = tomllib.loads(path.read_text(encoding="utf-8")).get("fuzzy")
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"{spec}: not valid TOML: {e}") from None
        if not isinstance(tables, list) or not tables:
            raise ValueError(f"{spec}: needs one or more [[fuzzy]] tables")
        return tables
    out = []
    for item in filter(None, (s.strip() for s in spec.split(";"))):
        if item == "spread":
            out.append({"name": "spread", "left": -1.0, "peak": 0.0, "right": 1.0})
            continue
        name, eq, rest = item.partition("=")
        body, at, rods = rest.partition("@")
        values = body.split("/")
        if not eq or len(values) != 3:
            raise ValueError(f"fuzzy '{item}': expected NAME=left/peak/right[@rods]")
        try:
            left, peak, right = (float(v) for v in values)
            table = {"name": name.strip(), "left": left, "peak": peak, "right": right}
            if at:
                table["rods"] = [int(r) for r in rods.split("/")]
        except ValueError:
            raise ValueError(f"fuzzy '{item}': values must be numbers") from None
        out.append(table)
    return out


def parse_start(spec: str | None) -> dict[str, float]:
    """`NAME=VALUE,...` (e.g. `C=1.3e6,c_h=2.2e6`) → starting values by label."""
    start = {}
    for item in filter(None, (s.strip() for s in (spec or "").split(","))):
        key, eq, value = item.partition("=")
        if not eq:
            raise ValueError(f"--start expects NAME=VALUE items, got {item!r}")
        try:
            start[key.strip()] = float(value)
        except ValueError:
            raise ValueError(f"--start {key}: {value!r} is not a number") from None
    return start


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
                raise ValueError(f"--prior expects NAME=MEAN±SD (or MEAN+-SD), got {item!r}")
            try:
                out[name.strip()] = (float(mean), float(sd))
            except ValueError:
                raise ValueError(f"--prior {name}: {mean!r}±{sd!r} are not numbers") from None
    return out


SOLVERS = ("tsit5", "dopri5", "dopri8", "kvaerno5")


def solver(name: str):
    """The diffrax solver named `name` (one of `SOLVERS`)."""
    import diffrax

    return {
        "tsit5": diffrax.Tsit5,
        "dopri5": diffrax.Dopri5,
        "dopri8": diffrax.Dopri8,
        "kvaerno5": diffrax.Kvaerno5,
    }[name]()


def parse_bounds(option: str, spec: str) -> tuple[float, float]:
    """`LOWER:UPPER` → `(lower, upper)` with `0 < lower < upper` (a design bound)."""
    lo, colon, hi = spec.partition(":")
    try:
        bounds = float(lo), float(hi)
    except ValueError:
        bounds = None
    if not colon or bounds is None or not 0 < bounds[0] < bounds[1]:
        raise ValueError(f"{option} {spec!r}: expected LOWER:UPPER with 0 < LOWER < UPPER")
    return bounds


def parse_rod_channel(spec: str) -> dict:
    """`KIND[@ROD][:key=value,...]` (e.g. `displacement`, `acceleration@2:noise=0.01,
    range=200`) → a rod-channel table (`rod` None: the excited rod); keys `position`,
    `noise`, `range`, `resolution`."""
    head, _, rest = spec.partition(":")
    kind, _, rod = head.partition("@")
    table: dict = {"kind": kind.strip(), "rod": int(rod) if rod.strip() else None}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq or key.strip() not in ("position", "noise", "range", "resolution"):
            raise ValueError(
                f"rod channel '{spec}': expected position=, noise=, range=, resolution=, got "
                f"'{item}'"
            )
        table[key.strip()] = float(value)
    return table
