"""env.policy_period: one decision held over k control steps (ppo/action_hold.py) against
hand-derived sums and a plain loop of env steps; the trainer's step count; the config's errors."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import PRESETS, EnvConfig, NetworkConfig, PPOConfig, RandomizationConfig, TrainConfig, replace
from seanav_jax.envs.base import BaseNavEnv
from seanav_jax.envs.trivial import PointGoalEnv
from seanav_jax.envs.types import Observation, Transition, Trial
from seanav_jax.io.metrics import read_metrics
from seanav_jax.ppo.action_hold import combine_steps, held_step
from seanav_jax.ppo.loop import run_training
from seanav_jax.ppo.train import make_train, num_updates_of

from env_rollout import open_room


def _fake_steps(done_at):
    """4 control steps with rewards 1, 2, 4, 8 and the episode ending at ``done_at`` (or never)."""
    k = 4
    done = np.zeros(k, bool)
    if done_at is not None:
        done[done_at] = True
    idx = jnp.arange(k, dtype=jnp.float32)
    obs = Observation(rays=idx[:, None, None] * jnp.ones((k, 1, 2)), proprio=jnp.zeros((k, 1, 12)),
                      goal=jnp.stack([idx, -idx], -1))
    return Transition(
        obs=obs, action=jnp.ones((k, 3)), reward=jnp.array([1.0, 2.0, 4.0, 8.0]),
        next_obs=obs._replace(goal=obs.goal + 100.0), terminated=jnp.asarray(done), truncated=jnp.zeros(k, bool),
        terms={"r_a": jnp.array([1.0, 1.0, 1.0, 1.0])},
        metrics={"episode_success": jnp.array([0.0, 0.0, 1.0, 0.5]), "n_blowups": jnp.array([1.0, 0.0, 1.0, 1.0]),
                 "speed": jnp.array([1.0, 2.0, 3.0, 10.0])},
    )


@pytest.mark.parametrize("done_at, reward, last, counted", [(None, 15.0, 3, 4), (2, 7.0, 2, 3), (0, 1.0, 0, 1)])
def test_combine_steps_sums_up_to_the_episode_end(done_at, reward, last, counted):
    tr = combine_steps(_fake_steps(done_at))
    assert float(tr.reward) == reward
    assert bool(tr.terminated) == (done_at is not None) and not bool(tr.truncated)
    np.testing.assert_array_equal(tr.next_obs.goal, [100.0 + last, 100.0 - last])
    np.testing.assert_array_equal(tr.obs.goal, [0.0, 0.0])  # the observation the decision saw
    assert float(tr.terms["r_a"]) == counted
    assert float(tr.metrics["episode_success"]) == [0.0, 0.0, 1.0, 0.5][last]
    assert float(tr.metrics["n_blowups"]) == sum([1.0, 0.0, 1.0, 1.0][:counted])
    np.testing.assert_allclose(float(tr.metrics["speed"]), np.mean([1.0, 2.0, 3.0, 10.0][:counted]))


QUIET = RandomizationConfig(obs_noise=False, cmd_noise=False, dynamics=False)


def test_held_step_equals_a_loop_of_env_steps():
    """k = 5 steps of a 3-step episode: the decision's Transition ends at the truncation (step 3),
    and the env runs on into its next episode for the two steps left."""
    env = BaseNavEnv(EnvConfig(episode_s=0.06, randomization=QUIET))
    state = env.reset_to(jax.random.PRNGKey(0), open_room(), Trial(jnp.array([-2.0, 0.0, 0.0]), jnp.array([3.0, 0.0])))
    action = jnp.array([1.0, 0.2, 0.3])
    got_state, got = jax.jit(held_step(env.step, 5))(state, action)

    s, trs, step = state, [], jax.jit(env.step)
    for _ in range(5):
        s, tr = step(s, action)
        trs.append(tr)
    assert [bool(t.truncated) for t in trs] == [False, False, True, False, False]
    np.testing.assert_allclose(got.reward, sum(float(t.reward) for t in trs[:3]), rtol=1e-6)
    assert bool(got.truncated) and not bool(got.terminated)
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6), got.next_obs, trs[2].next_obs)
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6), got.obs, state.obs)
    np.testing.assert_allclose(got_state.data.qpos, s.data.qpos, rtol=1e-5, atol=1e-6)
    assert int(got_state.step) == 2  # two steps into the next episode
    for name, term in got.terms.items():
        np.testing.assert_allclose(term, sum(float(t.terms[name]) for t in trs[:3]), rtol=1e-5, atol=1e-7, err_msg=name)


def test_held_step_of_one_is_the_step_itself():
    step = PointGoalEnv().step
    assert held_step(step, 1) is step  # k = 1 leaves every earlier run's program as it was


def test_trainer_counts_control_steps_and_learns_with_held_decisions(tmp_path):
    """policy_period = 2 on the trivial env: each update is num_envs x unroll x 2 control steps,
    the run length divides by it, and the point still learns to reach its goal."""
    ppo = PPOConfig(num_envs=32, unroll=8, num_minibatches=4, epochs=4, lr=1e-3,
                    network=NetworkConfig(hidden=(64, 64), encoder_hidden=(16,), latent=8))
    cfg = TrainConfig(total_steps=32 * 8 * 2 * 20, seeds=1, chunk_updates=10, ppo=ppo,
                      env=EnvConfig(policy_period=2))
    assert num_updates_of(cfg) == 20 and num_updates_of(replace(cfg, **{"env.policy_period": 1})) == 40
    trainer = make_train(cfg, PointGoalEnv())
    assert trainer.steps_per_update == 32 * 8 * 2
    state = run_training(cfg, PointGoalEnv(), tmp_path, trainer=trainer, progress=False, log_every_chunk=False)
    assert int(state.env_steps[0]) == 20 * 32 * 8 * 2
    rows = read_metrics(tmp_path)
    assert rows[-1]["env_steps"] == 20 * 32 * 8 * 2
    late = rows[-5:]
    success = sum(r["env/episode_success"] * r["env/episodes"] for r in late) / max(sum(r["env/episodes"] for r in late), 1)
    assert success > 0.8, success


@pytest.mark.parametrize("value, needle", [(0, "policy_period=0"), (True, "policy_period=True"), (2.5, "policy_period=2.5")])
def test_bad_policy_period_is_an_error(value, needle):
    with pytest.raises(ValueError, match="valid: a whole number of control steps >= 1") as err:
        EnvConfig(policy_period=value)
    assert needle in str(err.value)


def test_policy_period_on_the_legged_tier_is_an_error():
    with pytest.raises(ValueError, match="base tier only"):
        EnvConfig(policy_period=5, tier="legged")
    assert replace(PRESETS["tiny"], **{"env.policy_period": 5}).env.policy_period == 5
