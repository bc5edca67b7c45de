"""Benchmarks: forward solve against SciPy, gradients, vmapped sweeps, scaling.

Usage:
    python -m experiments.bench.bench [--quick] [--only SECTION ...]
                                      [--out experiments/bench/results.json] [--markdown]
    python -m experiments.bench.bench --markdown --from experiments/bench/results.json

Sections: forward, gradients, sweeps, scaling, levers, linear_fast_path, split_solver,
solver_choice and fuzzy_accuracy (the last four in their own modules). The case is the
shipped prototype (6 rods, N = 4 modes) under a 10 µm half-sine impulse in rod 1, 1 s
simulated, output every 0.5 ms, rtol 1e-8, atol 1e-12. Prints a table per section and the
targets (met or missed, with the measured ratio), and writes every number to JSON
(atomically). `--markdown` prints the tables as Markdown (for RESULTS.md). `--quick`
(≈ 1 min) is a smoke run: tiny durations, 2 repetitions, batches 1 and 4; its numbers
mean nothing.

Timings: compile time is jax's lower + compile (AOT), run time the median of the
repetitions of the compiled call. The machine may be shared: os.getloadavg() is
recorded before and after each section; the targets are ratios measured in one run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from experiments.bench.common import (
    ATOL,
    DT_OUT,
    IMPULSE,
    RTOL,
    rel_diff,
    scipy_solve,
)

HERE = Path(__file__).resolve().parent

SECTIONS = (
    "forward",
    "gradients",
    "sweeps",
    "scaling",
    "levers",
    "linear_fast_path",
    "split_solver",
    "solver_choice",
    "fuzzy_accuracy",
)


def settings(quick: bool) -> dict:
    """Sizes of every section; `quick` is the smoke-test version."""
    if quick:
        return dict(
            quick=True,
            duration=0.02,
            reps=2,
            scipy_reps=2,
            lsoda_reps=1,
            fd_solves=2,
            batches=[1, 4],
            loop_members=4,
            sweep_duration=0.02,
            modes=[1, 2],
            durations=[0.01, 0.02],
            flags=False,
            all_levers=False,
        )
    return dict(
        quick=False,
        duration=1.0,
        reps=7,
        scipy_reps=5,
        lsoda_reps=1,
        fd_solves=3,
        batches=[1, 16, 256, 1024],
        loop_members=32,
        sweep_duration=1.0,
        modes=[1, 2, 4, 8, 16, 32],
        durations=[0.125, 0.25, 0.5, 1.0, 2.0],
        flags=True,
        all_levers=True,
    )


# --- shared setup ---------------------------------------------------------------------


def _times(duration):
    return np.linspace(0.0, duration, int(round(duration / DT_OUT)) + 1)


def _case(duration, n_modes=None):
    import jaxhex

    model = jaxhex.load_prototype()
    if n_modes is not None:
        model = model.with_options(n_modes=n_modes)
    exc = jaxhex.Excitation(jaxhex.impulse(**IMPULSE))
    return model, exc, _times(duration)


def _compile(fn, *args):
    """AOT-compile `jax.jit(fn)` for `args`; returns (compiled, seconds)."""
    import jax

    start = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    return compiled, time.perf_counter() - start


def _run_times(fn, *args, reps):
    """Wall times of `reps` calls of `fn(*args)`, each waited for (s)."""
    import jax

    out = []
    for _ in range(reps):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        out.append(time.perf_counter() - start)
    return out


def _stats(runs):
    return {"median_s": statistics.median(runs), "min_s": min(runs), "runs_s": runs}


def _evaluations_per_step(solver) -> int:
    """Vector-field evaluations per accepted step of an explicit Runge–Kutta solver
    (its stages, less the one reused from the last step when it is FSAL)."""
    tableau = solver.tableau
    return len(tableau.c) + 1 - int(tableau.fsal)


# --- 1. forward solve against SciPy ---------------------------------------------------


def section_forward(cfg):
    import diffrax

    import jaxhex

    model, exc, ts = _case(cfg["duration"])

    def forward(m):
        traj = jaxhex.simulate(m, exc, ts)
        return traj.X, traj.num_steps, traj.num_rejected

    compiled, compile_s = _compile(forward, model)
    X, n_acc, n_rej = compiled(model)
    runs = _run_times(compiled, model, reps=cfg["reps"])
    X = np.asarray(X)
    ref = np.asarray(
        jaxhex.simulate(model, exc, ts, solver=diffrax.Dopri8(), rtol=1e-12, atol=1e-16).X
    )
    out = {
        "case": f"prototype, N={model.n_modes}, {ts[-1]:g} s, {ts.size} outputs",
        "jaxhex": {
            "solver": f"{type(jaxhex.default_solver(model)).__name__} (default)",
            "compile_s": compile_s,
            **_stats(runs),
            "steps": int(n_acc),
            "rejected": int(n_rej),
            "us_per_step": statistics.median(runs) / (int(n_acc) + int(n_rej)) * 1e6,
            "error_vs_reference": rel_diff(X, ref),
        },
        "reference": "jaxhex Dopri8, rtol 1e-12, atol 1e-16; errors are max|ΔX|/max|X|",
    }
    for method, reps in (("DOP853", cfg["scipy_reps"]), ("LSODA", cfg["lsoda_reps"])):
        walls = []
        for _ in range(reps):
            Xs, wall, nfev = scipy_solve(model, ts, method)
            walls.append(wall)
        out[f"scipy_{method}"] = {
            **_stats(walls),
            "nfev": nfev,
            "agreement_with_jaxhex": rel_diff(X, Xs),
            "error_vs_reference": rel_diff(Xs, ref),
            "speedup_of_jaxhex": statistics.median(walls) / statistics.median(runs),
        }
    out["equal_accuracy"] = _equal_accuracy(model, exc, ts, ref, out, cfg)
    return out


def _equal_accuracy(model, exc, ts, ref, out, cfg):
    """Work against precision: jaxhex at looser tolerances (one compiled program, the
    tolerances are data), and the loosest whose error is at most SciPy DOP853's at the
    common settings — the two at equal accuracy."""
    import jax.numpy as jnp

    import jaxhex

    def forward(m, rtol, atol):
        traj = jaxhex.simulate(m, exc, ts, rtol=rtol, atol=atol)
        return traj.X, traj.num_steps

    compiled, _ = _compile(forward, model, jnp.asarray(RTOL), jnp.asarray(ATOL))
    rows = []
    for rtol, atol in ((1e-8, 1e-12), (1e-7, 1e-11), (1e-6, 1e-10), (1e-5, 1e-9)):
        args = (model, jnp.asarray(rtol), jnp.asarray(atol))
        X, n = compiled(*args)
        runs = _run_times(compiled, *args, reps=cfg["reps"])
        rows.append(
            {
                "rtol": rtol,
                "atol": atol,
                **_stats(runs),
                "steps": int(n),
                "error_vs_reference": rel_diff(np.asarray(X), ref),
            }
        )
    scipy = out["scipy_DOP853"]
    ok = [r for r in rows if r["error_vs_reference"] <= scipy["error_vs_reference"]]
    best = min(ok, key=lambda r: r["median_s"]) if ok else None
    return {
        "jaxhex": rows,
        "scipy_DOP853_error": scipy["error_vs_reference"],
        "fastest_at_most_that_error": best,
        "speedup_of_jaxhex": None if best is None else scipy["median_s"] / best["median_s"],
    }


# --- 2. gradients ---------------------------------------------------------------------


def section_gradients(cfg):
    import diffrax
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    from jax.flatten_util import ravel_pytree

    import jaxhex

    model, exc, ts = _case(cfg["duration"])
    # A "measured" record: the model with C +3 % and c_h −3 %.
    truth = eqx.tree_at(lambda m: m.rods.stiffness.C, model, model.rods.stiffness.C * 1.03)
    truth = eqx.tree_at(lambda m: m.rods.hinge_stiffness, truth, truth.rods.hinge_stiffness * 0.97)
    measured = np.asarray(jaxhex.simulate(truth, exc, ts).X)
    scale = 1e-6  # m: residuals in µm
    params, static = eqx.partition(model, eqx.is_inexact_array)
    n_params = int(ravel_pytree(params)[0].size)

    def loss(p):
        X = jaxhex.simulate(eqx.combine(p, static), exc, ts).X
        return 0.5 * jnp.sum(((X - measured) / scale) ** 2)

    c0 = model.rods.stiffness.C

    def residuals(theta):  # 6 parameters: the rod stiffnesses, relative to nominal
        m = eqx.tree_at(lambda m: m.rods.stiffness.C, model, c0 * theta)
        X = jaxhex.simulate(m, exc, ts, adjoint=diffrax.ForwardMode()).X
        return ((X - measured) / scale).ravel()

    theta = jnp.ones(6)
    f_c, f_compile = _compile(loss, params)
    g_c, g_compile = _compile(jax.grad(loss), params)
    j_c, j_compile = _compile(jax.jacfwd(residuals), theta)
    g_mem = g_c.memory_analysis()
    f_runs = _run_times(f_c, params, reps=cfg["reps"])
    g_runs = _run_times(g_c, params, reps=cfg["reps"])
    j_runs = _run_times(j_c, theta, reps=cfg["reps"])
    f_med = statistics.median(f_runs)
    grad = g_c(params)
    flat_grad = np.asarray(ravel_pytree(grad)[0])
    jac = np.asarray(j_c(theta))

    # Finite differences on the SciPy baseline: P + 1 DOP853 solves. A few perturbed
    # solves are timed (and checked against the AD gradient); the FD time is
    # (P + 1) × their median, since every FD solve is the same solve.
    flat0, unravel = ravel_pytree(params)
    X0, base_wall, _ = scipy_solve(model, ts, "DOP853")
    loss0 = 0.5 * np.sum(((X0 - measured) / scale) ** 2)
    order = np.argsort(-np.abs(flat_grad))[: cfg["fd_solves"]]
    walls, checks = [base_wall], []
    for j in order:
        h = 1e-4 * abs(float(flat0[j]))
        m = eqx.combine(unravel(flat0.at[j].add(h)), static)
        Xj, wall, _ = scipy_solve(m, ts, "DOP853")
        walls.append(wall)
        fd = (0.5 * np.sum(((Xj - measured) / scale) ** 2) - loss0) / h
        checks.append({"index": int(j), "fd": float(fd), "ad": float(flat_grad[j])})
    fd_time = (n_params + 1) * statistics.median(walls)
    return {
        "n_params_gradient": n_params,
        "gradient_parameters": "every float leaf of the Hexapod (geometry, platform, rods)",
        "jacobian_parameters": "C of the six rods (diffrax.ForwardMode, jax.jacfwd)",
        "forward": {"compile_s": f_compile, **_stats(f_runs)},
        "grad_reverse": {
            "compile_s": g_compile,
            **_stats(g_runs),
            "x_forward": statistics.median(g_runs) / f_med,
            "xla_temp_mb": None if g_mem is None else g_mem.temp_size_in_bytes / 2**20,
        },
        "jacfwd_6": {
            "compile_s": j_compile,
            **_stats(j_runs),
            "x_forward": statistics.median(j_runs) / f_med,
            "shape": list(jac.shape),
        },
        "fd_scipy": {
            "estimated_s": fd_time,
            "timed_solves": len(walls),
            "solve_median_s": statistics.median(walls),
            "speedup_of_grad": fd_time / statistics.median(g_runs),
            "speedup_of_jacfwd": (6 + 1) * statistics.median(walls) / statistics.median(j_runs),
            "fd_vs_ad": checks,
        },
        "finite": bool(np.all(np.isfinite(flat_grad)) and np.all(np.isfinite(jac))),
    }


# --- 3. vmapped sweeps ----------------------------------------------------------------

_SWEEP_LO = np.array([0.8e6, 2.4e6, 0.002])  # C (N/m), c_h (N/m), ξ
_SWEEP_HI = np.array([1.2e6, 3.6e6, 0.01])


def _sweep_child(mode, n, duration):
    """Runs in a fresh process; prints one JSON line."""
    import jax
    import jax.numpy as jnp

    import jaxhex

    model, exc, ts = _case(duration)
    params = [
        jaxhex.FuzzyParameter("C", 0.8e6, 1.0e6, 1.2e6),
        jaxhex.FuzzyParameter("c_h", 2.4e6, 3.0e6, 3.6e6),
        jaxhex.FuzzyParameter("xi", 0.002, 0.005, 0.01),
    ]
    rng = np.random.default_rng(0)
    members = jnp.asarray(_SWEEP_LO + (_SWEEP_HI - _SWEEP_LO) * rng.random((n, 3)))

    def one(values):
        traj = jaxhex.simulate(jaxhex.apply_parameters(model, params, values), exc, ts)
        return traj.X, traj.num_steps

    out = {}
    if mode == "baseline":
        compiled, _ = _compile(one, members[0])
        jax.block_until_ready(compiled(members[0]))
    elif mode == "loop":
        compiled, out["compile_s"] = _compile(one, members[0])
        jax.block_until_ready(compiled(members[0]))
        start = time.perf_counter()
        steps = [int(compiled(row)[1]) for row in members]
        out["wall_s"] = time.perf_counter() - start
        out["members_per_s"] = n / out["wall_s"]
        out["steps_mean"] = float(np.mean(steps))
    else:
        batched = jax.vmap(one)
        compiled, out["compile_s"] = _compile(batched, members)
        mem = compiled.memory_analysis()
        if mem is not None:
            out["xla_temp_bytes"] = int(mem.temp_size_in_bytes)
            out["xla_output_bytes"] = int(mem.output_size_in_bytes)
        jax.block_until_ready(compiled(members))  # warm-up
        start = time.perf_counter()
        _, steps = jax.block_until_ready(compiled(members))
        out["wall_s"] = time.perf_counter() - start
        out["members_per_s"] = n / out["wall_s"]
        steps = np.asarray(steps)
        # Under vmap the while loop runs until the slowest member is done.
        out["steps_max"], out["steps_mean"] = int(steps.max()), float(steps.mean())
        out["lockstep_efficiency"] = float(steps.mean() / steps.max())
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out))


def _child(args, env=None):
    res = subprocess.run(
        [sys.executable, "-m", "experiments.bench.bench", "--child", *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        cwd=HERE.parents[1],
    )
    if res.returncode != 0:
        raise RuntimeError(f"child {args} failed ({res.returncode}):\n{res.stderr[-2000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def section_sweeps(cfg):
    d = cfg["sweep_duration"]
    base = _child(["sweep", "baseline", 1, d])
    loop = _child(["sweep", "loop", cfg["loop_members"], d])
    out = {
        "duration_s": d,
        "parameters": "C, c_h, ξ uniform in ±20 %, ×(0.4…2) for ξ",
        "memory": "peak RSS (ru_maxrss) of a fresh process per batch minus that of a "
        "process that compiles and runs one solve, per member; and XLA's compiled "
        "memory analysis (temp + output bytes) per member",
        "baseline_rss_mb": base["peak_rss_mb"],
        "loop": loop,
        "batches": {},
    }
    for n in cfg["batches"]:
        r = _child(["sweep", "vmap", n, d])
        r["speedup_vs_loop"] = r["members_per_s"] / loop["members_per_s"]
        r["rss_per_member_mb"] = (r["peak_rss_mb"] - base["peak_rss_mb"]) / n
        if "xla_temp_bytes" in r:
            r["xla_mb_per_member"] = (r["xla_temp_bytes"] + r["xla_output_bytes"]) / n / 2**20
        out["batches"][str(n)] = r
    return out


# --- 4. scaling -----------------------------------------------------------------------


def _exponent(x, y):
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def section_scaling(cfg):
    import jaxhex

    def timed(n_modes, duration):
        model, exc, ts = _case(duration, n_modes)

        def forward(m):
            traj = jaxhex.simulate(m, exc, ts)
            return traj.X, traj.num_steps

        compiled, compile_s = _compile(forward, model)
        _, steps = compiled(model)
        runs = _run_times(compiled, model, reps=max(2, cfg["reps"] // 2))
        return {
            "compile_s": compile_s,
            **_stats(runs),
            "steps": int(steps),
            "state_size": 24 + 12 * n_modes,
        }

    modes = {str(n): timed(n, cfg["duration"]) for n in cfg["modes"]}
    durations = {str(t): timed(4, t) for t in cfg["durations"]}
    ns = np.array(cfg["modes"], float)
    tm = np.array([modes[str(n)]["median_s"] for n in cfg["modes"]])
    st = np.array([modes[str(n)]["steps"] for n in cfg["modes"]], float)
    big = ns >= 4
    td = np.array(cfg["durations"], float)
    tt = np.array([durations[str(t)]["median_s"] for t in cfg["durations"]])
    return {
        "modes": modes,
        "durations": durations,
        "exponent_time_vs_modes": _exponent(ns, tm),
        "exponent_time_vs_modes_N_ge_4": _exponent(ns[big], tm[big]) if big.sum() > 1 else None,
        "exponent_steps_vs_modes": _exponent(ns, st),
        "exponent_time_vs_duration": _exponent(td, tt),
    }


# --- levers ---------------------------------------------------------------------------


def _flags_child(duration):
    """Forward solve in a fresh process (its XLA_FLAGS set by the parent)."""
    import jaxhex

    model, exc, ts = _case(duration)

    def forward(m):
        return jaxhex.simulate(m, exc, ts).X

    compiled, compile_s = _compile(forward, model)
    compiled(model).block_until_ready()
    runs = _run_times(compiled, model, reps=5)
    print(json.dumps({"compile_s": compile_s, "median_s": statistics.median(runs)}))


XLA_FLAG_SETS = (
    "",
    "--xla_cpu_use_thunk_runtime=false",
    "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1",
    "--xla_cpu_use_xnnpack=false",
    "--xla_cpu_use_fusion_emitters=false",
    "--xla_cpu_enable_concurrency_optimized_scheduler=false",
)


def section_levers(cfg):
    """What each speed lever gives on the forward solve (same process, same case)."""
    import diffrax
    import jax
    import jax.numpy as jnp

    import jaxhex

    model, exc, ts = _case(cfg["duration"])
    reps = max(2, cfg["reps"] // 2)
    ref = np.asarray(
        jaxhex.simulate(model, exc, ts, solver=diffrax.Dopri8(), rtol=1e-12, atol=1e-16).X
    )

    def measure(fn):
        compiled, compile_s = _compile(fn, model)
        X, n_acc, n_rej = compiled(model)
        runs = _run_times(compiled, model, reps=reps)
        return {
            "compile_s": compile_s,
            "median_s": statistics.median(runs),
            "steps": int(n_acc),
            "rejected": int(n_rej),
            "error_vs_reference": rel_diff(np.asarray(X), ref),
        }

    def sim(**kw):
        def fn(m):
            traj = jaxhex.simulate(m, exc, ts, **kw)
            return traj.X, traj.num_steps, traj.num_rejected

        return fn

    def pid(**kw):
        return diffrax.PIDController(rtol=RTOL, atol=ATOL, **kw)

    def clip(c):
        return diffrax.ClipStepSizeController(c, jump_ts=exc.breakpoints())

    def pytree_state(m):
        # The solve before this issue: diffrax stepping the State PyTree (8 leaves).
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(lambda t, y, args: m.vector_field(t, y, exc)),
            diffrax.Tsit5(),
            ts[0],
            ts[-1],
            None,
            m.rest_state(),
            args=(m, exc),
            saveat=diffrax.SaveAt(ts=jnp.asarray(ts), fn=lambda t, y, args: {"X": args[0].pose(y)}),
            stepsize_controller=clip(pid(pcoeff=0.3, icoeff=0.3)),
            max_steps=200_000,
        )
        return sol.ys["X"], sol.stats["num_accepted_steps"], sol.stats["num_rejected_steps"]

    out = {"solvers": {}, "controllers": {}}
    out["state"] = {"flat (default now)": measure(sim()), "pytree (before)": measure(pytree_state)}
    solvers = (
        ("Tsit5", diffrax.Tsit5()),
        ("Dopri5", diffrax.Dopri5()),
        ("Dopri8", diffrax.Dopri8()),
        ("Bosh3", diffrax.Bosh3()),
    )
    for name, solver in solvers if cfg["all_levers"] else solvers[2:3]:
        out["solvers"][name] = measure(sim(solver=solver))
    out["controllers"] = (
        {}
        if not cfg["all_levers"]
        else {
            "PI (0.3, 0.3) + clip (default)": measure(sim()),
            "PI (0.3, 0.3), no clip": measure(sim(stepsize_controller=pid(pcoeff=0.3, icoeff=0.3))),
            "I + clip": measure(sim(stepsize_controller=clip(pid()))),
            "PID (0.2, 0.4, 0.0) + clip": measure(
                sim(stepsize_controller=clip(pid(pcoeff=0.2, icoeff=0.4)))
            ),
        }
    )

    # The vector field alone: n evaluations in one compiled loop.
    y = jax.tree_util.tree_map(lambda x: x + 1e-7, model.rest_state())
    n_eval = 20_000

    def vf_loop(m):
        def body(i, y):
            d = m.vector_field(i * 1e-6, y, exc)
            return jax.tree_util.tree_map(lambda a, b: a + 1e-12 * b, y, d)

        return jax.lax.fori_loop(0, n_eval, body, y)

    compiled, _ = _compile(vf_loop, model)
    jax.block_until_ready(compiled(model))
    vf_us = statistics.median(_run_times(compiled, model, reps=reps)) / n_eval * 1e6
    default = out["state"]["flat (default now)"]
    step_us = default["median_s"] / (default["steps"] + default["rejected"]) * 1e6
    out["vector_field"] = {
        "us_per_eval": vf_us,
        "us_per_step": step_us,
        "share_of_step": _evaluations_per_step(jaxhex.default_solver(model)) * vf_us / step_us,
    }

    # A changed tolerance is a new value of a traced array: no recompilation.
    jaxhex.simulate(model, exc, ts, rtol=1e-8).X.block_until_ready()
    start = time.perf_counter()
    jaxhex.simulate(model, exc, ts, rtol=2e-8).X.block_until_ready()
    out["new_rtol_call_s"] = time.perf_counter() - start

    if cfg["flags"]:
        out["xla_flags"] = {}
        for flags in XLA_FLAG_SETS:
            env = dict(os.environ, XLA_FLAGS=flags)
            try:
                out["xla_flags"][flags or "(none)"] = _child(["flags", cfg["duration"]], env=env)
            except RuntimeError as err:
                out["xla_flags"][flags or "(none)"] = {"error": str(err)[-300:]}
    return out


# --- linear fast path (another module, optional) --------------------------------------


def section_split_solver(cfg):
    from experiments.bench import split_solver

    return split_solver.run(cfg["quick"])


def section_solver_choice(cfg):
    from experiments.bench import solver_choice

    return solver_choice.run(cfg["quick"])


def section_fuzzy_accuracy(cfg):
    from experiments.bench import fuzzy_accuracy

    return fuzzy_accuracy.run(cfg["quick"])


def section_linear_fast_path(cfg):
    from experiments.bench import linear_fast_path

    return linear_fast_path.run(cfg["quick"])


# --- report ---------------------------------------------------------------------------


def _machine():
    import diffrax
    import equinox
    import jax
    import jaxlib
    import lineax
    import optax
    import optimistix
    import scipy

    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
        mem = Path("/proc/meminfo").read_text().splitlines()[0].split()[1]
        ram_gb = int(mem) / 2**20
    except OSError:
        ram_gb = float("nan")
    mods = (jax, jaxlib, diffrax, equinox, optax, optimistix, lineax, np, scipy)
    return {
        "nproc": os.cpu_count(),
        "cpu": cpu,
        "ram_gib": round(ram_gb, 1),
        "python": platform.python_version(),
        "versions": {m.__name__: m.__version__ for m in mods},
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
    }


def targets(r: dict) -> list[tuple[str, str, float | None, bool | None]]:
    """(target, measured ratio or value, met) for each performance target present."""
    rows = []

    def add(name, value, ok, fmt):
        rows.append((name, fmt.format(value), value, ok))

    f = r.get("forward")
    if f and "scipy_DOP853" in f:
        s = f["scipy_DOP853"]["speedup_of_jaxhex"]
        add("forward ≥ 30× faster than SciPy DOP853 (same rtol, atol)", s, s >= 30, "{:.1f}×")
        e = (f.get("equal_accuracy") or {}).get("speedup_of_jaxhex")
        if e is not None:
            add("forward ≥ 30× faster than SciPy DOP853 (equal accuracy)", e, e >= 30, "{:.1f}×")
        c = f["jaxhex"]["compile_s"]
        add("compile of the forward solve ≤ 20 s", c, c <= 20, "{:.1f} s")
    g = r.get("gradients")
    if g and "grad_reverse" in g:
        x = g["grad_reverse"]["x_forward"]
        add("reverse-mode gradient ≤ 4× forward", x, x <= 4, "{:.2f}×")
        x = g["jacfwd_6"]["x_forward"]
        add("forward-mode Jacobian (6) ≤ 8× forward", x, x <= 8, "{:.2f}×")
        x = g["fd_scipy"]["speedup_of_grad"]
        add("gradient ≥ 50× faster than FD on SciPy", x, x >= 50, "{:.0f}×")
        x = g["fd_scipy"]["speedup_of_jacfwd"]
        add("Jacobian (6) ≥ 50× faster than FD on SciPy", x, x >= 50, "{:.0f}×")
        c = g["grad_reverse"]["compile_s"]
        add("compile of the gradient ≤ 40 s", c, c <= 40, "{:.1f} s")
    s = r.get("sweeps")
    if s and s.get("batches"):
        biggest = max(s["batches"], key=int)
        x = s["batches"][biggest]["speedup_vs_loop"]
        add(f"vmapped sweep ({biggest} members) ≥ 4× the loop", x, x >= 4, "{:.2f}×")
    return rows


def tables(r: dict, markdown: bool = False) -> str:
    """The result tables as plain text or Markdown."""
    lines = []

    def table(title, header, rows):
        if not rows:
            return
        if markdown:
            lines.append(f"\n**{title}**\n")
            lines.append("| " + " | ".join(header) + " |")
            lines.append("|" + "---|" * len(header))
            lines.extend("| " + " | ".join(map(str, row)) + " |" for row in rows)
        else:
            widths = [max(len(str(x)) for x in col) for col in zip(header, *rows)]
            lines.append(f"\n{title}")
            lines.append("  " + "  ".join(str(h).ljust(w) for h, w in zip(header, widths)))
            for row in rows:
                lines.append("  " + "  ".join(str(x).ljust(w) for x, w in zip(row, widths)))

    def s(x, fmt="{:.3g}"):
        return "—" if x is None else fmt.format(x)

    f = r.get("forward")
    if f:
        j = f["jaxhex"]
        rows = [
            [
                "jaxhex " + j["solver"],
                s(j["compile_s"], "{:.2f}"),
                s(j["median_s"], "{:.4f}"),
                f"{j['steps']} + {j['rejected']} rej.",
                "1",
                s(j["error_vs_reference"], "{:.1e}"),
                "—",
            ]
        ]
        for m in ("DOP853", "LSODA"):
            if f"scipy_{m}" in f:
                q = f[f"scipy_{m}"]
                rows.append(
                    [
                        f"SciPy {m}, NumPy vector field",
                        "—",
                        s(q["median_s"], "{:.3f}"),
                        f"{q['nfev']} evaluations",
                        s(q["speedup_of_jaxhex"], "{:.1f}×"),
                        s(q["error_vs_reference"], "{:.1e}"),
                        s(q["agreement_with_jaxhex"], "{:.1e}"),
                    ]
                )
        table(
            f"1. Forward solve ({f['case']}, rtol 1e-8, atol 1e-12)",
            [
                "solver",
                "compile (s)",
                "run (s)",
                "steps",
                "jaxhex faster by",
                "error vs ref.",
                "|jaxhex − it|",
            ],
            rows,
        )
    g = r.get("gradients")
    if g and "grad_reverse" in g:
        fd = g["fd_scipy"]
        rows = [
            [
                "forward loss",
                s(g["forward"]["compile_s"], "{:.2f}"),
                s(g["forward"]["median_s"], "{:.4f}"),
                "1×",
                "—",
            ],
            [
                f"jax.grad, {g['n_params_gradient']} parameters",
                s(g["grad_reverse"]["compile_s"], "{:.2f}"),
                s(g["grad_reverse"]["median_s"], "{:.4f}"),
                s(g["grad_reverse"]["x_forward"], "{:.2f}×"),
                s(fd["speedup_of_grad"], "{:.0f}×"),
            ],
            [
                "jax.jacfwd of residuals, 6 parameters",
                s(g["jacfwd_6"]["compile_s"], "{:.2f}"),
                s(g["jacfwd_6"]["median_s"], "{:.4f}"),
                s(g["jacfwd_6"]["x_forward"], "{:.2f}×"),
                s(fd["speedup_of_jacfwd"], "{:.0f}×"),
            ],
            [
                f"FD on SciPy DOP853, {g['n_params_gradient']} + 1 solves",
                "—",
                s(fd["estimated_s"], "{:.1f}"),
                "—",
                "—",
            ],
        ]
        table(
            "2. Gradients of a least-squares loss",
            ["what", "compile (s)", "run (s)", "× forward", "faster than FD"],
            rows,
        )
    sw = r.get("sweeps")
    if sw and "loop" in sw:
        rows = [
            [
                "Python loop over the jitted solve",
                s(sw["loop"]["members_per_s"], "{:.2f}"),
                "1×",
                "—",
                "—",
                "—",
            ]
        ]
        for n, b in sw["batches"].items():
            rows.append(
                [
                    f"vmap, {n} members",
                    s(b["members_per_s"], "{:.2f}"),
                    s(b["speedup_vs_loop"], "{:.2f}×"),
                    s(b.get("lockstep_efficiency"), "{:.2f}"),
                    s(b["rss_per_member_mb"], "{:.2f}"),
                    s(b.get("xla_mb_per_member"), "{:.2f}"),
                ]
            )
        table(
            f"3. Sweeps ({sw['duration_s']:g} s per member)",
            ["how", "members/s", "vs loop", "mean/max steps", "RSS MB/member", "XLA MB/member"],
            rows,
        )
    sc = r.get("scaling")
    if sc and "modes" in sc:
        rows = [
            [
                f"N = {n}",
                v["state_size"],
                s(v["compile_s"], "{:.2f}"),
                s(v["median_s"], "{:.4f}"),
                v["steps"],
            ]
            for n, v in sc["modes"].items()
        ]
        rows += [
            [
                f"{t} s, N = 4",
                72,
                s(v["compile_s"], "{:.2f}"),
                s(v["median_s"], "{:.4f}"),
                v["steps"],
            ]
            for t, v in sc["durations"].items()
        ]
        table("4. Scaling", ["case", "state size", "compile (s)", "run (s)", "steps"], rows)
        lines.append(
            f"  observed exponents: run time ∝ N^{sc['exponent_time_vs_modes']:.2f} "
            f"(N ≥ 4: {s(sc['exponent_time_vs_modes_N_ge_4'], '{:.2f}')}), steps ∝ "
            f"N^{sc['exponent_steps_vs_modes']:.2f}, run time ∝ T^"
            f"{sc['exponent_time_vs_duration']:.2f}"
        )
    lv = r.get("levers")
    if lv and "state" in lv:
        rows = []
        for group in ("state", "solvers", "controllers"):
            for name, v in lv[group].items():
                rows.append(
                    [
                        group,
                        name,
                        s(v["compile_s"], "{:.2f}"),
                        s(v["median_s"], "{:.4f}"),
                        f"{v['steps']} + {v['rejected']}",
                        s(v["error_vs_reference"], "{:.1e}"),
                    ]
                )
        for flags, v in lv.get("xla_flags", {}).items():
            rows.append(
                [
                    "XLA_FLAGS",
                    flags,
                    s(v.get("compile_s"), "{:.2f}"),
                    s(v.get("median_s"), "{:.4f}") if "error" not in v else "aborts",
                    "—",
                    "—",
                ]
            )
        table(
            "Levers (forward solve)",
            ["lever", "setting", "compile (s)", "run (s)", "steps + rejected", "error vs ref."],
            rows,
        )
        vf = lv["vector_field"]
        lines.append(
            f"  vector field alone: {vf['us_per_eval']:.2f} µs per evaluation; a step costs "
            f"{vf['us_per_step']:.2f} µs, of which the 6 evaluations are "
            f"{100 * vf['share_of_step']:.0f} %; a call with a new rtol took "
            f"{lv['new_rtol_call_s']:.3f} s (no recompilation)"
        )
    lf = r.get("linear_fast_path")
    if lf:
        rows = [[k, json.dumps(v) if isinstance(v, dict | list) else v] for k, v in lf.items()]
        table("Linear fast path", ["key", "value"], rows)
    rows = [[name, text, "met" if ok else "missed"] for name, text, _, ok in targets(r)]
    table("Targets (ratios measured in this run)", ["target", "measured", ""], rows)
    m = r.get("machine")
    if m:
        rows = [
            ["CPU", f"{m['cpu']}, {m['nproc']} cores, {m['ram_gib']} GiB"],
            ["Python", m["python"]],
            ["XLA_FLAGS", m["xla_flags"] or "(none)"],
        ]
        rows += [[k, v] for k, v in m["versions"].items()]
        table("Machine and versions", ["", ""], rows)
    rows = [
        [
            name,
            f"{v['wall_s']:.0f}",
            " / ".join(f"{x:.1f}" for x in v["loadavg_before"]),
            " / ".join(f"{x:.1f}" for x in v["loadavg_after"]),
        ]
        for name, v in r.items()
        if isinstance(v, dict) and "loadavg_before" in v
    ]
    table(
        "Sections: wall time and load average (1/5/15 min) before and after",
        ["section", "wall (s)", "load before", "load after"],
        rows,
    )
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="smoke run, ≈ 1 min")
    parser.add_argument("--only", nargs="+", choices=SECTIONS, help="sections to run")
    parser.add_argument("--out", default=str(HERE / "results.json"))
    parser.add_argument("--markdown", action="store_true", help="print Markdown tables")
    parser.add_argument("--from", dest="from_", help="render an existing JSON, run nothing")
    parser.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        import jaxhex  # noqa: F401  (float64)

        kind, *rest = args.child
        if kind == "sweep":
            return _sweep_child(rest[0], int(rest[1]), float(rest[2]))
        return _flags_child(float(rest[0]))
    if args.from_:
        print(tables(json.loads(Path(args.from_).read_text()), markdown=args.markdown))
        return None

    import jaxhex  # noqa: F401
    from jaxhex import atomic_path

    cfg = settings(args.quick)
    results = {"settings": cfg, "machine": _machine()}
    for name in args.only or SECTIONS:
        load_before = os.getloadavg()
        start = time.perf_counter()
        print(f"[bench] {name} …", file=sys.stderr, flush=True)
        section = globals()[f"section_{name}"](cfg)
        section["wall_s"] = time.perf_counter() - start
        section["loadavg_before"] = list(load_before)
        section["loadavg_after"] = list(os.getloadavg())
        results[name] = section
        with atomic_path(args.out) as tmp:  # after every section: a partial run is kept
            tmp.write_text(json.dumps(_clean(results), indent=1))
    print(tables(results, markdown=args.markdown))
    print(f"\nwrote {args.out}")
    return results


def _clean(x):
    """JSON-safe: NaN/inf become null."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


if __name__ == "__main__":
    main()
