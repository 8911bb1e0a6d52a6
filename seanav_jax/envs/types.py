"""Pytrees that flow through the environment: obstacles, observations, transitions.

Lengths are metres, angles radians, times seconds. ``K`` is the fixed number of
obstacle slots of a compiled scene; unused slots are inactive and parked far away.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

PARK_XY = 1.0e3  # where inactive obstacle slots sit (m); far beyond any ray or body


class Obstacles(NamedTuple):
    """K planar obstacles, each an oriented box or a circle (pillar), extruded upwards.

    center: (..., K, 2) m, world frame.
    half: (..., K, 2) m, box half extents along its own x/y axes (circles: (r, r)).
    yaw: (..., K) rad, box orientation (ignored for circles).
    is_circle: (..., K) bool.
    active: (..., K) bool; inactive slots never hit rays or bodies.
    velocity: (..., K, 2) m/s, for dynamic arenas (zero when static).
    """

    center: jax.Array
    half: jax.Array
    yaw: jax.Array
    is_circle: jax.Array
    active: jax.Array
    velocity: jax.Array

    @property
    def radius(self) -> jax.Array:
        """Circle radius (m), shape (..., K); equals half[..., 0]."""
        return self.half[..., 0]


def empty_obstacles(k: int) -> Obstacles:
    """K inactive obstacle slots, parked."""
    return Obstacles(
        center=jnp.full((k, 2), PARK_XY, jnp.float32),
        half=jnp.full((k, 2), 0.1, jnp.float32),
        yaw=jnp.zeros((k,), jnp.float32),
        is_circle=jnp.zeros((k,), bool),
        active=jnp.zeros((k,), bool),
        velocity=jnp.zeros((k, 2), jnp.float32),
    )


class Scene(NamedTuple):
    """One arena: its obstacles (walls included) and its half size.

    obstacles: Obstacles with K slots.
    half_size: (2,) m, the arena spans [-half_size, half_size] around its centre.
    origin: (2,) m, the arena centre in the world frame.
    """

    obstacles: Obstacles
    half_size: jax.Array
    origin: jax.Array


class Trial(NamedTuple):
    """A start pose and a goal. start: (3,) = (x, y, yaw); goal: (2,).

    path: (n, n) float16 m, the shortest-path distance from each cell of the room's
    free-space grid to the goal (``path_guide.distance_to_goal``), drawn with the training
    rooms of ``reward.guide_path``; None elsewhere (evaluation arenas, scene files).
    """

    start: jax.Array
    goal: jax.Array
    path: jax.Array | None = None


class Observation(NamedTuple):
    """What the policy sees (§3.2), newest frame last along the history axis.

    rays: (..., H_rho, 31) log-scaled ray distances, log(clip(d, 0.1, 5.0)).
    proprio: (..., H_i, 12) = gravity (3), previous action (3), lin vel (3), ang vel (3), robot frame.
    goal: (..., 2) m, relative goal position in the robot frame (refreshed at 10 Hz).
    memory: (..., 2) = (m behind the episode's least goal distance, s since it last fell),
    refreshed with the goal, with ``sensor.progress_memory`` (``envs/progress_memory.py``);
    None without it.
    visits: (..., K + 1) counts of the episode's breadcrumbs per sector around the heading and
    within ``visit_here`` m, refreshed with the goal, with ``sensor.visit_memory``
    (``envs/visit_memory.py``); None without it.
    critic: (..., 3) = (shortest-path distance to the goal m, straight-line distance m, 1 where
    the path is known else 0, when the first is the straight line), every step, with
    ``sensor.critic_path``; only the critic reads it (``networks.encode``); None without it.
    """

    rays: jax.Array
    proprio: jax.Array
    goal: jax.Array
    memory: jax.Array | None = None
    visits: jax.Array | None = None
    critic: jax.Array | None = None


class Transition(NamedTuple):
    """One environment step, as the trainer stores it.

    obs: Observation before the action; next_obs: the observation the action led to,
    taken before any automatic reset (the bootstrap target and Eq. 4's s_{t+1}).
    reward: (...,) total reward; terms: dict name -> (...,) weighted reward per term.
    terminated: (...,) bool, episode ended by the task (goal dwell / reach).
    truncated: (...,) bool, episode cut by the time limit (bootstrapped).
    metrics: dict of per-env diagnostics (collision, success, distance, ...).
    """

    obs: Observation
    action: jax.Array
    reward: jax.Array
    next_obs: Observation
    terminated: jax.Array
    truncated: jax.Array
    terms: dict[str, Any]
    metrics: dict[str, Any]
