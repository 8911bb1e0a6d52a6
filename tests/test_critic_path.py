"""The critic's path distance (``sensor.critic_path``): an asymmetric actor-critic whose critic
alone reads the shortest-path distance to the goal from the training room's distance field."""
import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import PRESETS, EnvConfig, RandomizationConfig, replace
from seanav_jax.envs.base import BaseNavEnv
from seanav_jax.envs.path_guide import distance_to_goal, path_distance
from seanav_jax.envs.types import Observation, Trial
from seanav_jax.ppo import networks

from env_rollout import open_room, physics_scan
from policy_files import ParamsOnlyTrainer, saved_policy

QUIET = RandomizationConfig(obs_noise=False, cmd_noise=False, dynamics=False)


# ----------------------------------------------------------------------------- path_distance


def test_path_distance_by_hand_in_an_open_grid():
    # 6 x 6 cells of 1 m over [-3, 3]^2, goal cell (row 2, col 2): centre (-0.5, -0.5)
    dist = distance_to_goal(jnp.ones((6, 6), bool), jnp.array([2, 2]), 1.0, 100)
    # from (1.5, -0.5), two cells east of the goal's centre, the straight line: 2 m
    assert float(path_distance(dist, 3.0, jnp.array([1.5, -0.5]))) == pytest.approx(2.0, abs=1e-6)
    # off a cell centre: the goal cell itself is in the window, so the straight line again
    assert float(path_distance(dist, 3.0, jnp.array([-0.2, -0.1]))) == pytest.approx(np.hypot(0.3, 0.4), abs=1e-6)


def _reference(dist, h, pos, reach=2):
    """The window's least dist + distance to the cell centre, by a Python loop."""
    n = dist.shape[0]
    cell = 2 * h / n
    col, row = (np.clip(np.floor(np.asarray(pos) / cell + n / 2), 0, n - 1)).astype(int)
    best = np.inf
    for r in range(row - reach, row + reach + 1):
        for c in range(col - reach, col + reach + 1):
            if 0 <= r < n and 0 <= c < n:
                centre = np.array([(c - (n - 1) / 2) * cell, (r - (n - 1) / 2) * cell])
                best = min(best, float(dist[r, c]) + float(np.linalg.norm(centre - pos)))
    return best


def test_path_distance_round_a_wall_matches_a_python_loop():
    free = np.ones((12, 12), bool)
    free[1:11, 6] = False  # a wall with gaps at rows 0 and 11
    dist = np.asarray(distance_to_goal(jnp.asarray(free), jnp.array([5, 2]), 0.5, 200))
    rng = np.random.default_rng(0)
    for pos in rng.uniform(-3.0, 3.0, (40, 2)):
        want = _reference(dist, 3.0, pos)
        got = float(path_distance(jnp.asarray(dist), 3.0, jnp.asarray(pos, jnp.float32)))
        assert got == pytest.approx(want, rel=1e-5) if np.isfinite(want) else np.isinf(got)
    # behind the wall the path is much longer than the straight line to the goal's centre
    behind = jnp.array([1.0, -0.25])
    straight = float(np.hypot(1.0 - (2 - 5.5) * 0.5, 0.0))
    assert float(path_distance(jnp.asarray(dist), 3.0, behind)) > straight + 1.5


def test_path_distance_without_a_field_is_inf():
    assert np.isinf(float(path_distance(jnp.full((8, 8), jnp.inf, jnp.float16), 4.0, jnp.zeros(2))))


# ----------------------------------------------------------------------------- the env


@functools.lru_cache(maxsize=None)
def _env(on: bool):
    return BaseNavEnv(replace(EnvConfig(randomization=QUIET), **{"sensor.critic_path": on}))


@functools.lru_cache(maxsize=None)
def _rollout(on: bool):
    """Jitted: reset (a training room with its field), then 60 steps of a constant command."""
    env = _env(on)

    @chex.assert_max_traces(n=1)
    def run(key, action):
        state = env.reset(key)
        return state, physics_scan(env, state, action, 60)[0]

    return jax.jit(run)


def test_off_by_default():
    assert not EnvConfig().sensor.critic_path
    state, states = _rollout(False)(jax.random.PRNGKey(0), jnp.zeros(3))
    assert state.obs.critic is None and states.obs.critic is None and state.path is None


def test_every_step_observes_the_path_distance_over_the_rooms_field():
    env = _env(True)
    run = _rollout(True)
    state, states = run(jax.random.PRNGKey(3), jnp.array([0.8, 0.0, 0.3]))
    run(jax.random.PRNGKey(4), jnp.array([0.5, 0.0, 0.0]))  # new values, no new trace
    qpos, critic = np.asarray(states.data.qpos), np.asarray(states.obs.critic)
    goal, origin, h = np.asarray(state.goal), np.asarray(state.scene.origin), float(state.scene.half_size[0])
    straight = np.linalg.norm(goal - qpos[:, :2], axis=-1)
    np.testing.assert_allclose(critic[:, 1], straight, rtol=1e-5, atol=1e-5)
    assert np.all(critic[:, 2] == 1.0) and np.all(critic[:, 0] >= critic[:, 1] - 1e-6)
    for t in (0, 29, 59):  # the step's own pose, not the 10 Hz refresh's
        want = max(float(path_distance(state.path, h, jnp.asarray(qpos[t, :2] - origin))), straight[t])
        assert critic[t, 0] == pytest.approx(want, rel=1e-5)
    np.testing.assert_allclose(np.asarray(state.obs.critic)[1],
                               np.linalg.norm(goal - np.asarray(state.data.qpos)[:2]), rtol=1e-5)
    assert env.cfg.reward.guide_path is False  # the field comes without r_guide's path


def test_a_room_without_a_field_gives_the_straight_line():
    env = _env(True)
    state = env.reset_to(jax.random.PRNGKey(0), open_room(), Trial(jnp.array([-2.0, 0.0, 0.0]), jnp.array([2.0, 1.0])))
    np.testing.assert_allclose(np.asarray(state.obs.critic), [np.hypot(4.0, 1.0), np.hypot(4.0, 1.0), 0.0], rtol=1e-6)
    state, _ = jax.jit(env.physics_step)(state, jnp.array([1.0, 0.0, 0.0]))
    c = np.asarray(state.obs.critic)
    assert c[0] == c[1] and c[2] == 0.0


def test_legged_tier_refuses_it():
    from seanav_jax.envs.legged_nav import LeggedNavEnv

    with pytest.raises(ValueError, match="critic_path"):
        LeggedNavEnv(replace(EnvConfig(), **{"sensor.critic_path": True}), loco_params={})


def test_the_brax_env_leaves_it_out_of_the_actors_vector():
    from seanav_jax.envs.brax_env import flatten_observation

    obs = Observation(rays=jnp.zeros((5, 31)), proprio=jnp.zeros((10, 12)), goal=jnp.zeros(2), critic=jnp.ones(3))
    assert flatten_observation(obs).shape == (5 * 31 + 10 * 12 + 2,)


# ----------------------------------------------------------------------------- the networks


def test_critic_features_by_hand_and_floored():
    got = np.asarray(networks.critic_features(jnp.array([[3.0, 1.5, 1.0], [2.0, 2.0, 0.0], [-1.0, -2.0, 1.0]])))
    np.testing.assert_allclose(got[0], [np.log1p(3.0), np.log(2.0), 1.0], rtol=1e-6)
    np.testing.assert_allclose(got[1], [np.log1p(2.0), 0.0, 0.0], rtol=1e-6)
    np.testing.assert_allclose(got[2], [0.0, 0.0, 1.0], atol=1e-7)  # Eq. 4's extrapolations stay finite
    g = jax.grad(lambda c: jnp.sum(networks.critic_features(c)))(jnp.array([-1.0, -2.0, 1.0]))
    assert np.all(np.isfinite(np.asarray(g)))


def _obs(rng, batch, critic: bool):
    return Observation(rays=jnp.asarray(rng.normal(size=batch + (5, 31)), jnp.float32),
                       proprio=jnp.asarray(rng.normal(size=batch + (10, 12)), jnp.float32),
                       goal=jnp.asarray(2.0 * rng.normal(size=batch + (2,)), jnp.float32),
                       critic=jnp.asarray(rng.uniform(0.5, 8.0, batch + (3,)), jnp.float32) if critic else None)


def test_only_the_critic_reads_it():
    rng = np.random.default_rng(0)
    obs = _obs(rng, (4,), True)
    cfg = PRESETS["paper"].ppo.network
    params = networks.init_policy(jax.random.PRNGKey(0), jax.tree.map(lambda x: x[0], obs), cfg)
    plain = networks.init_policy(jax.random.PRNGKey(0), jax.tree.map(lambda x: x[0], obs._replace(critic=None)), cfg)
    assert params["critic"]["mlp"][0]["w"].shape[0] == plain["critic"]["mlp"][0]["w"].shape[0] + 3
    assert params["actor"]["mlp"][0]["w"].shape == plain["actor"]["mlp"][0]["w"].shape
    other = obs._replace(critic=obs.critic * 3.0)
    np.testing.assert_array_equal(np.asarray(networks.policy_mean(params, obs)),
                                  np.asarray(networks.policy_mean(params, other)))
    assert float(jnp.max(jnp.abs(networks.value(params, obs) - networks.value(params, other)))) > 1e-4


def test_init_policy_gives_the_files_critic_zero_rows(tmp_path):
    from seanav_jax.experiments.train import initial_params

    cfg = PRESETS["tiny"]
    run_cfg = replace(cfg, **{"env.sensor.critic_path": True, "env.sensor.visit_memory": True})
    file_params, path = saved_policy(tmp_path, cfg)
    params, record = initial_params(str(path), ParamsOnlyTrainer(run_cfg), 1, run_cfg)
    k1 = run_cfg.env.sensor.visit_sectors + 1
    assert record["added_critic_inputs"] == 3 and record["added_memory_inputs"] == k1
    one = lambda tree: jax.tree.map(lambda x: jnp.asarray(x)[0], tree)  # noqa: E731
    rng = np.random.default_rng(1)
    obs = _obs(rng, (6,), True)
    obs = obs._replace(visits=jnp.asarray(rng.integers(0, 5, (6, k1)), jnp.float32))
    old_obs = obs._replace(critic=None, visits=None)
    # the new rows are zero: the run's first network computes what the file's did
    np.testing.assert_allclose(np.asarray(networks.value(one(params), obs)),
                               np.asarray(networks.value(one(file_params), old_obs)), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(networks.policy_mean(one(params), obs)),
                               np.asarray(networks.policy_mean(one(file_params), old_obs)), rtol=1e-5, atol=1e-6)
    assert params["critic"]["mlp"][0]["w"].shape[1] == params["actor"]["mlp"][0]["w"].shape[1] + 3


def test_init_policy_refuses_a_memory_after_the_files_critic_inputs(tmp_path, capsys):
    from seanav_jax.experiments.train import initial_params

    cfg = replace(PRESETS["tiny"], **{"env.sensor.critic_path": True})
    run_cfg = replace(cfg, **{"env.sensor.visit_memory": True})
    _, path = saved_policy(tmp_path, cfg)
    with pytest.raises(SystemExit) as e:
        initial_params(str(path), ParamsOnlyTrainer(run_cfg), 1, run_cfg)
    err = capsys.readouterr().err
    assert e.value.code == 2 and "critic_path" in err and err.count("\n") == 1


# ----------------------------------------------------------------------------- the loss


def test_the_ppo_loss_trains_the_critics_rows_and_not_through_the_actor():
    from seanav_jax.ppo.losses import PPOBatch, ppo_loss

    rng = np.random.default_rng(2)
    obs, next_obs = _obs(rng, (32,), True), _obs(rng, (32,), True)
    ppo = PRESETS["paper"].ppo
    params = networks.init_policy(jax.random.PRNGKey(0), jax.tree.map(lambda x: x[0], obs), ppo.network)
    action = jnp.asarray(rng.normal(size=(32, 3)), jnp.float32)
    batch = PPOBatch(obs=obs, next_obs=next_obs, action=action,
                     log_prob=networks.log_prob(networks.policy_mean(params, obs), networks.policy_log_std(params), action),
                     value=jnp.zeros(32), advantage=jnp.asarray(rng.normal(size=32), jnp.float32),
                     ret=jnp.asarray(rng.normal(size=32), jnp.float32))
    grads = jax.grad(lambda p: ppo_loss(p, batch, jax.random.PRNGKey(1), ppo)[0])(params)
    g_rows = np.asarray(grads["critic"]["mlp"][0]["w"][-3:])
    assert np.all(np.isfinite(g_rows)) and np.abs(g_rows).max() > 0.0  # value loss and Eq. 4's lambda_V reach them
    # the actor's loss terms do not see the critic's inputs: the same gradient with other ones
    scaled = batch._replace(obs=obs._replace(critic=obs.critic * 0.5), next_obs=next_obs._replace(critic=next_obs.critic * 2))
    actor_grad = lambda b: jax.grad(  # noqa: E731
        lambda a: ppo_loss({**params, "actor": a}, b, jax.random.PRNGKey(1), ppo)[0])(params["actor"])
    for a, b in zip(jax.tree.leaves(actor_grad(scaled)), jax.tree.leaves(actor_grad(batch))):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-7)
