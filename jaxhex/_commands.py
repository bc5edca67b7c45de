"""The command line's commands: simulate, sweep, identify, modes (parsing is in
`cli.py`). Progress and messages go to stderr; tables of results to stdout."""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path

from ._examples import PREFIX, example_config, example_record
from ._io import atomic_path
from ._specs import parse_excitation, parse_fuzzy, parse_priors, parse_start, solver


def _load_model(config):
    """The robot of a CONFIG argument (a path or `jaxhex:NAME`), or the prototype."""
    import jaxhex

    if not config:
        return jaxhex.load_prototype(), str(jaxhex.prototype_path())
    path = _config_path(config)
    return jaxhex.load_config(path), str(path)


def _config_path(config) -> Path:
    return example_config(config) if str(config).startswith(PREFIX) else Path(config)


def _record_path(record) -> Path:
    return example_record(record) if str(record).startswith(PREFIX) else Path(record)


def _check_figure(path) -> None:
    """Refuse an unsupported figure extension before any computation."""
    if path:
        from ._io import figure_format

        figure_format(path)


def join_processes(args) -> bool:
    """Join a multi-process run if `--coordinator`/`--num-processes`/`--process-id` or
    `--distributed` ask for it (before any JAX computation). True in process 0, the
    process that prints and writes files."""
    from . import _distributed

    given = (args.coordinator, args.num_processes, args.process_id)
    if args.distributed or any(v is not None for v in given):
        _distributed.initialize(*given)
    return _distributed.is_main_process()


def sweep_command(args) -> int:
    import jax

    import jaxhex

    from ._plot import plot_sweep

    _check_figure(args.plot)
    model, _ = _load_model(args.config)
    specs = [t for spec in (args.fuzzy or []) for t in parse_fuzzy(spec)]
    if not specs:
        if isinstance(model.rods.stiffness, jaxhex.FuzzyStiffness):
            specs = parse_fuzzy("spread")
        else:
            raise ValueError("give --fuzzy (the configuration's rod stiffness is not fuzzy)")
    params = []
    for t in specs:
        unknown = set(t) - {"name", "left", "peak", "right", "rods"}
        if unknown:
            raise ValueError(f"fuzzy table {t}: unknown key(s) {sorted(unknown)}")
        params.append(
            jaxhex.FuzzyParameter(t["name"], t["left"], t["peak"], t["right"], t.get("rods"))
        )
    try:
        alphas = [float(a) for a in args.alpha.split(",")]
    except ValueError:
        raise ValueError(f"--alpha must be comma-separated numbers, got {args.alpha!r}") from None
    specs, excitation, ts = _excitation_and_times(args)
    n = ts.shape[0]
    print(
        f"jaxhex sweep: {len(params)} fuzzy parameter(s) "
        f"({', '.join(p.label for p in params)}), α = {alphas}, method {args.method}, "
        f"{n} outputs over {float(ts[-1]):g} s; {jax.device_count()} device(s) in "
        f"{jax.process_count()} process(es)",
        file=sys.stderr,
    )
    result = jaxhex.fuzzy_sweep(
        model,
        excitation,
        ts,
        params,
        alphas,
        method=args.method,
        chunk=args.chunk,
        workdir=args.workdir,
        rtol=args.rtol,
        atol=args.atol,
    )
    main = jax.process_index() == 0  # in a multi-process run only process 0 writes
    if main:
        result.save(args.out)
    print(
        f"  {result.members.shape[0]} members ({result.n_evaluated} computed now) in "
        f"{result.wall_time:.1f} s; wrote {args.out}",
        file=sys.stderr,
    )
    for j, a in enumerate(result.alphas):
        shares = ", ".join(
            f"{lab} {100 * result.influence[j, k, :3].mean():.0f} %"
            for k, lab in enumerate(result.labels)
        )
        print(f"  α = {a:g}: influence on x, y, z: {shares}", file=sys.stderr)
    if args.plot and main:
        plot_sweep(args.plot, result, params)
        print(f"  wrote {args.plot}", file=sys.stderr)
    return 0


def identify_command(args) -> int:
    import jax

    import jaxhex

    from ._plot import plot_fit, plot_profile

    _check_figure(args.plot)
    if args.save_config and args.each:
        raise ValueError("--save-config writes one fitted robot; it does not go with --each")
    records = [jaxhex.load_record(_record_path(path)) for path in args.records]
    for r in records:
        for w in r.warnings:
            if args.config is None or "config" not in w:
                print(f"  {r.path.name}: {w}", file=sys.stderr)
    free = jaxhex.parse_free(args.free)
    start = parse_start(args.start)
    unknown = set(start) - {p.label for p in free}
    if unknown:
        raise ValueError(f"--start names parameters that are not free: {sorted(unknown)}")
    strategy = () if args.strategy == "none" else tuple(args.strategy.split(","))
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
    options = jaxhex.FitOptions(max_steps=args.max_steps, path=args.path)
    priors = parse_priors(args.prior)
    insist = [s.strip() for s in (args.insist or "").split(",") if s.strip()]
    if args.each:
        return _identify_each(args, records, models, free, start, strategy, options)
    for name in args.profile or []:
        if name not in {p.label for p in free}:
            raise ValueError(f"--profile {name}: not a free parameter ({args.free})")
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
        plot_fit(
            args.plot,
            r0.ts,
            r0.channels,
            r0.values,
            fitted,
            title=f"{r0.path.name} ({result.outcome.value}): " + ", ".join(parts),
        )
        print(f"  wrote {args.plot}", file=sys.stderr)
        for pr in profiles:
            target = Path(args.plot)
            tag = pr.label.replace("@", "_").replace("/", "-")
            out = target.with_name(f"{target.stem}.profile_{tag}{target.suffix}")
            plot_profile(out, pr)
            print(f"  wrote {out}", file=sys.stderr)
    if args.save_config and main:
        _save_fitted(args.save_config, model, free, result, records)
    return result.outcome.exit_code


def _save_fitted(path, model, free, result, records) -> None:
    """Write the identified robot: `model` with the fitted robot parameters (and the
    values of any held ones); offsets and delays belong to the records and are left
    out."""
    import jaxhex

    values = dict(zip(result.labels, result.estimate))
    values.update({lab: h["value"] for lab, h in getattr(result, "held", {}).items()})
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
        records, free, model=models, start=start, windows=windows, options=options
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


def rodtest_command(args) -> int:
    import jaxhex

    from ._plot import plot_fit

    records = [jaxhex.load_record(_record_path(path)) for path in args.records]
    if args.config:
        model = jaxhex.load_config(_config_path(args.config))
    else:
        model = jaxhex.record_model(records[0])
        if model is None:
            raise ValueError(
                f"{records[0].path.name}: the sidecar names no robot configuration ('config'); "
                "pass one with --config"
            )
    start = parse_start(args.start)
    print(
        f"jaxhex rodtest: {', '.join(r.path.name for r in records)}; fitting E and ξ_1…ξ_"
        f"{model.n_modes} of the tested rod",
        file=sys.stderr,
    )
    options = jaxhex.FitOptions(max_steps=args.max_steps)
    result = jaxhex.rodtest(records, model=model, start=start, options=options)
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
            args.plot,
            rec.ts,
            rec.channels,
            rec.values,
            fit.fitted[0],
            title=f"{rec.path.name} ({fit.outcome.value}): E = {level.modulus:.5g} Pa, "
            + ", ".join(f"ξ_{i + 1} = {x:.3g}" for i, x in enumerate(level.damping)),
        )
        print(f"  wrote {args.plot}", file=sys.stderr)
    return result.outcome.exit_code


def design_command(args) -> int:
    import jax.numpy as jnp

    import jaxhex

    from ._design import DesignSpace, ExperimentDesign
    from ._design_check import design_experiment
    from ._specs import parse_bounds, parse_rod_channel

    model, source = _load_model(args.config)
    if args.modes:
        model = model.with_options(n_modes=args.modes)
    free = jaxhex.parse_free(args.free)
    baseline = jaxhex.load_record(_record_path(args.baseline)) if args.baseline else None
    rods = tuple(int(r) for r in args.rods.split(","))
    space_args = {
        "kinds": tuple(k.strip() for k in args.kinds.split(",")),
        "rods": rods,
        "move_lasers": args.move_lasers,
        "criterion": args.criterion,
        "margin": args.margin,
    }
    for key in ("amplitude", "duration", "frequency", "spacing", "positions"):
        spec = getattr(args, key)
        if spec:
            space_args[key] = parse_bounds(f"--{key}", spec)
    space = DesignSpace(**space_args)
    tables = [parse_rod_channel(s) for s in (args.rod_channel or ["displacement"])]
    tables = [t for t in tables if t["kind"] != "none"]
    rod_sensors = []
    for j, t in enumerate(tables):
        defaults = {"position": 0.5, "range": 2e-3, "noise": 0.2e-6, "resolution": 0.0}
        if t["kind"] != "displacement" and not {"noise", "range"} <= set(t):
            raise ValueError(f"--rod-channel {t['kind']}: give noise= and range= (its unit)")
        v = {**defaults, **{k: t[k] for k in defaults if k in t}}
        rod = t["rod"] or rods[0]
        rod_sensors.append(
            jaxhex.RodSensor(
                f"r{j + 1}",
                rod,
                t["kind"],
                v["position"],
                v["range"],
                v["noise"],
                v["resolution"],
            )
        )
    lasers = baseline.sensors if baseline is not None else ()
    if args.lasers == "none":
        lasers = ()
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
        raise ValueError("design: no sensors (give --baseline for its lasers, or --rod-channel)")
    print(
        f"jaxhex design: free {', '.join(p.label for p in free)}; kinds {', '.join(space.kinds)} "
        f"in rods {list(rods)}; {len(like.sensors)} lasers, rod channels "
        f"{[f'{s.kind}@{s.rod}' for s in rod_sensors]}; {args.length:g} s at {args.dt:g} s",
        file=sys.stderr,
    )
    report = design_experiment(
        model, free, like, space, baseline=baseline, check=args.check, seed=args.seed
    )
    jaxhex.write_json(args.out, report.to_dict())
    print()
    print(report.summary())
    print(f"  wrote {args.out}", file=sys.stderr)
    if args.sidecar:
        tables = report.design.tables()
        sidecar = {"config": source, **tables}
        sidecar = {k: v for k, v in sidecar.items() if v}
        with atomic_path(args.sidecar) as tmp:
            tmp.write_text(jaxhex.toml_dumps(sidecar), encoding="utf-8")
        print(f"  wrote {args.sidecar}", file=sys.stderr)
    return 0


def _excitation_and_times(args):
    """The `--excitation` tables, their `Excitation`, and the output times of
    `--duration`/`--dt` (shared by simulate and sweep)."""
    import jax.numpy as jnp

    import jaxhex

    specs = [t for spec in (args.excitation or ["impulse"]) for t in parse_excitation(spec)]
    excitation = jaxhex.excitation_from_dicts(specs)
    if not args.duration > 0 or not args.dt > 0 or args.dt > args.duration:
        raise ValueError(f"need 0 < --dt ≤ --duration, got dt={args.dt}, duration={args.duration}")
    n = int(round(args.duration / args.dt)) + 1
    return specs, excitation, jnp.linspace(0.0, (n - 1) * args.dt, n)


def simulate_command(args) -> int:
    import diffrax
    import numpy as np

    import jaxhex

    from ._io import write_trajectory_csv
    from ._plot import plot_trajectory

    _check_figure(args.plot)
    model, source = _load_model(args.config)
    specs, excitation, ts = _excitation_and_times(args)
    n = ts.shape[0]
    print(
        f"jaxhex simulate: {source} ({model.n_modes} modes/rod, {model.kinematics} kinematics, "
        f"{model.variant.name} rods); {len(specs)} excitation(s); {n} outputs over "
        f"{float(ts[-1]):g} s\n  compiling and solving…",
        file=sys.stderr,
    )
    start = time.perf_counter()
    # diffrax's progress meter prints to stdout; all progress belongs on stderr.
    with contextlib.redirect_stdout(sys.stderr):
        traj = jaxhex.simulate(
            model,
            excitation,
            ts,
            solver=solver(args.solver),
            rtol=args.rtol,
            atol=args.atol,
            max_steps=args.max_steps,
            progress_meter=(
                diffrax.TextProgressMeter(minimum_increase=0.1) if args.progress else None
            ),
        )
        traj.X.block_until_ready()
    wall = time.perf_counter() - start
    write_trajectory_csv(args.out, traj.ts, traj.X)
    peak = np.max(np.abs(np.asarray(traj.X)), axis=0)
    print(
        f"  solved in {wall:.2f} s (compile included): {int(traj.num_steps)} steps, "
        f"{int(traj.num_rejected)} rejected\n"
        f"  peak |x|,|y|,|z| = {peak[0] * 1e6:.3f}, {peak[1] * 1e6:.3f}, {peak[2] * 1e6:.3f} µm; "
        f"|ψ|,|θ|,|φ| = {peak[3] * 1e6:.3f}, {peak[4] * 1e6:.3f}, {peak[5] * 1e6:.3f} µrad\n"
        f"  wrote {args.out}",
        file=sys.stderr,
    )
    if args.plot:
        _, axes = jaxhex.principal_stiffness_axes(model.geometry, model.series_stiffness())
        plot_trajectory(
            args.plot,
            traj.ts,
            traj.X,
            axes=np.asarray(axes),
            title=f"{Path(source).name}: {', '.join(s['kind'] for s in specs)}",
        )
        print(f"  wrote {args.plot}", file=sys.stderr)
    return 0


def modes_command(args) -> int:
    """`jaxhex modes`: the damped modes of the linearised model, a table (stdout), and
    optionally a JSON file and a figure."""
    import numpy as np

    import jaxhex

    from ._plot import plot_modes

    _check_figure(args.plot)
    model, source = _load_model(args.config)
    print(
        f"jaxhex modes: {source} ({model.n_modes} modes/rod, {model.variant.name} rods), "
        "linearised about the nominal pose at rest (stiffness at zero amplitude)\n"
        "  assembling M, D, K and solving the eigenproblem…",
        file=sys.stderr,
    )
    modes = jaxhex.modes(model)
    count = len(modes.frequency) if args.all else min(args.max, len(modes.frequency))
    print(modes.summary(count))
    if args.out:
        shape = np.asarray(modes.platform_shape)
        jaxhex.write_json(
            args.out,
            {
                "config": source,
                "units": {"frequency": "Hz", "damping_ratio": "1", "platform_share": "1"},
                "frequency": np.asarray(modes.frequency),
                "damped_frequency": np.asarray(modes.damped_frequency),
                "damping_ratio": np.asarray(modes.damping_ratio),
                "platform_share": np.asarray(modes.platform_share),
                "coordinates": list(modes.labels),
                "platform_shape_real": shape.real,
                "platform_shape_imag": shape.imag,
            },
        )
        print(f"  wrote {args.out}", file=sys.stderr)
    if args.plot:
        plot_modes(args.plot, modes, max_modes=count, title=f"{Path(source).name}: modes")
        print(f"  wrote {args.plot}", file=sys.stderr)
    return 0
