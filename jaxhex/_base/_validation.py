"""Validation of the values a user gives: one set of rules shared by the robot TOML
loader, the model constructors, the fuzzy-sweep members and the command-line flags.

Every check raises `InputError` (a `ValueError`) whose message names the field (a TOML
`[table] key`, a flag such as `--rtol`, or a constructor argument), the value (long
values shortened) and what a valid value looks like. The rules:

- numbers are numbers: a string or a boolean is refused where a number is expected,
  and every number must be finite;
- solver tolerances `0 < rtol < 1` and `atol > 0`;
- durations, output steps and step limits are finite, positive and bounded, and the
  memory a run needs is estimated before anything is allocated;
- every parameter lies in its domain (`positive`, `nonnegative`, `unit` = [0, 1),
  `any`; the parameter table, `_physics._parameters`, applies `real` with it), and a
  parameter's bounds in the closure of its domain;
- stiffnesses are plausible: at most `MAX_STIFFNESS` N/m;
- at most `MAX_MODES` rod modes;
- an inertia tensor is symmetric positive definite and its principal moments satisfy
  the triangle inequality (`I_1 ≤ I_2 + I_3`, which every real body does);
- angles lie in their range.

The checks run on concrete values only: under `jit`/`vmap` (traced values) the model
constructors skip them.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import jax
import numpy as np

from ._errors import InputError

# More modes per rod than any study here uses; every mode adds two states per rod and
# a frequency i·π·√(C/m) the solver must step.
MAX_MODES = 64
# Output samples per solve: the trajectory alone is 56 B per sample (t + 6 channels).
MAX_OUTPUTS = 50_000_000
# LM / ODE step limits beyond this are a typo: 1e9 ODE steps take days.
MAX_STEPS = 100_000_000
# A run may plan to use at most this share of the machine's memory.
MEMORY_SHARE = 0.5
# A plausibility bound on stiffnesses (N/m): a steel bar 1 m long and 1 m² in section
# has E·A/l ≈ 2e11 N/m; fifty times that is no rod or hinge of a hexapod, and a value
# beyond it is a typo (C = 1e300 puts the rod modes near 1e149 Hz, which no solver
# steps).
MAX_STIFFNESS = 1e13
DOMAINS = ("positive", "nonnegative", "unit", "open_unit", "any")


def shorten(value, limit: int = 120) -> str:
    """`repr(value)` cut to `limit` characters (NumPy scalars shown as plain numbers)."""
    if isinstance(value, np.generic):
        value = value.item()
    elif hasattr(value, "__array__") and not is_traced(value):  # NumPy / JAX arrays
        arr = np.asarray(value)
        value = arr.item() if arr.ndim == 0 else arr.tolist()
    text = repr(value)
    if len(text) <= limit:
        return text
    return f"{text[: limit - 1]}… ({len(text)} characters)"


def _fail(what: str, value, problem: str, fix: str | None = None) -> InputError:
    msg = f"{what} = {shorten(value)}: {problem}"
    return InputError(f"{msg}; {fix}" if fix else msg)


def is_traced(*values) -> bool:
    """True if any leaf of `values` is a JAX tracer (the checks are then skipped)."""
    leaves = jax.tree_util.tree_leaves(values)
    return any(isinstance(v, jax.core.Tracer) for v in leaves)


def is_number(value) -> bool:
    """A real number that is not a boolean (Python, NumPy or a 0-d array)."""
    if isinstance(value, bool | np.bool_ | str | bytes):
        return False
    if isinstance(value, int | float | np.integer | np.floating):
        return True
    if hasattr(value, "__array__") and not is_traced(value):
        arr = np.asarray(value)
        return arr.ndim == 0 and arr.dtype.kind in "iuf"
    return False


def domain_problem(x: float, domain: str) -> str | None:
    """What is wrong with `x` in `domain` (see `DOMAINS`), or None."""
    if domain not in DOMAINS:
        raise ValueError(f"unknown domain {domain!r}; choose from {DOMAINS}")
    if not math.isfinite(x):
        return "must be finite"
    ok = {
        "positive": x > 0,
        "nonnegative": x >= 0,
        "unit": 0 <= x < 1,
        "open_unit": 0 < x < 1,
        "any": True,
    }[domain]
    if ok:
        return None
    return {
        "positive": "must be > 0",
        "nonnegative": "must be >= 0",
        "unit": "must lie in [0, 1)",
        "open_unit": "must lie in (0, 1)",
    }[domain]


def check_domain(x: float, domain: str, what: str, value=None, fix: str | None = None) -> float:
    """`x` if it lies in `domain` (see `DOMAINS`), else `InputError`."""
    problem = domain_problem(x, domain)
    if problem:
        raise _fail(what, x if value is None else value, problem, fix)
    return x


def bounds_in_domain(lower, upper, domain: str, what: str) -> None:
    """Bounds `(lower, upper)` of a parameter (None: unbounded) lie in the closure of its
    `domain`: a parameter that must be > 0 may have the lower bound 0 (the bounded map
    never reaches its ends) but not −5. Each bound is finite."""
    low = {"positive": 0.0, "nonnegative": 0.0, "unit": 0.0, "open_unit": 0.0}.get(domain)
    high = 1.0 if domain in ("unit", "open_unit") else None
    for name, x in (("lower", lower), ("upper", upper)):
        if x is None:
            continue
        x = real(x, f"{what}: {name} bound")
        if (low is not None and x < low) or (high is not None and x > high):
            where = f"in [{low:g}, {high:g}]" if high is not None else f"≥ {low:g}"
            raise _fail(
                f"{what}: {name} bound",
                x,
                f"lies outside the parameter's domain ({domain}); a bound must be {where}",
            )


def real(value, what: str, domain: str = "any", fix: str | None = None) -> float:
    """`value` as a finite float in `domain`; strings and booleans are refused."""
    if not is_number(value):
        raise _fail(what, value, "must be a number", fix)
    try:
        x = float(value)
    except OverflowError:
        raise _fail(what, value, "is out of the float range", fix) from None
    return check_domain(x, domain, what, value, fix)


def integer(value, what: str, low: int | None = None, high: int | None = None, fix=None) -> int:
    """`value` as an int in `[low, high]`; floats, strings and booleans are refused."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise _fail(what, value, "must be an integer", fix)
    n = int(value)
    if low is not None and n < low:
        raise _fail(what, value, f"must be >= {low}", fix)
    if high is not None and n > high:
        raise _fail(what, value, f"must be <= {high}", fix)
    return n


def array(value, what: str, domain: str = "any", fix: str | None = None) -> np.ndarray:
    """A concrete array whose every element is `real` in `domain` (checked only for
    concrete values; a traced value is returned as it is)."""
    if is_traced(value):
        return value
    if isinstance(value, list | tuple):  # NumPy would turn True into 1 and "1" into 1.0
        bad = next((v for v in _leaves(value) if not is_number(v)), None)
        if bad is not None:
            raise _fail(what, value, f"every element must be a number, got {shorten(bad)}", fix)
    try:
        arr = np.asarray(value)
    except ValueError:  # ragged
        raise _fail(what, value, "must be a regular array of numbers", fix) from None
    if arr.dtype.kind not in "iuf":
        if arr.dtype == object or arr.dtype.kind in "USb":
            flat = arr.reshape(-1)
            bad = next((v for v in flat if not is_number(v)), None)
            raise _fail(what, value, f"every element must be a number, got {shorten(bad)}", fix)
        raise _fail(what, value, "must be numbers", fix)
    arr = arr.astype(float)
    for x in arr.reshape(-1):
        problem = domain_problem(float(x), domain)
        if problem:
            if arr.size > 1:
                problem = f"element {shorten(float(x))} {problem}"
            raise _fail(what, value, problem, fix)
    return arr


def per_rod(value, what: str, domain: str = "any"):
    """`value` (one number, or one per rod) checked with `array` and broadcast to the
    six rods, `(6,)` floats (JAX; a traced value is broadcast unchecked)."""
    import jax.numpy as jnp

    array(value, what, domain)
    try:
        return jnp.broadcast_to(jnp.asarray(value, dtype=float), (6,))
    except (ValueError, TypeError):
        raise _fail(what, value, "must be one number or one per rod (6)") from None


def _leaves(value):
    for v in value:
        if isinstance(v, list | tuple):
            yield from _leaves(v)
        else:
            yield v


def tolerances(rtol, atol, prefix: str = "--") -> tuple[float, float]:
    """Solver tolerances: `0 < rtol < 1` (relative), `atol > 0` (absolute)."""
    r = real(rtol, f"{prefix}rtol", "open_unit", "a relative tolerance such as 1e-8")
    a = real(atol, f"{prefix}atol", "positive", "an absolute tolerance such as 1e-12")
    return r, a


def n_modes(value, what: str = "[model] n_modes") -> int:
    """The number of rod modes, 1…`MAX_MODES`."""
    return integer(
        value,
        what,
        1,
        MAX_MODES,
        f"at most {MAX_MODES} modes per rod are supported: every mode adds two states per "
        "rod and a higher frequency the solver must resolve",
    )


def step_limit(value, what: str = "--max-steps") -> int:
    """A step limit, 1…`MAX_STEPS`."""
    return integer(value, what, 1, MAX_STEPS, "give a positive step limit such as 200000")


def memory_available() -> int:
    """Bytes of physical memory of this machine (0 if unknown)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 0


def check_memory(n_bytes: float, what: str, fix: str | None = None) -> None:
    """Refuse a run that would need more than `MEMORY_SHARE` of the machine's memory;
    `what` says what needs it, `fix` how to need less."""
    total = memory_available()
    if total and n_bytes > MEMORY_SHARE * total:
        fix = fix or "shorten the duration, raise the output step or split the run"
        raise InputError(
            f"{what}, which would need ≈ {n_bytes / 2**30:.3g} GiB of memory, more than "
            f"{MEMORY_SHARE:.0%} of this machine's {total / 2**30:.3g} GiB; {fix}"
        )


def output_times(
    duration,
    dt,
    *,
    bytes_per_sample: float = 200.0,
    members: int = 1,
    names: tuple[str, str] = ("--duration", "--dt"),
) -> int:
    """The number of output samples `round(duration/dt) + 1` of a run, after checking
    `0 < dt ≤ duration` (finite, s), the `MAX_OUTPUTS` bound and the memory estimate
    `samples × bytes_per_sample × members`. `names` are the flags (or arguments) of the
    duration and the step, as the messages name them."""
    d_name, h_name = names
    d = real(duration, d_name, "positive", "the simulated time in seconds, e.g. 0.2")
    h = real(dt, h_name, "positive", "the output interval in seconds, e.g. 5e-4")
    if h > d:
        raise _fail(h_name, dt, f"must be <= {d_name} = {shorten(duration)}")
    n = d / h + 1
    if not n <= MAX_OUTPUTS:
        raise InputError(
            f"{d_name} {shorten(duration)} / {h_name} {shorten(dt)} asks for {n:.3g} output "
            f"samples, more than {MAX_OUTPUTS:.0e}; raise {h_name} or shorten {d_name}"
        )
    n = int(round(d / h)) + 1
    check_memory(
        n * bytes_per_sample * members,
        f"{d_name} {shorten(duration)} / {h_name} {shorten(dt)}: {n} output samples × "
        f"{members} member(s)",
        f"shorten {d_name}, raise {h_name} or split the run",
    )
    return n


def inertia(value, what: str = "[platform] inertia") -> np.ndarray:
    """A 3×3 inertia tensor (kg·m²): numbers, finite, symmetric, positive definite, and
    principal moments obeying the triangle inequality."""
    if is_traced(value):
        return value
    if isinstance(value, list | tuple) and not (
        len(value) == 3 and all(isinstance(r, list | tuple) and len(r) == 3 for r in value)
    ):
        raise _fail(what, value, "must be a 3×3 array of numbers")
    if not isinstance(value, list | tuple) and not hasattr(value, "__array__"):
        raise _fail(what, value, "must be a 3×3 array of numbers")
    arr = array(value, what)
    if arr.shape != (3, 3):
        raise _fail(what, value, f"must have shape (3, 3), got {arr.shape}")
    scale = float(np.max(np.abs(arr)))
    if not np.allclose(arr, arr.T, rtol=0.0, atol=1e-12 * max(scale, 1e-300)):
        raise _fail(what, value, "must be symmetric (I_xy = I_yx, …)")
    eig = np.linalg.eigvalsh(arr / scale) * scale if scale > 0 else np.zeros(3)
    if not eig[0] > 0:
        raise _fail(what, value, f"must be positive definite (principal moments {eig.tolist()})")
    if eig[2] > (eig[0] + eig[1]) * (1 + 1e-9):
        raise _fail(
            what,
            value,
            f"violates the triangle inequality: the largest principal moment {eig[2]:.6g} "
            f"exceeds the sum of the other two {eig[0] + eig[1]:.6g}, which no rigid body "
            "does",
        )
    return arr


def angle(value, what: str, low: float, high: float, unit: str = "°") -> float:
    """An angle strictly inside `(low, high)` (in `unit`)."""
    x = real(value, what)
    if not low < x < high:
        raise _fail(what, value, f"must lie in ({low:g}{unit}, {high:g}{unit})")
    return x


def rods(value, what: str = "rods") -> tuple[int, ...]:
    """Distinct rod numbers 1…6."""
    if not isinstance(value, Sequence) or isinstance(value, str) or not value:
        raise _fail(what, value, "must be a non-empty list of rods 1…6")
    out = tuple(integer(r, what, 1, 6, "rods are numbered 1…6") for r in value)
    if len(set(out)) != len(out):
        raise _fail(what, value, "each rod may appear once")
    return out


# --------------------------------------------------------------------------------------
# Model parts (used by the constructors' __check_init__ and by the sweep members)
# --------------------------------------------------------------------------------------


def _plausible_stiffness(values: np.ndarray, what: str) -> None:
    if np.any(values > MAX_STIFFNESS):
        raise _fail(
            what,
            values.tolist(),
            f"exceeds {MAX_STIFFNESS:.0e} N/m, fifty times a 1 m steel bar of 1 m² section",
            "give the stiffness in N/m (a rod of the prototype is ≈ 1e6 N/m)",
        )


def check_platform(mass, inertia_tensor, where: str = "RigidPlatform") -> None:
    if is_traced(mass, inertia_tensor):
        return
    array(mass, f"{where}: mass", "positive", "the platform mass in kg is positive")
    inertia(np.asarray(inertia_tensor), f"{where}: inertia")


def check_rods(rods_, where: str = "Rods") -> None:
    """A `Rods`' values: positive density, area, joint mass, hinge stiffness;
    non-negative dampings; ξ in [0, 1); at most `MAX_MODES` modes."""
    n_modes(int(rods_.modal_damping.shape[-1]), f"{where}: number of modes")
    if is_traced(rods_):
        return
    for field, domain in (
        ("density", "positive"),
        ("area", "positive"),
        ("joint_mass", "positive"),
        ("hinge_stiffness", "positive"),
        ("hinge_damping", "nonnegative"),
        ("drive_damping", "nonnegative"),
        ("modal_damping", "unit"),
    ):
        values = array(getattr(rods_, field), f"{where}: {field}", domain)
        if field == "hinge_stiffness":
            _plausible_stiffness(values, f"{where}: {field}")


def check_stiffness(law, where: str = "stiffness") -> None:
    """A stiffness law's values: `0 < C ≤ MAX_STIFFNESS`; for a fuzzy law `C_m, C_a > 0`,
    `0 ≤ ΔC < C`, `0 ≤ A_1 < A_2` and a secant stiffness `C + shift·ΔC > 0`."""
    if is_traced(law):
        return
    if hasattr(law, "C"):
        c = array(law.C, f"{where}: C", "positive", "the rod stiffness in N/m is positive")
        _plausible_stiffness(c, f"{where}: C")
        return
    c_m = array(law.C_m, f"{where}: C_m", "positive")
    c_a = array(law.C_a, f"{where}: C_a", "positive")
    _plausible_stiffness(c_m, f"{where}: C_m")
    _plausible_stiffness(c_a, f"{where}: C_a")
    dc_m = array(law.dC_m, f"{where}: dC_m", "nonnegative")
    dc_a = array(law.dC_a, f"{where}: dC_a", "nonnegative")
    a1 = array(law.A_1, f"{where}: A_1", "nonnegative")
    a2 = array(law.A_2, f"{where}: A_2", "positive")
    shift = array(law.shift, f"{where}: shift")
    for name, dc, c in (("dC_m", dc_m, c_m), ("dC_a", dc_a, c_a)):
        if np.any(dc >= c):
            raise _fail(f"{where}: {name}", dc.tolist(), "must be smaller than the peak stiffness")
    if np.any(a1 >= a2):
        raise _fail(f"{where}: A_1", a1.tolist(), f"must be < A_2 = {a2.tolist()}")
    for name, dc, c in (("C_m", dc_m, c_m), ("C_a", dc_a, c_a)):
        if np.any(c + shift * dc <= 0):
            raise _fail(
                f"{where}: shift",
                shift.tolist(),
                f"gives a stiffness {name} + shift·d{name} <= 0; keep |shift| < {name}/d{name}",
            )


def check_model(model, where: str = "model") -> None:
    """Every physical value of a `Hexapod` (concrete values only)."""
    check_platform(model.platform.mass, model.platform.inertia, f"{where}: platform")
    check_rods(model.rods, f"{where}: rods")
    check_stiffness(model.rods.stiffness, f"{where}: rods.stiffness")
