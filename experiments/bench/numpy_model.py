"""The prototype's vector field in plain NumPy, as a user would write it for SciPy.

An independent transcription of jaxhex's default model (consistent modal rods, linear
small-angle kinematics, linear rod stiffness; docs/model.md) on a flat state vector,
the baseline of experiments/bench/bench.py. It shares no code with jaxhex: only the
numbers (joints, masses, stiffnesses) are read from a `Hexapod`.

State layout (length 24 + 12 N):
`[p (3), ṗ (3), angles (3), ω (3), u_R (6), u̇_R (6), q (6N, rod-major), q̇ (6N)]`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class NumpyHexapod:
    """Parameters of the linear-kinematics consistent-rod hexapod (SI units).

    `base_joints`, `platform_joints` (6, 3) m; `pole` (3,) m; `mass` kg; `inertia`
    (3, 3) kg·m²; per-rod (6,): `density` kg/m³, `area` m², `joint_mass` kg,
    `hinge_stiffness` N/m, `hinge_damping` N·s/m, `drive_damping` N·s/m, `C` N/m;
    `modal_damping` (6, N).
    """

    base_joints: np.ndarray
    platform_joints: np.ndarray
    pole: np.ndarray
    mass: float
    inertia: np.ndarray
    density: np.ndarray
    area: np.ndarray
    joint_mass: np.ndarray
    hinge_stiffness: np.ndarray
    hinge_damping: np.ndarray
    drive_damping: np.ndarray
    modal_damping: np.ndarray
    C: np.ndarray

    @classmethod
    def from_jaxhex(cls, model) -> NumpyHexapod:
        """Copy the numbers out of a jaxhex `Hexapod` (linear stiffness)."""
        g, r = model.geometry, model.rods

        def a(x):
            return np.array(x, dtype=float)

        return cls(
            base_joints=a(g.base_joints),
            platform_joints=a(g.platform_joints),
            pole=a(g.pole),
            mass=float(model.platform.mass),
            inertia=a(model.platform.inertia),
            density=a(r.density),
            area=a(r.area),
            joint_mass=a(r.joint_mass),
            hinge_stiffness=a(r.hinge_stiffness),
            hinge_damping=a(r.hinge_damping),
            drive_damping=a(r.drive_damping),
            modal_damping=a(r.modal_damping),
            C=a(r.stiffness.C),
        )

    @property
    def n_modes(self) -> int:
        return self.modal_damping.shape[1]

    @property
    def size(self) -> int:
        return 24 + 12 * self.n_modes


class HalfSinePulses:
    """`A_k sin(π (t − t_k)/τ_k)` on `[t_k, t_k + τ_k]`, else 0, with its two time
    derivatives (m, m/s, m/s²)."""

    def __init__(self, amplitude, start, duration):
        self.amplitude = np.broadcast_to(np.asarray(amplitude, float), (6,))
        self.start = np.broadcast_to(np.asarray(start, float), (6,))
        self.duration = np.broadcast_to(np.asarray(duration, float), (6,))

    def __call__(self, t):
        phase = (t - self.start) / self.duration
        inside = (phase >= 0.0) & (phase <= 1.0)
        w = np.pi / self.duration
        s, c = np.sin(np.pi * phase), np.cos(np.pi * phase)
        a = np.where(inside, self.amplitude, 0.0)
        return a * s, a * w * c, -a * w * w * s


class Harmonic:
    """`A_k sin(ω_k t + ψ_k)` and its two time derivatives."""

    def __init__(self, amplitude, omega, phase=0.0):
        self.amplitude = np.broadcast_to(np.asarray(amplitude, float), (6,))
        self.omega = np.broadcast_to(np.asarray(omega, float), (6,))
        self.phase = np.broadcast_to(np.asarray(phase, float), (6,))

    def __call__(self, t):
        arg = self.omega * t + self.phase
        s, c = np.sin(arg), np.cos(arg)
        return (
            self.amplitude * s,
            self.amplitude * self.omega * c,
            -self.amplitude * self.omega**2 * s,
        )


def _none(t):
    z = np.zeros(6)
    return z, z, z


def make_vector_field(p: NumpyHexapod, drive=None, base=None):
    """`f(t, y) -> dy/dt` for `scipy.integrate.solve_ivp`; `drive` and `base` map `t` to
    `(value, rate, accel)` of the drive length change `d` and the base motion `u_0`.

    Everything that does not depend on the state is computed once here.
    """
    drive = _none if drive is None else drive
    base = _none if base is None else base
    n = p.n_modes
    rod = p.pole + p.platform_joints - p.base_joints
    length = np.linalg.norm(rod, axis=1)
    axis = rod / length[:, None]
    arm_x_axis = np.cross(p.platform_joints, axis)  # b_k × n_k
    alpha = np.hstack([axis, arm_x_axis])  # η = α X (paper 000 eq. 12)
    inertia_inv = np.linalg.inv(p.inertia)
    m_r = p.density * p.area * length
    i = np.arange(1, n + 1, dtype=float)
    freq = i[None, :] * np.pi * np.sqrt(p.C / m_r)[:, None]  # p_i = iπ√(C/m_r)
    g_top = np.sqrt(2 * m_r)[:, None] * (-1.0) ** (i + 1) / (i * np.pi)
    g_base = np.sqrt(2 * m_r)[:, None] / (i * np.pi)
    m_eff = p.joint_mass + m_r * (1.0 / 3.0 - 2.0 / np.pi**2 * np.sum(1.0 / i**2))
    damp = 2.0 * p.modal_damping * freq
    freq2 = freq**2
    c_h, h_h, b_r, c = p.hinge_stiffness, p.hinge_damping, p.drive_damping, p.C
    k = 6 * n

    def f(t, y):
        x = np.concatenate([y[0:3], y[6:9]])
        x_rate = np.concatenate([y[3:6], y[9:12]])
        top, top_rate = y[12:18], y[18:24]
        q = y[24 : 24 + k].reshape(6, n)
        q_rate = y[24 + k :].reshape(6, n)
        d, d_rate, _ = drive(t)
        u0, u0_rate, u0_accel = base(t)
        # hinge forces T = c_h (u_R − η) + h_h (u̇_R − η̇), platform wrench αᵀ T
        force = c_h * (top - alpha @ x) + h_h * (top_rate - alpha @ x_rate)
        wrench = alpha.T @ force
        # rods: Schur complement of the (1 + N) mass matrix on ü_R
        elong = top - u0 - d
        elong_rate = top_rate - u0_rate - d_rate
        rhs_top = -(m_r / 6.0) * u0_accel - c * elong - b_r * elong_rate - force
        rhs_q = -g_base * u0_accel[:, None] - damp * q_rate - freq2 * q
        top_accel = (rhs_top - np.sum(g_top * rhs_q, axis=1)) / m_eff
        q_accel = rhs_q - g_top * top_accel[:, None]
        return np.concatenate(
            [
                y[3:6],
                wrench[:3] / p.mass,
                y[9:12],
                inertia_inv @ wrench[3:],
                top_rate,
                top_accel,
                q_rate.ravel(),
                q_accel.ravel(),
            ]
        )

    return f
