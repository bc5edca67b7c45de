"""Wall time of one 1 s simulation of the shipped prototype: compile, then run.

Usage: python -m experiments.time_simulation [--repeats 5]
Prints the compile time (first call minus a run) and the median run time. The full
benchmark (SciPy baseline, gradients, sweeps, scaling) is experiments/bench/bench.py.
"""

import argparse
import statistics
import time

import jax.numpy as jnp

import jaxhex


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--duration", type=float, default=1.0)
    args = parser.parse_args()
    model = jaxhex.load_prototype()
    exc = jaxhex.Excitation(jaxhex.impulse(1, 10e-6, 0.5e-3))
    ts = jnp.linspace(0.0, args.duration, int(round(args.duration / 5e-4)) + 1)

    start = time.perf_counter()
    traj = jaxhex.simulate(model, exc, ts)
    traj.X.block_until_ready()
    first = time.perf_counter() - start
    runs = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        traj = jaxhex.simulate(model, exc, ts)
        traj.X.block_until_ready()
        runs.append(time.perf_counter() - start)
    run = statistics.median(runs)
    print(
        f"prototype, {model.n_modes} modes/rod, {args.duration:g} s, {ts.shape[0]} outputs: "
        f"first call {first:.2f} s (compile ≈ {first - run:.2f} s), run median {run:.3f} s "
        f"of {args.repeats} (min {min(runs):.3f}); {int(traj.num_steps)} steps, "
        f"{int(traj.num_rejected)} rejected"
    )


if __name__ == "__main__":
    main()
