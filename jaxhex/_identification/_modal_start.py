"""A start from the measured modes: pair the model's modes with those `modal_identify`
finds in the record (frequency and MAC at the sensors), then fit the free physical
parameters to the measured frequencies (and the dampings the record resolves).

The modal problem is small and smooth in log-parameters: its residuals are
`ln f_model − ln f_measured` of several paired modes, not the phase of a time history,
so it has one basin where the time-domain cost has many, and several modes separate
parameters (rod and hinge stiffness in series) that one dominant frequency cannot.
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np

from .._base._errors import InputError
from .._physics._observation import predict_channels
from .._physics._parameters import PARAMETERS
from .._solution._modal import modes as model_modes
from ._modal_id import mac, modal_identify

#: Pairing: least MAC of a pair (1); largest log-frequency misfit of a pair after the
#: common frequency ratio is taken out (1, ≈ ±25 %); weight of the log-frequency misfit
#: against 1 − MAC in the pairing cost (1).
PAIR_MAC, PAIR_LOG_FREQUENCY, PAIR_WEIGHT = 0.8, 0.25, 1.0
#: The fit: floor of a measured frequency's relative σ (1); floor of a damping's
#: relative σ and the largest relative scatter for a damping to count as resolved (1);
#: σ of the weak log-prior that keeps unresolved directions at the start (1, log units).
SIGMA_F, SIGMA_Z, RESOLVED_Z, PRIOR_LOG = 2e-3, 0.05, 0.2, 2.0
#: Damping-like parameters (besides the modal damping `xi`, `xi_1`, …).
_DAMPING = ("xi", "h_h", "b_r")


def sensor_matrix(record) -> tuple[np.ndarray, list[int]]:
    """`(S, used)`: the readings of the record's pose and sensor channels `used` (indices)
    are `S @ (x, y, z, ψ, θ, φ)` to first order about the nominal pose (m per m or rad);
    rod channels are left out."""
    rods = {s.name for s in record.rod_sensors}
    used = [i for i, c in enumerate(record.channels) if c not in rods]
    names = tuple(record.channels[i] for i in used)
    sensors = tuple(s for s in record.sensors if s.name in names)

    obs = SimpleNamespace(channels=names, sensors=sensors, rod_sensors=())
    jac = jax.jacfwd(lambda x: predict_channels(x, obs))(jnp.zeros(6))
    return np.asarray(jac), used


def _model_at_sensors(model, s_matrix, f_max):
    """The model's modes below `f_max` (Hz): `(f, ζ, shapes at the channels)`."""
    md = model_modes(model)
    f = np.asarray(md.frequency)
    keep = f < f_max
    shapes = s_matrix @ np.asarray(md.platform_shape)[:, keep]
    return f[keep], np.asarray(md.damping_ratio)[keep], shapes


def pair_modes(f_meas, shape_meas, f_model, shape_model, *, ratio=None):
    """Pairs `(i, j, MAC)` of measured mode `i` with model mode `j` (one-to-one), chosen
    by the assignment that minimises `Σ (1 − MAC) + PAIR_WEIGHT |ln(f_j / (r f_i))|`,
    where `r` is the common ratio model/measured (searched over 1/4…4 unless given);
    a pair needs MAC ≥ `PAIR_MAC` and `|ln(f_j / (r f_i))| ≤ PAIR_LOG_FREQUENCY`. A swap
    of two close modes is followed by their shapes. Returns `(pairs, r)`."""
    from scipy.optimize import linear_sum_assignment

    f_meas, f_model = np.asarray(f_meas, float), np.asarray(f_model, float)
    if not len(f_meas) or not len(f_model):
        return [], 1.0
    m = mac(shape_meas, shape_model)
    log_gap = np.log(f_model[None, :] / f_meas[:, None])
    ratios = [float(ratio)] if ratio is not None else np.geomspace(0.25, 4.0, 161)
    best = (math.inf, [], 1.0)
    for r in ratios:
        gap = np.abs(log_gap - math.log(r))
        cost = (1 - m) + PAIR_WEIGHT * gap
        ok = (m >= PAIR_MAC) & (gap <= PAIR_LOG_FREQUENCY)
        rows, cols = linear_sum_assignment(np.where(ok, cost, 10.0))
        pairs = [(int(i), int(j), float(m[i, j])) for i, j in zip(rows, cols) if ok[i, j]]
        # More pairs first; then the lower cost of those paired.
        total = sum(cost[i, j] for i, j, _ in pairs) - 10.0 * len(pairs)
        if total < best[0]:
            best = (total, pairs, float(r))
    return best[1], best[2]


def _fit_rows(free):
    return [
        j
        for j, p in enumerate(free)
        if not p.is_nuisance
        and (PARAMETERS[p.name].stiffness_like or p.name in _DAMPING or p.name.startswith("xi"))
    ]


def modal_fit(model, free, values, measured, s_matrix, *, iterations: int = 3):
    """Fit the stiffness- and damping-like free parameters to `measured` modes.

    Alternates pairing (`pair_modes` at the current parameters) and a least-squares fit
    in the unconstrained coordinates of the free parameters (log for positive ones):
    residuals `(ln f_j − ln f_i)/σ_i` with `σ_i = max(scatter_i / f_i, SIGMA_F)`, and,
    when a damping parameter is free, `(ζ_j − ζ_i)/max(scatter, SIGMA_Z ζ_i)` of the
    modes whose damping is resolved (relative scatter below `RESOLVED_Z`), plus a weak
    prior `(z − z_start)/PRIOR_LOG`. Returns `(values, info)`; `info["pairs"]` lists
    the final pairs, `info["reason"]` why the start is not used (None when it is)."""
    from scipy.optimize import least_squares

    rows = _fit_rows(free)
    f_max = float(measured.nyquist)
    fm, zm = np.asarray(measured.frequency), np.asarray(measured.damping_ratio)
    sig_f = np.maximum(np.asarray(measured.frequency_std) / fm, SIGMA_F)
    zsd = np.asarray(measured.damping_std)
    resolved = zsd < RESOLVED_Z * zm
    sig_z = np.maximum(zsd, SIGMA_Z * zm)
    damping_free = any(free[j].name in _DAMPING or free[j].name.startswith("xi") for j in rows)
    refs = np.array([values[j] if free[j].transform == "log" else 1.0 for j in rows])
    z0 = np.array([free[j].to_unconstrained(values[j], r) for j, r in zip(rows, refs)])
    values = list(values)

    def model_at(z):
        m = model
        for k, j in enumerate(rows):
            m = free[j].apply(m, jnp.asarray(float(free[j].to_physical(np.float64(z[k]), refs[k]))))
        return m

    info = {"pairs": [], "reason": None, "ratio": 1.0, "rows": [free[j].label for j in rows]}
    z, ratio = z0.copy(), None
    for _ in range(iterations):
        f_mod, _, sh_mod = _model_at_sensors(model_at(z), s_matrix, 1.5 * f_max)
        pairs, r = pair_modes(fm, measured.shape, f_mod, sh_mod, ratio=ratio)
        info["ratio"] = r
        n_res = len(pairs) + (int(sum(resolved[i] for i, _, _ in pairs)) if damping_free else 0)
        if len(pairs) < 2 or n_res < len(rows):
            info["reason"] = (
                f"{len(pairs)} measured mode(s) pair with the model's (MAC ≥ {PAIR_MAC:g}), "
                f"{n_res} residual(s) for {len(rows)} parameter(s)"
            )
            return values, info
        ref_shapes = sh_mod[:, [j for _, j, _ in pairs]]
        ref_f = f_mod[[j for _, j, _ in pairs]]
        idx = np.array([i for i, _, _ in pairs])

        def residuals(zz, ref_shapes=ref_shapes, ref_f=ref_f, idx=idx):
            f_j, z_j, sh_j = _model_at_sensors(model_at(zz), s_matrix, 1.5 * f_max)
            # Follow each paired model mode by its shape (a swap of close modes).
            score = mac(ref_shapes, sh_j) - np.abs(np.log(f_j[None, :] / ref_f[:, None]))
            pick = np.argmax(score, axis=1)
            out = [(np.log(f_j[pick]) - np.log(fm[idx])) / sig_f[idx]]
            if damping_free:
                use = resolved[idx]
                out.append((z_j[pick][use] - zm[idx][use]) / sig_z[idx][use])
            out.append((zz - z0) / PRIOR_LOG)
            return np.concatenate(out)

        fit = least_squares(residuals, z, method="trf", x_scale=1.0, diff_step=1e-6)
        if not np.all(np.isfinite(fit.x)):
            info["reason"] = "the modal fit did not end at finite parameters"
            return values, info
        z, ratio = fit.x, 1.0  # at the fitted parameters the frequencies agree
        info["cost"] = float(fit.cost)
    f_mod, z_mod, sh_mod = _model_at_sensors(model_at(z), s_matrix, 1.5 * f_max)
    pairs, _ = pair_modes(fm, measured.shape, f_mod, sh_mod, ratio=1.0)
    info["pairs"] = [
        {
            "measured": fm[i],
            "model": f_mod[j],
            "mac": mc,
            "zeta_measured": zm[i],
            "zeta_model": z_mod[j],
        }  # fmt: skip
        for i, j, mc in pairs
    ]
    for k, j in enumerate(rows):
        values[j] = float(free[j].to_physical(np.float64(z[k]), refs[k]))
    return values, info


def modal_start(model, free, values, record, stream=None):
    """The start from the record's measured modes (`modal_identify`, then `modal_fit`).

    Returns `(values, info)`: the new start and `info` with `used` (bool), `reason`
    (why not, or which modes it used), `pairs`. On a record without a free decay, or
    with fewer pairs than parameters, `values` are returned unchanged."""
    info = {"used": False, "pairs": []}
    try:
        measured = modal_identify(record)
    except InputError as e:
        info["reason"] = f"no measured modes ({e})"
        return list(values), info
    s_matrix, used = sensor_matrix(record)
    if len(used) != len(record.channels):
        keep = [measured.channels.index(record.channels[i]) for i in used]
        measured = _subset(measured, keep)
    new, fit = modal_fit(model, free, values, measured, s_matrix)
    info.update(fit)
    info["measured"] = len(measured.frequency)
    if fit["reason"] is None:
        info["used"] = True
        listed = ", ".join(f"{p['measured']:.4g}" for p in fit["pairs"])
        info["reason"] = (
            f"{len(fit['pairs'])} of {len(measured.frequency)} measured modes paired ({listed} Hz)"
        )
    return new, info


def _subset(measured, rows):
    shape = measured.shape[rows]
    shape = shape / np.maximum(np.linalg.norm(shape, axis=0, keepdims=True), 1e-300)
    return dataclasses.replace(
        measured, shape=shape, channels=tuple(measured.channels[i] for i in rows)
    )


def first_stage(strategy, model, free, values, record, progress, stream):
    """The modal start as the first stage of `identify` (strategy `"modal"`, linear rod
    laws), printed to `stream` when `progress`: `(values, info)`, `info` as
    `modal_start`'s plus `fallback` — `"spectrum"` when the modal start is not used and
    the spectrum start follows, else None."""
    from .._physics._stiffness import FuzzyStiffness

    if "modal" not in strategy:
        info = {"used": False, "reason": "not in the strategy", "pairs": []}
    elif isinstance(model.rods.stiffness, FuzzyStiffness):
        info = {"used": False, "reason": "amplitude-dependent rods", "pairs": []}
    elif not _fit_rows(free):
        info = {"used": False, "reason": "no stiffness or damping parameter is free", "pairs": []}
    else:
        new, info = modal_start(model, free, values, record)
        values = new if info["used"] else values
    info["fallback"] = "spectrum" if not info["used"] and "spectrum" in strategy else None
    if progress and "modal" in strategy:
        if info["used"]:
            got = ", ".join(f"{p.label} {v:.4g}" for p, v in zip(free, values))
            print(f"  modal start: {info['reason']} → {got}", file=stream, flush=True)
        else:
            then = "; the spectrum start follows" if info["fallback"] else ""
            print(f"  modal start: not used — {info['reason']}{then}", file=stream, flush=True)
    return list(values), info
