"""The `jaxhex` command line."""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
import time
import tomllib
from pathlib import Path

SOLVERS = ("tsit5", "dopri5", "dopri8", "kvaerno5")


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


def _join_processes(args) -> bool:
    """Join a multi-process run if `--coordinator`/`--num-processes`/`--process-id` or
    `--distributed` ask for it (before any JAX computation). True in process 0, the
    process that prints and writes files."""
    from . import _distributed

    given = (args.coordinator, args.num_processes, args.process_id)
    if args.distributed or any(v is not None for v in given):
        _distributed.initialize(*given)
    return _distributed.is_main_process()


def _sweep_command(args) -> int:
    import jax

    import jaxhex

    from ._plot import plot_sweep

    model = jaxhex.load_config(args.config) if args.config else jaxhex.load_prototype()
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


def _identify_command(args) -> int:
    import jax
    import numpy as np

    import jaxhex

    from ._identify import (
        identify,
        parse_free,
        predict_records,
        truth_value,
        write_identification_json,
    )
    from ._plot import plot_fit

    records = [jaxhex.load_record(path) for path in args.records]
    model = jaxhex.load_config(args.config) if args.config else None
    for r in records:
        for w in r.warnings:
            print(f"  {r.path.name}: {w}", file=sys.stderr)
    free = parse_free(args.free)
    start = {}
    for item in filter(None, (s.strip() for s in (args.start or "").split(","))):
        key, eq, value = item.partition("=")
        if not eq:
            raise ValueError(f"--start expects NAME=VALUE items, got {item!r}")
        try:
            start[key.strip()] = float(value)
        except ValueError:
            raise ValueError(f"--start {key}: {value!r} is not a number") from None
    unknown = set(start) - {p.label for p in free}
    if unknown:
        raise ValueError(f"--start names parameters that are not free: {sorted(unknown)}")
    strategy = () if args.strategy == "none" else tuple(args.strategy.split(","))
    if args.each:
        return _identify_each(args, records, model, free, start, strategy)
    print(
        f"jaxhex identify: {', '.join(r.path.name for r in records)}; free "
        f"{', '.join(p.label for p in free)}; {args.starts} start(s); strategy "
        f"{', '.join(strategy) or 'whole record'}",
        file=sys.stderr,
    )
    result = identify(
        records,
        free,
        model=model,
        start=start,
        starts=args.starts,
        strategy=strategy,
        max_steps=args.max_steps,
    )
    truth = records[0].truth if len(records) == 1 else None
    main = jax.process_index() == 0  # in a multi-process run only process 0 writes
    if main:
        write_identification_json(
            args.out, result, truth=truth, extra={"records": [str(r.path) for r in records]}
        )
    print(
        f"\n  {'parameter':<12} {'estimate':>13} {'95 % interval':>29} {'truth':>13} {'error':>8}"
    )
    for j, lab in enumerate(result.labels):
        lo, hi = result.interval[j]
        t = truth_value(truth, lab) if truth else None
        err = f"{100 * (result.estimate[j] - t) / t:+.2f} %" if t else ""
        ts_ = f"{t:.6g}" if t is not None else "—"
        print(
            f"  {lab:<12} {result.estimate[j]:>13.6g} [{lo:>12.6g}, {hi:>12.6g}] {ts_:>13} {err:>8}"
        )
    print(
        f"\n  cost {result.cost:.6g}, residual RMS/σ {np.round(result.residual_rms, 3).tolist()}, "
        f"{result.steps} LM steps, {result.wall_time:.1f} s; status {result.status}"
    )
    for w in result.warnings:
        print(f"  warning: {w}")
    print(f"  wrote {args.out}", file=sys.stderr)
    if args.plot and main:
        fitted = predict_records(records, free, result.estimate, model=model)[0]
        r0 = records[0]
        plot_fit(
            args.plot,
            r0.ts,
            r0.channels,
            r0.values,
            fitted,
            title=f"{r0.path.name}: "
            + ", ".join(f"{lab} = {v:.4g}" for lab, v in zip(result.labels, result.estimate)),
        )
        print(f"  wrote {args.plot}", file=sys.stderr)
    return 0


def _identify_each(args, records, model, free, start, strategy) -> int:
    """`identify --each`: every record fitted on its own, all solves vmapped; with
    `C_m` and `C_a` free, their fuzzy numbers from the ensemble."""
    import json

    import jax

    import jaxhex

    from ._io import atomic_path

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
        records, free, model=model, start=start, windows=windows, max_steps=args.max_steps
    )
    report = result.to_dict([r.truth for r in records])
    labels = set(result.labels)
    if {"C_m", "C_a"} <= labels:
        fuzzy = jaxhex.ensemble_fuzzy_numbers(result)
        report["fuzzy_numbers"] = fuzzy.to_dict()
    print(f"\n  {'record':<14}" + "".join(f" {lab:>26}" for lab in result.labels))
    for row in report["records"]:
        cells = []
        for lab in result.labels:
            e = row["parameters"][lab]
            err = (
                f" {100 * e['relative_error']:+.2f}%" if e.get("relative_error") is not None else ""
            )
            cells.append(f"{e['estimate']:.5g} ± {e['standard_error']:.2g}{err}")
        print(f"  {row['record']:<14}" + "".join(f" {c:>26}" for c in cells))
    for lab, f in report.get("fuzzy_numbers", {}).items():
        print(
            f"  fuzzy number {lab}: tri({f['support'][0]:.5g}, {f['peak']:.5g}, "
            f"{f['support'][1]:.5g}) from {len(f['records'])} records"
        )
    print(f"  {result.wall_time:.1f} s")
    if jax.process_index() == 0:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(out) as tmp:
            tmp.write_text(json.dumps(report, indent=1))
        print(f"  wrote {args.out}", file=sys.stderr)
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


def _solver(name: str):
    import diffrax

    return {
        "tsit5": diffrax.Tsit5,
        "dopri5": diffrax.Dopri5,
        "dopri8": diffrax.Dopri8,
        "kvaerno5": diffrax.Kvaerno5,
    }[name]()


def _simulate_command(args) -> int:
    import diffrax
    import numpy as np

    import jaxhex

    from ._io import write_trajectory_csv
    from ._plot import plot_trajectory

    model = jaxhex.load_config(args.config) if args.config else jaxhex.load_prototype()
    source = args.config or str(jaxhex.prototype_path())
    specs, excitation, ts = _excitation_and_times(args)
    n = ts.shape[0]
    print(
        f"jaxhex simulate: {source} ({model.n_modes} modes/rod, {model.kinematics} kinematics, "
        f"{model.variant} rods); {len(specs)} excitation(s); {n} outputs over "
        f"{float(ts[-1]):g} s",
        file=sys.stderr,
    )
    start = time.perf_counter()
    traj = jaxhex.simulate(
        model,
        excitation,
        ts,
        solver=_solver(args.solver),
        rtol=args.rtol,
        atol=args.atol,
        max_steps=args.max_steps,
        progress_meter=diffrax.TextProgressMeter(minimum_increase=0.1) if args.progress else None,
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


def _add_distributed_arguments(parser) -> None:
    group = parser.add_argument_group(
        "multi-process run (docs/cluster.md)",
        "Start one process per host (or per device group), all with the same arguments "
        "but their own --process-id; they split the batch, process 0 prints and writes "
        "the output files.",
    )
    group.add_argument(
        "--coordinator", metavar="HOST:PORT", help="address of process 0's coordinator"
    )
    group.add_argument("--num-processes", type=int, metavar="N", help="number of processes")
    group.add_argument("--process-id", type=int, metavar="I", help="this process, 0…N−1")
    group.add_argument(
        "--distributed",
        action="store_true",
        help="join a multi-process run, the missing settings detected from the cluster "
        "environment (SLURM, Open MPI) or JAX_COORDINATOR_ADDRESS",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxhex", description="Hexapod on elastic rods: simulation and identification."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser(
        "simulate",
        help="simulate a robot configuration and write the platform trajectory",
        description="Simulate the hexapod and write t,x,y,z,psi,theta,phi (SI units) as CSV.",
    )
    sim.add_argument("config", nargs="?", help="robot TOML (default: the shipped prototype)")
    sim.add_argument(
        "--excitation",
        action="append",
        metavar="SPEC",
        help="KIND[:key=value,...] or a TOML file of [[excitation]] tables; repeatable. "
        "Kinds: impulse (rod, amplitude, duration, start), packet (amplitude, duration, "
        "spacing, start, rods=1/2/3), harmonic (rod, amplitude, frequency [Hz], phase), "
        "step (rod, amplitude, start, rise_time); key target=base for base motion. "
        "Default: impulse:rod=1,amplitude=1e-5,duration=5e-4",
    )
    sim.add_argument("--duration", type=float, default=1.0, help="simulated time (s), default 1")
    sim.add_argument("--dt", type=float, default=5e-4, help="output interval (s), default 5e-4")
    sim.add_argument("--solver", choices=SOLVERS, default="tsit5")
    sim.add_argument("--rtol", type=float, default=1e-8)
    sim.add_argument("--atol", type=float, default=1e-12)
    sim.add_argument("--max-steps", type=int, default=200_000)
    sim.add_argument("--progress", action="store_true", help="print solver progress")
    sim.add_argument("--out", required=True, help="output CSV")
    sim.add_argument("--plot", help="output PNG: x–y trajectory and time histories")
    sim.set_defaults(func=_simulate_command)

    sw = sub.add_parser(
        "sweep",
        help="propagate fuzzy parameters through the simulation (α-level envelopes)",
        description="Vectorised fuzzy-parameter sweep; writes lower/upper envelopes per "
        "α-level (alphas, ts, channels, labels, lower, upper, influence, members) as NPZ.",
    )
    sw.add_argument("config", nargs="?", help="robot TOML (default: the shipped prototype)")
    sw.add_argument(
        "--fuzzy",
        action="append",
        metavar="SPEC",
        help="NAME=left/peak/right[@rods] (';'-separated or repeated), 'spread', or a TOML "
        "file of [[fuzzy]] tables. Names: C, C_m, C_a, dC_m, dC_a, A_1, A_2, spread, xi, "
        "c_h, h_h, b_r, m_j, mass",
    )
    sw.add_argument("--alpha", default="0,0.5,1", help="α-levels, default 0,0.5,1")
    sw.add_argument("--method", choices=("transformation", "vertex"), default="transformation")
    sw.add_argument("--excitation", action="append", metavar="SPEC", help="as for simulate")
    sw.add_argument("--duration", type=float, default=0.2, help="simulated time (s), default 0.2")
    sw.add_argument("--dt", type=float, default=5e-4, help="output interval (s)")
    sw.add_argument("--chunk", type=int, default=64, help="members per vmapped chunk")
    sw.add_argument("--workdir", help="save finished chunks here; rerun to resume")
    sw.add_argument("--rtol", type=float, default=1e-8)
    sw.add_argument("--atol", type=float, default=1e-12)
    sw.add_argument("--out", required=True, help="output NPZ")
    sw.add_argument("--plot", help="output PNG: nested envelopes and membership functions")
    _add_distributed_arguments(sw)
    sw.set_defaults(func=_sweep_command)

    ide = sub.add_parser(
        "identify",
        help="identify physical parameters from measured records",
        description="Levenberg–Marquardt identification (forward-mode Jacobians through the "
        "simulation) of the free parameters from one or several records (fitted jointly); "
        "writes estimates, standard errors, 95 % intervals, correlations and the cost "
        "history as JSON.",
    )
    ide.add_argument("records", nargs="+", help="record CSV files (sidecars beside them)")
    ide.add_argument("--config", help="robot TOML (default: the record's sidecar config)")
    ide.add_argument(
        "--free",
        default="C,c_h,xi",
        help="free parameters, e.g. 'C,c_h,xi', 'E', 'C@1,C@2', "
        "'xi[0.0001:0.1]', 'offset:s1', 'delay' (default C,c_h,xi)",
    )
    ide.add_argument("--start", help="starting values NAME=VALUE,... (default: the config's)")
    ide.add_argument(
        "--starts",
        type=int,
        default=1,
        help="random starts within ±50 %% solved together (vmap), best kept",
    )
    ide.add_argument(
        "--strategy",
        default="spectrum,window",
        help="'spectrum,window' (default), 'spectrum', 'window' or 'none'",
    )
    ide.add_argument("--max-steps", type=int, default=60, help="LM steps per stage")
    ide.add_argument(
        "--each",
        action="store_true",
        help="fit each record on its own (an ensemble, solves vmapped) instead of jointly; "
        "with C_m and C_a free, also fit their fuzzy numbers to the ensemble",
    )
    ide.add_argument("--out", required=True, help="output JSON")
    ide.add_argument("--plot", help="output PNG: measured vs fitted, residuals, spectrum")
    _add_distributed_arguments(ide)
    ide.set_defaults(func=_identify_command)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from ._config import ConfigError
    from ._simulate import SimulationError

    try:
        if hasattr(args, "coordinator") and not _join_processes(args):
            # The other processes of a multi-process run compute their share quietly.
            quiet = io.StringIO()
            with contextlib.redirect_stdout(quiet), contextlib.redirect_stderr(quiet):
                return args.func(args)
        return args.func(args)
    except KeyboardInterrupt:
        print(f"jaxhex {args.command}: interrupted; no output file was written", file=sys.stderr)
        return 130
    except (ConfigError, ValueError, FileNotFoundError, SimulationError) as e:
        print(f"jaxhex {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
