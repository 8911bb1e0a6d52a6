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
