"""How well a locomotion policy tracks velocity commands: mean |v - c| per axis and fall rate.

Episodes last ``cfg.env.episode_s`` (20 s for the shipped config) with the training
distribution of commands, redrawn every U(4, 10) s, and the training randomization (friction
and trunk mass per episode, observation noise). The policy acts with its mean. An episode that
falls stops counting at the fall; the tracking error averages the steps before it.
v is the trunk's velocity in its own frame (vx, vy m/s; yaw rate rad/s).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from seanav_jax.envs.locomotion import LocomotionEnv
from seanav_jax.envs.locomotion_config import LocoTrainConfig
from seanav_jax.ppo import networks

AXES = ("x", "y", "yaw")


def tracking_rollout(params, env: LocomotionEnv, key: jax.Array, episodes: int):
    """One seed's params (no seed axis): (error sums (E, 3), alive steps (E,), fell (E,) bool)
    over ``env.episode_steps`` control steps of ``episodes`` envs."""
    states = jax.vmap(env.reset)(jax.random.split(key, episodes))

    def body(carry, _):
        s, alive = carry
        action = networks.policy_mean(params, s.obs)
        s, tr = jax.vmap(env.physics_step)(s, action)
        err = jnp.stack([tr.metrics["vel_err_x"], tr.metrics["vel_err_y"], tr.metrics["vel_err_yaw"]], -1)
        err = jnp.where(alive[:, None], err, 0.0)  # where, not a product: a fallen env may be non-finite
        fell = alive & (tr.terminated | (tr.metrics["n_blowups"] > 0))
        return (s, alive & ~fell), (err, alive, fell)

    _, (err, alive, fell) = lax.scan(body, (states, jnp.ones(episodes, bool)), None, length=env.episode_steps)
    return jnp.sum(err, 0), jnp.sum(alive, 0), jnp.any(fell, 0)


def tracking_report(params, cfg: LocoTrainConfig, episodes: int = 100, seed: int = 0,
                    env: LocomotionEnv | None = None) -> dict:
    """Tracking error and fall rate of seed-stacked ``params`` (leaves (S, ...)).

    Returns {"episodes", "episode_s", "per_seed": [{"mean_abs_err": {x, y, yaw}, "fall_rate"}],
    "mean_abs_err": {axis: [mean, std over seeds]}, "fall_rate": [mean, std]}; units m/s
    (x, y) and rad/s (yaw). Every seed sees the same episodes (keys from ``seed``).
    """
    env = env or LocomotionEnv(cfg.env)
    key = jax.random.PRNGKey(seed)
    run = jax.jit(jax.vmap(lambda p: tracking_rollout(p, env, key, episodes)))
    err_sum, alive, fell = jax.device_get(run(params))  # (S, E, 3), (S, E), (S, E)
    per_step = np.sum(err_sum, 1) / np.maximum(np.sum(alive, 1), 1)[:, None]  # (S, 3), step-weighted
    fall = np.mean(fell, 1)
    per_seed = [{"mean_abs_err": {a: float(per_step[s, i]) for i, a in enumerate(AXES)}, "fall_rate": float(fall[s])}
                for s in range(per_step.shape[0])]
    return {
        "episodes": episodes,
        "episode_s": cfg.env.episode_s,
        "commands": {"lin_x": cfg.env.commands.lin_x, "lin_y": cfg.env.commands.lin_y, "yaw": cfg.env.commands.yaw,
                     "resample_s": cfg.env.commands.resample_s},
        "per_seed": per_seed,
        "mean_abs_err": {a: [float(np.mean(per_step[:, i])), float(np.std(per_step[:, i]))] for i, a in enumerate(AXES)},
        "fall_rate": [float(np.mean(fall)), float(np.std(fall))],
    }


def format_tracking(report: dict) -> str:
    """One line: mean |v - c| per axis and the fall rate (mean +- std over seeds)."""
    e = report["mean_abs_err"]
    return (f"tracking over {report['episodes']} x {report['episode_s']:g} s episodes: "
            f"|vx - cx| {e['x'][0]:.3f} m/s, |vy - cy| {e['y'][0]:.3f} m/s, |wz - cyaw| {e['yaw'][0]:.3f} rad/s, "
            f"fall rate {100 * report['fall_rate'][0]:.1f} %")
