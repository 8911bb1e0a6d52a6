"""A plain env rollout under a policy's mean, shared by tests that compare against the env
(test_record, test_export), cached so that one pytest process compiles it once; and an open
room and a scan of physics steps (test_progress_memory, test_visit_memory, test_critic_path)."""
import functools

import jax
import jax.numpy as jnp

from seanav_jax.envs.base import BaseNavEnv
from seanav_jax.envs.types import Scene, empty_obstacles
from seanav_jax.experiments.evaluate import initial_outcome, trial_step


def open_room():
    """A 10 x 10 m room with only its four walls."""
    ob = empty_obstacles(8)
    for i, (cx, cy, hx, hy) in enumerate([(0.0, 5.05, 5.1, 0.05), (0.0, -5.05, 5.1, 0.05),
                                         (5.05, 0.0, 0.05, 5.1), (-5.05, 0.0, 0.05, 5.1)]):
        ob = ob._replace(center=ob.center.at[i].set([cx, cy]), half=ob.half.at[i].set([hx, hy]),
                         active=ob.active.at[i].set(True))
    return Scene(ob, jnp.array([5.0, 5.0]), jnp.zeros(2))


def physics_scan(env, state, action, steps: int):
    """``steps`` of ``env.physics_step`` (no auto-reset) from ``state`` under the constant ``action``
    -> (states, transitions), stacked; traceable, for the memory tests' jitted rollouts."""

    def body(s, _):
        s, tr = env.physics_step(s, action)
        return s, (s, tr)

    return jax.lax.scan(body, state, None, length=steps)[1]


STEPS = 75  # control steps of every rollout (1.5 s at 50 Hz)


@functools.lru_cache(maxsize=2)
def _compiled(env_cfg):
    env = BaseNavEnv(env_cfg)

    def roll(params, key, scene, trial):
        s0 = env.reset_to(key, scene, trial)

        def body(carry, t):  # the evaluator's own step: the mean, held over env.policy_period steps
            s, outcome = carry
            s2, outcome, tr = trial_step(env, params, s, outcome, t)
            return (s2, outcome), (s2.data.qpos, s2.obs, s2.prev_action, tr.action)

        carry0 = (s0, initial_outcome(STEPS * env_cfg.dt))
        _, (qpos, obs, command, action) = jax.lax.scan(body, carry0, jnp.arange(STEPS))
        cat = lambda a, b: jnp.concatenate([a[None], b])
        return {"qpos": cat(s0.data.qpos, qpos), "obs": jax.tree.map(cat, s0.obs, obs),
                "command": command, "action": action}

    return jax.jit(roll)


def env_rollout(env_cfg, params, key, scene, trial) -> dict:
    """STEPS steps of ``BaseNavEnv(env_cfg)`` from ``reset_to(key, scene, trial)`` under the
    mean of ``params`` (one seed), by ``evaluate.trial_step``. Returns numpy: qpos (STEPS + 1, 3) and obs (leaves
    (STEPS + 1, ...)) from the reset on, command (saturated) and action (STEPS, 3)."""
    return jax.device_get(_compiled(env_cfg)(params, key, scene, trial))
