"""The observation model: what a record's channels measure, predicted from the motion.

A record measures pose channels (`x, y, z, psi, theta, phi`, copied from the platform
coordinates), laser-sensor channels `s1…sK` and rod channels `r1…rK`. A laser sensor
reads the displacement of its platform point `b` (platform axes, origin at the pole)
along its unit beam direction `e` (base axes), `s = e · (Δp + (R − I) b)`, with `R` the
exact rotation of the pose's rotation vector (paper 000: laser triangulation sensors,
2 mm range, 0.2 µm noise, 0.5 ms sampling). A rod sensor reads rod k's axial field at a
position `ξ = x/l` along it (0 at the base end): the displacement
`u = u_0 (1 − ξ) + u_R ξ + Σ q_i φ_i(x)` (a laser on a target clamped to the rod; at
`ξ = ½` paper 000's midsection displacement), the elastic strain `∂u/∂x − d/l` (a
strain gauge) or the acceleration `ü` (an accelerometer), from the full state of the
simulated system (`AbstractModalRodModel.field`). Each channel has a noise standard
deviation `σ`, the weight of its residuals in identification.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._base._compile import jit
from ._rotation import rotation_matrix_from_vector

POSE_CHANNELS = ("x", "y", "z", "psi", "theta", "phi")
# The papers' laser triangulation sensor: the defaults of a sensor table.
SENSOR_DEFAULTS = {"range": 2.0e-3, "noise": 0.2e-6, "resolution": 0.0}
# σ of a pose channel (m or rad) when nothing states one: only the relative weighting
# matters then, the covariance is scaled by the residual variance.
POSE_NOISE = 1e-7
# What a rod sensor reads, with the unit of its readings.
ROD_KINDS = {"displacement": "m", "strain": "1", "acceleration": "m/s²"}


class Sensor(eqx.Module):
    """A laser displacement sensor (paper 000: laser triangulation).

    **Arguments:**

    - `name` (static): the CSV column, `"s1"`, `"s2"`, ….
    - `point`: `b`, the platform point the beam hits, platform axes, origin at the
      pole (m), shape `(3,)`.
    - `direction`: `e`, the beam direction in base axes, shape `(3,)`; normalised here.
    - `range`: full measuring range (m); readings lie in `[−range/2, +range/2]`.
    - `noise`: standard deviation of the reading noise (m).
    - `resolution`: quantisation step of the reading (m), 0 for none.
    """

    name: str = eqx.field(static=True)
    point: Float[Array, "3"]
    direction: Float[Array, "3"]
    range: Float[Array, ""]
    noise: Float[Array, ""]
    resolution: Float[Array, ""]

    def __init__(
        self,
        name: str,
        point: ArrayLike,
        direction: ArrayLike,
        range: ArrayLike = SENSOR_DEFAULTS["range"],
        noise: ArrayLike = SENSOR_DEFAULTS["noise"],
        resolution: ArrayLike = SENSOR_DEFAULTS["resolution"],
    ):
        point = jnp.asarray(point, dtype=float)
        direction = jnp.asarray(direction, dtype=float)
        if point.shape != (3,) or direction.shape != (3,):
            raise ValueError(
                f"Sensor {name!r}: point and direction must have shape (3,), got "
                f"{point.shape} and {direction.shape}"
            )
        norm = jnp.linalg.norm(direction)
        if not isinstance(norm, jax.core.Tracer) and not (
            math.isfinite(float(norm)) and float(norm) > 0
        ):
            raise ValueError(f"Sensor {name!r}: direction must be a finite non-zero vector")
        self.name = name
        self.point = point
        self.direction = direction / norm
        self.range = jnp.asarray(range, dtype=float)
        self.noise = jnp.asarray(noise, dtype=float)
        self.resolution = jnp.asarray(resolution, dtype=float)


class RodSensor(eqx.Module):
    """A sensor on a rod: its axial displacement, strain or acceleration at one position.

    **Arguments:**

    - `name` (static): the CSV column, `"r1"`, `"r2"`, ….
    - `rod` (static): the rod, 1…6.
    - `kind` (static): `"displacement"` (m), `"strain"` (1) or `"acceleration"` (m/s²).
    - `position`: `ξ = x/l`, the position along the rod from its base end, in [0, 1]
      (½: the midsection).
    - `range`: full measuring range (readings in `[−range/2, +range/2]`), > 0.
    - `noise`: standard deviation of the reading noise, > 0.
    - `resolution`: quantisation step of the reading, ≥ 0 (0 for none).

    Units of `range`, `noise` and `resolution` are those of `kind`.
    """

    name: str = eqx.field(static=True)
    rod: int = eqx.field(static=True)
    kind: str = eqx.field(static=True)
    position: Float[Array, ""]
    range: Float[Array, ""]
    noise: Float[Array, ""]
    resolution: Float[Array, ""]

    def __init__(self, name, rod, kind, position=0.5, range=2.0e-3, noise=0.2e-6, resolution=0.0):
        if kind not in ROD_KINDS:
            raise ValueError(
                f"RodSensor {name!r}: kind must be one of {list(ROD_KINDS)}, got {kind!r}"
            )
        if isinstance(rod, bool) or not isinstance(rod, int | np.integer) or not 1 <= rod <= 6:
            raise ValueError(f"RodSensor {name!r}: rod must be an integer 1…6, got {rod!r}")
        self.name, self.rod, self.kind = name, int(rod), kind
        self.position = jnp.asarray(position, dtype=float)
        self.range = jnp.asarray(range, dtype=float)
        self.noise = jnp.asarray(noise, dtype=float)
        self.resolution = jnp.asarray(resolution, dtype=float)

    @property
    def unit(self) -> str:
        """The unit of the readings: `"m"`, `"1"` or `"m/s²"`."""
        return ROD_KINDS[self.kind]


def rod_readings(system, excitation, ts, states, rod_sensors: Sequence[RodSensor]) -> Array:
    """Readings `(n, K)` of rod sensors along a trajectory of `system` (a `Hexapod` or a
    `RodRig`) under `excitation`: `states` is the trajectory's full state at `ts`
    (`simulate(..., outputs=("state",))`). Accelerations come from the system's rates
    at each sample. Pure JAX (jit, vmap, grad)."""
    if not rod_sensors:
        return jnp.zeros((jnp.shape(ts)[0], 0))
    variant = system.variant
    if not hasattr(variant, "field"):
        raise ValueError(
            f"rod channels: variant={variant.name!r} has no axial field along the rod; use "
            "a modal variant (consistent, static_correction)"
        )
    rods = jnp.array([s.rod - 1 for s in rod_sensors])
    positions = jnp.stack([s.position for s in rod_sensors])
    kinds = list(ROD_KINDS)
    pick = jnp.array([kinds.index(s.kind) for s in rod_sensors])
    columns = jnp.arange(len(rod_sensors))

    def one(t, state):
        rod_state, rates, inputs = system.rod_motion(t, state, excitation)
        fields = variant.field(
            system.rods, system.rod_lengths, rod_state, inputs, rates, rods, positions
        )
        return jnp.stack(fields)[pick, columns]

    return jax.vmap(one)(jnp.asarray(ts, dtype=float), states)


def _readings_one(x, points, directions):
    # (R − I) first, Δp last: a pure translation reads exactly e·Δp.
    rot_minus_eye = rotation_matrix_from_vector(x[3:6]) - jnp.eye(3)
    moved = points @ rot_minus_eye.T + x[:3]  # Δp + (R − I) b, one row per sensor
    return jnp.sum(directions * moved, axis=-1)


@jit
def _readings_flat(flat, points, directions):
    # Compiled once per shape; eagerly, the vmapped rotation costs a dispatch per op.
    return jax.vmap(_readings_one, in_axes=(0, None, None))(flat, points, directions)


def sensor_readings(
    X: Float[ArrayLike, "*n 6"],
    sensors_point: Float[ArrayLike, "K 3"],
    sensors_direction: Float[ArrayLike, "K 3"],
) -> Float[Array, "*n K"]:
    """Readings `s_j = e_j · (Δp + (R − I) b_j)` (m) of K sensors along a pose trajectory.

    `X`: poses `(x, y, z, ψ, θ, φ)` (m, rad), shape `(n, 6)` (or `(6,)`); the rotation
    part is a rotation vector and `R` its exact rotation matrix. `sensors_point`: the
    points `b_j` in platform axes (m), `(K, 3)`; `sensors_direction`: unit beam
    directions `e_j` in base axes, `(K, 3)` (not renormalised here). Pure JAX: jit,
    vmap and grad apply.
    """
    X = jnp.asarray(X, dtype=float)
    points = jnp.asarray(sensors_point, dtype=float)
    directions = jnp.asarray(sensors_direction, dtype=float)
    if X.shape[-1:] != (6,):
        raise ValueError(f"sensor_readings: X must have shape (n, 6), got {X.shape}")
    if points.ndim != 2 or points.shape[1] != 3 or directions.shape != points.shape:
        raise ValueError(
            "sensor_readings: sensors_point and sensors_direction must both have shape "
            f"(K, 3), got {points.shape} and {directions.shape}"
        )
    out = _readings_flat(X.reshape(-1, 6), points, directions)
    return out.reshape(X.shape[:-1] + (points.shape[0],))


def pose_channels(X: Float[ArrayLike, "*n 6"], names: Sequence[str]) -> Float[Array, "*n k"]:
    """The columns `names` (any of `x, y, z, psi, theta, phi`, in that given order) of
    a pose trajectory `X` (n, 6)."""
    X = jnp.asarray(X, dtype=float)
    unknown = [n for n in names if n not in POSE_CHANNELS]
    if unknown:
        raise ValueError(
            f"pose_channels: unknown channel(s) {unknown}; choose from {POSE_CHANNELS}"
        )
    return X[..., np.array([POSE_CHANNELS.index(n) for n in names], dtype=int)]


def predict_channels(
    X: Float[ArrayLike, "*n 6"],
    record_like: Any,
    rod_values: Float[ArrayLike, "*n r"] | None = None,
) -> Float[Array, "*n k"]:
    """The measured channels of a record, in its CSV order, from a pose trajectory `X`.

    `record_like`: a `Record` or an `Observation`, or anything with `channels` (names:
    pose channels, `s`-channels, `r`-channels), `sensors` (a `Sensor` per `s`-channel)
    and, with rod channels, `rod_sensors` (a `RodSensor` per `r`-channel) whose readings
    are `rod_values` (`rod_readings`, one column per rod sensor in that order). Pose
    channels are copied from `X`, `s`-channels are `sensor_readings`. The result is
    comparable with `record.values` when `X` is sampled at `record.ts`. Pure JAX in
    `X` (jit/vmap/grad); close over the record or pass it through `eqx.filter_jit`.
    """
    X = jnp.asarray(X, dtype=float)
    channels = tuple(record_like.channels)
    by_name = {s.name: s for s in record_like.sensors}
    rod_names = [s.name for s in getattr(record_like, "rod_sensors", ())]
    sensor_names = [c for c in channels if c not in POSE_CHANNELS and c not in rod_names]
    missing = [c for c in sensor_names if c not in by_name]
    if missing:
        raise ValueError(
            f"predict_channels: channel(s) {missing} are neither pose channels "
            f"{POSE_CHANNELS} nor named by a sensor"
        )
    used_rods = [c for c in channels if c in rod_names]
    if used_rods and rod_values is None:
        raise ValueError(
            f"predict_channels: rod channel(s) {used_rods} need the rod readings "
            "(Observation.predict_trajectory, or pass rod_values from rod_readings)"
        )
    parts = [X]
    if sensor_names:
        points = jnp.stack([by_name[c].point for c in sensor_names])
        directions = jnp.stack([by_name[c].direction for c in sensor_names])
        parts.append(sensor_readings(X, points, directions))
    if rod_names and rod_values is not None:
        parts.append(jnp.asarray(rod_values, dtype=float))
    full = jnp.concatenate(parts, axis=-1)
    n_s = len(sensor_names)
    index = [
        POSE_CHANNELS.index(c)
        if c in POSE_CHANNELS
        else (6 + n_s + rod_names.index(c) if c in rod_names else 6 + sensor_names.index(c))
        for c in channels
    ]
    return full[..., np.array(index, dtype=int)]


# --------------------------------------------------------------------------------------
# The record
# --------------------------------------------------------------------------------------


class Observation(eqx.Module):
    """What a record measures, as the loss needs it.

    - `channels` (static): the measured channels in order (pose channels, `s`-channels
      and `r`-channels).
    - `sensors`: one `Sensor` per `s`-channel, in order.
    - `sigma`: the noise standard deviation of each channel (its unit), `(k,)`: the
      noise its sidecar table states (a pose channel's `[[pose]]` table, a sensor's or
      rod sensor's `noise`), else the placeholder `POSE_NOISE`.
    - `noise_known` (static): every σ is a stated noise, so residuals in units of σ are
      standard normal for an adequate model; otherwise σ only weights channels.
    - `rod_sensors`: one `RodSensor` per `r`-channel, in order.

    `predict(X)` maps a pose trajectory `(n, 6)` to the channels `(n, k)` of a record
    without rod channels; `predict_trajectory` maps a simulated trajectory (with its
    full state when `needs_state`) to all channels.
    """

    channels: tuple[str, ...] = eqx.field(static=True)
    sensors: tuple[Sensor, ...]
    sigma: Float[Array, " k"]
    noise_known: bool = eqx.field(static=True, default=False)
    rod_sensors: tuple[RodSensor, ...] = ()

    @property
    def needs_state(self) -> bool:
        """Rod channels are measured: the prediction needs the trajectory's full state."""
        return bool(self.rod_sensors)

    def predict(self, X: Float[ArrayLike, "*n 6"]) -> Float[Array, "*n k"]:
        """The channels from a pose trajectory `X` (m, rad); no rod channels."""
        return predict_channels(X, self)

    def predict_trajectory(self, system, excitation, trajectory) -> Float[Array, "n k"]:
        """The channels from a `Trajectory` of `system` (a `Hexapod` or a `RodRig`)
        under `excitation`; rod channels need `trajectory.state`."""
        rod_values = None
        if self.rod_sensors:
            if trajectory.state is None:
                raise ValueError(
                    "Observation.predict_trajectory: rod channels need the full state "
                    "(simulate with outputs=('state',))"
                )
            rod_values = rod_readings(
                system, excitation, trajectory.ts, trajectory.state, self.rod_sensors
            )
        return predict_channels(trajectory.X, self, rod_values)


def observation(
    channels: Sequence[str],
    sensors: Sequence[Sensor],
    rod_sensors: Sequence[RodSensor] = (),
    pose_noise: dict[str, float] | None = None,
) -> Observation:
    """The `Observation` of `channels` measured by `sensors` and `rod_sensors`, pose
    channels with the noise `pose_noise[name]` (σ as in `Observation`)."""
    pose_noise = dict(pose_noise or {})
    stated = {s.name: float(s.noise) for s in (*sensors, *rod_sensors)}
    stated.update({k: float(v) for k, v in pose_noise.items()})
    sigma = np.array([stated.get(c, 0.0) for c in channels])
    known = bool(np.all(sigma > 0))
    sigma = np.where(sigma > 0, sigma, POSE_NOISE)
    return Observation(
        tuple(channels), tuple(sensors), jnp.asarray(sigma), known, tuple(rod_sensors)
    )
