"""The `identify` command: its checks, the fit, the report, `--each` and `--save-config`
(the other commands are in `_commands.py`)."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from .._base import _validation as check
from .._data._io import check_outputs
from ._commands import (
    _check_figure,
    _check_out,
    _config_path,
    _record_inputs,
    _record_path,
    start_computing,
)
from ._specs import (
    parse_priors,
    parse_start,
    parse_strategy,
)


@dataclasses.dataclass(frozen=True)
class Flags:
    """The fit's flags, parsed once: `--free`, `--start`, `--strategy`, `--prior`."""

    free: list
    start: dict
    strategy: tuple
    priors: dict


def _check_identify_args(args) -> Flags:
    """Everything `identify` is given, checked before any record is fitted: the flags
    (returned parsed), and that no output is one of the inputs (records, their sidecars,
    configurations) and every output can be written."""

    from .._identification._free import parse_free  # JAX only for commands that compute

    free = parse_free(args.free, where="--free")
    _check_profiles(args.profile, free, args.free)
    flags = Flags(
        free, parse_start(args.start), parse_strategy(args.strategy), parse_priors(args.prior)
    )
    check.integer(args.starts, "--starts", 1, 100_000, "the number of starts, e.g. 8")
    check.step_limit(args.max_steps)
    _check_distinct(args.records)
    inputs = _record_inputs([_record_path(r) for r in args.records])
    if args.config:
        inputs.append(_config_path(args.config))
    outputs = {"--out": args.out, "--plot": args.plot}
    outputs["--save-config"] = getattr(args, "save_config", None)
    if args.plot:  # each --profile adds a figure beside the plot
        target = Path(args.plot)
        for name in args.profile or []:
            tag = name.replace("@", "_").replace("/", "-")
            out = target.with_name(f"{target.stem}.profile_{tag}{target.suffix}")
            outputs[f"--plot (profile of {name})"] = out
    check_outputs(outputs, inputs)
    _check_out(args.out, "the JSON report")
    if args.plot:
        from .._data._io import figure_format

        figure_format(args.plot)
    return flags


def _check_distinct(records) -> None:
    """Each record once: a record given twice would count its samples twice (every
    standard error ÷ √2) with no new information, so it is refused."""
    import os

    from .._base._errors import InputError

    seen: dict[str, str] = {}
    for r in records:
        real = os.path.realpath(_record_path(r))
        if real in seen:
            raise InputError(
                f"records: {r} is given twice (also as {seen[real]}); a record fitted twice "
                "counts its samples twice (standard errors ÷ √2) with no new information: "
                "give each record once"
            )
        seen[real] = r


def _check_profiles(names, free, spec) -> None:
    """Each `--profile NAME` is a free model parameter with another free one beside it
    (the profile re-fits the others at each grid value)."""
    from .._base._errors import InputError

    labels = {p.label: p for p in free}
    for name in names or []:
        if name not in labels:
            raise InputError(f"--profile {name}: not a free parameter (--free {spec})")
        if labels[name].is_nuisance:
            raise InputError(f"--profile {name}: a nuisance parameter; profile a model parameter")
        if len(free) < 2:
            raise InputError(
                f"--profile {name}: needs another free parameter to re-fit at each value "
                f"(--free {spec} has one); free another or drop --profile"
            )


def identify_command(args) -> int:
    start_computing(args)
    import jax

    import jaxhex

    from .._data._plot import plot_fit, plot_profile

    flags = _check_identify_args(args)
    _check_figure(args.plot)
    if args.save_config and args.each:
        raise ValueError("--save-config writes one fitted robot; it does not go with --each")
    records = [jaxhex.load_record(_record_path(path)) for path in args.records]
    for r in records:
        for w in r.warnings:
            if args.config is None or "config" not in w:
                print(f"  {r.path.name}: {w}", file=sys.stderr)
    free, start, strategy = flags.free, flags.start, flags.strategy
    unknown = set(start) - {p.label for p in free}
    if unknown:
        raise ValueError(f"--start names parameters that are not free: {sorted(unknown)}")
    if args.config:
        model = jaxhex.load_config(_config_path(args.config))
        models = [model] * len(records)
    else:  # each record's own robot, resolved once here
        models = [jaxhex.record_model(r) for r in records]
        missing = [r.path.name for r, m in zip(records, models) if m is None]
        if missing:
            raise ValueError(
                f"{', '.join(missing)}: the sidecar names no robot configuration ('config'); "
                "pass one with --config"
            )
        model = models[0]
    reduction = jaxhex.FullModel() if args.rod_modes == "full" else jaxhex.BandReduction()
    options = jaxhex.FitOptions(max_steps=args.max_steps, path=args.path, reduction=reduction)
    priors = flags.priors
    insist = [s.strip() for s in (args.insist or "").split(",") if s.strip()]
    if args.each:
        return _identify_each(args, records, models, free, start, strategy, options)
    print(
        f"jaxhex identify: {', '.join(r.path.name for r in records)}; free "
        f"{', '.join(p.label for p in free)}; {args.starts} start(s); strategy "
        f"{', '.join(strategy) or 'whole record'}\n"
        "  compiling the simulation and its Jacobian (first solve)…",
        file=sys.stderr,
    )
    result = jaxhex.identify(
        records,
        free,
        model=model,
        start=start,
        priors=priors,
        insist=insist,
        starts=args.starts,
        strategy=strategy,
        options=options,
        progress=True,  # the library is silent by default; the command line reports
    )
    truth = records[0].truth if len(records) == 1 else None
    profiles = []
    for name in args.profile or []:
        print(f"  profile likelihood of {name}…", file=sys.stderr, flush=True)
        profiles.append(
            jaxhex.profile(
                records, free, name, model=model, result=result, priors=priors, options=options
            )
        )
    main = jax.process_index() == 0  # in a multi-process run only process 0 writes
    if main:
        extra = {"records": [str(r.path) for r in records]}
        if profiles:
            extra["profiles"] = {pr.label: pr.to_dict() for pr in profiles}
        jaxhex.write_identification_json(args.out, result, truth=truth, extra=extra)
    print()
    print(result.summary(truth))
    for pr in profiles:
        lo, hi = (f"{v:.6g}" if v is not None else "open" for v in pr.interval)
        print(f"  profile {pr.label}: 95 % interval [{lo}, {hi}] (Δχ² ≤ {pr.threshold:.3g})")
    print(f"  wrote {args.out}", file=sys.stderr)
    if args.plot and main:
        fitted = result.fitted[0]
        r0 = records[0]
        parts = [
            f"{lab} = {v:.4g} ± {se:.2g} {jaxhex.parameter_unit(lab)}"
            for lab, v, se in zip(result.labels, result.estimate, result.standard_error)
        ]
        obs = r0.observation()
        plot_fit(
            r0.ts,
            r0.channels,
            r0.values,
            fitted,
            sigma=obs.sigma if obs.noise_known else None,
            path=args.plot,
            title=f"{r0.path.name} ({result.outcome.value}): " + ", ".join(parts),
        )
        print(f"  wrote {args.plot}", file=sys.stderr)
        for pr in profiles:
            target = Path(args.plot)
            tag = pr.label.replace("@", "_").replace("/", "-")
            out = target.with_name(f"{target.stem}.profile_{tag}{target.suffix}")
            plot_profile(pr, path=out)
            print(f"  wrote {out}", file=sys.stderr)
    if args.save_config and main:
        _save_fitted(args.save_config, model, free, result, records)
    return result.outcome.exit_code


def _save_fitted(path, model, free, result, records) -> None:
    """Write the identified robot: `model` with the fitted robot parameters (and the
    values of any held ones); offsets and delays belong to the records and are left
    out."""
    import jaxhex

    values = result.values()  # fitted and held
    fitted = model
    for p in free:
        if not p.is_nuisance and p.label in values:
            fitted = p.apply(fitted, values[p.label])
    lines = [f"identified by jaxhex identify from {', '.join(str(r.path) for r in records)}:"]
    lines += [
        f"  {lab} = {v!r} ± {se:.3g} (standard error)"
        for lab, v, se in zip(result.labels, result.estimate, result.standard_error)
    ]
    lines.append(
        f"outcome {result.outcome.value}; every other value as in the starting configuration"
    )
    jaxhex.save_config(fitted, path, comment="\n".join(lines))
    print(f"  wrote {path} (the identified robot)", file=sys.stderr)


def _identify_each(args, records, models, free, start, strategy, options) -> int:
    """`identify --each`: every record fitted on its own, all solves vmapped; with
    `C_m` and `C_a` free, their fuzzy numbers from the ensemble."""
    import jax

    import jaxhex

    if len(records) < 2:
        raise ValueError("--each needs at least two records")
    if args.starts != 1:
        raise ValueError("--each fits one start per record; drop --starts")
    windows = (0.25, 0.5, 1.0) if "window" in strategy else (1.0,)
    print(
        f"jaxhex identify --each: {len(records)} records, each fitted alone (vmapped); free "
        f"{', '.join(p.label for p in free)}",
        file=sys.stderr,
    )
    result = jaxhex.identify_ensemble(
        records, free, model=models, start=start, windows=windows, options=options, progress=True
    )
    report = result.to_dict([r.truth for r in records])
    labels = set(result.labels)
    if {"C_m", "C_a"} <= labels and result.converged.sum() >= 2:
        fuzzy = jaxhex.ensemble_fuzzy_numbers(result)
        report["fuzzy_numbers"] = fuzzy.to_dict()
    print(f"\n  {'record':<14} {'outcome':<10}" + "".join(f" {lab:>26}" for lab in result.labels))
    for row in report["records"]:
        cells = []
        for lab in result.labels:
            e = row["parameters"][lab]
            err = (
                f" {100 * e['relative_error']:+.2f}%" if e.get("relative_error") is not None else ""
            )
            cells.append(f"{e['estimate']:.5g} ± {e['standard_error']:.2g}{err}")
        print(f"  {row['record']:<14} {row['outcome']:<10}" + "".join(f" {c:>26}" for c in cells))
    for row in report["records"]:
        for w in row["warnings"]:
            print(f"  warning ({row['record']}): {w}")
    for lab, f in report.get("fuzzy_numbers", {}).items():
        print(
            f"  fuzzy number {lab}: tri({f['support'][0]:.5g}, {f['peak']:.5g}, "
            f"{f['support'][1]:.5g}) from {len(f['records'])} records"
        )
    print(f"  {result.wall_time:.1f} s")
    if jax.process_index() == 0:
        jaxhex.write_json(args.out, report)
        print(f"  wrote {args.out}", file=sys.stderr)
    worst = max(result.outcomes, key=lambda o: o.exit_code)
    return worst.exit_code
