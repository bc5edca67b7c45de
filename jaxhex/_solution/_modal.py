"""Modal analysis and frequency response of the linearised hexapod.

Both work on the second-order form `M z̈ + D ż + K z = f` of `assemble_linear`, whose
coordinates `z` are, in order (see `coordinate_labels`):

- `x, y, z` (m): pole displacement; `psi, theta, phi` (rad): small platform rotations;
- `u1 … u6` (m): axial displacement of each rod's top end `u_R`;
- `q1_1 … q6_N` (√kg·m): modal coordinate `i` of rod `k` (label `q{k}_{i}`), rod-major;
  the static-correction variant adds two residual coordinates per rod (`N + 2`).

The damping is not proportional (the hinge, drive and modal dampers act on different
coordinates), so the modes are those of the first-order system: complex eigenvalues
`λ = −ζ ω_n ± j ω_n sqrt(1 − ζ²)` and complex mode shapes.
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Complex, Float

from .._base._compile import jit
from .._physics._linear import LinearSystem, assemble_linear
from .._physics._model import Hexapod

POSE_LABELS = ("x", "y", "z", "psi", "theta", "phi")
_FORCE_UNITS = ("N", "N", "N", "N·m", "N·m", "N·m")
_assemble = jit(assemble_linear)


def coordinate_labels(model: Hexapod) -> tuple[str, ...]:
    """Names of the coordinates of `assemble_linear(model)`, in order (module docstring)."""
    n = model.variant.n_coordinates(model.n_modes)
    rods = tuple(f"u{k}" for k in range(1, 7))
    modal = tuple(f"q{k}_{i}" for k in range(1, 7) for i in range(1, n + 1))
    return POSE_LABELS + rods + modal


def _unit(label: str) -> str:
    if label in ("psi", "theta", "phi"):
        return "rad"
    if label.startswith("q"):
        return "√kg·m"
    return "m"


def coordinate_unit(label: str) -> str:
    """SI unit of a coordinate named by `coordinate_labels`."""
    return _unit(label)


class Modes(eqx.Module):
    """Damped modes of the linearised model, sorted by natural frequency.

    **Fields** (`r` oscillatory modes, `n` coordinates):

    - `frequency`: undamped natural frequencies `f_n = ω_n / 2π` (Hz), `(r,)`.
    - `damped_frequency`: `f_d = f_n sqrt(1 − ζ²)` (Hz), `(r,)`.
    - `damping_ratio`: `ζ = −Re λ / |λ|` (1), `(r,)`.
    - `eigenvalue`: `λ` with `Im λ > 0` (1/s), `(r,)`; each mode also has `conj(λ)`.
    - `shape`: mode shapes `φ` (complex), `(n, r)`: column `j` is the displacement part of
      the eigenvector of `λ_j` in the coordinates of `labels`, scaled so that
      `φᴴ M φ = 1` (SI units) and so that its largest mass-weighted entry is real and
      positive. The free response of mode `j` is `Re(c φ_j e^{λ_j t})`.
    - `platform_share`: fraction of the mode's kinetic energy `φᴴ M φ` carried by the
      platform coordinates `x … phi` (1), `(r,)`: ≈ 1 for platform modes, ≈ 0 for the
      rods' own axial modes.
    - `energy`: `|φ_i|² M_ii`, each coordinate's part of the mode's kinetic energy
      (diagonal of `M`; 1), `(n, r)`.
    - `overdamped`: the real eigenvalues (1/s), `(m,)`, sorted; `2n = 2r + m`.
    - `labels` (static): coordinate names (see `coordinate_labels`).
    """

    frequency: Float[Array, " r"]
    damped_frequency: Float[Array, " r"]
    damping_ratio: Float[Array, " r"]
    eigenvalue: Complex[Array, " r"]
    shape: Complex[Array, "n r"]
    platform_share: Float[Array, " r"]
    energy: Float[Array, "n r"]
    overdamped: Float[Array, " m"]
    labels: tuple[str, ...] = eqx.field(static=True)

    @property
    def platform_shape(self) -> Complex[Array, "6 r"]:
        """The platform rows `x … phi` of `shape`."""
        return self.shape[:6]

    def to_dataframe(self, *, shapes: bool = False):
        """The modes as a `pandas.DataFrame` (the `frames` extra), one row per mode
        (index `mode`, 1…r): `frequency` and `damped_frequency` (Hz), `damping_ratio`
        and `platform_share` (1), `dominant` (the coordinate with most of the mode's
        kinetic energy); with `shapes=True` also the complex platform shape entries
        `shape_x … shape_phi`. Units in `attrs["units"]`."""
        from .._base._frames import pandas

        pd = pandas()
        energy = np.asarray(self.energy)
        columns = {
            "frequency": np.asarray(self.frequency),
            "damped_frequency": np.asarray(self.damped_frequency),
            "damping_ratio": np.asarray(self.damping_ratio),
            "platform_share": np.asarray(self.platform_share),
            "dominant": [self.labels[int(i)] for i in np.argmax(energy, axis=0)],
        }
        units = {"frequency": "Hz", "damped_frequency": "Hz", "damping_ratio": "1"}
        units |= {"platform_share": "1", "dominant": ""}
        if shapes:
            for k, name in enumerate(self.labels[:6]):
                columns[f"shape_{name}"] = np.asarray(self.shape[k])
                units[f"shape_{name}"] = "φᴴMφ = 1"  # mass-normalised, SI
        index = pd.Index(np.arange(1, len(self.frequency) + 1), name="mode")
        frame = pd.DataFrame(columns, index=index)
        frame.attrs["units"] = units
        return frame

    def summary(self, max_modes: int | None = None) -> str:
        """A table: mode, `f_n` (Hz), `ζ` (%), platform energy share (%), and the
        coordinate that carries most of the mode's kinetic energy."""
        rows = [
            f"{'mode':>4} {'f_n (Hz)':>10} {'zeta (%)':>9} {'platform (%)':>12}  dominant",
        ]
        count = len(self.frequency) if max_modes is None else min(max_modes, len(self.frequency))
        energy = np.asarray(self.energy)
        for j in range(count):
            dominant = self.labels[int(np.argmax(energy[:, j]))]
            rows.append(
                f"{j + 1:>4} {float(self.frequency[j]):>10.2f} "
                f"{100 * float(self.damping_ratio[j]):>9.3f} "
                f"{100 * float(self.platform_share[j]):>12.1f}  {dominant}"
            )
        if len(self.overdamped):
            rows.append(
                f"overdamped (real) eigenvalues (1/s): "
                f"{', '.join(f'{float(v):.4g}' for v in self.overdamped)}"
            )
        return "\n".join(rows)


def _balanced(system: LinearSystem):
    """`L⁻¹` with `M = L Lᵀ`, and `K̃ = L⁻¹ K L⁻ᵀ`, `D̃ = L⁻¹ D L⁻ᵀ`."""
    chol = np.linalg.cholesky(np.asarray(system.M))
    l_inv = np.linalg.solve(chol, np.eye(chol.shape[0]))
    k_t = l_inv @ np.asarray(system.K) @ l_inv.T
    d_t = l_inv @ np.asarray(system.D) @ l_inv.T
    return chol, l_inv, 0.5 * (k_t + k_t.T), 0.5 * (d_t + d_t.T)


def modes(model: Hexapod, *, system: LinearSystem | None = None) -> Modes:
    """Natural frequencies, damping ratios and mode shapes of the linearised model.

    **Arguments:**

    - `model`: a `Hexapod` whose rods have a second-order form (consistent or static
      correction); the stiffness
      law is taken at zero amplitude, the kinematics linearised about the nominal pose
      (see `assemble_linear`).
    - `system`: optional, the `LinearSystem` to analyse instead of
      `assemble_linear(model)` (e.g. from `assemble_linear_damped`; then `labels` only
      names its first `12 + 6N` coordinates).

    **Returns:** a `Modes`, oscillatory modes sorted by `f_n`.

    Solved on the host with NumPy (LAPACK `geev`) in mass-normalised coordinates
    `y = Lᵀ z` (`M = L Lᵀ`), which keeps the problem well scaled whatever the units of the
    coordinates; not for use under `jit`. Raises `ValueError` for the printed variant
    (no mass matrix).
    """
    system = _assemble(model) if system is None else system
    chol, l_inv, k_t, d_t = _balanced(system)
    n = k_t.shape[0]
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-k_t, -d_t]])
    lam, vec = np.linalg.eig(a)
    scale = np.abs(lam).max()
    real = np.abs(lam.imag) <= 1e-12 * scale
    osc = np.flatnonzero((lam.imag > 0) & ~real)
    order = osc[np.argsort(np.abs(lam[osc]))]
    lam_o = lam[order]
    y = vec[:n, order]  # mass-normalised displacement coordinates
    y = y / np.linalg.norm(y, axis=0, keepdims=True)  # yᴴ y = φᴴ M φ = 1
    pivot = np.argmax(np.abs(y), axis=0)
    phase = y[pivot, np.arange(y.shape[1])]
    y = y * (np.abs(phase) / phase)[None, :]
    shape = l_inv.T @ y  # z = L⁻ᵀ y
    # The platform block of M is not coupled to the rods' block, so the platform's share
    # of φᴴ M φ is that of its own coordinates.
    m_pp = np.asarray(system.M)[:6, :6]
    share = np.real(np.einsum("ir,ij,jr->r", shape[:6].conj(), m_pp, shape[:6]))
    omega = np.abs(lam_o)
    zeta = -lam_o.real / omega
    labels = coordinate_labels(model)
    if len(labels) != n:
        labels = labels[:n] + tuple(f"z{i}" for i in range(len(labels), n))
    return Modes(
        frequency=jnp.asarray(omega / (2 * np.pi)),
        damped_frequency=jnp.asarray(lam_o.imag / (2 * np.pi)),
        damping_ratio=jnp.asarray(zeta),
        eigenvalue=jnp.asarray(lam_o),
        shape=jnp.asarray(shape),
        platform_share=jnp.asarray(share),
        energy=jnp.asarray(np.abs(shape) ** 2 * np.diag(np.asarray(system.M))[:, None]),
        overdamped=jnp.asarray(np.sort(lam[real].real)),
        labels=labels,
    )


class FrequencyResponse(eqx.Module):
    """Steady-state harmonic response of chosen coordinates to chosen inputs.

    **Fields:**

    - `freqs`: frequencies `f` (Hz), `(n_f,)`.
    - `response`: `H(f)` (complex), `(n_f, n_out, n_in)`: an input `Re(a e^{jωt})` on
      input `i` gives output `o` the motion `Re(H[:, o, i] a e^{jωt})`, `ω = 2π f`.
    - `outputs`, `inputs` (static): names of the output coordinates and of the inputs.
    - `input_units` (static): unit of each input (N, N·m or m).

    `unit(o, i)` is the unit of `response[:, o, i]` (e.g. `m/N` for a receptance).
    """

    freqs: Float[Array, " f"]
    response: Complex[Array, "f o i"]
    outputs: tuple[str, ...] = eqx.field(static=True)
    inputs: tuple[str, ...] = eqx.field(static=True)
    input_units: tuple[str, ...] = eqx.field(static=True)

    def unit(self, output: int, input: int) -> str:
        """Unit of `response[:, output, input]`."""
        num, den = _unit(self.outputs[output]), self.input_units[input]
        return "1" if num == den else f"{num}/{den}"

    def magnitude(self) -> Float[Array, "f o i"]:
        """`|H|`, in the units of `unit(o, i)`."""
        return jnp.abs(self.response)

    def phase(self) -> Float[Array, "f o i"]:
        """`arg H` (rad), in (−π, π]: the output leads the input by this angle."""
        return jnp.angle(self.response)


def _select(labels: Sequence[str], wanted, what: str) -> list[int]:
    index = {name: i for i, name in enumerate(labels)}
    unknown = [w for w in wanted if w not in index]
    if unknown:
        raise ValueError(
            f"frf: unknown {what} {unknown}; coordinates are {', '.join(labels[:12])}, "
            f"q1_1 … {labels[-1]}"
        )
    return [index[w] for w in wanted]


def _input_forces(model: Hexapod, inputs, labels):
    """`(B_0, B_1, B_2, names, units)`: the generalised force of unit input `i` is
    `B_0 + jω B_1 − ω² B_2` (columns)."""
    size = len(labels)
    if isinstance(inputs, str) and inputs in ("drive", "base"):
        from ._discrete import input_matrices  # the same matrices as the fast path

        b_e, b_rate, b_acc = input_matrices(model)
        zero = jnp.zeros_like(b_acc)
        # e = u_0 + d: a drive length change d enters through e only; base motion u_0
        # through e and through the acceleration ü_0 = −ω² u_0.
        b2 = zero if inputs == "drive" else b_acc
        prefix = "d" if inputs == "drive" else "u0"
        names = tuple(f"{prefix}{k}" for k in range(1, 7))
        return b_e, b_rate, b2, names, ("m",) * 6
    names = POSE_LABELS if isinstance(inputs, str) and inputs == "force" else tuple(inputs)
    if isinstance(inputs, str) and inputs != "force":
        raise ValueError(
            f"frf: inputs must be 'force', 'drive', 'base' or coordinate names, got {inputs!r}"
        )
    cols = _select(labels, names, "input coordinate(s)")
    b0 = jnp.zeros((size, len(cols))).at[jnp.asarray(cols), jnp.arange(len(cols))].set(1.0)
    units = tuple(
        _FORCE_UNITS[POSE_LABELS.index(n)]
        if n in POSE_LABELS
        else ("N" if n.startswith("u") else "N/√kg")
        for n in names
    )
    zero = jnp.zeros_like(b0)
    return b0, zero, zero, names, units


@jit
def _solve(m, d, k, b0, b1, b2, rows, omega):
    def one(w):
        dyn = k - w**2 * m + 1j * w * d
        force = b0 + 1j * w * b1 - w**2 * b2
        return jnp.linalg.solve(dyn, force.astype(dyn.dtype))[rows]

    return jax.vmap(one)(omega)


def frf(
    model: Hexapod,
    freqs: Float[ArrayLike, " f"],
    *,
    inputs: str | Sequence[str] = "force",
    outputs: str | Sequence[str] = "pose",
) -> FrequencyResponse:
    """Frequency response `H(f)` of the linearised model (`assemble_linear`).

    `H(ω) = S (K − ω² M + jω D)⁻¹ B(ω)`, with `S` selecting the outputs and `B(ω)` the
    generalised forces of unit inputs.

    **Arguments:**

    - `model`: a `Hexapod` whose rods have a second-order form (consistent or static
      correction).
    - `freqs`: frequencies (Hz).
    - `inputs`: `"force"` (default) — a generalised force on each platform coordinate:
      forces `x, y, z` (N) at the pole and moments `psi, theta, phi` (N·m), so `H` is
      the receptance (m/N, rad/N·m, …); `"drive"` — the drive length change `d_k` of each
      rod (m), the drive disturbance of the records; `"base"` — the base-end axial
      displacement `u_0k` of each rod (m); or a sequence of coordinate names
      (`coordinate_labels`) that each receive a unit generalised force.
    - `outputs`: `"pose"` (default; `x … phi`), `"all"`, or coordinate names.

    **Returns:** a `FrequencyResponse`; its `response` is ordered `(f, out, in)` over
    frequencies in Hz. python-control and `scipy.signal` order a MIMO response
    `(out, in, ω)` over ω in rad/s: `np.moveaxis(r.response, 0, -1)` at `ω = 2π f`.
    `to_state_space` gives the same system as `(A, B, C, D)`.

    The inputs `"drive"` and `"base"` enter as in the equations of motion: the rod force
    `C e + b_r ė` with `e = u_0 + d`, and for the base also the inertial terms
    `−(m_r/6) ü_0` and `−g⁰_i ü_0`. Differentiable with respect to the model's leaves.
    """
    system = _assemble(model)
    labels = coordinate_labels(model)
    if isinstance(outputs, str):
        if outputs not in ("pose", "all"):
            raise ValueError(
                f"frf: outputs must be 'pose', 'all' or coordinate names, got {outputs!r}"
            )
        out_names = POSE_LABELS if outputs == "pose" else labels
    else:
        out_names = tuple(outputs)
    rows = jnp.asarray(_select(labels, out_names, "output coordinate(s)"))
    b0, b1, b2, in_names, in_units = _input_forces(model, inputs, labels)
    freqs = jnp.atleast_1d(jnp.asarray(freqs, dtype=float))
    response = _solve(system.M, system.D, system.K, b0, b1, b2, rows, 2 * jnp.pi * freqs)
    return FrequencyResponse(freqs, response, out_names, in_names, in_units)
