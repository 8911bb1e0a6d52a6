"""A physics blow-up (NaN state, deep penetration) in one env resets that env alone and is counted."""
import jax
import jax.numpy as jnp
import numpy as np

from seanav_jax.config import EnvConfig
from seanav_jax.envs.base import BaseNavEnv
from seanav_jax.ppo.train import Rollout, rollout_metrics


def _wedged(scene, pos, k):
    """Env k's scene with only two boxes, meeting face to face at the robot's position ``pos``:
    their push-outs cancel, so the footprint stays 0.165 m or more inside both."""
    ob = scene.obstacles
    n_slots = ob.active.shape[1]
    center = jnp.full((n_slots, 2), 1e3).at[0].set(pos + jnp.array([-1.0, 0.0])).at[1].set(pos + jnp.array([1.0, 0.0]))
    ob = ob._replace(
        center=ob.center.at[k].set(center), half=ob.half.at[k].set(jnp.ones((n_slots, 2))),
        yaw=ob.yaw.at[k].set(0.0), is_circle=ob.is_circle.at[k].set(False),
        active=ob.active.at[k].set(jnp.arange(n_slots) < 2), velocity=ob.velocity.at[k].set(0.0),
    )
    return scene._replace(obstacles=ob)


def test_nan_and_deep_penetration_reset_only_their_env_and_are_counted():
    env = BaseNavEnv(EnvConfig())
    healthy = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), 4))
    # env 1: NaN velocity; env 2: wedged between two boxes; envs 0 and 3 untouched
    states = healthy._replace(data=healthy.data.replace(qvel=healthy.data.qvel.at[1].set(jnp.nan)),
                              scene=_wedged(healthy.scene, healthy.data.qpos[2, :2], 2))
    action = jnp.zeros((4, 3))
    step = jax.jit(jax.vmap(env.step))
    after, tr = step(states, action)
    after_healthy, tr_healthy = step(healthy, action)

    np.testing.assert_array_equal(tr.metrics["n_blowups"], [0.0, 1.0, 1.0, 0.0])
    np.testing.assert_array_equal(tr_healthy.metrics["n_blowups"], [0.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(after.step, [1, 0, 0, 1])  # only the blown-up envs restarted
    np.testing.assert_array_equal(after.data.qpos[1:3], states.spare_trial.start[1:3])
    np.testing.assert_array_equal(tr.truncated, [False, True, True, False])
    assert not bool(tr.terminated[1:3].any())
    for leaf in jax.tree.leaves((tr.reward, tr.terms, tr.metrics, tr.next_obs, after.obs, after.data.qpos)):
        assert np.all(np.isfinite(np.asarray(leaf)))
    # the blown-up envs bootstrap from their last finite observation; the others step as if nothing happened
    for a, b in zip(jax.tree.leaves(tr.next_obs), jax.tree.leaves(states.obs)):
        np.testing.assert_array_equal(np.asarray(a)[1:3], np.asarray(b)[1:3])
    for a, b in zip(jax.tree.leaves((after, tr)), jax.tree.leaves((after_healthy, tr_healthy))):
        if a.ndim:
            np.testing.assert_array_equal(np.asarray(a)[[0, 3]], np.asarray(b)[[0, 3]])
    assert float(jnp.min(tr.reward[1:3])) == 0.0 == float(jnp.max(tr.reward[1:3]))

    ro = Rollout(obs=tr.obs, next_obs=tr.next_obs, action=action[None], log_prob=jnp.zeros((1, 4)),
                 reward=tr.reward[None], terminated=tr.terminated[None], truncated=tr.truncated[None],
                 terms=jax.tree.map(lambda x: x[None], tr.terms), metrics=jax.tree.map(lambda x: x[None], tr.metrics))
    m = rollout_metrics(ro)
    assert float(m["env/n_blowups"]) == 2.0 and float(m["env/episodes"]) == 2.0
    assert all(np.isfinite(float(v)) for v in m.values())

    # the next step from the reset envs is healthy again
    _, tr2 = step(after, action)
    np.testing.assert_array_equal(tr2.metrics["n_blowups"], [0.0, 0.0, 0.0, 0.0])
