"""The linear fast path: an exact discretisation of the linear model at the output rate.

For a linear model (small-angle kinematics, `LinearStiffness` rods, a rod model with a
second-order form: consistent or static-correction) the equations of motion are
`M z̈ + D ż + K z = f(t)` (`assemble_linear`) with
the excitation entering as

    f = B_e e + B_ė ė + B_a ü_0,    e = u_0 + d,

(rows of the rod top ends: `C e + b_r ė − (m_r/6) ü_0`; modal rows: `−g^0_i ü_0`, the
rod model's equations). Over one output sample `h` the state advances as
`x_{n+1} = Φ x_n + ∫_0^h e^{A(h−s)} B w(t_n + s) ds` with `Φ = e^{Ah}`. The input
`w = (e, ė, ü_0)` is interpolated on each of `substeps` equal sub-steps by a polynomial
of degree `degree` through Gauss–Legendre nodes, and that polynomial is integrated
against the kernel exactly (Van Loan's augmented exponential), so the only error is the
interpolation error of the input, independent of how fast the modes are.

Samples that contain a kink of the input (`excitation.breakpoints()`, plus the knots
of `Sampled` signals: cubics between knots, held beyond the ends) are split at each
kink, so piecewise-cubic inputs are integrated exactly; the cost grows with the number
of kinks inside the record. The interior knots of a `Sampled` signal (where only the
third derivative jumps) split nothing when every one lies on a sample time, as the
knots of a record's own input columns do: each sample then holds one cubic, which its
own rule integrates exactly (`split_decision`; before this, a 0.25 s record's 501
knots cost 2 × 13 walk products each and ten times an impulse record's LM step). A
piece of arbitrary length is composed exactly from dyadic pieces `h/2^j`,
`j ≤ levels`, whose rules come from one Taylor series at the finest level and repeated
squaring of the augmented exponential; the remainder (`< h/2^levels`) is a third-order
Taylor step.

Internally the state is balanced — mass-normalised coordinates `y = Lᵀ z`
(`M = L Lᵀ`), velocities divided by a frequency scale, time in units of `h` — so the
exponentials are well scaled whatever the units of the coordinates.

Accuracy at the defaults (`degree=5`, `substeps=1`, `levels=12`), measured on the
prototype at 0.5 ms against `simulate` at rtol 1e-12 over 1 s (worst channel of
max|ΔX|/max|X|): 1.1e-8 for the 0.5 ms rod-1 impulse and a 6-rod packet, 1.4e-10 for
an off-grid 0.37 ms pulse, 1e-10 for a 50 Hz base harmonic; `degree=5, substeps=2`
brings all four to ≈ 1.4e-10 at about twice the input evaluations. The squaring chain
costs ≈ 2^levels·eps in `Φ` (6e-12 at `levels=12`).

References: C. Van Loan, "Computing integrals
involving the matrix exponential", IEEE TAC 23 (1978) (the augmented exponential).
"""

from __future__ import annotations

from collections.abc import Sequence

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._base._compile import jit
from .._physics._excitation import AbstractSignal, Delayed, Excitation, Sampled, Sum, Zero
from .._physics._geometry import inverse_jacobian
from .._physics._linear import assemble_linear
from .._physics._model import Hexapod, State
from .._physics._platform import PlatformState
from .._physics._rods._rod import RodInputs, RodState, rod_mass
from .._physics._rods._rod_models import AbstractModalRodModel
from .._physics._stiffness import LinearStiffness
from ._simulate import OUTPUTS, Trajectory

_TAYLOR_TERMS = 12  # finest-level series; exact to 1e-14 while ‖Ã‖₁ h/2^levels ≤ 0.5


def check_linear(model: Hexapod, who: str = "simulate_linear") -> None:
    """Raise `ValueError` unless `model` is linear (the conditions of the fast path)."""
    if not isinstance(model.variant, AbstractModalRodModel):
        raise ValueError(
            f"{who}: variant={model.variant.name!r} has no second-order form (the printed "
            "variant imposes the top end through a filter); use jaxhex.simulate"
        )
    if model.kinematics != "linear":
        raise ValueError(
            f"{who}: finite kinematics (kinematics={model.kinematics!r}) are not linear; "
            "use jaxhex.simulate"
        )
    if not isinstance(model.rods.stiffness, LinearStiffness):
        raise ValueError(
            f"{who}: the rod stiffness {type(model.rods.stiffness).__name__} depends on "
            "the amplitude, so the model is not linear; use jaxhex.simulate"
        )


PATHS = ("exact", "adaptive")


def choose_path(option: str, model: Hexapod) -> str:
    """The prediction path for `option` (`"auto"`, `"exact"`, `"adaptive"`): `"auto"` is
    the exact discretisation when the model is linear (small angles, linear stiffness,
    a modal rod variant), else the adaptive solver; `"exact"` for a model that is not
    linear raises `ValueError` saying why."""
    if option not in ("auto", *PATHS):
        raise ValueError(f"path must be 'auto', 'exact' or 'adaptive', got {option!r}")
    if option == "adaptive":
        return "adaptive"
    try:
        check_linear(model, "the exact path")
    except ValueError as e:
        if option == "exact":
            raise
        del e
        return "adaptive"
    return "exact"


def _coordinates(model: Hexapod) -> int:
    """Size of `z`: platform (6), top ends (6) and the modal coordinates (6·m)."""
    return 12 + 6 * model.variant.n_coordinates(model.n_modes)


def input_matrices(model: Hexapod) -> tuple[Array, Array, Array]:
    """How the excitation enters `M z̈ + D ż + K z = f` (coordinates of `assemble_linear`).

    **Returns:** `(B_e, B_ė, B_a)`, each `(12 + 6m, 6)`: `f = B_e e + B_ė ė + B_a ü_0`
    with `e = u_0 + d` the imposed end-to-end length change (m), `ė` (m/s) and the
    base-end acceleration `ü_0` (m/s²); `f` in N on the `u_R` rows, √kg·m/s² on the
    modal rows.
    """
    rods = model.rods
    m_r = rod_mass(rods, model.rod_lengths)
    g_0 = model.variant.modal_blocks(rods, model.rod_lengths).g_base
    m = g_0.shape[-1]
    size = _coordinates(model)
    top = jnp.arange(6) + 6
    modal = 12 + jnp.arange(6 * m)
    b_e = jnp.zeros((size, 6)).at[top, jnp.arange(6)].set(rods.stiffness.nominal())
    b_rate = jnp.zeros((size, 6)).at[top, jnp.arange(6)].set(rods.drive_damping)
    b_acc = jnp.zeros((size, 6)).at[top, jnp.arange(6)].set(-m_r / 6.0)
    b_acc = b_acc.at[modal, jnp.repeat(jnp.arange(6), m)].set(-g_0.reshape(-1))
    return b_e, b_rate, b_acc


def state_to_vector(state: State) -> Float[Array, " 2n"]:
    """`(z, ż)` in the coordinates of `assemble_linear` from a small-angle `State`."""
    p, r = state.platform, state.rods
    z = jnp.concatenate([p.position, p.attitude, r.top, r.modal.reshape(-1)])
    zd = jnp.concatenate([p.velocity, p.angular_velocity, r.top_rate, r.modal_rate.reshape(-1)])
    return jnp.concatenate([z, zd])


def vector_to_state(x: Float[Array, "... 2n"], n_coordinates: int) -> State:
    """Inverse of `state_to_vector` (any leading axes), `n_coordinates` modal
    coordinates per rod."""
    size = 12 + 6 * n_coordinates
    z, zd = x[..., :size], x[..., size:]
    lead = x.shape[:-1]
    platform = PlatformState(z[..., :3], zd[..., :3], z[..., 3:6], zd[..., 3:6])
    rods = RodState(
        z[..., 6:12],
        zd[..., 6:12],
        z[..., 12:].reshape(*lead, 6, n_coordinates),
        zd[..., 12:].reshape(*lead, 6, n_coordinates),
    )
    return State(platform, rods)


def _gauss_nodes(degree: int) -> np.ndarray:
    nodes, _ = np.polynomial.legendre.leggauss(degree + 1)
    return 0.5 * (nodes + 1.0)


def _node_weights_map(degree: int) -> np.ndarray:
    # Interpolant u(σ) = Σ_k u_k σ^k/k! through the nodes: u_k = Σ_i V⁻¹[k, i] w_i.
    c = _gauss_nodes(degree)
    k = np.arange(degree + 1)
    fact = np.array([float(np.prod(np.arange(1, i + 1))) for i in k])
    vander = c[:, None] ** k[None, :] / fact[None, :]
    return np.linalg.inv(vander)


def _factorial(n: int) -> float:
    return float(np.prod(np.arange(1, n + 1, dtype=float)))


class LinearDiscretisation(eqx.Module):
    """Exact sample-rate discretisation of a linear hexapod model (`discretise`).

    Balanced state `x̃ = (Lᵀ z, Lᵀ ż / ω_s)` (`M = L Lᵀ`); dimensionless time `t/dt`;
    dimensionless inputs `w̃ = (e, dt·ė, dt²·ü_0)`.

    - `dt`: sample interval (s).
    - `phi`: `Φ = e^{Ã}`, the one-sample transition of `x̃`, `(2n, 2n)`.
    - `gamma`: `(Q, 2n, 18)` weights of the input at the `Q = substeps·(degree+1)`
      `nodes` (fractions of a sample): `x̃_{n+1} = Φ x̃_n + Σ_q Γ_q w̃(t_n + ν_q dt)`.
    - `nodes`: `(Q,)`.
    - `level_phi`, `level_gamma`: the same for the dyadic pieces `dt/2^j`,
      `j = log2(substeps) … levels`, used in samples that contain a kink.
    - `a`, `b`: `Ã`, `B̃` of `dx̃/dτ = Ã x̃ + B̃ w̃` (τ = t/dt).
    - `to_balanced`, `from_balanced`: `x̃ = T (z, ż)` and its inverse `(2n, 2n)`.
    - `degree`, `substeps`, `levels` (static): interpolation degree per sub-step,
      sub-steps per sample (a power of two), finest dyadic level.
    """

    dt: Float[Array, ""]
    phi: Float[Array, "m m"]
    gamma: Float[Array, "q m 18"]
    nodes: Float[Array, " q"]
    level_phi: Float[Array, "j m m"]
    level_gamma: Float[Array, "j k m 18"]
    a: Float[Array, "m m"]
    b: Float[Array, "m 18"]
    to_balanced: Float[Array, "m m"]
    from_balanced: Float[Array, "m m"]
    degree: int = eqx.field(static=True)
    substeps: int = eqx.field(static=True)
    levels: int = eqx.field(static=True)


def _lower_inverse(chol):
    """`L⁻¹` of a lower-triangular `L`, solved 16 columns at a time: XLA's CPU triangular
    solve is ~1000× slower with more than 32 right-hand sides (measured: 20 ms vs 14 µs
    for a 36×36 factor)."""
    n = chol.shape[0]
    eye = jnp.eye(n)
    cols = [
        jax.scipy.linalg.solve_triangular(chol, eye[:, i : i + 16], lower=True)
        for i in range(0, n, 16)
    ]
    return jnp.concatenate(cols, axis=1)


def balanced_system(system, inputs, dt):
    """`(Ã, B̃, T, T⁻¹)` of `M z̈ + D ż + K z = B_e e + B_ė ė + B_a ü_0` (`system` a
    `LinearSystem`, `inputs` the three `(n, 6)` input matrices) in the balanced
    coordinates of `LinearDiscretisation`, time in units of `dt`."""
    b_e, b_rate, b_acc = inputs
    n = system.M.shape[0]
    chol = jnp.linalg.cholesky(system.M)
    l_inv = _lower_inverse(chol)
    k_t = l_inv @ system.K @ l_inv.T
    d_t = l_inv @ system.D @ l_inv.T
    # Any positive scale is an exact similarity; √max diag(K̃) balances the two
    # off-diagonal blocks of Ã. Its derivative is irrelevant, hence stop_gradient.
    omega = jax.lax.stop_gradient(jnp.sqrt(jnp.max(jnp.diag(k_t))))
    eye, zero = jnp.eye(n), jnp.zeros((n, n))
    a = dt * jnp.block([[zero, omega * eye], [-k_t / omega, -d_t]])
    forcing = jnp.concatenate([b_e, b_rate / dt, b_acc / dt**2], axis=1)
    b = jnp.concatenate([jnp.zeros((n, 18)), dt / omega * (l_inv @ forcing)])
    to_bal = jax.scipy.linalg.block_diag(chol.T, chol.T / omega)
    from_bal = jax.scipy.linalg.block_diag(l_inv.T, omega * l_inv.T)
    return a, b, to_bal, from_bal


def _balanced_system(model: Hexapod, dt):
    return balanced_system(assemble_linear(model), input_matrices(model), dt)


def _finest_rule(a, b, delta, degree):
    """Φ and Ψ_k (k ≤ degree) of a piece of dimensionless length `delta` by Taylor series:
    `Φ = Σ_m a^m/m!`, `Ψ_k = ∫_0^1 e^{a(1−σ)} b σ^k/k! dσ = Σ_m a^m b/(m+k+1)!` with
    `a = Ã δ`, `b = B̃ δ`, summed by Horner's rule."""
    a, b = a * delta, b * delta
    m = np.arange(_TAYLOR_TERMS, -1, -1)
    k = np.arange(degree + 1)
    inv_fact = np.array([1.0 / _factorial(i) for i in range(_TAYLOR_TERMS + degree + 2)])

    def horner(carry, mm):
        phi, psi = carry
        phi = a @ phi + jnp.eye(a.shape[0]) * jnp.asarray(inv_fact)[mm]
        coef = jnp.asarray(inv_fact)[mm + k + 1]
        psi = jnp.einsum("ij,kjm->kim", a, psi) + coef[:, None, None] * b[None]
        return (phi, psi), None

    zero = (jnp.zeros_like(a), jnp.zeros((degree + 1, *b.shape)))
    (phi, psi), _ = jax.lax.scan(horner, zero, jnp.asarray(m))
    return phi, psi


def _double(phi, psi):
    """The rule of a piece twice as long: square the augmented exponential
    `[[Φ, Ψ], [0, N]]` (N the exponential of the shift of the input polynomial) and
    rescale the polynomial blocks back to the local time of the longer piece."""
    degree = psi.shape[0] - 1
    shift = np.array(
        [
            [1.0 / _factorial(j - k) if j >= k else 0.0 for j in range(degree + 1)]
            for k in range(degree + 1)
        ]
    )
    psi_n = jnp.einsum("kl,kij->lij", shift, psi)
    scale = 2.0 ** -np.arange(degree + 1)
    new_psi = (jnp.einsum("ij,kjm->kim", phi, psi) + psi_n) * scale[:, None, None]
    return phi @ phi, new_psi


def discretise(
    model: Hexapod, dt: float | ArrayLike, *, degree: int = 5, substeps: int = 1, levels: int = 12
) -> LinearDiscretisation:
    """Discretise the linear model exactly at the sample interval `dt`.

    **Arguments:**

    - `model`: a linear `Hexapod` (a modal rod variant, small-angle kinematics,
      `LinearStiffness`); anything else raises `ValueError`.
    - `dt`: sample interval (s), may be traced.
    - `degree`: degree of the input polynomial on each sub-step (static).
    - `substeps`: sub-steps per sample, a power of two (static); the input is
      interpolated on each, the kernel is integrated exactly.
    - `levels`: finest dyadic level `dt/2^levels` for splitting samples at kinks
      (static); a kink is located to within the third-order remainder step below it.

    **Returns:** a `LinearDiscretisation`.
    """
    check_linear(model, "discretise")
    _check_config(degree, substeps, levels)
    return _discretise_jit(
        model, jnp.asarray(dt, dtype=float), int(degree), int(substeps), int(levels)
    )


def _check_config(degree, substeps, levels):
    s = int(np.log2(substeps)) if substeps >= 1 else -1
    if s < 0 or 2**s != substeps:
        raise ValueError(f"substeps must be a power of two, got {substeps}")
    if not 0 <= int(degree) <= 12:
        raise ValueError(f"degree must be 0…12, got {degree}")
    if int(levels) < s + 1 or int(levels) > 30:
        raise ValueError(f"levels must be log2(substeps)+1…30, got {levels}")


_SERIES_MESSAGE = (
    "discretise: ‖Ã‖₁·2^-levels > 0.5, the finest-level series is not accurate; "
    "raise levels or use a shorter dt"
)


def _discretise(model, dt, degree, substeps, levels, throw=True):
    a, b, to_bal, from_bal = _balanced_system(model, dt)
    return discretise_balanced(a, b, to_bal, from_bal, dt, degree, substeps, levels, throw)


def discretise_balanced(a, b, to_bal, from_bal, dt, degree, substeps, levels, throw=True):
    """The `LinearDiscretisation` of a balanced system (`balanced_system`); `throw` as
    in `simulate_linear`."""
    s = int(np.log2(substeps))
    norm = jnp.max(jnp.sum(jnp.abs(a), axis=0))
    inaccurate = norm * 2.0**-levels > 0.5
    if throw:
        a_checked = eqx.error_if(a, inaccurate, _SERIES_MESSAGE)
    else:  # a failed member: non-finite, so `Trajectory.ok` is False
        a_checked = jnp.where(inaccurate, jnp.nan, a)
    phi, psi = _finest_rule(a_checked, b, 2.0**-levels, degree)

    def double(carry, _):
        return _double(*carry), carry

    # Levels `levels`, …, s, coarsest first in the stacks (index 0 ↔ level s); the last
    # carry is level s, so no doubling beyond it is computed.
    (phi_s, psi_s), (finer_phi, finer_psi) = jax.lax.scan(
        double, (phi, psi), None, length=levels - s
    )
    level_phi = jnp.concatenate([phi_s[None], finer_phi[::-1]])
    level_psi = jnp.concatenate([psi_s[None], finer_psi[::-1]])
    level_gamma = jnp.einsum("jkim,kq->jqim", level_psi, jnp.asarray(_node_weights_map(degree)))
    # One sample = `substeps` sub-steps of level s: Γ of sub-step r carries Φ_s^{S−1−r}.
    phi_s, gamma_s = level_phi[0], level_gamma[0]
    carry, weights = jnp.eye(phi_s.shape[0]), []
    for _ in range(substeps):
        weights.append(jnp.einsum("ij,qjm->qim", carry, gamma_s))
        carry = carry @ phi_s
    gamma = jnp.concatenate(weights[::-1])
    c = _gauss_nodes(degree)
    nodes = jnp.asarray(np.concatenate([(r + c) / substeps for r in range(substeps)]))
    return LinearDiscretisation(
        dt=dt,
        phi=carry,
        gamma=gamma,
        nodes=nodes,
        level_phi=level_phi,
        level_gamma=level_gamma,
        a=a,
        b=b,
        to_balanced=to_bal,
        from_balanced=from_bal,
        degree=int(degree),
        substeps=int(substeps),
        levels=int(levels),
    )


_discretise_jit = jit(_discretise)


# --- inputs -------------------------------------------------------------------------


def _inputs(excitation: Excitation, t, dt):
    """`w̃ = (e, dt ė, dt² ü_0)` at times `t` (any shape), last axis 18, from each
    signal's `derivatives` as in `Excitation.inputs`; `Zero` signals are skipped (and
    `d̈`, which the model does not use, is removed by the compiler)."""
    flat = jnp.reshape(jnp.asarray(t, dtype=float), (-1,))
    e = e_rate = u_acc = jnp.zeros((flat.shape[0], 6))
    if not isinstance(excitation.drive, Zero):
        d, d_rate, _ = jax.vmap(excitation.drive.derivatives)(flat)
        e, e_rate = e + d, e_rate + d_rate
    if not isinstance(excitation.base, Zero):
        u, u_rate, u_acc = jax.vmap(excitation.base.derivatives)(flat)
        e, e_rate = e + u, e_rate + u_rate
    w = jnp.concatenate([e, dt * e_rate, dt**2 * u_acc], axis=-1)
    return w.reshape(*jnp.shape(t), 18)


def _signal_kinks(signal: AbstractSignal, xp=jnp) -> tuple[list[Array], list[Array]]:
    """`(kinks, smooth)`: times where an input or its first or second derivative jumps,
    and the interior knots of `Sampled` signals, where only the third derivative does
    (`xp`: `jax.numpy`, or `numpy` for a concrete signal).

    A `Sampled` signal is a cubic between knots: its third derivative jumps at every
    knot, and ḋ jumps at the first and last knot, where the end value is held."""
    if isinstance(signal, Sampled):
        times = xp.asarray(signal.times)
        return [times[xp.array([0, -1])]], [times[1:-1]]
    if isinstance(signal, Sum):
        parts = [_signal_kinks(term, xp) for term in signal.terms]
        return [k for p in parts for k in p[0]], [k for p in parts for k in p[1]]
    if isinstance(signal, Delayed):
        hard, smooth = _signal_kinks(signal.signal, xp)
        delay = xp.asarray(signal.delay)
        return [k + delay for k in hard], [k + delay for k in smooth]
    return [], []


def _kink_sets(excitation: Excitation) -> tuple[Array, Array]:
    """`(kinks, smooth)` of `excitation`: `breakpoints()` and the end knots of `Sampled`
    signals; the interior knots of `Sampled` signals (`_signal_kinks`)."""
    drive, base = _signal_kinks(excitation.drive), _signal_kinks(excitation.base)
    empty = jnp.zeros((0,))
    hard = jnp.concatenate([excitation.breakpoints(), *drive[0], *base[0]])
    return hard, jnp.concatenate([empty, *drive[1], *base[1]])


def kinks(excitation: Excitation) -> Array:
    """Times (s) where an input or one of its derivatives jumps:
    `excitation.breakpoints()` and the knots of `Sampled` signals."""
    return jnp.concatenate(_kink_sets(excitation))


ON_GRID = 1e-6  # a knot this close to a sample time (fraction of a sample) is on it


def knots_off_grid(excitation: Excitation, ts, dt=None) -> Array:
    """Whether an interior knot of a `Sampled` input lies inside a sample of the
    uniform `ts` (more than `ON_GRID` of a sample from every sample time); `dt` as in
    `input_plan`.

    Only there must `propagate` split samples at those knots: the natural spline's
    value and first two derivatives are continuous at an interior knot, so a knot on a
    sample time leaves one cubic inside each sample, which the sample's own rule
    integrates exactly. A knot `δ` of a sample (δ ≤ `ON_GRID`) from a sample time and
    not split changes that sample's input integral by ≲ δ²/2 relative (the base
    acceleration's slope jump; δ³/6 for ė, δ⁴/24 for e). **Returns** a boolean scalar
    (False without `Sampled` inputs)."""
    return _off_grid(_kink_sets(excitation)[1], ts, dt, jnp)


def _off_grid(smooth, ts, dt, xp):
    if smooth.shape[0] == 0:
        return xp.asarray(False)
    n_samples = ts.shape[0] - 1
    dt = (ts[-1] - ts[0]) / n_samples if dt is None else dt
    u = (smooth - ts[0]) / dt
    frac = u - xp.floor(u)
    inside = (u > ON_GRID) & (u < n_samples - ON_GRID)
    return xp.any(inside & (frac > ON_GRID) & (frac < 1.0 - ON_GRID))


def split_decision(excitation: Excitation, ts, split_knots: bool | None = None) -> bool | None:
    """The static `split_knots` of `propagate` for `excitation` at `ts`: `split_knots`
    if given; True without interior `Sampled` knots (nothing to skip); outside a trace,
    `knots_off_grid` evaluated now; under a trace None (decided at run time).

    Splitting a sample at a knot costs two dyadic walks (≈ 2·levels products with `Φ`
    of the pieces, for every member of a batch and every column of a forward-mode
    Jacobian): a record's own input columns put a knot on every sample time, where
    splitting changes nothing."""
    if split_knots is not None:
        return bool(split_knots)
    signals = (excitation.drive, excitation.base)
    leaves = jax.tree_util.tree_leaves((excitation, ts))
    if any(isinstance(leaf, jax.core.Tracer) for leaf in leaves):
        return None if any(_signal_kinks(s)[1] for s in signals) else True
    # Concrete: in NumPy, so that deciding compiles and dispatches nothing.
    smooth = np.concatenate([np.zeros(0)] + [k for s in signals for k in _signal_kinks(s, np)[1]])
    if smooth.shape[0] == 0:
        return True
    return bool(_off_grid(smooth, np.asarray(ts, dtype=float), None, np))


# --- pieces of a sample, for samples with kinks ---------------------------------------
#
# What a sample's inputs are and where its kinks split it depends on the excitation and
# the sample times only, not on the model: `input_plan` evaluates it once, and
# `propagate_planned` applies any member's discretisation to it (a sweep shares one
# plan over all its members).


class _WalkPlan(eqx.Module):
    """The inputs of one dyadic walk (`_walk_plan`), for any discretisation."""

    active: Array  # (steps,) bool: which dyadic pieces the walk takes
    w: Array  # (steps, degree + 1, 18): the input at each piece's nodes
    rest: Array  # the remainder below the finest level (fraction of a sample)
    w_rest: Array  # (18,): the input of the remainder step


def _step_levels(substeps: int, levels: int) -> np.ndarray:
    # Steps: `substeps` pieces of level s (dt/S each), then one of each finer level.
    s = int(np.log2(substeps))
    return np.concatenate([np.zeros(substeps, int), np.arange(1, levels - s + 1)])


def _walk_plan(excitation, t_start, length, dt, use_input, degree, substeps, levels):
    """The pieces of `[t_start, t_start + length·dt]` (`0 ≤ length ≤ 1`) and their
    inputs, weighted by `use_input` (0 or 1)."""
    s = int(np.log2(substeps))
    j = levels
    count = jnp.floor(length * 2.0**j)
    rest = length - count * 2.0**-j
    count = count.astype(jnp.int64)
    full = count >> (j - s)
    active = jnp.concatenate(
        [
            jnp.arange(substeps) < full,
            ((count >> (j - s - np.arange(1, j - s + 1))) & 1) == 1,
        ]
    )
    c = jnp.asarray(_gauss_nodes(degree))

    def step(pos, item):
        level, on = item
        size = 2.0 ** -(level + s)
        w = _inputs(excitation, t_start + (pos + c * size) * dt, dt) * use_input
        return pos + jnp.where(on, size, 0.0), w

    levels_ = jnp.asarray(_step_levels(substeps, levels))
    pos, w = jax.lax.scan(step, jnp.zeros(()), (levels_, active))
    # Remainder below the finest level, at the end of the walk: input at its midpoint but
    # at least 2^-(levels+10) before the end. A walk ends at a kink or a sample time; the
    # input there is one-sided, and d(walk)/d(length) must see the value before it even
    # when the remainder is empty (a kink on a sample).
    back = jnp.maximum(0.5 * rest, 2.0 ** -(j + 10))
    w_rest = _inputs(excitation, t_start + (pos + rest - back) * dt, dt) * use_input
    return _WalkPlan(active, w, rest, w_rest)


def _walk(disc: LinearDiscretisation, plan: _WalkPlan, x0):
    """Advance `x0` over the pieces of a walk (`_walk_plan`)."""

    def step(x, item):
        level, on, w = item
        new = disc.level_phi[level] @ x + jnp.einsum("qij,qj->i", disc.level_gamma[level], w)
        return jnp.where(on, new, x), None

    # A scan, not unrolled: unrolling halves the sweep's kink cost (0.2 → 0.07 ms per
    # member) but adds 1–3 s to compiling every program with a linear simulation.
    levels_ = jnp.asarray(_step_levels(disc.substeps, disc.levels))
    x, _ = jax.lax.scan(step, x0, (levels_, plan.active, plan.w))
    # The remainder (`< dt/2^levels`): a third-order Taylor step.
    a = disc.a * plan.rest
    ax = a @ x
    a2x = a @ ax
    bw = disc.b @ plan.w_rest
    abw = a @ bw
    return x + ax + a2x / 2 + a @ a2x / 6 + plan.rest * (bw + abw / 2 + a @ abw / 6)


class InputPlan(eqx.Module):
    """The excitation on a uniform time grid, as `propagate_planned` consumes it:
    independent of the model, so one plan serves every member of a sweep
    (`input_plan`).

    - `w`: `(n − 1, Q, 18)` dimensionless inputs `w̃` at each sample's nodes.
    - `head`, `tail`: per kink, the walks from the sample start (or the previous kink in
      that sample) to the kink and from the kink to the sample's end (leading axis: kinks).
    - `where`, `valid`: the sample each kink lies in, and whether it lies in the record.
    - `mask`: `(n − 1,)`, 1 on samples that contain a kink (their input is the walks').
    """

    w: Array
    head: _WalkPlan | None
    tail: _WalkPlan | None
    where: Array
    valid: Array
    mask: Array


def input_plan(
    excitation: Excitation,
    ts,
    degree: int = 5,
    substeps: int = 1,
    levels: int = 12,
    dt=None,
    smooth_knots: bool = True,
) -> InputPlan:
    """The model-independent part of `propagate` for uniform `ts`: the inputs at the
    nodes of every sample and the pieces of the samples that contain kinks, for a
    discretisation of that `degree`, `substeps` and `levels` (static) and interval `dt`
    (default the spacing of `ts`; it places the pieces of the kink samples).

    `smooth_knots=False` (static) does not split samples at the interior knots of
    `Sampled` inputs: exact to ≲ `ON_GRID`² when those knots lie on sample times
    (`knots_off_grid` is False), e.g. a record's own input columns, and one kink walk
    per knot cheaper."""
    w = _sample_inputs(excitation, ts, degree, substeps)
    return InputPlan(w, *_kink_plan(excitation, ts, degree, substeps, levels, dt, smooth_knots))


def _sample_inputs(excitation, ts, degree, substeps):
    """`w̃` at the nodes of every sample of `ts`, `(n − 1, Q, 18)`."""
    n_samples = ts.shape[0] - 1
    t0, h = ts[0], (ts[-1] - ts[0]) / n_samples
    c = _gauss_nodes(degree)
    nodes = jnp.asarray(np.concatenate([(r + c) / substeps for r in range(substeps)]))
    starts = t0 + h * jnp.arange(n_samples)
    return _inputs(excitation, starts[:, None] + nodes[None, :] * h, h)


def _kink_plan(excitation, ts, degree, substeps, levels, dt, smooth_knots):
    """The kink fields of an `InputPlan`: `(head, tail, where, valid, mask)`."""
    n_samples = ts.shape[0] - 1
    t0 = ts[0]
    dt = (ts[-1] - t0) / n_samples if dt is None else dt
    hard, smooth = _kink_sets(excitation)
    times = jnp.sort(jnp.concatenate([hard, smooth]) if smooth_knots else hard)
    if times.shape[0] == 0:
        none = jnp.zeros((0,), dtype=bool)
        return None, None, jnp.zeros((0,), jnp.int64), none, jnp.zeros(n_samples)
    u = (times - t0) / dt
    index = jnp.floor(u)
    valid = (index >= 0) & (index < n_samples)
    # In [0, 1) exactly; no clip, whose derivative is halved or lost at a bound (a kink
    # on a sample time, frac = 0, must keep d frac / d t = 1/dt).
    frac = u - index
    same_prev = jnp.concatenate([jnp.array([False]), index[1:] == index[:-1]])
    last = jnp.concatenate([index[1:] != index[:-1], jnp.array([True])])
    start_frac = jnp.where(same_prev, jnp.concatenate([jnp.zeros(1), frac[:-1]]), 0.0)
    sample_t0 = t0 + index * dt
    config = (degree, substeps, levels)

    def walks(ts0, f0, f1, is_last):
        head = _walk_plan(excitation, ts0 + f0 * dt, f1 - f0, dt, 1.0, *config)
        tail = _walk_plan(excitation, ts0 + f1 * dt, 1.0 - f1, dt, is_last * 1.0, *config)
        return head, tail

    head, tail = jax.vmap(walks)(sample_t0, start_frac, frac, last)
    where = jnp.clip(index, 0, n_samples - 1).astype(jnp.int64)
    mask = jnp.zeros(n_samples).at[where].max(valid * 1.0)
    return head, tail, where, valid, mask


def compact_plan(plan: InputPlan) -> tuple[InputPlan, tuple[int, ...]]:
    """A concrete `plan` (outside `jit`) without the work that contributes exactly zero.

    Dropped: the kinks whose walks start from zero with zero input (a kink repeated at
    the same time, e.g. the start of a pulse listed for every rod, a kink outside the
    record), and the input channels (of the 18 of `w̃`) that are zero at every node.
    Returns the plan and the kept channels: discretise with `B̃[:, channels]`
    (`discretise_balanced`) to propagate it; the result equals the full plan's up to
    the order of summation.
    """
    walks = [] if plan.head is None else [plan.head, plan.tail]
    arrays = [plan.w] + [a for walk in walks for a in (walk.w, walk.w_rest)]
    used = np.zeros(plan.w.shape[-1], dtype=bool)
    for a in arrays:
        used |= np.any(np.asarray(a) != 0, axis=tuple(range(np.ndim(a) - 1)))
    channels = tuple(int(c) for c in np.flatnonzero(used)) or (0,)
    cols = np.asarray(channels)
    if plan.head is None:
        return eqx.tree_at(lambda p: p.w, plan, plan.w[..., cols]), channels
    head, tail = plan.head, plan.tail
    empty_head = ~np.asarray(head.active).any(axis=1) & (np.asarray(head.rest) == 0)

    def silent(a):  # zero at every node of each kink's walk
        a = np.asarray(a)
        return ~np.any(a != 0, axis=tuple(range(1, a.ndim)))

    silent_tail = silent(tail.w) & silent(tail.w_rest)
    keep = np.flatnonzero(np.asarray(plan.valid) & ~(empty_head & silent_tail))

    def walk(p: _WalkPlan) -> _WalkPlan:
        return _WalkPlan(
            p.active[keep], p.w[keep][..., cols], p.rest[keep], p.w_rest[keep][:, cols]
        )

    compact = InputPlan(
        plan.w[..., cols], walk(head), walk(tail), plan.where[keep], plan.valid[keep], plan.mask
    )
    return compact, channels


def _kink_corrections(disc, plan: InputPlan):
    """Contributions of the samples that contain kinks, `(n − 1, 2m)`."""
    return _corrections(disc, plan.head, plan.tail, plan.where, plan.valid, plan.w.shape[0])


def _corrections(disc, head, tail, where, valid, n_samples):
    size = disc.phi.shape[0]
    if head is None:
        return jnp.zeros((n_samples, size))

    def one(head, tail):
        return _walk(disc, tail, _walk(disc, head, jnp.zeros(size)))

    contrib = jax.vmap(one)(head, tail) * valid[:, None]
    return jnp.zeros((n_samples, size)).at[where].add(contrib)


def propagate_planned(disc: LinearDiscretisation, plan: InputPlan, x0):
    """`propagate` with the inputs of an `input_plan` (of the same `ts`, and of
    `disc`'s `degree`, `substeps`, `levels`)."""
    return _propagate_balanced(disc, plan, x0) @ disc.from_balanced.T


def _propagate_balanced(disc, plan, x0):
    """`propagate_planned` in the balanced coordinates `x̃` (`x0` physical)."""
    return _recursion(disc, plan.w, plan.mask, _kink_corrections(disc, plan), x0)


def _recursion(disc, w, mask, fix, x0):
    """`x̃_{n+1} = Φ x̃_n + g_n`: `g_n` from the node inputs `w`, or `fix` where `mask`
    is 1 (the samples with kinks); `x0` physical, returns `x̃` at every sample."""
    drive = jnp.einsum("nqj,qij->ni", w, disc.gamma)
    drive = drive * (1.0 - mask[:, None]) + fix

    def step(x, g):
        new = disc.phi @ x + g
        return new, new

    x0 = disc.to_balanced @ x0
    _, xs = jax.lax.scan(step, x0, drive)
    return jnp.concatenate([x0[None], xs])


def propagate(disc: LinearDiscretisation, excitation, ts, x0, split_knots: bool | None = None):
    """The states `(z, ż)` at every `ts` (uniform, spacing `disc.dt`) from `x0` at
    `ts[0]`, shape `(n, 2m)`.

    `split_knots` (static): whether samples are split at the interior knots of
    `Sampled` inputs (True), not (False: exact only while `knots_off_grid` is False,
    see `split_decision`), or `None`: split only when a knot lies inside a sample,
    decided at run time (`lax.cond`; both branches are compiled)."""
    config = (disc.degree, disc.substeps, disc.levels, disc.dt)
    n_samples = ts.shape[0] - 1

    def kink_terms(smooth_knots):  # the samples with kinks: their inputs and mask
        head, tail, where, valid, mask = _kink_plan(excitation, ts, *config, smooth_knots)
        return _corrections(disc, head, tail, where, valid, n_samples), mask

    if _kink_sets(excitation)[1].shape[0] == 0 or split_knots is not None:
        fix, mask = kink_terms(True if split_knots is None else bool(split_knots))
    else:  # only the kink pieces differ: the rest is shared by both branches
        off_grid = knots_off_grid(excitation, ts, disc.dt)
        fix, mask = jax.lax.cond(off_grid, lambda: kink_terms(True), lambda: kink_terms(False))
    w = _sample_inputs(excitation, ts, disc.degree, disc.substeps)
    return _recursion(disc, w, mask, fix, x0) @ disc.from_balanced.T


def simulate_planned(
    model: Hexapod,
    excitation: Excitation,
    ts,
    plan: InputPlan,
    channels: Sequence[int] | None = None,
    *,
    throw: bool = True,
) -> Trajectory:
    """`simulate_linear` from the rest state at the defaults (`degree=5`, `substeps=1`,
    `levels=12`), with the inputs of `plan = input_plan(excitation, ts)`, or of a
    `compact_plan` and its `channels`: for many models on one excitation (a sweep),
    which share the plan. The `Trajectory` has the pose `X` only. Not jitted."""
    dt = (ts[-1] - ts[0]) / (ts.shape[0] - 1)
    a, b, to_bal, from_bal = _balanced_system(model, dt)
    if channels is not None:  # only the input channels the excitation uses
        b = b[:, np.asarray(channels)]
    disc = discretise_balanced(a, b, to_bal, from_bal, dt, 5, 1, 12, throw)
    balanced = _propagate_balanced(disc, plan, state_to_vector(model.rest_state()))
    # Only the pose is returned: transform its 6 rows, not all 2m (finite balanced
    # states and rows give a finite pose, so `ok` is judged on them).
    pose_rows = disc.from_balanced[:6]
    return Trajectory(
        ts=ts,
        X=balanced @ pose_rows.T,
        hinge_force=None,
        midsection=None,
        elongation=None,
        state=None,
        result=diffrax.RESULTS.successful,
        ok=jnp.all(jnp.isfinite(balanced)) & jnp.all(jnp.isfinite(pose_rows)),
        num_steps=jnp.asarray(ts.shape[0] - 1),
        num_rejected=jnp.asarray(0),
    )


@jit
def _run(model, disc, excitation, ts, y0, config, outputs, throw, split_knots):
    if disc is None:
        dt = (ts[-1] - ts[0]) / (ts.shape[0] - 1)
        disc = _discretise(model, dt, *config, throw=throw)
    x0 = state_to_vector(model.rest_state() if y0 is None else y0)
    xs = propagate(disc, excitation, ts, x0, split_knots)
    return _trajectory(model, excitation, ts, xs, outputs)


def _check_ts(ts) -> tuple[int, float | None]:
    if isinstance(ts, jax.core.Tracer):
        return ts.shape[0], None
    ts_np = np.asarray(ts, dtype=float)
    if ts_np.ndim != 1 or ts_np.shape[0] < 2:
        raise ValueError(
            f"simulate_linear: ts must be 1-D with at least 2 times, got shape {ts_np.shape}"
        )
    steps = np.diff(ts_np)
    if not np.all(np.isfinite(ts_np)) or not np.all(steps > 0):
        raise ValueError("simulate_linear: ts must be finite and strictly increasing")
    h = (ts_np[-1] - ts_np[0]) / (ts_np.shape[0] - 1)
    worst = float(np.max(np.abs(steps - h)))
    if worst > 1e-9 * h:
        raise ValueError(
            f"simulate_linear: ts must be uniformly spaced (the discretisation is at one "
            f"sample interval); steps differ from {h:.6g} s by up to {worst:.3g} s"
        )
    return ts_np.shape[0], h


def simulate_linear(
    model: Hexapod,
    excitation: Excitation,
    ts: Float[ArrayLike, " n"],
    *,
    y0: State | None = None,
    outputs: Sequence[str] = (),
    discretisation: LinearDiscretisation | None = None,
    degree: int = 5,
    substeps: int = 1,
    levels: int = 12,
    throw: bool = True,
    split_knots: bool | None = None,
) -> Trajectory:
    """Simulate a linear hexapod model by its exact discretisation at the output rate.

    The fast path of `simulate` for linear models: the same trajectory (to the input
    interpolation error, ≈ 1e-8 relative on the prototype at the defaults, see the
    module notes) at a fraction of the cost; works under `jit`, `vmap`, `jax.grad` and
    `jax.jacfwd`. Every output time is a sample of the discretisation, so the cost is
    independent of the tolerances and of the stiffness of the rod modes.

    **Arguments:**

    - `model`: a `Hexapod` with a modal rod variant (consistent or static correction),
      `kinematics="linear"` and `LinearStiffness` rods; otherwise `ValueError` (use
      `jaxhex.simulate`).
    - `excitation`: an `Excitation`.
    - `ts`: output times (s), uniformly spaced (`ValueError` otherwise), at least 2.
    - `y0`: initial `State` at `ts[0]`; default `model.rest_state()`.
    - `outputs`: extra outputs as in `simulate`: `"hinge_force"`, `"midsection"`,
      `"elongation"`, `"state"`.
    - `discretisation`: a precomputed `discretise(model, dt)` to reuse (its `dt` must
      be the spacing of `ts`); default computed here.
    - `degree`, `substeps`, `levels`: see `discretise` (static).
    - `throw`: a model too stiff for `levels` raises (at run time under `jit`); with
      `throw=False` the trajectory is non-finite and `Trajectory.ok` is False (as
      `simulate` reports a failed solve), e.g. for one member of a batch.
    - `split_knots`: split the samples that contain an interior knot of a `Sampled`
      input (True) or not (False; exact only when every such knot lies on a sample
      time). Default None: decided here from the knots (`split_decision`) — a record's
      own input columns, a knot on every sample time, are not split — or, under a
      trace, at run time (both variants compiled). Static.

    **Returns:** a `Trajectory` (`num_steps` = number of samples, `num_rejected` = 0).
    """
    check_linear(model)
    unknown = set(outputs) - set(OUTPUTS)
    if unknown:
        raise ValueError(
            f"simulate_linear: unknown outputs {sorted(unknown)}; choose from {OUTPUTS}"
        )
    n, h = _check_ts(ts)
    ts = jnp.asarray(ts, dtype=float)
    if discretisation is None:
        _check_config(degree, substeps, levels)
    elif h is not None and not isinstance(discretisation.dt, jax.core.Tracer):
        if abs(float(discretisation.dt) - h) > 1e-9 * h:
            raise ValueError(
                f"simulate_linear: discretisation.dt = {float(discretisation.dt):.6g} s but "
                f"ts is spaced by {h:.6g} s"
            )
    config = (int(degree), int(substeps), int(levels))
    split = split_decision(excitation, ts, split_knots)
    return _run(
        model, discretisation, excitation, ts, y0, config, tuple(outputs), bool(throw), split
    )


def _trajectory(model, excitation, ts, xs, outputs) -> Trajectory:
    m = model.variant.n_coordinates(model.n_modes)
    size = _coordinates(model)
    z, zd = xs[:, :size], xs[:, size:]
    extra = {}
    if {"hinge_force", "midsection", "elongation"} & set(outputs):
        alpha = inverse_jacobian(model.geometry)
        rods = model.rods
        rod_in = jax.vmap(excitation.inputs)(ts)
        top, top_rate = z[:, 6:12], zd[:, 6:12]
        if "hinge_force" in outputs:
            extra["hinge_force"] = rods.hinge_stiffness * (top - z[:, :6] @ alpha.T) + (
                rods.hinge_damping * (top_rate - zd[:, :6] @ alpha.T)
            )
        if "elongation" in outputs:
            extra["elongation"] = top - rod_in.base - rod_in.drive
        if "midsection" in outputs:
            modal = z[:, 12:].reshape(-1, 6, m)

            def mid(inputs: RodInputs, top, modal):
                state = RodState(top, jnp.zeros(6), modal, jnp.zeros_like(modal))
                return model.variant.midsection(rods, model.rod_lengths, state, inputs)

            extra["midsection"] = jax.vmap(mid)(rod_in, top, modal)
    if "state" in outputs:
        extra["state"] = vector_to_state(xs, m)
    return Trajectory(
        ts=ts,
        X=z[:, :6],
        hinge_force=extra.get("hinge_force"),
        midsection=extra.get("midsection"),
        elongation=extra.get("elongation"),
        state=extra.get("state"),
        result=diffrax.RESULTS.successful,
        ok=jnp.all(jnp.isfinite(xs)),
        num_steps=jnp.asarray(ts.shape[0] - 1),
        num_rejected=jnp.asarray(0),
    )
