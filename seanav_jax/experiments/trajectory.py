"""Per-step trajectories of evaluation trials, for replay pages and plots.

The steps are ``evaluate.trial_step`` (the evaluator's own step under the policy mean),
so a trajectory is what the evaluator saw, frame by frame.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from seanav_jax.config import TrainConfig
from seanav_jax.envs import geometry
from seanav_jax.envs.base import BaseNavEnv
from seanav_jax.envs.types import Scene, Trial
from seanav_jax.experiments.evaluate import initial_outcome, trial_step


class Trajectory(NamedTuple):
    """One trial, frame by frame; frame 0 is the start, frame t follows command t - 1.

    pose: (..., T + 1, 3) x, y (m) and yaw (rad), world frame.
    rays: (..., T + 1, R) true ray distances (m), capped at the sensor range.
    command: (..., T, 3) the policy mean (cx m/s, cy m/s, cyaw rad/s), robot frame.
    collision: (..., T + 1) bool, the expanded shape touches an obstacle.
    goal_dist: (..., T + 1) m.
    goal: (..., 2) m. success: (...,) bool. steps: (...,) int, frames the trial used
    beyond frame 0 (its success step, or T).
    """

    pose: jax.Array
    rays: jax.Array
    command: jax.Array
    collision: jax.Array
    goal_dist: jax.Array
    goal: jax.Array
    success: jax.Array
    steps: jax.Array


def make_trajectory_runner(cfg: TrainConfig, horizon_s: float = 20.0):
    """A jitted ``run(params, scenes_N, trials_N, keys_N) -> Trajectory (N, ...)``.

    params: one policy (no seed axis); scenes/trials: leaves (N, ...); keys: (N, 2).
    """
    env = BaseNavEnv(cfg.env)
    sensor = cfg.env.sensor
    n_steps = int(round(horizon_s / cfg.env.dt))

    def rays_at(pose, scene: Scene):
        dirs = geometry.ray_directions(pose[2], sensor.n_rays, sensor.fov)
        return geometry.ray_distances(pose[:2], dirs, scene.obstacles, sensor.ray_max)

    def one_trial(params, scene: Scene, trial: Trial, key):
        state = env.reset_to(key, scene, trial)

        def body(carry, t):
            s, outcome = carry
            s2, outcome2, tr = trial_step(env, params, s, outcome, t)
            frame = (s2.data.qpos, rays_at(s2.data.qpos, s2.scene), tr.action,
                     tr.metrics["collision_expanded"] > 0, tr.metrics["goal_dist"], outcome2.success)
            return (s2, outcome2), frame

        (_, outcome), (pose, rays, command, hit, dist, done) = jax.lax.scan(
            body, (state, initial_outcome(horizon_s)), jnp.arange(n_steps))
        start = state.data.qpos
        steps = jnp.where(outcome.success, jnp.argmax(done) + 1, n_steps)
        return Trajectory(
            pose=jnp.concatenate([start[None], pose]),
            rays=jnp.concatenate([rays_at(start, scene)[None], rays]),
            command=command,
            collision=jnp.concatenate([jnp.zeros(1, bool), hit]),
            goal_dist=jnp.concatenate([jnp.linalg.norm(state.goal - start[:2])[None], dist]),
            goal=state.goal, success=outcome.success, steps=steps,
        )

    return jax.jit(jax.vmap(one_trial, in_axes=(None, 0, 0, 0)))


_cached_runner = functools.lru_cache(maxsize=4)(make_trajectory_runner)  # one compile per config and horizon


def trial_trajectories(params, cfg: TrainConfig, scenes: Scene, trials: Trial, seed: int = 0,
                       horizon_s: float = 20.0) -> list[dict]:
    """Roll out N trials (leaves (N, ...)) and cut each at its end -> N dicts of numpy arrays
    with the fields of ``Trajectory`` (pose (n + 1, 3), command (n, 3), ... for n = steps)."""
    n = trials.goal.shape[0]
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    traj = jax.device_get(_cached_runner(cfg, float(horizon_s))(params, scenes, trials, keys))
    out = []
    for i in range(n):
        k = int(traj.steps[i])
        one = {f: np.asarray(getattr(traj, f)[i]) for f in Trajectory._fields}
        for f in ("pose", "rays", "collision", "goal_dist"):
            one[f] = one[f][:k + 1]
        one["command"] = one["command"][:k]
        one["success"], one["steps"] = bool(one["success"]), k
        out.append(one)
    return out

