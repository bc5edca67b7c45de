"""Modal identification of a record's measured channels, with no model and no start.

The Eigensystem Realization Algorithm (J.-N. Juang and R. S. Pappa, "An eigensystem
realization algorithm for modal parameter identification and model reduction", Journal
of Guidance, Control, and Dynamics 8(5), 1985) on the free decay that follows the
record's excitation: the samples `y_k` (one column per channel) after the last instant
the inputs change are the Markov parameters of a single-input realisation, so with the
block Hankel matrices `H_0 = [y_{i+j}]`, `H_1 = [y_{i+j+1}]` (`p` block rows, `q`
columns) and the truncated SVD `H_0 ≈ U_n Σ_n V_nᵀ` of order `n`,

    A = Σ_n^{-1/2} U_nᵀ H_1 V_n Σ_n^{-1/2},    C = (U_n Σ_n^{1/2})[first block row],

the poles are `λ = ln(μ)/Δt` for the eigenvalues `μ` of `A`, and the mode shapes at the
channels `C ψ` for its eigenvectors `ψ`. The order is not known, so it is scanned and the
poles that persist from one order to the next (the stabilization diagram) are the modes.

Records whose excitation lasts to the end (a harmonic drive, a sampled drive column that
never stops) have no free decay: their Markov parameters come from the inputs and
outputs by OKID (`_okid.py`) and go to the same ERA. A drive pulse shorter than the
sampling step is not seen in the sampled inputs, so records with a free decay use ERA on
it.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from .._base._compile import jit
from .._base._errors import InputError
from ._okid import observer_markov

#: Default stable-pole tolerances between consecutive model orders: relative frequency
#: change (1), relative damping-ratio change (1), least MAC (1).
FREQUENCY_TOL, DAMPING_TOL, MAC_TOL = 0.01, 0.05, 0.98


@dataclasses.dataclass(frozen=True, eq=False)
class MeasuredModes:
    """Modes identified from a record's free decay (`modal_identify`), sorted by `f_n`.

    **Modes** (`r` modes, `k` channels): `frequency` — undamped natural frequency
    `|λ|/2π` (Hz), `(r,)`; `damping_ratio` — `ζ = −Re λ/|λ|` (1), `(r,)`;
    `frequency_std`, `damping_std` — their scatter (sample standard deviation) over the
    model orders where the mode is stable (Hz, 1): a measure of how well the record
    resolves the mode, not a confidence interval; `shape` — complex mode shapes at the
    channels (channel units, unit norm, largest entry real positive), `(k, r)`;
    `count` — the number of model orders where the mode is stable, `(r,)`; `share` —
    the mode's share of the free decay's energy (sum of squares of the channels, each
    scaled to unit RMS; median over its orders; 1), `(r,)`. Modes above the Nyquist
    frequency appear aliased (at `2 f_Nyquist − f`, …), as in any sampled record.

    **Stabilization diagram** (`P` poles over all orders): `orders` — the model orders
    scanned (state dimension), `(o,)`; `pole_order`, `pole_frequency` (Hz),
    `pole_damping` (1), `pole_stable` (bool) — every oscillatory pole with `ζ` in
    `[0, max_damping]` below the Nyquist frequency, `(P,)`.

    **Settings:** `channels`; `dt` (s); `t_start` — the time of the first sample used
    (s): the free decay after the excitation; `n_samples` used; `block_rows` `p`;
    `tolerances` — `frequency` and `damping` (relative changes) and `mac` (least MAC)
    between consecutive orders, `min_count`, `min_share`; `singular_values` of `H_0` (channel units
    scaled to unit RMS); `nyquist` (Hz); `method` (`"ERA"` on the free decay, or
    `"OKID"`, the input–output realisation); `source` — the record.
    """

    frequency: np.ndarray
    damping_ratio: np.ndarray
    frequency_std: np.ndarray
    damping_std: np.ndarray
    shape: np.ndarray
    count: np.ndarray
    share: np.ndarray
    orders: np.ndarray
    pole_order: np.ndarray
    pole_frequency: np.ndarray
    pole_damping: np.ndarray
    pole_stable: np.ndarray
    channels: tuple[str, ...]
    dt: float
    t_start: float
    n_samples: int
    block_rows: int
    tolerances: dict
    singular_values: np.ndarray
    nyquist: float
    method: str = "ERA"
    source: str = ""

    def summary(self) -> str:
        """A table of the modes: `f_n` (Hz) ± its scatter, `ζ` (%) ± its scatter, the
        number of orders where stable, and the channel with the largest amplitude."""
        rows = [
            f"{'mode':>4} {'f_n (Hz)':>10} {'± (Hz)':>8} {'zeta (%)':>9} {'± (%)':>7} "
            f"{'stable':>6}  largest"
        ]
        for j in range(len(self.frequency)):
            big = self.channels[int(np.argmax(np.abs(self.shape[:, j])))]
            rows.append(
                f"{j + 1:>4} {self.frequency[j]:>10.3f} {self.frequency_std[j]:>8.3f} "
                f"{100 * self.damping_ratio[j]:>9.3f} {100 * self.damping_std[j]:>7.3f} "
                f"{int(self.count[j]):>6}  {big}"
            )
        if not len(self.frequency):
            rows.append("   (no stable mode)")
        return "\n".join(rows)

    def to_dict(self) -> dict:
        """Plain data for JSON (`jaxhex.write_json`): shapes as real and imaginary parts."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        shape = out.pop("shape")
        out["shape_real"], out["shape_imag"] = shape.real, shape.imag
        out["units"] = {
            "frequency": "Hz",
            "damping_ratio": "1",
            "dt": "s",
            "t_start": "s",
            "nyquist": "Hz",
            "shape": "channel units, unit norm",
        }
        return out


@jit
def _inputs_at(excitation, ts):
    return jax.vmap(lambda t: excitation.drive(t) + excitation.base(t))(ts)


def free_decay_start(record, refine: int = 16) -> float:
    """The time (s) after which the record's inputs (drive length changes and base
    motion) no longer change: the last instant, on a grid `refine` times finer than the
    sampling (and at the excitation's breakpoints), where they differ from their final
    value by more than 1e-9 of their peak; `-inf` for a record without inputs."""
    ts = np.asarray(record.ts)
    grid = np.linspace(ts[0], ts[-1], refine * (len(ts) - 1) + 1)
    kinks = np.asarray(record.excitation.breakpoints(), dtype=float).ravel()
    kinks = kinks[np.isfinite(kinks) & (kinks >= ts[0]) & (kinks <= ts[-1])]
    grid = np.union1d(grid, kinks)
    u = np.asarray(_inputs_at(record.excitation, grid))
    peak = float(np.max(np.abs(u))) if u.size else 0.0
    if peak == 0.0:
        return -math.inf
    moving = np.flatnonzero(np.any(np.abs(u - u[-1]) > 1e-9 * peak, axis=1))
    return float(grid[moving[-1] + 1]) if moving.size and moving[-1] + 1 < len(grid) else math.inf


def _hankel(y: np.ndarray, rows: int, cols: int, shift: int) -> np.ndarray:
    """Block Hankel matrix `[Y_{i+j+shift}]` of Markov parameters `y` `(N, m, r)`."""
    idx = np.add.outer(np.arange(rows), np.arange(cols)) + shift
    m, r = y.shape[1:]
    return np.transpose(y[idx], (0, 2, 1, 3)).reshape(rows * m, cols * r)


def _realise(u, s, v0, g, m, order, dt):
    """Poles `λ` (1/s), channel shapes (unit RMS channels) and each pole's share of the
    response's energy, of the order-`order` ERA realisation, from the SVD `u, s` of
    `H_0`, the first `r` rows `v0` of `V` (`r` inputs) and `G = Uᵀ H_1 V` (leading
    block)."""
    root = np.sqrt(s[:order])
    a = g[:order, :order] / root[:, None] / root[None, :]
    c = u[:m, :order] * root[None, :]
    mu, psi = np.linalg.eig(a)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.log(mu.astype(complex)) / dt
        # The input matrix B = Σ^{1/2} V_nᵀ[:, :r] in modal coordinates; mode j then
        # contributes Σ_k |C ψ_j b_j μ_j^k|² = |C ψ_j b_j|² / (1 − |μ_j|²) to Σ_k |Y_k|².
        b = np.linalg.solve(psi, root[:, None] * v0[:order])
        shapes = c @ psi
        energy = np.sum(np.abs(shapes) ** 2, axis=0) * np.sum(np.abs(b) ** 2, axis=1)
        energy = energy / np.maximum(1 - np.abs(mu) ** 2, 1e-300)
    return lam, shapes, energy / np.sum(energy[np.isfinite(energy)])


def _mac(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Modal assurance criterion `|aᴴ b|² / (aᴴa bᴴb)` between the columns of `a` and `b`."""
    num = np.abs(a.conj().T @ b) ** 2
    den = np.real(np.sum(a.conj() * a, axis=0))[:, None] * np.real(np.sum(b.conj() * b, axis=0))
    return num / np.maximum(den, 1e-300)


def mac(a, b) -> np.ndarray:
    """MAC matrix between the (complex) mode shapes in the columns of `a` and `b` (1)."""
    return _mac(np.atleast_2d(np.asarray(a).T).T, np.atleast_2d(np.asarray(b).T).T)


def _normalised(phi: np.ndarray) -> np.ndarray:
    peak = np.max(np.abs(phi), axis=0, keepdims=True)  # first: a norm of ~1e300 overflows
    phi = phi / np.where(peak > 0, peak, 1.0)
    phi = phi / np.maximum(np.linalg.norm(phi, axis=0, keepdims=True), 1e-300)
    pivot = phi[np.argmax(np.abs(phi), axis=0), np.arange(phi.shape[1])]
    return phi * (np.abs(pivot) / np.where(pivot == 0, 1, pivot))[None, :]


def _poles_by_order(y, rows, orders, dt, max_damping, f_max):
    """Per order: `(f, ζ, shapes, share)` of the oscillatory poles in range, from the
    Markov parameters `y` `(N, m, r)`, and the SVD's singular values."""
    m, r = y.shape[1:]
    cols = y.shape[0] - rows
    h0, h1 = _hankel(y, rows, cols, 0), _hankel(y, rows, cols, 1)
    u, s, vt = np.linalg.svd(h0, full_matrices=False)
    rank = int(np.sum(s > s[0] * 1e-13))
    top = min(max(orders), len(s))
    g = u[:, :top].T @ (h1 @ vt[:top].T)
    found = []
    for n in orders:
        # Above the numerical rank (a noise-free record) the order-`rank` realisation
        # is the exact one: every higher order repeats it.
        lam, shapes, share = _realise(u, s, vt[:, :r], g, m, min(n, rank, top), dt)
        w = np.abs(lam)
        with np.errstate(invalid="ignore", divide="ignore"):
            zeta = -lam.real / w
        keep = (
            np.isfinite(lam)
            & (lam.imag > 0)
            & (zeta >= 0)
            & (zeta <= max_damping)
            & (w / (2 * np.pi) < f_max)
        )
        order = np.argsort(w[keep])
        found.append(
            (
                w[keep][order] / (2 * np.pi),
                zeta[keep][order],
                _normalised(shapes[:, keep][:, order]),
                2 * share[keep][order],  # with its conjugate
            )
        )
    return found, s


def _stable(found, tol_f, tol_z, tol_mac):
    """Which poles of each order have a pole of the previous order within the tolerances."""
    flags = [np.zeros(len(found[0][0]), bool)]
    for (f0, z0, p0, _), (f1, z1, p1, _) in zip(found[:-1], found[1:]):
        if not len(f0) or not len(f1):
            flags.append(np.zeros(len(f1), bool))
            continue
        df = np.abs(f1[:, None] - f0[None, :]) <= tol_f * f1[:, None]
        dz = np.abs(z1[:, None] - z0[None, :]) <= tol_z * np.maximum(z1[:, None], 1e-12)
        ok = df & dz & (_mac(p1, p0) >= tol_mac)
        flags.append(ok.any(axis=1))
    return flags


def _clusters(found, flags, tol_f, tol_mac, min_count):
    """Stable poles gathered into modes: a pole joins the mode whose first member (the
    highest order's) is within `2 tol_f` in frequency and `tol_mac` in MAC, at most one
    pole per order; modes with fewer than `min_count` poles are dropped."""
    modes = []  # [reference f, reference shape, members [(f, ζ, shape, order index)]]
    for i in range(len(found) - 1, -1, -1):
        f, z, p, e = found[i]
        for j in np.flatnonzero(flags[i]):
            home = None
            for mode in modes:
                close = abs(f[j] - mode[0]) <= 2 * tol_f * mode[0]
                if close and mode[3] != i and _mac(p[:, j : j + 1], mode[1])[0, 0] >= tol_mac:
                    home = mode
                    break
            if home is None:
                modes.append([f[j], p[:, j : j + 1], [], -1])
                home = modes[-1]
            home[2].append((f[j], z[j], p[:, j], e[j]))
            home[3] = i
    return [m[2] for m in modes if len(m[2]) >= min_count]


def _unit_rms(a: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    # each channel over its largest value first: data near the float range would
    # overflow in the square
    peak = np.max(np.abs(a), axis=0)
    unit = a / np.where(peak > 0, peak, 1.0)
    scale = peak * np.sqrt(np.mean((unit - unit.mean(axis=0)) ** 2, axis=0))
    if not np.all((scale > 0) & np.isfinite(scale)):
        raise InputError(what)
    return a / scale, scale


def _markov_parameters(record, y, start, method, max_order):
    """`(Y (N, m, r), first sample, channel scale, method)`: ERA's Markov parameters —
    the free decay's samples (`r = 1`) or, for `"OKID"`, those of the inputs that move."""
    ts = np.asarray(record.ts)
    t0 = free_decay_start(record) if start is None else float(start)
    first = int(np.searchsorted(ts, t0)) if math.isfinite(t0) else (0 if t0 < 0 else len(ts))
    free = len(ts) - first
    if method not in ("auto", "era", "okid"):
        raise InputError(f"modal_identify: method must be 'auto', 'era' or 'okid', got {method!r}")
    if method == "era" or (method == "auto" and free >= max(20, len(ts) // 4)):
        if free < 20:
            raise InputError(
                f"{record.path}: ERA needs a free decay of at least 20 samples after the "
                f"excitation ends (at t = {t0:.6g} s, {free} samples left); use "
                "method='okid' for a record forced to the end"
            )
        out, scale = _unit_rms(y[first:], f"{record.path}: a channel is constant")
        return out[:, :, None], first, scale, "ERA"
    u = np.asarray(_inputs_at(record.excitation, jnp.asarray(ts)))
    moving = np.flatnonzero(np.std(u, axis=0) > 1e-12 * max(float(np.max(np.abs(u))), 1e-300))
    if not moving.size:
        raise InputError(
            f"{record.path}: too short a free decay ({free} samples after t = {t0:.6g} s) "
            "and no input that moves at the samples (a pulse shorter than the sampling step "
            "is not seen by OKID); give start= the time the excitation ends"
        )
    u, _ = _unit_rms(u[:, moving], "an input is constant")
    out, scale = _unit_rms(y, f"{record.path}: a channel is constant")
    m, r = out.shape[1], u.shape[1]
    p = min(max(-(-max_order // m) + 4, 20), (len(ts) - 1) // (2 * (r + m) + 2))
    if p < 4:
        raise InputError(f"{record.path}: {len(ts)} samples are too few for OKID")
    count = min(len(ts) // 2, max(4 * p, 2 * max_order // r + max_order // m + 4))
    return observer_markov(u, out, p, count), 0, scale, "OKID"


def _channel_values(record, channels) -> tuple[tuple[str, ...], np.ndarray]:
    """The names of the channels used (default all) and their values, `(names, y)`,
    `y` of shape `(n, k)` in the record's units; `InputError` for an unknown one."""
    names = tuple(record.channels) if channels is None else tuple(channels)
    unknown = [c for c in names if c not in record.channels]
    if unknown or not names:
        raise InputError(
            f"modal_identify: unknown channel(s) {unknown}; record has {record.channels}"
        )
    return names, np.asarray(record.values)[:, [record.channels.index(c) for c in names]]


def _hankel_size(n: int, m: int, r: int, block_rows, orders) -> tuple[int, np.ndarray]:
    """The Hankel matrix's block rows and the model orders it can realise, `(rows,
    orders)`, for `n` Markov parameters of `m` outputs and `r` inputs; `InputError`
    when `block_rows` or every order is out of range."""
    # A square Hankel matrix (the damping estimates gain from the rows), at most 720 rows
    # so that a long record's SVD stays small.
    wide = max(min(n * r // (m + r), 720 // m), 2)
    rows = int(block_rows) if block_rows is not None else wide
    if not 2 <= rows <= n // 2:
        raise InputError(f"modal_identify: block_rows {rows} must be in 2…{n // 2}")
    limit = min(rows * m, (n - rows) * r) - 1
    orders = np.unique(orders[(orders >= 2) & (orders <= limit)])
    if not len(orders):
        raise InputError(f"modal_identify: no order in range 2…{limit}")
    return rows, orders


def _mode_table(groups, scale):
    """Per cluster of stable poles `(f, ζ, shape, share)`: the median frequency (Hz)
    and damping ratio, their scatter (standard deviations), the shape of the pole
    nearest the median frequency (rescaled by `scale`), the count and the median
    share: `(freq, zeta, fsd, zsd, shapes, counts, shares)`, lists."""
    freq, zeta, fsd, zsd, shapes, counts, shares = [], [], [], [], [], [], []
    for g in groups:
        f = np.array([p[0] for p in g])
        z = np.array([p[1] for p in g])
        pick = int(np.argmin(np.abs(f - np.median(f))))
        freq.append(float(np.median(f)))
        zeta.append(float(np.median(z)))
        fsd.append(float(np.std(f, ddof=1)))
        zsd.append(float(np.std(z, ddof=1)))
        shapes.append(g[pick][2] * scale)
        counts.append(len(g))
        shares.append(float(np.median([p[3] for p in g])))
    return freq, zeta, fsd, zsd, shapes, counts, shares


def modal_identify(
    record,
    *,
    orders=None,
    block_rows: int | None = None,
    start: float | None = None,
    channels=None,
    max_damping: float = 0.5,
    frequency_tol: float = FREQUENCY_TOL,
    damping_tol: float = DAMPING_TOL,
    mac_tol: float = MAC_TOL,
    min_count: int | None = None,
    min_share: float = 1e-6,
    method: str = "auto",
) -> MeasuredModes:
    """Natural frequencies, damping ratios and mode shapes at the sensors from a
    record's free decay by the Eigensystem Realization Algorithm, or from its inputs and
    outputs by OKID and ERA (module docstring).

    **Arguments:**

    - `record`: a `Record` (`load_record`, `Record.from_arrays`).
    - `orders`: model orders (state dimensions, even) to scan; default `2, 4, …, 80`
      (limited by the Hankel matrix's size).
    - `block_rows`: block rows `p` of the Hankel matrix; default about a
      `1/(k + 1)` share of the free-decay samples (`k` channels), so that it is square,
      at most `720/k`.
    - `start`: the time (s) of the first sample used; default the end of the
      excitation (`free_decay_start`).
    - `channels`: names of the channels to use (default all).
    - `max_damping`: poles with `ζ` above it are not modes (1).
    - `frequency_tol`, `damping_tol`: a pole is stable when the previous order has one
      whose frequency differs by at most `frequency_tol·f` and damping ratio by at most
      `damping_tol·ζ` (relative, 1; defaults 1 % and 5 %), with `mac_tol` (default 0.98)
      the least MAC of their shapes at the channels.
    - `min_count`: a mode is reported when it is stable at this many orders (default a
      quarter of the orders scanned, at least 3) and carries at least `min_share` of
      the free decay's energy (1; default 1e-6: in a noise-free record, the poles that
      fit the rounding errors carry about 1e-10).
    - `method`: `"era"` — ERA on the free decay (at least 20 samples); `"okid"` — the
      whole record's Markov parameters from its inputs (the drive length changes and
      base motion at the samples) and outputs by OKID, then ERA; `"auto"` (default):
      ERA when the free decay is at least a quarter of the record (and 20 samples),
      else OKID.

    **Returns:** a `MeasuredModes`.

    Raises `InputError` when ERA has too short a free decay, OKID no input that moves
    at the samples, or a channel is unknown or constant. Runs on the host with NumPy.
    """
    ts = np.asarray(record.ts)
    names, y = _channel_values(record, channels)
    orders = np.arange(2, 81, 2) if orders is None else np.asarray(orders, dtype=int)
    markov, first, scale, method = _markov_parameters(record, y, start, method, max(orders))
    n, m, r = markov.shape
    rows, orders = _hankel_size(n, m, r, block_rows, orders)
    dt = float(record.dt)
    nyquist = 0.5 / dt
    found, sv = _poles_by_order(markov, rows, list(orders), dt, max_damping, nyquist)
    flags = _stable(found, frequency_tol, damping_tol, mac_tol)
    count = max(3, len(orders) // 4) if min_count is None else int(min_count)
    groups = _clusters(found, flags, frequency_tol, mac_tol, count)
    groups = [g for g in groups if np.median([p[3] for p in g]) >= min_share]
    groups.sort(key=lambda g: np.median([p[0] for p in g]))
    freq, zeta, fsd, zsd, shapes, counts, shares = _mode_table(groups, scale)
    shape = _normalised(np.array(shapes).T) if shapes else np.zeros((m, 0), complex)
    return MeasuredModes(
        frequency=np.array(freq),
        damping_ratio=np.array(zeta),
        frequency_std=np.array(fsd),
        damping_std=np.array(zsd),
        shape=shape,
        count=np.array(counts, dtype=int),
        share=np.array(shares),
        orders=orders,
        pole_order=np.concatenate([np.full(len(fo[0]), o) for o, fo in zip(orders, found)]),
        pole_frequency=np.concatenate([fo[0] for fo in found]),
        pole_damping=np.concatenate([fo[1] for fo in found]),
        pole_stable=np.concatenate(flags),
        channels=names,
        dt=dt,
        t_start=float(ts[first]),
        n_samples=int(len(ts) - first),
        block_rows=rows,
        tolerances={
            "frequency": frequency_tol,
            "damping": damping_tol,
            "mac": mac_tol,
            "min_count": count,
            "min_share": min_share,
        },
        singular_values=sv[: 2 * int(orders[-1])],
        nyquist=nyquist,
        method=method,
        source=str(record.path),
    )
