"""A tiny, fast point-goal environment with the navigation env's interface, for testing PPO.

A holonomic point with a heading drives to a goal 1-2 m away inside a square arena. The
command (cx, cy, cyaw) is saturated and applied directly (no lag) in the robot frame.
Observations have the real structure with small sizes: rays (H_rho, R) are log distances to
the arena walls, proprio (H_i, 12) = gravity (3), previous command (3), lin vel (3), ang vel (3),
goal (2) the relative goal in the robot frame.

Reward per step: progress = (d_{t-1} - d_t) / (v_max dt) (1 when driving straight at full
speed) plus ``reach_bonus`` on arrival. terminated: within ``goal_radius`` of the goal;
truncated: ``episode_steps`` reached. Auto-reset by ``where``; ``Transition.next_obs`` is the
pre-reset observation.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from seanav_jax.envs.types import Observation, Transition

RAY_MIN, RAY_MAX = 0.1, 5.0  # m, as the real sensor


class PointGoalState(NamedTuple):
    """pos (2,) m world; yaw () rad; cmd (3,) last saturated command; goal (2,) m world;
    t () int32 steps into the episode; obs Observation; key PRNG key for the next reset."""

    pos: jax.Array
    yaw: jax.Array
    cmd: jax.Array
    goal: jax.Array
    t: jax.Array
    obs: Observation
    key: jax.Array


class PointGoalEnv:
    """Point-mass goal reaching. All settings are static Python values."""

    action_size = 3

    def __init__(
        self,
        *,
        dt: float = 0.1,  # s per step
        episode_steps: int = 40,  # time limit (truncation)
        goal_radius: float = 0.25,  # m, reaching terminates
        goal_range: tuple[float, float] = (1.0, 2.0),  # m, initial goal distance
        arena_half: float = 3.0,  # m, square arena [-a, a]^2 around the start
        v_max: float = 1.0,  # m/s, |cx|, |cy| saturation
        yaw_rate_max: float = 2.0,  # rad/s
        reach_bonus: float = 5.0,
        n_rays: int = 8,
        ray_history: int = 2,
        proprio_history: int = 3,
    ):
        self.dt = dt
        self.episode_steps = episode_steps
        self.goal_radius = goal_radius
        self.goal_range = goal_range
        self.arena_half = arena_half
        self.v_max = v_max
        self.yaw_rate_max = yaw_rate_max
        self.reach_bonus = reach_bonus
        self.n_rays = n_rays
        self.ray_history = ray_history
        self.proprio_history = proprio_history
        self._ray_angles = jnp.linspace(-math.pi / 2, math.pi / 2, n_rays)

    # ------------------------------------------------------------------ observation
    def _rays(self, pos, yaw):
        """Log distance (R,) to the arena walls along the ray fan."""
        ang = yaw + self._ray_angles
        d = jnp.stack([jnp.cos(ang), jnp.sin(ang)], -1)  # (R, 2)
        a = self.arena_half
        safe = jnp.where(jnp.abs(d) > 1e-6, d, 1e-6)
        t = jnp.where(d > 0, (a - pos) / safe, (-a - pos) / safe)  # (R, 2) hit distance per axis
        t = jnp.where(jnp.abs(d) > 1e-6, t, 1e6)
        return jnp.log(jnp.clip(jnp.min(t, -1), RAY_MIN, RAY_MAX))

    def _frames(self, pos, yaw, cmd, goal):
        c, s = jnp.cos(yaw), jnp.sin(yaw)
        rel = goal - pos
        goal_robot = jnp.stack([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1]])
        proprio = jnp.concatenate(
            [jnp.array([0.0, 0.0, -1.0]), cmd, jnp.array([cmd[0], cmd[1], 0.0]), jnp.array([0.0, 0.0, cmd[2]])]
        )
        return self._rays(pos, yaw), proprio, goal_robot

    # ------------------------------------------------------------------ interface
    def reset(self, key) -> PointGoalState:
        """Start at the origin with a random heading; goal at U(goal_range) m in a random direction."""
        key, k_u = jax.random.split(key)
        return self._fresh(key, jax.random.uniform(k_u, (3,)))

    def _fresh(self, key, u) -> PointGoalState:
        """Initial state from three U(0, 1) numbers u (heading, goal direction, goal distance)."""
        yaw = (2.0 * u[0] - 1.0) * math.pi
        ang = (2.0 * u[1] - 1.0) * math.pi
        lo, hi = self.goal_range
        dist = lo + (hi - lo) * u[2]
        goal = dist * jnp.stack([jnp.cos(ang), jnp.sin(ang)])
        pos = jnp.zeros((2,))
        cmd = jnp.zeros((3,))
        rays, proprio, goal_robot = self._frames(pos, yaw, cmd, goal)
        obs = Observation(
            rays=jnp.tile(rays, (self.ray_history, 1)),
            proprio=jnp.tile(proprio, (self.proprio_history, 1)),
            goal=goal_robot,
        )
        return PointGoalState(pos=pos, yaw=yaw, cmd=cmd, goal=goal, t=jnp.zeros((), jnp.int32), obs=obs, key=key)

    def step(self, state: PointGoalState, action) -> tuple[PointGoalState, Transition]:
        """Apply the saturated command for dt; auto-reset when the episode ends."""
        lim = jnp.array([self.v_max, self.v_max, self.yaw_rate_max])
        cmd = jnp.clip(action, -lim, lim)
        c, s = jnp.cos(state.yaw), jnp.sin(state.yaw)
        vel_world = jnp.stack([c * cmd[0] - s * cmd[1], s * cmd[0] + c * cmd[1]])
        pos = jnp.clip(state.pos + self.dt * vel_world, -self.arena_half, self.arena_half)
        yaw = jnp.mod(state.yaw + self.dt * cmd[2] + math.pi, 2 * math.pi) - math.pi
        t = state.t + 1

        d_prev = jnp.linalg.norm(state.goal - state.pos)
        d = jnp.linalg.norm(state.goal - pos)
        reached = d < self.goal_radius
        truncated = (t >= self.episode_steps) & ~reached
        terms = {
            "progress": (d_prev - d) / (self.v_max * self.dt),
            "reach": self.reach_bonus * reached.astype(jnp.float32),
        }
        reward = terms["progress"] + terms["reach"]

        rays, proprio, goal_robot = self._frames(pos, yaw, cmd, state.goal)
        next_obs = Observation(
            rays=jnp.concatenate([state.obs.rays[1:], rays[None]], 0),
            proprio=jnp.concatenate([state.obs.proprio[1:], proprio[None]], 0),
            goal=goal_robot,
        )
        metrics = {
            "distance": d,
            "episode_success": reached.astype(jnp.float32),
            "episode_length": t.astype(jnp.float32),
        }
        transition = Transition(
            obs=state.obs, action=action, reward=reward, next_obs=next_obs,
            terminated=reached, truncated=truncated, terms=terms, metrics=metrics,
        )
        key, k_u = jax.random.split(state.key)
        stepped = PointGoalState(pos=pos, yaw=yaw, cmd=cmd, goal=state.goal, t=t, obs=next_obs, key=key)
        fresh = self._fresh(key, jax.random.uniform(k_u, (3,)))
        done = reached | truncated
        new_state = jax.tree.map(lambda a, b: jnp.where(done, a, b), fresh, stepped)
        return new_state, transition
