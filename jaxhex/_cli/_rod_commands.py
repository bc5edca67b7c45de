"""The command line's rod-test and experiment-design commands: `rodtest`, `design`
(parsing is in `cli.py`). Every flag and output is checked before any computation, as
for the other commands (`_commands.py`)."""

from __future__ import annotations

import re
import sys

from .._base import _validation as check
from .._base._errors import InputError
from .._data._io import atomic_path, check_outputs
from ._commands import (
    _check_figure,
    _check_out,
    _config_path,
    _load_model,
    _record_inputs,
    _record_path,
    start_computing,
)
from ._specs import parse_bounds, parse_rod_channel, parse_start


def rodtest_command(args) -> int:
    start_computing(args)
    import jaxhex

    from .._data._plot import plot_fit

    start = parse_start(args.start)
    bad = sorted(k for k in start if k not in ("E", "xi") and not re.fullmatch(r"xi_[1-9]\d*", k))
    if bad:
        raise InputError(
            f"--start {check.shorten(', '.join(bad))}: the rod test starts from E, xi (every "
            "mode) or xi_1, xi_2, … (one mode), e.g. E=1.5e9,xi=0.005"
        )
    check.step_limit(args.max_steps)
    paths = [_record_path(r) for r in args.records]
    inputs = _record_inputs(paths)
    if args.config:
        inputs.append(_config_path(args.config))
    check_outputs({"--out": args.out, "--toml": args.toml, "--plot": args.plot}, inputs)
    _check_out(args.out, "the rod test's JSON report")
    _check_figure(args.plot)
    records = [jaxhex.load_record(p) for p in paths]
    if args.config:
        model = jaxhex.load_config(_config_path(args.config))
    else:
        model = jaxhex.record_model(records[0])
        if model is None:
            raise InputError(
                f"{records[0].path.name}: the sidecar names no robot configuration ('config'); "
                "pass one with --config"
            )
    print(
        f"jaxhex rodtest: {', '.join(r.path.name for r in records)}; fitting E and ξ_1…ξ_"
        f"{model.n_modes} of the tested rod",
        file=sys.stderr,
    )
    options = jaxhex.FitOptions(max_steps=args.max_steps)
    result = jaxhex.rodtest(records, model=model, start=start, options=options, progress=True)
    truths = jaxhex.rodtest_truths(records, result)
    report = result.to_dict(truths)
    report["records"] = [str(r.path) for r in records]
    jaxhex.write_json(args.out, report)
    print()
    print(result.summary(truths))
    print()
    print(result.config_toml(), end="")
    print(f"  wrote {args.out}", file=sys.stderr)
    if args.toml:
        with atomic_path(args.toml) as tmp:
            tmp.write_text(result.config_toml(), encoding="utf-8")
        print(f"  wrote {args.toml}", file=sys.stderr)
    if args.plot:
        level = result.levels[0]
        rec = next(r for r in records if str(r.path) == level.records[0])
        fit = level.identification
        plot_fit(
            rec.ts,
            rec.channels,
            rec.values,
            fit.fitted[0],
            sigma=rec.observation().sigma if rec.observation().noise_known else None,
            path=args.plot,
            title=f"{rec.path.name} ({fit.outcome.value}): E = {level.modulus:.5g} Pa, "
            + ", ".join(f"ξ_{i + 1} = {x:.3g}" for i, x in enumerate(level.damping)),
        )
        print(f"  wrote {args.plot}", file=sys.stderr)
    return result.outcome.exit_code


def _design_flags(args):
    """The design's flags, checked: `(rods, space arguments, rod-channel tables)`."""
    from .._identification._design import KINDS

    try:
        rods = [int(r) for r in args.rods.split(",")]
    except ValueError:
        raise InputError(
            f"--rods = {check.shorten(args.rods)}: must be rod numbers 1…6 separated by ',', "
            "e.g. 1,4"
        ) from None
    rods = check.rods(rods, "--rods")
    kinds = tuple(k.strip() for k in args.kinds.split(","))
    if not kinds or any(k not in KINDS for k in kinds) or len(set(kinds)) != len(kinds):
        raise InputError(
            f"--kinds = {check.shorten(args.kinds)}: give any of {', '.join(KINDS)} "
            "(comma-separated, each once)"
        )
    margin = check.real(args.margin, "--margin", "positive", "a share of the half range in (0, 1]")
    if margin > 1:
        raise InputError(f"--margin = {check.shorten(args.margin)}: must be <= 1")
    space = {
        "kinds": kinds,
        "rods": rods,
        "move_lasers": args.move_lasers,
        "criterion": args.criterion,
        "margin": margin,
    }
    for key in ("amplitude", "duration", "frequency", "spacing", "positions"):
        spec = getattr(args, key)
        if spec:
            space[key] = parse_bounds(f"--{key}", spec)
    if "positions" in space and space["positions"][1] > 1:
        raise InputError(f"--positions = {check.shorten(args.positions)}: ξ = x/l is at most 1")
    check.output_times(args.length, args.dt, bytes_per_sample=2000.0, names=("--length", "--dt"))
    check.real(args.start, "--start", "nonnegative", "the pulse start in seconds, e.g. 2e-3")
    if args.start >= args.length:
        raise InputError(f"--start = {check.shorten(args.start)}: must be < --length")
    if args.modes is not None:
        check.n_modes(args.modes, "--modes")
    check.integer(args.check, "--check", 0, 10_000, "the number of noisy records, e.g. 20")
    if args.check == 1:
        raise InputError("--check = 1: the realised spread needs at least 2 noisy records")
    check.integer(args.seed, "--seed", 0, None, "a non-negative seed")
    tables = [parse_rod_channel(s) for s in (args.rod_channel or ["displacement"])]
    return rods, space, [t for t in tables if t["kind"] != "none"]


def design_command(args) -> int:
    start_computing(args)
    import jax.numpy as jnp

    import jaxhex

    from .._identification._design import DesignSpace, ExperimentDesign
    from .._identification._design_check import design_experiment
    from .._identification._free import parse_free  # JAX only for commands that compute

    free = parse_free(args.free, where="--free")
    rods, space_args, tables = _design_flags(args)
    inputs = [_config_path(args.config) if args.config else jaxhex.prototype_path()]
    if args.baseline:
        inputs += _record_inputs([_record_path(args.baseline)])
    check_outputs({"--out": args.out, "--sidecar": args.sidecar}, inputs)
    _check_out(args.out, "the design's JSON report")
    model, source = _load_model(args.config)
    if args.modes:
        model = model.with_options(n_modes=args.modes)
    space = DesignSpace(**space_args)
    baseline = jaxhex.load_record(_record_path(args.baseline)) if args.baseline else None
    rod_sensors = []
    for j, t in enumerate(tables):
        defaults = {"position": 0.5, "range": 2e-3, "noise": 0.2e-6, "resolution": 0.0}
        v = {**defaults, **{k: t[k] for k in defaults if k in t}}
        rod = t["rod"] or rods[0]
        rod_sensors.append(
            jaxhex.RodSensor(
                f"r{j + 1}", rod, t["kind"], v["position"], v["range"], v["noise"], v["resolution"]
            )
        )
    lasers = baseline.sensors if baseline is not None and args.lasers == "baseline" else ()
    like = ExperimentDesign(
        "impulse",
        rods[0],
        jnp.asarray(1e-4),
        jnp.asarray(5e-4),
        jnp.asarray(50.0),
        jnp.asarray(0.02),
        tuple(lasers),
        tuple(rod_sensors),
        start=args.start,
        length=args.length,
        dt=args.dt,
    )
    if not like.sensors and not like.rod_sensors:
        raise InputError(
            "design: no sensors; give --baseline for its lasers, or a --rod-channel other than none"
        )
    print(
        f"jaxhex design: free {', '.join(p.label for p in free)}; kinds {', '.join(space.kinds)} "
        f"in rods {list(rods)}; {len(like.sensors)} lasers, rod channels "
        f"{[f'{s.kind}@{s.rod}' for s in rod_sensors]}; {args.length:g} s at {args.dt:g} s",
        file=sys.stderr,
    )
    report = design_experiment(
        model,
        free,
        like,
        space,
        baseline=baseline,
        check=args.check,
        seed=args.seed,
        progress=True,
    )
    jaxhex.write_json(args.out, report.to_dict())
    print()
    print(report.summary())
    print(f"  wrote {args.out}", file=sys.stderr)
    if args.sidecar:
        sidecar = {"config": source, **report.design.tables()}
        sidecar = {k: v for k, v in sidecar.items() if v}
        with atomic_path(args.sidecar) as tmp:
            tmp.write_text(jaxhex.toml_dumps(sidecar), encoding="utf-8")
        print(f"  wrote {args.sidecar}", file=sys.stderr)
    return 0
