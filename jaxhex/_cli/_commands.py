"""The command line's commands: simulate, sweep, identify, modes (parsing is in
`cli.py`). Progress and messages go to stderr; tables of results to stdout."""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path

from .._base import _validation as check
from .._base._errors import InputError, OutputError
from .._data._examples import PREFIX, example_config, example_record
from .._data._io import check_outputs
from ._specs import (
    parse_alphas,
    parse_excitation,
    parse_fuzzy,
    solver,
)


def start_computing(args) -> None:
    """Before a command computes: JAX's persistent compilation cache, so that a second
    run loads its programs instead of compiling them (off with `--no-compile-cache` or
    `$JAXHEX_NO_COMPILE_CACHE`; `_runtime.enable_compilation_cache`). With the cache on,
    equinox's in-program error checks return NaN instead of raising through a host
    callback, which JAX never caches: jaxhex's checks of the results (non-finite
    outputs, the fit's `failed` outcome) report such a failure instead."""
    from .._base._runtime import enable_compilation_cache

    if enable_compilation_cache(getattr(args, "no_compile_cache", False)) is not None:
        import equinox._errors

        equinox._errors.EQX_ON_ERROR = "nan"  # read when a program is traced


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


def _record_inputs(records) -> list[Path]:
    """The records' CSV files, their sidecars and the robot files the sidecars name:
    the inputs no output may overwrite."""
    import tomllib

    inputs = []
    for record in records:
        inputs.append(record)
        sidecar = record.with_suffix(".toml")
        if sidecar.is_file():
            inputs.append(sidecar)
            try:  # the robot a sidecar names is an input too (errors: the loader's job)
                config = tomllib.loads(sidecar.read_bytes().decode("utf-8-sig")).get("config")
            except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
                config = None
            if isinstance(config, str):
                inputs.append(sidecar.parent / config)
    return inputs


def _check_figure(path) -> None:
    """Refuse an unsupported figure extension before any computation."""
    if path:
        from .._data._io import figure_format

        figure_format(path)


def _check_out(path, kind: str, suffix: str | None = None) -> None:
    """Refuse an `--out` name that would put `kind` under another format's extension: a
    `.toml` name is a robot configuration's or a sidecar's; `suffix`, if given, is the
    only one accepted."""
    if not path:
        return
    ext = Path(path).suffix.lower()
    if (suffix is not None and ext != suffix) or ext == ".toml":
        want = f"a name ending in {suffix}" if suffix else "another name"
        raise OutputError(f"--out {path}: this command writes {kind}; give {want}")


def join_processes(args) -> bool:
    """Join a multi-process run if `--coordinator`/`--num-processes`/`--process-id` or
    `--distributed` ask for it (before any JAX computation). True in process 0, the
    process that prints and writes files."""
    from .._base import _distributed

    given = (args.coordinator, args.num_processes, args.process_id)
    if args.distributed or any(v is not None for v in given):
        timeout = check.real(
            args.coordinator_timeout, "--coordinator-timeout", "positive", "seconds, e.g. 120"
        )
        if args.process_id not in (None, 0):
            print(
                f"jaxhex {args.command}: process {args.process_id} joining the run of "
                f"{args.coordinator or 'the cluster'} (waiting up to {timeout:g} s)…",
                file=sys.stderr,
                flush=True,
            )
        _distributed.initialize(*given, timeout=timeout)
    return _distributed.is_main_process()


def _spec_files(specs) -> list[str]:
    return [s for s in specs or [] if s.endswith(".toml")]


def sweep_command(args) -> int:
    start_computing(args)
    import jax

    import jaxhex

    from .._data._plot import plot_sweep
    from .._sweeps._sweep import check_sweep_size

    check.tolerances(args.rtol, args.atol)
    check.integer(args.chunk, "--chunk", 1, 1_000_000, "members per chunk, e.g. 64")
    inputs = [_config_path(args.config) if args.config else jaxhex.prototype_path()]
    inputs += [*_spec_files(args.excitation), *_spec_files(args.fuzzy)]
    check_outputs({"--out": args.out, "--plot": args.plot}, inputs, workdir=args.workdir)
    _check_out(args.out, "an NPZ archive", ".npz")
    _check_figure(args.plot)
    model, _ = _load_model(args.config)
    specs = [t for spec in (args.fuzzy or []) for t in parse_fuzzy(spec)]
    if not specs:
        if isinstance(model.rods.stiffness, jaxhex.FuzzyStiffness):
            specs = parse_fuzzy("spread")
        else:
            raise InputError("give --fuzzy (the configuration's rod stiffness is not fuzzy)")
    params = []
    for t in specs:
        try:
            params.append(
                jaxhex.FuzzyParameter(t["name"], t["left"], t["peak"], t["right"], t.get("rods"))
            )
        except ValueError as e:
            raise InputError(f"--fuzzy {t['name']}: {e}") from None
    alphas = parse_alphas(args.alpha)
    specs, excitation, ts = _excitation_and_times(args)
    n = ts.shape[0]
    # The member count and memory, from the arguments alone, before anything is built.
    check_sweep_size(params, alphas, args.method, n * 6, names=("--fuzzy", "--alpha"))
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
        progress=True,  # the library is silent by default; the command line reports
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
        if not result.influence[j, :, :3].any():  # α = 1: no spread, nothing to share
            print(f"  α = {a:g}: no spread (every parameter at its peak)", file=sys.stderr)
            continue
        shares = ", ".join(
            f"{lab} {100 * result.influence[j, k, :3].mean():.0f} %"
            for k, lab in enumerate(result.labels)
        )
        print(f"  α = {a:g}: influence on x, y, z: {shares}", file=sys.stderr)
    if args.plot and main:
        plot_sweep(result, params, path=args.plot)
        print(f"  wrote {args.plot}", file=sys.stderr)
    return 0


def _excitation_and_times(args, members: int = 1):
    """The `--excitation` tables, their `Excitation`, and the output times of
    `--duration`/`--dt` (shared by simulate and sweep), all checked."""
    import jax.numpy as jnp

    import jaxhex

    n = check.output_times(args.duration, args.dt, members=members)
    specs = [t for spec in (args.excitation or ["impulse"]) for t in parse_excitation(spec)]
    excitation = jaxhex.excitation_from_dicts(specs)
    ts = jnp.linspace(0.0, (n - 1) * args.dt, n)
    return specs, excitation, ts


# A long simulation is solved in segments of at most this many output samples and
# this much simulated time, each from the state the previous one ended in: between two
# segments Python runs, so Ctrl-C takes effect within one segment's solve (≈ 0.5 s
# for the prototype) rather than at the end. Equal segments share one compilation.
SEGMENT_SAMPLES = 2001
SEGMENT_SECONDS = 1.0


def solve_in_segments(
    model, excitation, ts, *, max_steps, progress_meter=None, progress=False, **kwargs
):
    """`jaxhex.simulate` over the output times `ts`, in segments (see
    `SEGMENT_SAMPLES`) when there are many; returns `(X (n, 6), accepted steps,
    rejected steps)`. `max_steps` bounds the steps of the whole solve. Raises
    `SimulationError` as `simulate` does. `progress_meter` is used by a single solve;
    with segments, `progress` prints one line per segment instead."""
    import diffrax
    import jax
    import jax.numpy as jnp
    import numpy as np

    import jaxhex

    from .._solution._simulate import SimulationError

    ts = np.asarray(ts, dtype=float)
    n = ts.shape[0]
    dt = (ts[-1] - ts[0]) / (n - 1)
    per = max(2, min(SEGMENT_SAMPLES, int(SEGMENT_SECONDS / dt) + 1))
    if n <= per:
        traj = jaxhex.simulate(
            model, excitation, ts, max_steps=max_steps, progress_meter=progress_meter, **kwargs
        )
        return np.asarray(traj.X), int(traj.num_steps), int(traj.num_rejected)
    # Equal segments (one compile); the last one runs on past ts[-1] by < 1 segment.
    k = -(-(n - 1) // (per - 1))
    xs, y0, accepted, rejected = [], None, 0, 0
    for j in range(k):
        t0 = ts[0] + j * (per - 1) * dt
        seg = t0 + dt * np.arange(per)
        traj = jaxhex.simulate(
            model,
            excitation,
            jnp.asarray(seg),
            y0=y0,
            outputs=("state",),
            max_steps=max_steps,
            throw=False,
            **kwargs,
        )
        keep = min(per, n - j * (per - 1))  # samples of this segment inside ts
        x = np.asarray(traj.X)
        accepted += int(traj.num_steps)
        rejected += int(traj.num_rejected)
        hit_limit = bool(traj.result == diffrax.RESULTS.max_steps_reached)
        if accepted > max_steps or (hit_limit and not np.all(np.isfinite(x[:keep]))):
            raise SimulationError(
                f"jaxhex.simulate failed: the solver reached max_steps={max_steps} "
                f"({accepted} accepted) by t = {seg[-1]:.6g} s of [{ts[0]:.6g}, {ts[-1]:.6g}] "
                "s. Fix: raise --max-steps, loosen --rtol/--atol, or shorten --duration."
            )
        if not np.all(np.isfinite(x[:keep])) or (keep == per and not bool(traj.ok)):
            bad = np.flatnonzero(~np.all(np.isfinite(x[:keep]), axis=1))
            reached = seg[bad[0]] if bad.size else seg[-1]
            raise SimulationError(
                f"jaxhex.simulate failed: the solve stopped or the state became non-finite "
                f"near t = {reached:.6g} s of [{ts[0]:.6g}, {ts[-1]:.6g}] s. Fix: check the "
                "parameters, raise --max-steps or loosen --rtol/--atol."
            )
        xs.append(x[: keep - 1] if j < k - 1 else x[:keep])
        if progress:
            t_done = min(seg[-1], ts[-1])
            print(f"  segment {j + 1}/{k}: t = {t_done:.6g} of {ts[-1]:.6g} s", file=sys.stderr)
        y0 = jax.tree_util.tree_map(lambda leaf: leaf[-1], traj.state)
    return np.concatenate(xs, axis=0), accepted, rejected


def simulate_command(args) -> int:
    start_computing(args)
    import diffrax
    import numpy as np

    import jaxhex

    from .._data._io import write_trajectory_csv
    from .._data._plot import plot_trajectory

    rtol, atol = check.tolerances(args.rtol, args.atol)
    max_steps = check.step_limit(args.max_steps)
    inputs = [_config_path(args.config) if args.config else jaxhex.prototype_path()]
    inputs += _spec_files(args.excitation)
    check_outputs({"--out": args.out, "--plot": args.plot}, inputs)
    _check_out(args.out, "the trajectory CSV")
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
    chosen = solver(args.solver)
    chosen = jaxhex.default_solver(model) if chosen is None else chosen
    start = time.perf_counter()
    # diffrax's progress meter prints to stdout; all progress belongs on stderr.
    with contextlib.redirect_stdout(sys.stderr):
        X, steps, rejected = solve_in_segments(
            model,
            excitation,
            ts,
            solver=chosen,
            rtol=rtol,
            atol=atol,
            max_steps=max_steps,
            progress_meter=(
                diffrax.TextProgressMeter(minimum_increase=0.1) if args.progress else None
            ),
            progress=args.progress,
        )
    wall = time.perf_counter() - start
    write_trajectory_csv(args.out, ts, X)
    peak = np.max(np.abs(X), axis=0)
    print(
        f"  solved in {wall:.2f} s (compile included) with {type(chosen).__name__}: "
        f"{steps} steps, {rejected} rejected\n"
        f"  peak |x|,|y|,|z| = {peak[0] * 1e6:.3f}, {peak[1] * 1e6:.3f}, {peak[2] * 1e6:.3f} µm; "
        f"|ψ|,|θ|,|φ| = {peak[3] * 1e6:.3f}, {peak[4] * 1e6:.3f}, {peak[5] * 1e6:.3f} µrad\n"
        f"  wrote {args.out}",
        file=sys.stderr,
    )
    if args.plot:
        _, axes = jaxhex.principal_stiffness_axes(model.geometry, model.series_stiffness())
        plot_trajectory(
            ts,
            X,
            path=args.plot,
            axes=np.asarray(axes),
            title=f"{Path(source).name}: {', '.join(s['kind'] for s in specs)}",
        )
        print(f"  wrote {args.plot}", file=sys.stderr)
    return 0


def modes_command(args) -> int:
    """`jaxhex modes`: the damped modes of the linearised model, a table (stdout), and
    optionally a JSON file and a figure."""
    start_computing(args)
    import numpy as np

    import jaxhex

    from .._data._plot import plot_modes

    check.integer(args.max, "--max", 1, None, "the number of modes in the table, e.g. 24")
    inputs = [_config_path(args.config) if args.config else jaxhex.prototype_path()]
    check_outputs({"--out": args.out, "--plot": args.plot}, inputs)
    _check_out(args.out, "JSON")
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
        plot_modes(modes, max_modes=count, title=f"{Path(source).name}: modes", path=args.plot)
        print(f"  wrote {args.plot}", file=sys.stderr)
    return 0
