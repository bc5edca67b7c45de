"""The command line's subcommands: one function per subcommand that adds it and its
arguments to the parser, called by `jaxhex.cli.build_parser` in the order `--help`
lists them. `debug` is the parent parser of the options every subcommand has
(`--debug`, `--no-compile-cache`).

Only the standard library here: the parser, `--help` and `--version` need no JAX.
"""

from __future__ import annotations

import argparse


def add_distributed_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of a multi-process run, added to `parser` in a group of their own."""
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


def add_simulate(
    sub: argparse._SubParsersAction, debug: argparse.ArgumentParser, solvers: tuple[str, ...]
) -> None:
    """`jaxhex simulate` and its arguments, added to `sub`; `solvers`: the choices
    of `--solver`."""
    sim = sub.add_parser(
        "simulate",
        parents=[debug],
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
        choices=solvers,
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


def add_sweep(sub: argparse._SubParsersAction, debug: argparse.ArgumentParser) -> None:
    """`jaxhex sweep` and its arguments (with the multi-process ones), added to `sub`."""
    sw = sub.add_parser(
        "sweep",
        parents=[debug],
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
    add_distributed_arguments(sw)
    sw.set_defaults(func=None)


def add_identify(
    sub: argparse._SubParsersAction,
    debug: argparse.ArgumentParser,
    strategies: tuple[str, ...],
    default_strategy: tuple[str, ...],
) -> None:
    """`jaxhex identify` and its arguments (with the multi-process ones), added to
    `sub`; `strategies`, `default_strategy`: the names `--strategy` takes and its
    default."""
    ide = sub.add_parser(
        "identify",
        parents=[debug],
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
        "--rod-modes",
        choices=("band", "full"),
        default="band",
        help="on the adaptive path: 'band' (default) condenses the rod modes far above the "
        "record's band and checks that at the estimate (a refit with every mode above "
        "0.1 SE); 'full' simulates every mode",
    )
    ide.add_argument(
        "--strategy",
        default=",".join(default_strategy),
        help=f"any of {', '.join(strategies)}, comma-separated (default "
        f"{','.join(default_strategy)}), or 'none' (the whole record at once)",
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
    add_distributed_arguments(ide)
    ide.set_defaults(func=None)


def add_rodtest(sub: argparse._SubParsersAction, debug: argparse.ArgumentParser) -> None:
    """`jaxhex rodtest` and its arguments, added to `sub`."""
    rt = sub.add_parser(
        "rodtest",
        parents=[debug],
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


def add_design(sub: argparse._SubParsersAction, debug: argparse.ArgumentParser) -> None:
    """`jaxhex design` and its arguments, added to `sub`."""
    de = sub.add_parser(
        "design",
        parents=[debug],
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


def add_modes(sub: argparse._SubParsersAction, debug: argparse.ArgumentParser) -> None:
    """`jaxhex modes` and its arguments, added to `sub`."""
    mo = sub.add_parser(
        "modes",
        parents=[debug],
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


def add_modal(sub: argparse._SubParsersAction, debug: argparse.ArgumentParser) -> None:
    """`jaxhex modal` and its arguments, added to `sub`."""
    mo = sub.add_parser(
        "modal",
        parents=[debug],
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
