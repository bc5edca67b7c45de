"""One process of tests/test_distributed.py: a small sweep and a toy multi-start fit on
every device of every process, the results saved per process for the test to compare.

    python tests/_distributed_worker.py OUTDIR [--coordinator HOST:PORT
        --num-processes N --process-id I] [--cli] [--resume]

Set XLA_FLAGS=--xla_force_host_platform_device_count=K before starting it for K CPU
devices. With `--cli` the `jaxhex sweep` command runs first (and joins the processes;
process 0 writes OUTDIR/cli_0.npz), and again to resume from its workdir; otherwise the
script joins them itself. `--resume` repeats the sweep after process 0 deleted its last
chunk. Writes OUTDIR/result_<process>.npz.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import jaxhex

# Nothing here may touch JAX arrays: the worker must join the processes first.
TS = np.linspace(0.0, 0.01, 21)  # s: 10 ms
MEMBERS = np.linspace(0.9e6, 1.1e6, 5)[:, None]  # odd: the last chunk is padded
CHUNK = 4
# `jaxhex sweep` arguments (3 distinct members: odd again).
CLI_SWEEP = ["sweep", "--fuzzy", "C=0.9e6/1e6/1.1e6@1", "--alpha", "0,1", "--duration", "0.01"]


def sweep_setup():
    """The sweep's excitation and fuzzy parameter (after joining: they build arrays)."""
    excitation = jaxhex.Excitation(jaxhex.impulse(1, 10e-6, 0.5e-3))
    return excitation, (jaxhex.FuzzyParameter("C", 0.9e6, 1.0e6, 1.1e6, rods=(1,)),)  # N/m


class ToyProblem(eqx.Module):
    """Residuals of `a exp(−b t)` against fixed data, in units of a σ = 0.1 µm noise (as
    `_Problem`'s are weighted): a cheap stand-in for `_Problem` (the multi-start solver
    only calls `residuals`, and its stopping rule reads ½χ² in σ units)."""

    t: jnp.ndarray
    y: jnp.ndarray

    def residuals(self, z):
        return (z[0] * jnp.exp(-z[1] * self.t) - self.y) / 1e-7

    def n_data(self):
        return self.t.shape[0]

    @property
    def noise_known(self) -> bool:
        return True


def toy_problem() -> ToyProblem:
    t = jnp.linspace(0.0, 2.0, 41)
    return ToyProblem(t, 2.0 * jnp.exp(-3.0 * t) + 0.01 * jnp.sin(7.0 * t))


TOY_STARTS = np.array([[1.0, 1.0], [3.0, 2.0], [0.5, 5.0], [2.5, 0.5], [1.5, 4.0]])


def solve_toy():
    from jaxhex._identification._least_squares import LevenbergMarquardt, solve_all

    # A first-order test far below the default, so the optimum is reached to ~1e-10.
    solver = LevenbergMarquardt(gain_tol=1e-14, patience=30)
    state = solve_all(solver, jnp.asarray(TOY_STARTS), toy_problem(), 100)
    ok = state.converged(1e-14)
    return {
        k: np.asarray(v)
        for k, v in zip(("values", "ok", "steps", "costs"), (state.z, ok, state.steps, state.cost))
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("outdir")
    ap.add_argument("--coordinator")
    ap.add_argument("--num-processes", type=int)
    ap.add_argument("--process-id", type=int)
    ap.add_argument("--cli", action="store_true")
    ap.add_argument("--resume", action="store_true")
    args = ap.parse_args(argv)
    out = Path(args.outdir)
    dist = []
    if args.coordinator:
        dist = ["--coordinator", args.coordinator, "--num-processes", str(args.num_processes)]
        dist += ["--process-id", str(args.process_id)]
    t0 = time.perf_counter()
    if args.cli:
        from jaxhex.cli import main as cli

        tag = args.process_id or 0
        common = [*CLI_SWEEP, "--chunk", str(CHUNK), "--workdir", str(out / "cli_work")]
        code = cli([*common, *dist, "--out", str(out / f"cli_{tag}.npz")])
        assert code == 0, f"jaxhex sweep exited {code}"
        # Rerun: every chunk is loaded from the workdir, nothing recomputed.
        code = cli([*common, "--out", str(out / f"cli_rerun_{tag}.npz")])
        assert code == 0, f"jaxhex sweep (rerun) exited {code}"
    elif args.coordinator:
        from jaxhex._base._distributed import initialize

        initialize(args.coordinator, args.num_processes, args.process_id)

    import jax

    from jaxhex._base._distributed import is_main_process

    model = jaxhex.load_prototype()
    exc, params = sweep_setup()
    work = out / "work"
    outputs, computed = jaxhex.evaluate_members(
        model, exc, TS, params, MEMBERS, chunk=CHUNK, workdir=work, progress=True
    )
    resumed, recomputed = outputs, 0
    if args.resume:
        # Process 0 drops the last chunk; every process must recompute exactly that one.
        if is_main_process():
            (work / "chunk_00001.npz").unlink()
        resumed, recomputed = jaxhex.evaluate_members(
            model, exc, TS, params, MEMBERS, chunk=CHUNK, workdir=work, progress=False
        )
    toy = solve_toy()
    jaxhex.save_npz(
        out / f"result_{jax.process_index()}.npz",
        outputs=outputs,
        computed=computed,
        resumed=resumed,
        recomputed=recomputed,
        devices=jax.device_count(),
        local_devices=jax.local_device_count(),
        processes=jax.process_count(),
        **{f"toy_{k}": v for k, v in toy.items()},
    )
    print(
        f"worker {jax.process_index()}/{jax.process_count()}: {jax.device_count()} devices, "
        f"{time.perf_counter() - t0:.1f} s",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
