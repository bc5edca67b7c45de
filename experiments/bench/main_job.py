"""The main job's timings: identification and sweeps on the path they now take.

Usage: python -m experiments.bench.main_job [--only demo,fit,starts,coverage,sweep,
       gradient,fuzzy] [--baseline DIR] [--out experiments/bench/main_job.json]

Each section is measured in a fresh process (compile included where the section says
so), one run, with the load average before and after:

- `demo`: `make demo`'s command end to end (`jaxhex identify` on `impulse_linear`,
  `--free C,c_h` 30 % off, JSON and PNG), wall time of the whole process; with
  `--baseline DIR` (a checkout of an earlier jaxhex with its own `.venv`) the same
  command there, side by side.
- `fit`: the fit alone in that command (`Identification.wall_time`, compile included).
- `starts`: 16 random starts within ±50 % of the truth on `impulse_linear` (C, c_h).
- `coverage`: 50 noise realisations of `impulse_linear` fitted at once (C, c_h).
- `sweep`: a linear α-cut sweep of 1024 members (C and c_h fuzzy), members/s on the
  exact path and on the adaptive one.
- `gradient`: reverse-mode gradient of the least-squares loss over a forward solve,
  on the exact path.
- `fuzzy`: the five-parameter fuzzy identification of `decay_fuzzy`.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SECTIONS = ("demo", "fit", "starts", "coverage", "sweep", "gradient", "fuzzy")
DEMO = [
    "identify",
    "data/records/impulse_linear.csv",
    "--free",
    "C,c_h",
    "--start",
    "C=1.3e6,c_h=2.2e6",
]


def _load() -> float:
    return os.getloadavg()[0]


def _demo(root: Path, out_dir: Path) -> dict:
    exe = root / ".venv" / "bin" / "jaxhex"
    cmd = [str(exe), *DEMO, "--out", str(out_dir / "d.json"), "--plot", str(out_dir / "d.png")]
    t0 = time.perf_counter()
    res = subprocess.run(cmd, cwd=root, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    return {"wall_s": wall, "exit": res.returncode, "root": str(root)}


def _child(section: str) -> dict:
    """One section in this process (called in a fresh process by `main`)."""
    import jax.numpy as jnp
    import numpy as np

    import jaxhex

    rec = jaxhex.load_record(ROOT / "data" / "records" / "impulse_linear.csv")
    model = jaxhex.record_model(rec)
    out: dict = {}
    if section == "fit":
        free = jaxhex.parse_free("C,c_h")
        res = jaxhex.identify(
            [rec], free, model=model, start={"C": 1.3e6, "c_h": 2.2e6}, progress=False
        )
        out |= {"fit_s": res.wall_time, "outcome": res.outcome.value, "path": res.path}
    elif section == "starts":
        from experiments import identify_studies

        t0 = time.perf_counter()
        r = identify_studies.starts_study(16)
        out |= {"wall_s": time.perf_counter() - t0, "at_best": r["starts_at_global_minimum"]}
    elif section == "coverage":
        from experiments import identify_studies

        t0 = time.perf_counter()
        r = identify_studies.coverage_study(50)
        out |= {"wall_s": time.perf_counter() - t0, "summary": r["summary"]}
    elif section == "sweep":
        params = [
            jaxhex.FuzzyParameter("C", 0.8e6, 1e6, 1.2e6),
            jaxhex.FuzzyParameter("c_h", 2.4e6, 3e6, 3.6e6),
        ]
        ts = jnp.linspace(0.0, 0.2, 401)
        exc = jaxhex.Excitation(jaxhex.impulse(1, 10e-6, 0.5e-3))
        rng = np.random.default_rng(0)
        members = np.stack(
            [rng.uniform(0.8e6, 1.2e6, 1024), rng.uniform(2.4e6, 3.6e6, 1024)], axis=1
        )
        for path in ("exact", "adaptive"):
            kw = dict(chunk=256, path=path, progress=False)
            jaxhex.evaluate_members(model, exc, ts, params, members[:256], **kw)  # compile
            t0 = time.perf_counter()
            jaxhex.evaluate_members(model, exc, ts, params, members, **kw)
            wall = time.perf_counter() - t0
            out[path] = {"wall_s": wall, "members_per_s": 1024 / wall}
        out["ratio"] = out["exact"]["members_per_s"] / out["adaptive"]["members_per_s"]
    elif section == "gradient":
        import equinox as eqx
        import jax

        def loss(c):
            m = eqx.tree_at(lambda q: q.rods.stiffness.C, model, c)
            x = jaxhex.simulate_linear(m, rec.excitation, rec.ts).X
            return jnp.sum(x**2)

        c = model.rods.stiffness.C
        fwd = jax.jit(loss)
        grad = jax.jit(jax.grad(loss))
        fwd(c).block_until_ready()
        grad(c).block_until_ready()

        def timed(f, reps=20):
            t0 = time.perf_counter()
            for _ in range(reps):
                jax.block_until_ready(f(c))
            return (time.perf_counter() - t0) / reps

        tf, tg = timed(fwd), timed(grad)
        out |= {"forward_s": tf, "gradient_s": tg, "ratio": tg / tf}
    elif section == "fuzzy":
        r = jaxhex.load_record(ROOT / "data" / "records" / "decay_fuzzy.csv")
        free = jaxhex.parse_free("C_m,C_a,A_1[5e-7:5e-6],A_2[4e-6:2e-5],c_h")
        start = {"C_m": 0.75e6, "C_a": 1.2e6, "A_1": 3e-6, "A_2": 6e-6}
        t0 = time.perf_counter()
        res = jaxhex.identify([r], free, model=jaxhex.record_model(r), start=start, progress=False)
        errors = {
            lab: float((v - jaxhex.truth_value(r.truth, lab)) / jaxhex.truth_value(r.truth, lab))
            for lab, v in res.values().items()
        }
        out |= {
            "wall_s": time.perf_counter() - t0,
            "outcome": res.outcome.value,
            "relative_errors": errors,
            "path": res.path,
        }
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="sections, comma-separated (default all)")
    ap.add_argument("--baseline", help="an earlier jaxhex checkout with its own .venv")
    ap.add_argument("--out", default=str(ROOT / "experiments" / "bench" / "main_job.json"))
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_child(args.child)))
        return 0
    import jaxhex

    sections = args.only.split(",") if args.only else list(SECTIONS)
    results: dict = {}
    tmp = ROOT / "out" / "bench_main_job"
    tmp.mkdir(parents=True, exist_ok=True)
    for name in sections:
        before = _load()
        print(f"[main_job] {name} …", file=sys.stderr, flush=True)
        if name == "demo":
            r = {"now": _demo(ROOT, tmp)}
            if args.baseline:
                r["baseline"] = _demo(Path(args.baseline), tmp)
                r["ratio"] = r["baseline"]["wall_s"] / r["now"]["wall_s"]
        else:
            res = subprocess.run(
                [sys.executable, "-m", "experiments.bench.main_job", "--child", name],
                cwd=ROOT,
                capture_output=True,
                text=True,
            )
            if res.returncode != 0:
                r = {"error": res.stderr[-2000:]}
            else:
                r = json.loads(res.stdout.strip().splitlines()[-1])
        r["load_before"], r["load_after"] = before, _load()
        results[name] = r
        print(json.dumps({name: r}, indent=1), file=sys.stderr, flush=True)
        jaxhex.write_json(args.out, results)  # after every section: a partial run is kept
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
