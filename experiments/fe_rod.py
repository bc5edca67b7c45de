"""An independent finite-element model of the hexapod, the reference of the modal rod model.

The hexapod of `data/prototype.toml` (linear kinematics, linear rods) is rebuilt here
in NumPy with a different discretisation of the same physics (rods with distributed
mass, hinges, rigid platform): each rod is a chain of two-node linear bar elements with
consistent mass matrices instead of a top-end coordinate plus fixed–fixed modes.
Nothing of jaxhex's rod code, vector field or linear assembly is used: only the
parameters are read from the model. The FE model is integrated with SciPy's DOP853;
both models are driven by a half-sine length change in rod 1 and must give the same
platform trajectory (tests/test_fe_reference.py).

FE model, rod k (nodes 0…n_e, node 0 at the base, fixed; top node = `u_R`):

- element stiffness `(C n_e)[[1, −1], [−1, 1]]` (so `EA/l = C`), consistent element
  mass `(m_r/n_e)/6 [[2, 1], [1, 2]]`, `m_r = ρ s_e l`; the hinge mass `m_j` sits on
  the top node;
- the drive's length change `d(t)` is a uniform eigenstrain `d/l`: element force
  `(C n_e)(Δu_e − d/n_e)`;
- drive damping: force `−b_r (u̇_R − ḋ)` on the top node;
- hinge: `T = c_h (u_R − η) + h_h (u̇_R − η̇)`, `η = α X`, `α_k = [n_k, b_k × n_k]`;
  `−T` on the top node, `+T α_kᵀ` on the platform;
- platform (small angles): `M ẍ = Σ T_k n_k`, `I ω̇ = Σ (b_k × n_k) T_k`, `θ̇ = ω`.

Modal damping ξ is set to zero in the modal model (the FE chain has no per-mode
damping); `h_h` and `b_r` are the prototype's. Run with `pytest -s` to see the errors.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp

import jaxhex

N_MODES = 4  # modes per rod in the modal model under test (the prototype's)
N_ELEMENTS = 60  # bar elements per rod in the FE reference
N_ELEMENTS_COARSE = 30  # for the FE convergence check
TOLERANCE = 0.01  # RMS error / RMS of the FE signal, per channel
ROD = 1  # the rod (1…6) that receives the impulse
AMPLITUDE = 10e-6  # m, half-sine drive length change
DURATION = 0.5e-3  # s, pulse length τ
DT = 0.05e-3  # s, output sampling
N_SAMPLES = 601  # 0…30 ms
TS = np.arange(N_SAMPLES) * DT
RTOL = 1e-10
CHANNELS = ("x", "y", "z", "psi", "theta", "phi")


# --- the FE reference (NumPy/SciPy only) ------------------------------------------


def parameters(model):
    """Plain NumPy copies of the physical parameters, and the kinematics from the
    joints: lengths `l_k`, axes `n_k` and the rows `α_k = [n_k, b_k × n_k]`."""
    g, r, p = model.geometry, model.rods, model.platform
    base = np.asarray(g.base_joints)
    top = np.asarray(g.platform_joints)
    rod = np.asarray(g.pole) + top - base
    length = np.linalg.norm(rod, axis=1)
    axis = rod / length[:, None]
    return {
        "length": length,
        "alpha": np.hstack([axis, np.cross(top, axis)]),
        "rod_mass": np.asarray(r.density) * np.asarray(r.area) * length,
        "C": np.asarray(r.stiffness.C),
        "m_j": np.asarray(r.joint_mass),
        "c_h": np.asarray(r.hinge_stiffness),
        "h_h": np.asarray(r.hinge_damping),
        "b_r": np.asarray(r.drive_damping),
        "mass": float(p.mass),
        "inertia": np.asarray(p.inertia),
    }


def bar_chain(stiffness, rod_mass, n_elements):
    """Element-by-element assembly of one rod: `(M, K, g)` over the nodes 0…n_e, with
    `g` the nodal load of a unit drive length change (eigenstrain `1/l`)."""
    n = n_elements + 1
    mass, stiff, load = np.zeros((n, n)), np.zeros((n, n)), np.zeros(n)
    k_e = stiffness * n_elements  # EA/l_e with EA/l = C
    m_e = rod_mass / n_elements
    for e in range(n_elements):
        idx = np.ix_([e, e + 1], [e, e + 1])
        stiff[idx] += k_e * np.array([[1.0, -1.0], [-1.0, 1.0]])
        mass[idx] += m_e / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])
        # Element force k_e (Δu − d/n_e): the eigenstrain part loads the element's
        # nodes with ∓k_e/n_e per unit d.
        load[[e, e + 1]] += k_e / n_elements * np.array([-1.0, 1.0])
    return mass, stiff, load


def fe_matrices(par, n_elements, rod):
    """Second-order FE system `M ÿ + D ẏ + K y = g d(t) + h ḋ(t)`.

    Unknowns: nodes 1…n_e of rods 1…6 (rod k's node j at `k n_e + j − 1`), then the
    platform's `X = (x, y, z, ψ, θ, φ)`. `rod` (1…6) is the driven rod.
    """
    nr = 6 * n_elements
    size = nr + 6
    mass, stiff, damp = (np.zeros((size, size)) for _ in range(3))
    g, h = np.zeros(size), np.zeros(size)
    plat = slice(nr, size)
    mass[plat, plat] = np.block(
        [[par["mass"] * np.eye(3), np.zeros((3, 3))], [np.zeros((3, 3)), par["inertia"]]]
    )
    for k in range(6):
        m_k, k_k, g_k = bar_chain(par["C"][k], par["rod_mass"][k], n_elements)
        dofs = slice(k * n_elements, (k + 1) * n_elements)
        mass[dofs, dofs] += m_k[1:, 1:]  # node 0 fixed (u_0 = 0)
        stiff[dofs, dofs] += k_k[1:, 1:]
        top = (k + 1) * n_elements - 1
        mass[top, top] += par["m_j"][k]
        damp[top, top] += par["b_r"][k]  # −b_r (u̇_R − ḋ)
        if k == rod - 1:
            g[dofs] += g_k[1:]
            h[top] += par["b_r"][k]
        # Hinge spring-damper between u_R and η = α_k X.
        w = np.zeros(size)
        w[top] = 1.0
        w[plat] = -par["alpha"][k]
        stiff += par["c_h"][k] * np.outer(w, w)
        damp += par["h_h"][k] * np.outer(w, w)
    return mass, stiff, damp, g, h


def drive(t):
    """Half-sine `d(t) = A sin(πt/τ)` on [0, τ] and its rate."""
    w = np.pi / DURATION
    return AMPLITUDE * np.sin(w * t), AMPLITUDE * w * np.cos(w * t)


def fe_simulate(par, n_elements, rod=ROD, ts=TS):
    """Platform trajectory `X(ts)` (n, 6) of the FE model from rest.

    First-order form `y = (u, v)`, `u̇ = v`, `v̇ = −M⁻¹K u − M⁻¹D v + M⁻¹(g d + h ḋ)`,
    with dense matrices. Solved on [0, τ] (pulse) and [τ, t_end] (free) so that the
    jumps of ḋ fall on interval ends.
    """
    mass, stiff, damp, g, h = fe_matrices(par, n_elements, rod)
    size = mass.shape[0]
    a_u = -np.linalg.solve(mass, stiff)
    a_v = -np.linalg.solve(mass, damp)
    b_d, b_r = np.linalg.solve(mass, g), np.linalg.solve(mass, h)

    def free(t, y):
        u, v = y[:size], y[size:]
        return np.concatenate([v, a_u @ u + a_v @ v])

    def forced(t, y):
        d, d_rate = drive(t)
        dy = free(t, y)
        dy[size:] += b_d * d + b_r * d_rate
        return dy

    # Scaled absolute tolerances, 1e-11 of the scales A (displacements, i.e. 1e-16 m)
    # and Aπ/τ (velocities).
    atol = 1e-11 * AMPLITUDE * np.repeat([1.0, np.pi / DURATION], size)
    opts = dict(method="DOP853", rtol=RTOL, atol=atol, max_step=DURATION / 4)
    inside = ts < DURATION
    first = solve_ivp(
        forced,
        (0.0, DURATION),
        np.zeros(2 * size),
        t_eval=np.append(ts[inside], DURATION),
        **opts,
    )
    second = solve_ivp(free, (DURATION, ts[-1]), first.y[:, -1], t_eval=ts[~inside], **opts)
    assert first.success and second.success
    y = np.concatenate([first.y[:, :-1], second.y], axis=1)
    return y[size - 6 : size].T


# --- the modal model under test -----------------------------------------------------


def jaxhex_simulate(model, n_modes, rod=ROD, ts=TS):
    model = eqx.tree_at(lambda m: m.rods.modal_damping, model, jnp.zeros((6, n_modes)))
    excitation = jaxhex.Excitation(jaxhex.impulse(rod=rod, amplitude=AMPLITUDE, duration=DURATION))
    traj = jaxhex.simulate(model, excitation, jnp.asarray(ts), rtol=RTOL, atol=1e-16)
    return np.asarray(traj.X)


def relative_error(x, ref):
    """RMS error / RMS of the reference, per channel."""
    return np.sqrt(np.mean((x - ref) ** 2, axis=0) / np.mean(ref**2, axis=0))


def show(label, err):
    cells = "  ".join(f"{c}={e:.2e}" for c, e in zip(CHANNELS, err))
    print(f"{label}: {cells}")
