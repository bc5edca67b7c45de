"""The linearised hexapod as a first-order state-space model `ẋ = A x + B u`,
`y = C x + D u`, for control design, observers and Bode plots in other libraries
(python-control, `scipy.signal`, harold): the same system `frf` evaluates.

Inputs enter the second-order form as `M z̈ + D ż + K z = B₀ u + B₁ u̇ + B₂ ü` (a drive
length change through the rod force `C e + b_r ė`, base motion also through the
inertial terms). A proper state-space model has no `u̇` or `ü`, so the state is shifted
by the input: `w = z − M⁻¹B₂ u` and `v = ẇ − M⁻¹B₁' u` with `B₁' = B₁ − D M⁻¹B₂` and
`B₀' = B₀ − K M⁻¹B₂`; then `(K + sD + s²M)⁻¹ (B₀ + sB₁ + s²B₂)` is exactly
`C (sI − A)⁻¹ B + D` (the feedthrough `D` is `S M⁻¹B₂`, the base's inertial part).
With force and drive inputs the shift is zero and `x = (z, ż)`.
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._base._errors import InputError
from .._physics._model import Hexapod
from .._physics._observation import ROD_KINDS, Observation
from .._physics._rods._rod import RodInputs
from ._modal import POSE_LABELS, _assemble, _input_forces, _select, coordinate_labels


class StateSpace(eqx.Module):
    """A continuous-time state-space model `ẋ = A x + B u`, `y = C x + D u` (SI units,
    time in s), unpacked as `A, B, C, D = jaxhex.to_state_space(...)`.

    **Fields:** `A` `(2n, 2n)` (1/s), `B` `(2n, m)`, `C` `(p, 2n)`, `D` `(p, m)`, NumPy
    arrays; `states` (the coordinates of `coordinate_labels` then their rates, `d…`;
    with base inputs the state is shifted by the input, see the module docs), `inputs`,
    `outputs` (names) and `input_units`.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...] = eqx.field(static=True)
    inputs: tuple[str, ...] = eqx.field(static=True)
    outputs: tuple[str, ...] = eqx.field(static=True)
    input_units: tuple[str, ...] = eqx.field(static=True)

    def __iter__(self):
        return iter((self.A, self.B, self.C, self.D))

    def frequency_response(self, freqs) -> np.ndarray:
        """`C (j2πf I − A)⁻¹ B + D`, `(f, out, in)` as `frf`'s `response` (f in Hz)."""
        freqs = np.atleast_1d(np.asarray(freqs, dtype=float))
        eye = np.eye(self.A.shape[0])
        return np.stack(
            [
                self.C @ np.linalg.solve(2j * np.pi * f * eye - self.A, self.B) + self.D
                for f in freqs
            ]
        )


def _rod_rows(model: Hexapod, rod_sensors):
    """The rod channels' readings as `G_z z + G_a z̈ + G_d d + G_b u_0 + G_ab ü_0`
    (the rod model's axial field is linear in all of them): the five matrices."""
    from ._discrete import vector_to_state

    variant = model.variant
    if not hasattr(variant, "field"):
        raise InputError(f"to_state_space: rod channels need a modal rod model, not {variant.name}")
    n_c = variant.n_coordinates(model.n_modes)
    rods = jnp.array([s.rod - 1 for s in rod_sensors])
    positions = jnp.stack([jnp.asarray(s.position, dtype=float) for s in rod_sensors])
    pick = jnp.array([list(ROD_KINDS).index(s.kind) for s in rod_sensors])

    def reading(z, z_acc, drive, base, base_acc):
        zero = jnp.zeros_like(z)
        state = vector_to_state(jnp.concatenate([z, zero]), n_c).rods
        rates = vector_to_state(jnp.concatenate([zero, z_acc]), n_c).rods  # ü_R, q̈
        inputs = RodInputs(drive, jnp.zeros(6), base, jnp.zeros(6), base_acc)
        fields = variant.field(model.rods, model.rod_lengths, state, inputs, rates, rods, positions)
        return jnp.stack(fields)[pick, jnp.arange(len(rod_sensors))]

    n = 12 + 6 * n_c
    args = (jnp.zeros(n), jnp.zeros(n), jnp.zeros(6), jnp.zeros(6), jnp.zeros(6))
    return [np.asarray(g) for g in jax.jacfwd(reading, argnums=(0, 1, 2, 3, 4))(*args)]


def _output_matrix(model: Hexapod, outputs, labels, inputs):
    """`(S, S_acc, S_in, names)`: the outputs as `S z + S_acc z̈ + S_in u`."""
    n = len(labels)
    if isinstance(outputs, Observation):
        # The channels' Jacobian at rest: pose channels copy X, sensors are linearised.
        pose = [c for c in outputs.channels if c not in {s.name for s in outputs.rod_sensors}]
        obs = Observation(tuple(pose), outputs.sensors, jnp.ones(len(pose)))  # σ unused
        jac = jax.jacfwd(lambda x: obs.predict(x[None])[0])(jnp.zeros(6))
        rows = {
            c: np.concatenate([np.asarray(jac[k]), np.zeros(n - 6)]) for k, c in enumerate(pose)
        }
        zero_in = np.zeros(6 if isinstance(inputs, str) else len(inputs))
        acc = {c: np.zeros(n) for c in pose}
        direct = {c: zero_in for c in pose}
        if outputs.rod_sensors:
            g_z, g_a, g_d, g_b, g_ab = _rod_rows(model, outputs.rod_sensors)
            g_in = g_d if inputs == "drive" else g_b if inputs == "base" else None
            for k, s in enumerate(outputs.rod_sensors):
                rows[s.name], acc[s.name] = g_z[k], g_a[k]
                direct[s.name] = zero_in if g_in is None else g_in[k]
                if inputs == "base" and np.any(g_ab[k]):
                    acc[s.name] = np.nan * g_a[k]  # ü_0 feeds through: not proper
        names = tuple(outputs.channels)
        stack = [np.stack([d[c] for c in names]) for d in (rows, acc, direct)]
        return (*stack, names)
    if isinstance(outputs, str):
        if outputs not in ("pose", "all"):
            raise InputError(
                f"to_state_space: outputs must be 'pose', 'all', coordinate names or an "
                f"Observation, got {outputs!r}"
            )
        names = POSE_LABELS if outputs == "pose" else labels
    else:
        names = tuple(outputs)
    try:
        rows = _select(labels, names, "output coordinate(s)")
    except ValueError as e:
        raise InputError(str(e).replace("frf:", "to_state_space:")) from None
    S = np.zeros((len(rows), n))
    S[np.arange(len(rows)), rows] = 1.0
    return S, np.zeros_like(S), 0.0, names


def to_state_space(
    model: Hexapod,
    *,
    inputs: str | Sequence[str] = "force",
    outputs: str | Sequence[str] | Observation = "pose",
) -> StateSpace:
    """The linearised model (`assemble_linear`) as `(A, B, C, D)`.

    **Arguments:**

    - `model`: a `Hexapod` whose rods have a second-order form (consistent or static
      correction).
    - `inputs`: as `frf`'s — `"force"` (forces N, moments N·m on `x … phi`), `"drive"`
      (drive length changes `d1…d6`, m), `"base"` (base-end displacements `u01…u06`, m),
      or coordinate names that each receive a unit generalised force.
    - `outputs`: `"pose"` (`x … phi`, m and rad), `"all"` coordinates, coordinate names,
      or an `Observation` (a record's `observation()`): pose and laser-sensor channels
      (linearised about rest) and rod channels — displacement (m) and strain (1) with
      any input, acceleration (m/s²) with force inputs (with drive or base inputs its
      response grows with frequency: `InputError`).

    **Returns:** a `StateSpace` (unpacks to `A, B, C, D`). Its frequency response
    equals `frf(model, f, inputs=…, outputs=…)` at every `f` (Hz); python-control's
    `ss(A, B, C, D)` gives it as `(out, in, ω)` in rad/s.

    Raises `InputError` for unknown inputs or outputs, `ValueError` for the printed
    variant (no mass matrix).
    """
    system = _assemble(model)
    labels = coordinate_labels(model)
    if isinstance(inputs, str) and inputs not in ("force", "drive", "base"):
        raise InputError(
            f"to_state_space: inputs must be 'force', 'drive', 'base' or coordinate names, "
            f"got {inputs!r}"
        )
    try:
        b0, b1, b2, in_names, in_units = _input_forces(model, inputs, labels)
    except ValueError as e:
        raise InputError(str(e).replace("frf:", "to_state_space:")) from None
    M, Dm, K = (np.asarray(a) for a in (system.M, system.D, system.K))
    b0, b1, b2 = (np.asarray(b) for b in (b0, b1, b2))
    S, S_acc, S_in, out_names = _output_matrix(model, outputs, labels, inputs)
    accelerations = np.any(S_acc != 0, axis=1)
    if np.any(accelerations) and (np.any(b1) or np.any(b2) or np.any(np.isnan(S_acc))):
        bad = [c for c, a in zip(out_names, accelerations) if a]
        raise InputError(
            f"to_state_space: acceleration channels {bad} respond to {inputs!r} inputs "
            "through their rate or acceleration, which no (A, B, C, D) can hold (the "
            "response grows with frequency); use force inputs, or displacement and strain "
            "channels"
        )
    n = M.shape[0]
    shift2 = np.linalg.solve(M, b2)  # z = w + M⁻¹B₂ u
    b1p = b1 - Dm @ shift2
    b0p = b0 - K @ shift2
    shift1 = np.linalg.solve(M, b1p)  # ẇ = v + M⁻¹B₁' u
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), -np.linalg.solve(M, Dm)]])
    B = np.concatenate([shift1, np.linalg.solve(M, b0p - Dm @ shift1)])
    # y = S z + S_acc z̈ + S_in u, with z = w + M⁻¹B₂u and (force inputs only, when
    # S_acc ≠ 0) z̈ = −M⁻¹K z − M⁻¹D ż + M⁻¹B₀ u.
    C = np.concatenate([S, np.zeros_like(S)], axis=1) + S_acc @ A[n:]
    D = S @ shift2 + S_in + S_acc @ B[n:]
    states = labels + tuple(f"d{c}" for c in labels)
    return StateSpace(A, B, C, D, states, tuple(in_names), tuple(out_names), tuple(in_units))
