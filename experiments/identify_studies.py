"""Identification studies on the FE-reference record `impulse_linear` (the identification targets).

    python -m experiments.identify_studies starts   [--n 16] [--out F]
    python -m experiments.identify_studies coverage [--n 50] [--free C,c_h] [--out F]
    python -m experiments.identify_studies fit {fuzzy_5param,C_ch_xi} [--out F]

`starts`: n random starts within ±50 % of the truth for (C, c_h), solved together by
the vmapped multi-start; counts the starts that reach the global minimum (cost within
1e-6 relative of the best).

`coverage`: n fresh noise realisations of the same record — the FE reference's clean
readings (re-simulated by `experiments/make_records.py`) plus 0.2 µm noise and 0.05 µm
quantisation with seeds 1…n — identified all at once (`jaxhex.identify_ensemble`, the n
Levenberg–Marquardt solves vmapped) from the same start 30 % off; reports how often each
95 % interval covers the truth, and the scatter of the estimates against the standard
errors. The diagnostics beside it (`coverage_diagnostics`) ask whether a shortfall is
real: the Clopper–Pearson interval of the measured coverage, the χ² interval of the
scatter / standard-error ratio, the model-error bias (a fit of the noise-free FE
readings from the same start), and a scaled interval whose factor is fitted on one half
of the realisations and measured on the other.

`fit`: one of the single-record fits (`FITS`) from a start 30–50 % off every
parameter's truth (the offsets are in `FITS`): the five-parameter fuzzy fit on
`decay_fuzzy` and the (C, c_h, ξ) fit on `impulse_linear`, with the default strategy
(whose spectrum stage first moves the stiffness starts towards the record's
frequencies: the report's `start` is the start after it, `start_given` the one given),
and `fuzzy_5param_window`, the fuzzy fit without the spectrum stage.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import jaxhex
from experiments import make_records
from jaxhex import identify, parse_free, truth_value

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "data" / "records" / "impulse_linear.csv"
FREE = "C,c_h"
RESULTS = Path(__file__).resolve().parent / "results"
# record, free parameters, and the start as a factor on each truth (±30…50 %)
FITS = {
    "fuzzy_5param": (
        "decay_fuzzy",
        "C_m,C_a,A_1,A_2,c_h",
        {"C_m": 1.4, "C_a": 0.6, "A_1": 1.3, "A_2": 0.7, "c_h": 1.5},
    ),
    "C_ch_xi": ("impulse_linear", "C,c_h,xi", {"C": 1.4, "c_h": 0.6, "xi": 1.5}),
}
# The default strategy's spectrum stage moves a stiffness start towards the record's
# frequencies before the fit; this variant skips it, so every parameter starts off.
FITS["fuzzy_5param_window"] = FITS["fuzzy_5param"]
STRATEGIES = {"fuzzy_5param_window": ("window",)}


def _generator():
    return make_records


def starts_study(n: int) -> dict:
    record = jaxhex.load_record(RECORD)
    free = parse_free(FREE)
    truth = {p.label: truth_value(record.truth, p.label) for p in free}
    t0 = time.perf_counter()
    res = identify(
        [record],
        free,
        model=jaxhex.record_model(record),
        start=truth,
        starts=n,
        start_spread=0.5,
        seed=1,
        strategy=("window",),
        progress=True,
    )
    out = {
        "starts": res.starts,
        "starts_converged": res.starts_converged,
        "starts_at_global_minimum": res.starts_at_best,
        "estimate": dict(zip(res.labels, res.estimate.tolist())),
        "truth": truth,
        "wall_time_s": time.perf_counter() - t0,
    }
    print(
        f"{res.starts_at_best}/{res.starts} starts reached the global minimum "
        f"({res.starts_converged} converged), {out['wall_time_s']:.0f} s"
    )
    return out


def clean_readings(gen=None):
    """The FE reference's noise-free readings of `impulse_linear` (re-simulated)."""
    gen = gen or _generator()
    record = jaxhex.load_record(RECORD)
    c = truth_value(record.truth, "C")
    spec = next(s for s in gen.record_specs(np.full(6, c)) if s.name == "impulse_linear")
    return gen.run_record(spec, gen.load_robot(), gen.N_ELEMENTS, gen.SUBSTEPS)["clean"]


def realisations(n: int, clean=None, gen=None, first_seed: int = 1):
    """`n` noise realisations of `impulse_linear`: its clean readings plus 0.2 µm noise
    and 0.05 µm quantisation, seeds `[20261214, first_seed…]`."""
    gen = gen or _generator()
    clean = clean_readings(gen) if clean is None else clean
    record = jaxhex.load_record(RECORD)
    sensors = gen.sensor_tables()
    out = []
    for seed in range(first_seed, first_seed + n):
        values = gen.measure(clean, sensors, np.random.default_rng([20261214, seed]))
        out.append(eqx.tree_at(lambda r: r.values, record, jnp.asarray(values)))
    return out


def coverage_study(n: int, free_spec: str = FREE, records=None) -> dict:
    """Identify `free_spec` on `n` noise realisations at once (vmapped) from the same
    start 30 % off the truth; count how often each 95 % interval covers the truth."""
    records = realisations(n) if records is None else records
    free = parse_free(free_spec)
    truth = {p.label: truth_value(records[0].truth, p.label) for p in free}
    start = {lab: (1.3 if k % 2 == 0 else 0.7) * v for k, (lab, v) in enumerate(truth.items())}
    t0 = time.perf_counter()
    model = jaxhex.record_model(records[0])
    res = jaxhex.identify_ensemble(records, free, model=model, start=start)
    rows = []
    for i in range(len(records)):
        row = {"seed": i + 1, "converged": bool(res.converged[i])}
        for j, lab in enumerate(res.labels):
            lo, hi = res.interval[i, j]
            row[lab] = {
                "estimate": float(res.estimate[i, j]),
                "standard_error": float(res.standard_error[i, j]),
                "lo": float(lo),
                "hi": float(hi),
                "covered": bool(lo <= truth[lab] <= hi),
            }
        rows.append(row)
    summary = {}
    for lab in truth:
        err = np.array([(r[lab]["estimate"] - truth[lab]) / truth[lab] for r in rows])
        se = np.array([r[lab]["standard_error"] / truth[lab] for r in rows])
        summary[lab] = {
            "coverage": float(np.mean([r[lab]["covered"] for r in rows])),
            "mean_relative_error": float(err.mean()),
            "std_relative_error": float(err.std(ddof=1)) if len(err) > 1 else 0.0,
            "mean_relative_standard_error": float(se.mean()),
        }
        s = summary[lab]
        print(
            f"{lab}: 95 % interval covers the truth in {100 * s['coverage']:.0f} % of {n}; "
            f"error {100 * s['mean_relative_error']:+.3f} ± {100 * s['std_relative_error']:.3f} %"
            f" (scatter) vs standard error {100 * s['mean_relative_standard_error']:.3f} %"
        )
    return {
        "n": n,
        "free": free_spec,
        "truth": truth,
        "start": start,
        "summary": summary,
        "rows": rows,
        "wall_time_s": time.perf_counter() - t0,
    }


def fit_study(name: str) -> dict:
    """The fit `FITS[name]` from its start off the truth; the report (`to_dict(truth)`)
    with the start factors and the wall time."""
    record_name, free_spec, factors = FITS[name]
    record = jaxhex.load_record(ROOT / "data" / "records" / f"{record_name}.csv")
    free = parse_free(free_spec)
    start = {p.label: factors[p.label] * truth_value(record.truth, p.label) for p in free}
    t0 = time.perf_counter()
    labels = tuple(p.label for p in free)  # fit every one, determined or not
    model = jaxhex.record_model(record)
    kwargs = {"strategy": STRATEGIES[name]} if name in STRATEGIES else {}
    res = identify([record], free, model=model, start=start, insist=labels, **kwargs)
    out = res.to_dict(record.truth)
    out["start_given"] = start  # `parameters.*.start`: after the strategy's start stages
    out["record"] = f"data/records/{record_name}.csv"
    out["start_factors"] = factors
    out["wall_time_s"] = time.perf_counter() - t0
    for lab, e in out["parameters"].items():
        print(
            f"{lab}: start {e['start']:.4g} ({factors[lab]:.2f} × truth), estimate "
            f"{e['estimate']:.6g}, error {100 * e['relative_error']:+.3f} %, "
            f"{e.get('error_in_se') or 0.0:+.2f} SE"
        )
    return out


def _clopper_pearson(k: int, n: int, level: float = 0.95) -> list[float]:
    from scipy.stats import beta

    a = (1.0 - level) / 2.0
    lo = 0.0 if k == 0 else float(beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1.0 - a, k + 1, n - k))
    return [lo, hi]


def _scaled_coverage(err, se, z: float = 1.959964) -> dict:
    """A scaled interval `± z k SE`, `k` = scatter / mean SE fitted on one half of the
    realisations and measured on the other (both ways)."""
    n = err.size
    halves = (np.arange(n) < n // 2, np.arange(n) >= n // 2)
    covered, factors = [], []
    for fit, test in (halves, halves[::-1]):
        k = float(np.sqrt(np.mean((err[fit] / se[fit]) ** 2)))
        factors.append(k)
        covered.extend((np.abs(err[test]) <= z * k * se[test]).tolist())
    return {"factors": factors, "coverage": float(np.mean(covered)), "n_tested": n}


def coverage_diagnostics(result: dict, bias: dict | None = None) -> dict:
    """Is a coverage below 95 % real? (module docstring) — per parameter."""
    from scipy.stats import binom, chi2

    rows, n = result["rows"], result["n"]
    out = {}
    for lab, t in result["truth"].items():
        err = np.array([r[lab]["estimate"] - t for r in rows])
        se = np.array([r[lab]["standard_error"] for r in rows])
        k = int(sum(r[lab]["covered"] for r in rows))
        ratio = float(np.std(err, ddof=1) / np.mean(se))
        lo, hi = chi2.ppf([0.975, 0.025], n - 1)
        out[lab] = {
            "covered": k,
            "coverage_clopper_pearson_95": _clopper_pearson(k, n),
            "p_value_at_most_k_if_95": float(binom.cdf(k, n, 0.95)),
            "scatter_over_se": ratio,
            "scatter_over_se_95": [
                ratio * float(np.sqrt((n - 1) / lo)),
                ratio * float(np.sqrt((n - 1) / hi)),
            ],
            "rms_error_over_se": float(np.sqrt(np.mean((err / se) ** 2))),
            "scaled_interval": _scaled_coverage(err, se),
        }
        if bias is not None:
            b = bias[lab]
            out[lab]["noise_free_error_relative"] = b["relative_error"]
            out[lab]["noise_free_error_in_se"] = b["error_in_se"]
    return out


def noise_free_bias(free_spec: str = FREE, clean=None, gen=None) -> dict:
    """Fit the FE reference's noise-free readings from the coverage start: the error left
    is the model error's (FE rods vs jaxhex's modes), in relative terms and in SE."""
    record = jaxhex.load_record(RECORD)
    clean = clean_readings(gen) if clean is None else clean
    record = eqx.tree_at(lambda r: r.values, record, jnp.asarray(clean))
    free = parse_free(free_spec)
    truth = {p.label: truth_value(record.truth, p.label) for p in free}
    start = {lab: (1.3 if k % 2 == 0 else 0.7) * v for k, (lab, v) in enumerate(truth.items())}
    res = identify([record], free, model=jaxhex.record_model(record), start=start)
    d = res.to_dict(record.truth)["parameters"]
    return {
        lab: {"relative_error": d[lab]["relative_error"], "error_in_se": d[lab]["error_in_se"]}
        for lab in truth
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("study", choices=("starts", "coverage", "fit"))
    parser.add_argument("fit", nargs="?", choices=tuple(FITS), help="which fit (fit)")
    parser.add_argument("--n", type=int, default=None)
    parser.add_argument("--free", default=FREE, help="free parameters (coverage)")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    n = args.n or (16 if args.study == "starts" else 50)
    if args.study == "fit":
        if args.fit is None:
            parser.error("fit: name the fit (" + ", ".join(FITS) + ")")
        result = fit_study(args.fit)
        default = RESULTS / f"identify_{args.fit}.json"
    elif args.study == "starts":
        result, default = starts_study(n), Path("out/starts.json")
    else:
        t0 = time.perf_counter()
        clean = clean_readings()
        result = coverage_study(n, args.free, realisations(n, clean))
        bias = noise_free_bias(args.free, clean)
        result["diagnostics"] = coverage_diagnostics(result, bias)
        result["wall_time_s_with_diagnostics"] = time.perf_counter() - t0
        if n > 50:  # keep the committed file small: the per-realisation rows up to 50
            result["rows"] = result["rows"][:50]
            result["rows_kept"] = 50
        default = RESULTS / f"coverage_impulse_linear_{n}.json"
    out = Path(args.out) if args.out else default
    out.parent.mkdir(parents=True, exist_ok=True)
    from jaxhex import write_json

    write_json(out, result)  # strict JSON: a non-finite number is null
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
