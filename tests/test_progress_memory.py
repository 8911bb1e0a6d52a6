"""``sensor.progress_memory`` (envs/progress_memory.py): the best goal distance and the time
since it fell, kept by the base tier's step, observed by the policy, and added to a policy
trained without it at zero weight. Its export is pinned in tests/test_export.py."""
import functools
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import PRESETS, EnvConfig, NetworkConfig, RandomizationConfig, replace
from seanav_jax.envs.base import BaseNavEnv
from seanav_jax.envs.progress_memory import (MEMORY_SIZE, SINCE_CAP, initial_progress, memory_observation,
                                             update_progress)
from seanav_jax.envs.types import Observation, Trial
from seanav_jax.ppo import networks
from seanav_jax.ppo.memory_inputs import add_memory_inputs

from env_rollout import open_room, physics_scan

QUIET = RandomizationConfig(obs_noise=False, cmd_noise=False, dynamics=False)
SMALL = NetworkConfig(hidden=(16, 8), encoder_hidden=(8,), latent=4, init_log_std=-0.5)
DT, EPS = 0.02, 0.05


def test_update_by_hand():
    p = initial_progress(5.0)
    np.testing.assert_allclose(np.asarray(p), [5.0, 0.0])
    # 4.98 is within eps of the best: no progress, the clock runs
    p = update_progress(p, jnp.float32(4.98), DT, EPS)
    np.testing.assert_allclose(np.asarray(p), [5.0, 0.02], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(memory_observation(p, jnp.float32(4.98))), [0.0, 0.02], atol=1e-6)
    # 4.90 beats 5.0 by more than eps: new best, clock back to 0
    p = update_progress(p, jnp.float32(4.90), DT, EPS)
    np.testing.assert_allclose(np.asarray(p), [4.90, 0.0], rtol=1e-6)
    # backing off to 5.5 m: 0.6 m behind the best, 0.04 s since
    p = update_progress(update_progress(p, jnp.float32(4.95), DT, EPS), jnp.float32(5.5), DT, EPS)
    np.testing.assert_allclose(np.asarray(p), [4.90, 0.04], rtol=1e-5)
    np.testing.assert_allclose(np.asarray(memory_observation(p, jnp.float32(5.5))), [0.6, 0.04], rtol=1e-5)


def _reference(dists, start, dt, eps):
    """Plain Python: (best, since) after each distance."""
    best, since, out = start, 0.0, []
    for d in dists:
        if d < best - eps:
            best, since = d, 0.0
        else:
            since = min(since + dt, SINCE_CAP)
        out.append((best, since))
    return np.array(out)


def test_matches_a_python_loop_and_caps_the_clock():
    rng = np.random.default_rng(0)
    # a random walk of goal distances, 2000 steps (40 s at 50 Hz: long enough to reach the cap)
    dists = np.abs(6.0 + np.cumsum(rng.normal(0.0, 0.03, 2000))).astype(np.float32)
    want = _reference(dists.tolist(), float(dists[0]), DT, EPS)

    def body(p, d):
        p = update_progress(p, d, DT, EPS)
        return p, p

    _, got = jax.lax.scan(body, initial_progress(dists[0]), jnp.asarray(dists))
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-4, atol=2e-3)
    # a distance that never falls: the clock stops at the cap
    _, flat = jax.lax.scan(body, initial_progress(3.0), jnp.full(2000, 3.0))
    assert float(flat[-1, 1]) == pytest.approx(SINCE_CAP)


def test_progress_eps_must_be_positive():
    with pytest.raises(ValueError, match="progress_eps"):
        replace(EnvConfig(), **{"sensor.progress_eps": 0.0})


@functools.lru_cache(maxsize=None)
def _env(memory: bool):
    return BaseNavEnv(replace(EnvConfig(randomization=QUIET), **{"sensor.progress_memory": memory}))


@functools.lru_cache(maxsize=None)
def _rollout(memory: bool):
    """Jitted: reset_to the trial, then n steps of one command -> (states, transitions), stacked."""
    env = _env(memory)

    @chex.assert_max_traces(n=1)
    def run(key, trial, action):
        state = env.reset_to(key, open_room(), trial)
        return state, physics_scan(env, state, action, 100)

    return jax.jit(run)


def test_off_by_default_and_no_new_leaves():
    state, (states, tr) = _rollout(False)(jax.random.PRNGKey(0), Trial(jnp.array([-2.0, 0.0, 0.0]), jnp.array([2.0, 0.0])),
                                          jnp.zeros(3))
    assert state.progress is None and state.obs.memory is None and tr.obs.memory is None


def test_standing_still_runs_the_clock_and_backing_off_shows_the_excess():
    run = _rollout(True)
    ray_period = _env(True).cfg.sensor.ray_period
    # facing the goal 4 m away, standing still: the best stays 4 m, the clock runs at dt per step
    trial = Trial(jnp.array([-2.0, 0.0, 0.0]), jnp.array([2.0, 0.0]))
    state, (states, tr) = run(jax.random.PRNGKey(0), trial, jnp.zeros(3))
    np.testing.assert_allclose(np.asarray(state.progress), [4.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(np.asarray(state.obs.memory), [0.0, 0.0])
    np.testing.assert_allclose(np.asarray(states.progress[:, 1]), DT * np.arange(1, 101), rtol=1e-4)
    # the observation holds the value of the last refresh (every ray_period steps)
    steps = np.arange(1, 101)
    last_refresh = (steps // ray_period) * ray_period
    np.testing.assert_allclose(np.asarray(states.obs.memory[:, 1]), DT * last_refresh, rtol=1e-4, atol=1e-6)

    # facing away from the goal and driving on: no progress, and the excess is the distance gained
    away = Trial(jnp.array([0.0, 0.0, np.pi]), jnp.array([2.0, 0.0]))
    _, (states, tr) = run(jax.random.PRNGKey(0), away, jnp.array([1.0, 0.0, 0.0]))
    assert float(states.progress[-1, 0]) == pytest.approx(2.0, abs=1e-5)
    gone = float(tr.metrics["goal_dist"][-1]) - 2.0
    assert gone > 0.5  # 2 s at up to 1 m/s
    refreshed = 100 // ray_period * ray_period - 1  # index of the last refresh step
    np.testing.assert_allclose(float(states.obs.memory[-1, 0]), float(tr.metrics["goal_dist"][refreshed]) - 2.0,
                               rtol=1e-4)
    np.testing.assert_allclose(float(states.obs.memory[-1, 1]), DT * (refreshed + 1), rtol=1e-4)

    # driving at the goal: the best follows the robot, so the clock keeps restarting
    _, (states, tr) = run(jax.random.PRNGKey(0), trial, jnp.array([1.0, 0.0, 0.0]))
    moving = np.asarray(tr.metrics["speed"]) > 0.5
    assert moving.sum() > 30
    assert float(np.max(np.asarray(states.progress[:, 1])[moving])) < 0.2  # 0.05 m at >= 0.5 m/s: < 0.1 s


def test_auto_reset_restarts_the_memory():
    env = _env(True)
    state = env.reset_to(jax.random.PRNGKey(0), open_room(), Trial(jnp.array([-2.0, 0.0, 0.0]), jnp.array([2.0, 0.0])))
    # an episode at its last step, with a stale memory
    state = state._replace(step=jnp.int32(env.episode_steps - 1), progress=jnp.array([1.0, 12.0]),
                           obs=state.obs._replace(memory=jnp.array([3.0, 12.0])))
    new, tr = jax.jit(env.step)(state, jnp.zeros(3))
    assert bool(tr.truncated)
    spare_dist = float(jnp.linalg.norm(state.spare_trial.goal - state.spare_trial.start[:2]))
    np.testing.assert_allclose(np.asarray(new.progress), [spare_dist, 0.0], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(new.obs.memory), [0.0, 0.0])


def _obs(rng, batch, memory: bool):
    return Observation(rays=jnp.asarray(rng.normal(size=batch + (5, 31)), jnp.float32),
                       proprio=jnp.asarray(rng.normal(size=batch + (10, 12)), jnp.float32),
                       goal=jnp.asarray(2.0 * rng.normal(size=batch + (2,)), jnp.float32),
                       memory=jnp.asarray(np.abs(rng.normal(size=batch + (2,))) * 5.0, jnp.float32) if memory else None)


def test_network_takes_the_memory_and_zero_rows_keep_the_old_policy():
    rng = np.random.default_rng(0)
    plain = jax.vmap(lambda k: networks.init_policy(k, _obs(rng, (), False), SMALL))(jax.random.split(jax.random.PRNGKey(1), 2))
    plain["actor"]["mlp"][-1]["w"] = plain["actor"]["mlp"][-1]["w"] * 100.0  # outputs large enough to compare
    with_memory = add_memory_inputs(plain, MEMORY_SIZE)
    want = jax.eval_shape(lambda: networks.init_policy(jax.random.PRNGKey(0), _obs(rng, (), True), SMALL))
    assert jax.tree.map(lambda x: x.shape, want) == jax.tree.map(lambda x: x.shape[1:], with_memory)
    assert want["actor"]["mlp"][0]["w"].shape[0] == plain["actor"]["mlp"][0]["w"].shape[1] + MEMORY_SIZE

    obs = _obs(rng, (2, 6), True)
    wide = jax.tree.map(jnp.asarray, with_memory)
    for fn in (networks.policy_mean, networks.value):
        before = jax.vmap(fn)(plain, obs._replace(memory=None))
        after = jax.vmap(fn)(wide, obs)
        assert float(jnp.max(jnp.abs(before))) > 0.1
        np.testing.assert_allclose(np.asarray(after), np.asarray(before), rtol=1e-5, atol=1e-5)
    # a network initialised with the memory does read it
    fresh = networks.init_policy(jax.random.PRNGKey(2), _obs(rng, (), True), SMALL)
    v0 = networks.value(fresh, obs)
    v1 = networks.value(fresh, obs._replace(memory=obs.memory + jnp.array([2.0, 10.0])))
    assert float(jnp.max(jnp.abs(v1 - v0))) > 1e-3


def test_memory_features_by_hand():
    np.testing.assert_allclose(np.asarray(networks.memory_features(jnp.array([[np.e - 1.0, 15.0]]))), [[1.0, 1.5]],
                               rtol=1e-6)


class _State(NamedTuple):
    params: dict


def test_init_policy_adds_the_memory_to_a_file_without_it(tmp_path):
    from seanav_jax.experiments.train import initial_params
    from seanav_jax.io.policy import example_observation, save_policy

    cfg = PRESETS["tiny"]
    run_cfg = replace(cfg, **{"env.sensor.progress_memory": True})
    file_params = jax.vmap(lambda k: networks.init_policy(k, example_observation(cfg), cfg.ppo.network))(
        jax.random.split(jax.random.PRNGKey(0), 1))
    path = save_policy(tmp_path / "p.npz", file_params, cfg, {"commit": "test"})

    class Trainer:
        @staticmethod
        def init(key):
            return _State(networks.init_policy(key, example_observation(run_cfg), run_cfg.ppo.network))

    params, record = initial_params(str(path), Trainer, 2, run_cfg)
    assert record["added_memory_inputs"] == MEMORY_SIZE
    w = np.asarray(params["actor"]["mlp"][0]["w"])
    assert w.shape[0] == 2
    np.testing.assert_array_equal(w[:, -MEMORY_SIZE:], 0.0)
    np.testing.assert_array_equal(w[0, :-MEMORY_SIZE], np.asarray(file_params["actor"]["mlp"][0]["w"][0]))


def test_legged_tier_refuses_the_memory():
    from seanav_jax.envs.legged_nav import LeggedNavEnv

    with pytest.raises(ValueError, match="progress_memory"):
        LeggedNavEnv(replace(EnvConfig(), **{"sensor.progress_memory": True}), loco_params={})
