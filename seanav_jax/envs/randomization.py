"""Domain randomization of Table 5 as pure functions of a key.

Per episode: friction and mass (they change the servo response). Per step: command
noise and observation noise. Each switch in RandomizationConfig turns its row off.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from seanav_jax.config import RandomizationConfig, ServoConfig, BodyConfig


class Dynamics(NamedTuple):
    """Per-episode physical parameters: friction coefficient and trunk mass (kg)."""

    friction: jax.Array
    mass: jax.Array


def sample_dynamics(key, cfg: RandomizationConfig, servo: ServoConfig, body: BodyConfig) -> Dynamics:
    """Friction ~ U(friction_range), mass ~ nominal + U(-mass_delta, mass_delta)."""
    if not cfg.dynamics:
        return Dynamics(jnp.float32(servo.friction), jnp.float32(body.mass))
    kf, km = jax.random.split(key)
    friction = jax.random.uniform(kf, (), minval=cfg.friction_range[0], maxval=cfg.friction_range[1])
    mass = body.mass + jax.random.uniform(km, (), minval=-cfg.mass_delta, maxval=cfg.mass_delta)
    return Dynamics(friction, mass)


def command_noise(key, cfg: RandomizationConfig) -> jax.Array:
    """Additive noise on (cx, cy, cyaw): U(+-0.2) m/s, U(+-0.2) m/s, U(+-0.3) rad/s -> (3,)."""
    if not cfg.cmd_noise:
        return jnp.zeros(3)
    scale = jnp.array([cfg.cmd_lin_noise, cfg.cmd_lin_noise, cfg.cmd_ang_noise])
    return jax.random.uniform(key, (3,), minval=-1.0, maxval=1.0) * scale


def proprio_noise(key, cfg: RandomizationConfig) -> jax.Array:
    """Noise for the 12 proprio entries: gravity (3), previous action (3, none), lin vel (3),
    ang vel (3) -> (12,)."""
    if not cfg.obs_noise:
        return jnp.zeros(12)
    scale = jnp.concatenate([jnp.full(3, cfg.gravity_noise), jnp.zeros(3),
                             jnp.full(3, cfg.lin_vel_noise), jnp.full(3, cfg.ang_vel_noise)])
    return jax.random.uniform(key, (12,), minval=-1.0, maxval=1.0) * scale


def ray_noise(key, n_rays: int, cfg: RandomizationConfig) -> jax.Array:
    """Additive ray distance noise U(+-0.2) m -> (n_rays,)."""
    if not cfg.obs_noise:
        return jnp.zeros(n_rays)
    return jax.random.uniform(key, (n_rays,), minval=-cfg.ray_noise, maxval=cfg.ray_noise)


def drop_rays(key, distances: jax.Array, max_range: float, cfg: RandomizationConfig) -> jax.Array:
    """A sparse lidar: each ray (..., R) m misses with probability ``cfg.ray_dropout`` and then
    reads ``max_range`` (no return). Off (distances unchanged, no key used) at 0."""
    if cfg.ray_dropout <= 0.0:
        return distances
    return jnp.where(jax.random.bernoulli(key, cfg.ray_dropout, distances.shape), max_range, distances)
