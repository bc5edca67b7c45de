"""The `jaxhex` command line: `jaxhex simulate`, `sweep`, `identify`, `modes`, `rodtest`,
`design`, `modal`.

`main(argv)` runs one command and returns its exit status: 0 on success, 2 for an
error in the user's input (a configuration, record, specification, flag or output
path; the message names the file, field and value and how to fix it, and no output
file is written), 130 when interrupted (no output file written), 1 for an internal
error (a bug). No Python traceback is printed unless `--debug` is given.
"""

from __future__ import annotations

# Only the standard library here: the parser, `--help` and `--version` need no JAX, and
# main() installs its Ctrl-C handler (`_cli._interrupt`) before a command's modules
# (and JAX) are imported.
import argparse
import contextlib
import io
import sys
import traceback
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ._cli._specs import parse_excitation, parse_fuzzy, parse_start

# The choices the parser offers. `_cli._specs.solver` maps the solver names; the
# strategies are `_identification._identify.STRATEGIES` and `DEFAULT_STRATEGY`, copied
# here so that the parser needs no JAX (test_hardening.py and test_specs.py check).
SOLVERS = ("auto", "tsit5", "dopri5", "dopri8", "kvaerno5")
STRATEGIES = ("modal", "spectrum", "peaks", "window", "smooth", "restart")
DEFAULT_STRATEGY = ("spectrum", "peaks", "window", "restart")

# Each command's function, imported only when the command runs.
_COMMANDS = {
    "simulate": "_commands:simulate_command",
    "sweep": "_commands:sweep_command",
    "modes": "_commands:modes_command",
    "identify": "_identify_command:identify_command",
    "rodtest": "_rod_commands:rodtest_command",
    "design": "_rod_commands:design_command",
    "modal": "_modal_command:modal_command",
}
_SPECS = ("parse_excitation", "parse_fuzzy", "parse_start")

_DEBUG = argparse.ArgumentParser(add_help=False)
_DEBUG.add_argument(
    "--debug", action="store_true", help="on an error, also print the Python traceback"
)
_DEBUG.add_argument(
    "--no-compile-cache",
    action="store_true",
    help="do not use JAX's persistent compilation cache in the user's cache directory "
    "(also: JAXHEX_NO_COMPILE_CACHE=1)",
)

__all__ = ["build_parser", "main", "parse_excitation", "parse_fuzzy", "parse_start"]


def __getattr__(name):  # the specification parsers, imported when first asked for
    if name in _SPECS:
        from ._cli import _specs

        return getattr(_specs, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
        "--coordinator-timeout",
        type=float,
        default=120.0,
        metavar="S",
        help="seconds a process other than 0 waits for the coordinator, default 120",
    )
    group.add_argument(
        "--distributed",
        action="store_true",
        help="join a multi-process run, the missing settings detected from the cluster "
        "environment (SLURM, Open MPI) or JAX_COORDINATOR_ADDRESS",
    )


class _Version(argparse.Action):
    """`--version`, the package metadata read only when asked for (it costs more than
    the rest of the parser)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        from ._base._version import __version__

        print(f"jaxhex {__version__}")  # on stdout, as argparse's own version action
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxhex",
        description="Hexapod on elastic rods: simulation, modes and identification. "
        "CONFIG and RECORD arguments take a path or jaxhex:NAME for the shipped examples "
        "(jaxhex:prototype, jaxhex:octahedron, jaxhex:prototype_fuzzy; jaxhex:impulse_linear, "
        "jaxhex:packet_linear, jaxhex:decay_fuzzy, jaxhex:ensemble/e01 … e12; rod tests "
        "jaxhex:rods/tap_linear, rods/tap_small, rods/tap_large; jaxhex:rods/joint_impulse).",
    )
    parser.add_argument("--version", action=_Version, help="show the version and exit")
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser(
        "simulate",
        parents=[_DEBUG],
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
    sim.add_argument(
        "--solver",
        choices=SOLVERS,
        default="auto",
        help="auto (default): dopri8 for a linear rod law, tsit5 for a fuzzy one",
    )
    sim.add_argument("--rtol", type=float, default=1e-8)
    sim.add_argument("--atol", type=float, default=1e-12)
    sim.add_argument("--max-steps", type=int, default=200_000)
    sim.add_argument("--progress", action="store_true", help="print solver progress")
    sim.add_argument("--out", required=True, help="output CSV")
    sim.add_argument(
        "--plot", help="output figure (.png, .pdf or .svg): x–y trajectory and time histories"
    )
    sim.set_defaults(func=None)

    sw = sub.add_parser(
        "sweep",
        parents=[_DEBUG],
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
    sw.add_argument(
        "--plot",
        help="output figure (.png, .pdf or .svg): nested envelopes and membership functions",
    )
    _add_distributed_arguments(sw)
    sw.set_defaults(func=None)

    ide = sub.add_parser(
        "identify",
        parents=[_DEBUG],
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
        help="starts over the box ×/÷3 around the start (scrambled Sobol) solved together "
        "(vmap), best kept",
    )
    ide.add_argument(
        "--prior",
        action="append",
        metavar="NAME=MEAN±SD",
        help="Gaussian prior (physical units, applied in the parameter's unconstrained "
        "space; a MAP fit), e.g. 'xi=0.005±0.003' or 'xi=0.005+-0.003'; repeatable",
    )
    ide.add_argument(
        "--insist",
        metavar="LIST",
        help="fit these even where the record does not determine them (default: such "
        "parameters are held at their start and reported)",
    )
    ide.add_argument(
        "--profile",
        action="append",
        metavar="NAME",
        help="profile likelihood of a free parameter: the cost curve and the interval it "
        "gives (JSON 'profiles'; with --plot also a figure); repeatable",
    )
    ide.add_argument(
        "--path",
        choices=("auto", "exact", "adaptive"),
        default="auto",
        help="prediction path: the exact discretisation of a linear model or the adaptive "
        "solver (default auto: exact when the model is linear)",
    )
    ide.add_argument(
        "--strategy",
        default=",".join(DEFAULT_STRATEGY),
        help=f"any of {', '.join(STRATEGIES)}, comma-separated (default "
        f"{','.join(DEFAULT_STRATEGY)}), or 'none' (the whole record at once)",
    )
    ide.add_argument("--max-steps", type=int, default=60, help="LM steps per stage")
    ide.add_argument(
        "--each",
        action="store_true",
        help="fit each record on its own (an ensemble, solves vmapped) instead of jointly; "
        "with C_m and C_a free, also fit their fuzzy numbers to the ensemble",
    )
    ide.add_argument("--out", required=True, help="output JSON")
    ide.add_argument(
        "--plot",
        help="output figure (.png, .pdf or .svg): measured vs fitted, residuals, spectrum",
    )
    ide.add_argument(
        "--save-config",
        metavar="FITTED.toml",
        help="write the identified robot as a robot configuration (the starting "
        "configuration with the fitted values; read it with load_config or pass it as CONFIG)",
    )
    _add_distributed_arguments(ide)
    ide.set_defaults(func=None)

    rt = sub.add_parser(
        "rodtest",
        parents=[_DEBUG],
        help="E and the modal damping ξ_i of a rod from its own oscillation on the test rig",
        description="The rod test: one rod clamped in the rig (its top end held at a static "
        "stretch, its base end tapped or shaken; the sidecar's [rig] table), measured by rod "
        "channels (lasers on targets clamped to the rod, strain gauges, accelerometers). "
        "Fits the modulus E (from the frequencies p_i = iπ√(E/ρ)/l) and ξ_1…ξ_N (from the "
        "decays) of each stretch level; writes the estimates with 95 %% intervals as JSON and "
        "the [rods] modal_damping and [rods.stiffness] tables for the robot configuration.",
    )
    rt.add_argument("records", nargs="+", help="rod-test record CSV files (sidecars beside them)")
    rt.add_argument("--config", help="robot TOML (default: the first record's sidecar config)")
    rt.add_argument("--start", help="starting values E=…,xi=… or xi_2=… (default: the config's)")
    rt.add_argument("--max-steps", type=int, default=60, help="LM steps per stage")
    rt.add_argument("--out", required=True, help="output JSON")
    rt.add_argument("--toml", help="also write the robot-configuration tables to this file")
    rt.add_argument("--plot", help="output PNG: measured vs fitted of the first level")
    rt.set_defaults(func=None)

    de = sub.add_parser(
        "design",
        parents=[_DEBUG],
        help="choose the excitation and sensors that determine the free parameters best",
        description="Experiment design on the Fisher information (forward-mode Jacobians "
        "through the exact path of a linear robot): for every excitation kind and driven rod "
        "listed, the pulse length (or frequency, or packet spacing), the rod channels' "
        "positions (and with --move-lasers the lasers' points and beams) that minimise the "
        "A- or D-criterion of the predicted standard errors, the drive amplitude set by the "
        "sensor ranges; the predicted relative standard errors beside those of the baseline "
        "record's own design, and with --check N the realised ones from N noisy records.",
    )
    de.add_argument("config", nargs="?", help="robot TOML (default: the shipped prototype)")
    de.add_argument("--free", default="C,c_h,xi", help="free parameters (default C,c_h,xi)")
    de.add_argument(
        "--baseline",
        default="jaxhex:impulse_linear",
        help="record whose design is the comparison and whose lasers the design starts from "
        "(default jaxhex:impulse_linear); '' for none",
    )
    de.add_argument("--lasers", choices=("baseline", "none"), default="baseline")
    de.add_argument("--move-lasers", action="store_true", help="also move points and beams")
    de.add_argument(
        "--rod-channel",
        action="append",
        metavar="SPEC",
        help="KIND[@ROD][:position=…,noise=…,range=…,resolution=…]; KIND displacement (default: "
        "one laser on the driven rod), strain, acceleration, or none; repeatable",
    )
    de.add_argument("--kinds", default="impulse,tap,harmonic", help="excitation kinds to try")
    de.add_argument("--rods", default="1", help="driven rods to try, e.g. 1,4")
    de.add_argument("--amplitude", help="drive amplitude bounds LO:HI (m), default 1e-6:1e-3")
    de.add_argument("--duration", help="pulse length bounds (s), default 2e-4:5e-3")
    de.add_argument("--frequency", help="harmonic frequency bounds (Hz), default 5:900")
    de.add_argument("--spacing", help="packet spacing bounds (s), default 2e-3:4e-2")
    de.add_argument("--positions", help="rod-channel position bounds ξ = x/l, default 0.05:0.95")
    de.add_argument("--length", type=float, default=0.3, help="record length (s), default 0.3")
    de.add_argument("--dt", type=float, default=5e-4, help="sampling (s), default 5e-4")
    de.add_argument("--start", type=float, default=2e-3, help="pulse start (s), default 2e-3")
    de.add_argument("--margin", type=float, default=0.9, help="share of each half range used")
    de.add_argument("--criterion", choices=("A", "D"), default="A")
    de.add_argument("--modes", type=int, help="modes per rod of the model (default: config's)")
    de.add_argument("--check", type=int, default=0, help="fit N noisy records of the design")
    de.add_argument("--seed", type=int, default=0, help="seed of the check's noise")
    de.add_argument("--out", required=True, help="output JSON")
    de.add_argument("--sidecar", help="write the design's sidecar tables (TOML) here")
    de.set_defaults(func=None)

    mo = sub.add_parser(
        "modes",
        parents=[_DEBUG],
        help="natural frequencies, damping ratios and mode shapes of the linearised model",
        description="Damped modes of the model linearised about its nominal pose at rest "
        "(stiffness at zero amplitude): a table of f_n (Hz), ζ (%%), the platform's share "
        "of each mode's kinetic energy and the coordinate that carries most of it.",
    )
    mo.add_argument("config", nargs="?", help="robot TOML (default: the shipped prototype)")
    mo.add_argument("--max", type=int, default=24, help="modes in the table, default 24")
    mo.add_argument("--all", action="store_true", help="list every mode")
    mo.add_argument("--out", help="output JSON: frequencies, damping, platform mode shapes")
    mo.add_argument(
        "--plot", help="output figure (.png, .pdf or .svg): f_n against ζ, platform modes"
    )
    mo.set_defaults(func=None)

    mo = sub.add_parser(
        "modal",
        parents=[_DEBUG],
        help="natural frequencies, damping ratios and mode shapes measured in a record",
        description="Modal identification of a record's measured channels with no model: "
        "the Eigensystem Realization Algorithm on the free decay after the excitation "
        "ends (or on the Markov parameters OKID finds from the inputs and outputs of a "
        "record forced to the end), model orders scanned, the poles stable from one "
        "order to the next are the modes (a table of f_n (Hz), ζ (%%) and their scatter "
        "over the orders).",
    )
    mo.add_argument("record", help="record CSV (sidecar beside it), or jaxhex:NAME")
    mo.add_argument("--max-order", type=int, default=80, help="largest model order, default 80")
    mo.add_argument(
        "--start", type=float, help="first time used (s); default the end of the excitation"
    )
    mo.add_argument(
        "--method",
        choices=("auto", "era", "okid"),
        default="auto",
        help="era: the free decay; okid: inputs and outputs (a record forced to the end); "
        "auto (default): era when the free decay is a quarter of the record, else okid",
    )
    mo.add_argument("--out", help="output JSON: the modes, their scatter, every pole")
    mo.add_argument("--plot", help="output figure (.png, .pdf or .svg): stabilization diagram")
    mo.set_defaults(func=None)
    return parser


def _user_error(e: BaseException) -> str | None:
    """The message of an error the user's input or environment caused, else None."""
    from ._base._validation import shorten
    from ._solution._simulate import SimulationError

    if isinstance(e, ValueError | SimulationError):  # ConfigError, RecordError, InputError…
        return str(e)
    if isinstance(e, OSError):  # a file that is missing, unreadable, a directory, a full disk
        where = e.filename if e.filename is not None else ""
        what = e.strerror or str(e)
        return f"{where}: {what}" if where else what
    if isinstance(e, RecursionError | MemoryError):
        return (
            f"{type(e).__name__}: the input is too large or too deeply nested ({shorten(str(e))})"
        )
    return None


def _command_name(argv) -> str:
    """`jaxhex COMMAND` from the arguments, before they are parsed."""
    words = sys.argv[1:] if argv is None else argv
    command = next((w for w in words if not str(w).startswith("-")), None)
    return f"jaxhex {command}" if command in _COMMANDS else "jaxhex"


def _command_function(args):
    """The function of `args.command`, its module imported now (JAX with it)."""
    if args.func is not None:
        return args.func
    import importlib

    module, _, name = _COMMANDS[args.command].partition(":")
    func = getattr(importlib.import_module(f"{__package__}._cli.{module}"), name)
    # The compilation cache before anything compiles: JAX decides at its first
    # compilation whether a persistent cache is used, and the imports below compile.
    from ._cli._commands import start_computing

    start_computing(args)
    # The whole public API now, while an interrupt still ends the process at once,
    # rather than module by module as the command reaches for it.
    package = importlib.import_module(__package__)
    for public in package._EXPORTS:
        getattr(package, public)
    return func


def _run(func, args) -> int:
    if hasattr(args, "coordinator"):
        from ._cli._commands import join_processes

        if not join_processes(args):
            # The other processes of a multi-process run compute their share quietly.
            quiet = io.StringIO()
            with contextlib.redirect_stdout(quiet), contextlib.redirect_stderr(quiet):
                return func(args)
    return func(args)


def main(argv: list[str] | None = None) -> int:
    """Run one command; returns the exit status (0 success, 2 an error in the user's
    input, 130 interrupted, 1 an internal error, which is a bug)."""
    from ._cli._interrupt import Interrupt  # the standard library only

    stop = Interrupt(_command_name(argv), exit_now=argv is None)
    stop.install()
    try:
        status = _main(argv, stop)
    finally:
        stop.restore()
    return stop.end(status)


def _main(argv, stop) -> int:
    args = None
    try:
        try:
            args = build_parser().parse_args(argv)
        except SystemExit as e:  # argparse: --help (0) or a usage error (2), already printed
            return e.code if isinstance(e.code, int) else 2
        stop.name = f"jaxhex {args.command}"
        from ._data._io import output_transaction

        func = _command_function(args)
        stop.phase = "running"
        # Every output of the command is renamed into place at the end, or removed.
        with output_transaction() as outputs:
            status = _run(func, args)
            if stop.seen:  # an interrupt that a callback swallowed: the run is void
                raise KeyboardInterrupt
            stop.phase = "committing"
            outputs.commit()
        return status
    except KeyboardInterrupt:
        print(stop.message, file=sys.stderr)
        return 130
    except Exception as e:
        if getattr(args, "debug", False):
            traceback.print_exc()
        if stop.seen:
            print(stop.message, file=sys.stderr)
            return 130
        name = stop.name
        message = _user_error(e)
        if message is not None:
            print(f"{name}: error: {message}", file=sys.stderr)
            return 2
        print(
            f"{name}: internal error ({type(e).__name__}: {e}); no output "
            "file was written. This is a bug in jaxhex: rerun with --debug for the traceback "
            "and report it",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
