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

from ._cli import _parser  # the subcommands' arguments (the standard library only)

if TYPE_CHECKING:
    from ._cli._specs import parse_excitation, parse_fuzzy, parse_start

# The choices the parser offers. `_cli._specs.solver` maps the solver names; the
# strategies are `_identification._identify.STRATEGIES` and `DEFAULT_STRATEGY`, copied
# here so that the parser needs no JAX (test_hardening.py and test_specs.py check).
SOLVERS = ("auto", "tsit5", "dopri5", "dopri8", "kvaerno5")
STRATEGIES = ("modal", "spectrum", "peaks", "window", "smooth", "restart")
DEFAULT_STRATEGY = ("modal", "spectrum", "peaks", "window", "restart")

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
    _parser.add_simulate(sub, _DEBUG, SOLVERS)
    _parser.add_sweep(sub, _DEBUG)
    _parser.add_identify(sub, _DEBUG, STRATEGIES, DEFAULT_STRATEGY)
    _parser.add_rodtest(sub, _DEBUG)
    _parser.add_design(sub, _DEBUG)
    _parser.add_modes(sub, _DEBUG)
    _parser.add_modal(sub, _DEBUG)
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
