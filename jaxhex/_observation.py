"""The observation model: what a record's channels measure, predicted from the pose.

A record measures pose channels (`x, y, z, psi, theta, phi`, copied from the platform
coordinates) and laser-sensor channels `s1…sK`. A sensor reads the displacement of its
platform point `b` (platform axes, origin at the pole) along its unit beam direction
`e` (base axes), `s = e · (Δp + (R − I) b)`, with `R` the exact rotation of the pose's
rotation vector (paper 000: laser triangulation sensors, 2 mm range, 0.2 µm noise,
0.5 ms sampling). Each channel has a noise standard deviation `σ`, the weight of its
residuals in identification.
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

from ._rotation import rotation_matrix_from_vector

POSE_CHANNELS = ("x", "y", "z", "psi", "theta", "phi")
# The papers' laser triangulation sensor: the defaults of a sensor table.
SENSOR_DEFAULTS = {"range": 2.0e-3, "noise": 0.2e-6, "resolution": 0.0}
# σ of a pose channel (m or rad) when nothing states one: only the relative weighting
# matters then, the covariance is scaled by the residual variance.
POSE_NOISE = 1e-7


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


def _readings_one(x, points, directions):
    # (R − I) first, Δp last: a pure translation reads exactly e·Δp.
    rot_minus_eye = rotation_matrix_from_vector(x[3:6]) - jnp.eye(3)
    moved = points @ rot_minus_eye.T + x[:3]  # Δp + (R − I) b, one row per sensor
    return jnp.sum(directions * moved, axis=-1)


@jax.jit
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


def predict_channels(X: Float[ArrayLike, "*n 6"], record_like: Any) -> Float[Array, "*n k"]:
    """The measured channels of a record, in its CSV order, from a pose trajectory `X`.

    `record_like`: a `Record`, or anything with `channels` (names: pose channels and
    `s`-channels) and `sensors` (a sequence of `Sensor`, one per `s`-channel). Pose
    channels are copied from `X`, `s`-channels are `sensor_readings`. The result is
    comparable with `record.values` when `X` is sampled at `record.ts`. Pure JAX in
    `X` (jit/vmap/grad); close over the record or pass it through `eqx.filter_jit`.
    """
    X = jnp.asarray(X, dtype=float)
    channels = tuple(record_like.channels)
    by_name = {s.name: s for s in record_like.sensors}
    sensor_names = [c for c in channels if c not in POSE_CHANNELS]
    missing = [c for c in sensor_names if c not in by_name]
    if missing:
        raise ValueError(
            f"predict_channels: channel(s) {missing} are neither pose channels "
            f"{POSE_CHANNELS} nor named by a sensor"
        )
    full = X
    if sensor_names:
        points = jnp.stack([by_name[c].point for c in sensor_names])
        directions = jnp.stack([by_name[c].direction for c in sensor_names])
        full = jnp.concatenate([X, sensor_readings(X, points, directions)], axis=-1)
    index = [
        POSE_CHANNELS.index(c) if c in POSE_CHANNELS else 6 + sensor_names.index(c)
        for c in channels
    ]
    return full[..., np.array(index, dtype=int)]


# --------------------------------------------------------------------------------------
# The record
# --------------------------------------------------------------------------------------


class Observation(eqx.Module):
    """What a record measures, as the loss needs it.

    - `channels` (static): the measured channels in order (pose channels and
      `s`-channels).
    - `sensors`: one `Sensor` per `s`-channel, in order.
    - `sigma`: the noise standard deviation of each channel (m or rad), `(k,)`: a
      sensor's `noise` (or `POSE_NOISE` if it is 0), `POSE_NOISE` for pose channels.
    - `noise_known` (static): every σ is a stated sensor noise, so residuals in units of
      σ are standard normal for an adequate model; otherwise σ only weights channels.

    `predict(X)` maps a pose trajectory `(n, 6)` to the channels `(n, k)`.
    """

    channels: tuple[str, ...] = eqx.field(static=True)
    sensors: tuple[Sensor, ...]
    sigma: Float[Array, " k"]
    noise_known: bool = eqx.field(static=True, default=False)

    def predict(self, X: Float[ArrayLike, "*n 6"]) -> Float[Array, "*n k"]:
        """The channels from a pose trajectory `X` (m, rad)."""
        return predict_channels(X, self)


def observation(channels: Sequence[str], sensors: Sequence[Sensor]) -> Observation:
    """The `Observation` of `channels` measured by `sensors` (σ as in `Observation`)."""
    by_name = {s.name: s for s in sensors}
    sigma = np.array([float(by_name[c].noise) if c in by_name else POSE_NOISE for c in channels])
    known = all(c in by_name and float(by_name[c].noise) > 0 for c in channels)
    sigma = np.where(sigma > 0, sigma, POSE_NOISE)
    return Observation(tuple(channels), tuple(sensors), jnp.asarray(sigma), known)
