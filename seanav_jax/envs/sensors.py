"""Observation pieces (§3.2): log-scaled rays, proprio frames, and their histories."""
from __future__ import annotations

import jax
import jax.numpy as jnp

from seanav_jax.config import SensorConfig


def log_rays(distances: jax.Array, cfg: SensorConfig) -> jax.Array:
    """log(clip(d, ray_min, ray_max)) for distances (..., R) in metres."""
    return jnp.log(jnp.clip(distances, cfg.ray_min, cfg.ray_max))


def push_history(history: jax.Array, frame: jax.Array) -> jax.Array:
    """Drop the oldest frame, append ``frame`` as the newest (last) row: (H, D), (D,) -> (H, D)."""
    return jnp.concatenate([history[1:], frame[None]], axis=0)


def proprio_frame(gravity_body, prev_action, lin_vel_body, ang_vel_body) -> jax.Array:
    """The 12-d internal observation i_t: gravity (3), a_{t-1} (3), v (3), omega (3)."""
    return jnp.concatenate([gravity_body, prev_action, lin_vel_body, ang_vel_body], axis=-1)


def world_to_body(vec_xy: jax.Array, yaw: jax.Array) -> jax.Array:
    """Rotate world-frame planar vectors (..., 2) into the frame of a body at ``yaw``."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    return jnp.stack([c * vec_xy[..., 0] + s * vec_xy[..., 1], -s * vec_xy[..., 0] + c * vec_xy[..., 1]], -1)


def body_to_world(vec_xy: jax.Array, yaw: jax.Array) -> jax.Array:
    """Rotate body-frame planar vectors (..., 2) into the world frame."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    return jnp.stack([c * vec_xy[..., 0] - s * vec_xy[..., 1], s * vec_xy[..., 0] + c * vec_xy[..., 1]], -1)


def front_rays(directions: jax.Array, forward_xy: jax.Array) -> jax.Array:
    """(R,) bool: rays of world directions (R, 2) within ±90° of the heading ``forward_xy`` (2,).

    The tolerance keeps the paper's ±π/2 end rays, whose cosine is -4e-8 in float32."""
    return directions @ forward_xy > -1e-6


def clear_direction(distances: jax.Array, directions: jax.Array, forward_xy: jax.Array,
                    tie_tol: float = 0.05) -> jax.Array:
    """û_{i*}, the direction (2,) of the longest ray, for r_clear (Eq. 1).

    distances: (R,) m, capped at the ray range; directions: (R, 2) world unit vectors;
    forward_xy: (2,) heading. Rays within ``tie_tol`` m of the longest tie, and the tie goes
    to the ray nearest the heading. Without this, plain argmax takes the first capped ray,
    the rightmost one, wherever several rays see free space to the range limit: r_clear then
    paid for turning right in open space, not for driving on.
    """
    longest = distances >= jnp.max(distances) - tie_tol
    along = jnp.where(longest, directions @ forward_xy, -jnp.inf)
    return directions[jnp.argmax(along)]
