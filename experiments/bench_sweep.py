"""Throughput of vmapped fuzzy sweeps against a Python loop over the jitted simulation.

Usage: python experiments/bench_sweep.py [--members 256,4096] [--chunk 256]
                                          [--duration 0.1] [--loop 64] [--out FILE.json]

Each batch size runs in a fresh process so its peak resident memory (ru_maxrss) is its
own; a baseline process that compiles and runs one simulation gives the memory the JAX
runtime needs anyway. Members are random parameter sets (C, c_h, ξ) inside their
0-cuts. Prints a table and writes JSON.
"""

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path


def _setup(duration):
    import jax.numpy as jnp

    import jaxhex

    model = jaxhex.load_prototype()
    exc = jaxhex.Excitation(jaxhex.impulse(1, 10e-6, 0.5e-3))
    ts = jnp.linspace(0.0, duration, int(round(duration / 5e-4)) + 1)
    params = [
        jaxhex.FuzzyParameter("C", 0.8e6, 1.0e6, 1.2e6),
        jaxhex.FuzzyParameter("c_h", 2.4e6, 3.0e6, 3.6e6),
        jaxhex.FuzzyParameter("xi", 0.002, 0.005, 0.01),
    ]
    return jaxhex, model, exc, ts, params


def _members(n, seed=0):
    import numpy as np

    rng = np.random.default_rng(seed)
    lo, hi = np.array([0.8e6, 2.4e6, 0.002]), np.array([1.2e6, 3.6e6, 0.01])
    return lo + (hi - lo) * rng.random((n, 3))


def child(mode, n, chunk, duration):
    jaxhex, model, exc, ts, params = _setup(duration)
    members = _members(n)
    if mode == "baseline":
        jaxhex.simulate(
            jaxhex.apply_parameters(model, params, members[0]), exc, ts
        ).X.block_until_ready()
        out = {}
    elif mode == "vmap":
        # Compile on one chunk first so the timing is of the sweep, not of XLA.
        jaxhex.evaluate_members(
            model, exc, ts, params, members[:chunk], chunk=chunk, progress=False
        )
        start = time.perf_counter()
        jaxhex.evaluate_members(model, exc, ts, params, members, chunk=chunk, progress=False)
        wall = time.perf_counter() - start
        out = {"wall_s": wall, "members_per_s": n / wall}
    else:
        import equinox as eqx
        import jax.numpy as jnp

        @eqx.filter_jit
        def one(values):
            return jaxhex.simulate(jaxhex.apply_parameters(model, params, values), exc, ts).X

        one(jnp.asarray(members[0])).block_until_ready()
        start = time.perf_counter()
        for row in members:
            one(jnp.asarray(row)).block_until_ready()
        wall = time.perf_counter() - start
        out = {"wall_s": wall, "members_per_s": n / wall}
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out))


def run(mode, n, chunk, duration):
    res = subprocess.run(
        [sys.executable, __file__, "--child", mode, str(n), str(chunk), str(duration)],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--members", default="256,4096")
    parser.add_argument("--chunk", type=int, default=256)
    parser.add_argument("--duration", type=float, default=0.1)
    parser.add_argument("--loop", type=int, default=64, help="members timed in the loop")
    parser.add_argument("--out", default="out/bench_sweep.json")
    parser.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        mode, n, chunk, duration = args.child
        return child(mode, int(n), int(chunk), float(duration))

    sizes = [int(s) for s in args.members.split(",")]
    rows = {"duration_s": args.duration, "chunk": args.chunk}
    base = run("baseline", 1, 1, args.duration)
    loop = run("loop", args.loop, 1, args.duration)
    rows["baseline_rss_mb"] = base["peak_rss_mb"]
    rows["loop"] = loop
    print(
        f"sweep benchmark: prototype, {args.duration:g} s simulated per member, 3 fuzzy "
        f"parameters; chunk {args.chunk}"
    )
    print(f"  baseline process (one simulation): peak RSS {base['peak_rss_mb']:.0f} MB")
    print(
        f"  Python loop over jitted simulate ({args.loop} members): "
        f"{loop['members_per_s']:.1f} members/s"
    )
    for n in sizes:
        r = run("vmap", n, min(args.chunk, n), args.duration)
        r["speedup_vs_loop"] = r["members_per_s"] / loop["members_per_s"]
        r["rss_above_baseline_mb"] = r["peak_rss_mb"] - base["peak_rss_mb"]
        rows[f"vmap_{n}"] = r
        print(
            f"  vmapped sweep, {n:5d} members: {r['members_per_s']:.1f} members/s "
            f"({r['speedup_vs_loop']:.2f}× the loop), {r['wall_s']:.1f} s, peak RSS "
            f"{r['peak_rss_mb']:.0f} MB ({r['rss_above_baseline_mb']:.0f} MB above baseline)"
        )
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rows, indent=1))
    print(f"  wrote {args.out}")


if __name__ == "__main__":
    main()
