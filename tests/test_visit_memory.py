"""``sensor.visit_memory`` (envs/visit_memory.py): breadcrumbs dropped by the base tier's step,
counted by egocentric sector, observed by the policy, and added to a policy trained without
them at zero weight."""
import functools
import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import PRESETS, EnvConfig, NetworkConfig, RandomizationConfig, replace
from seanav_jax.envs.base import BaseNavEnv
from seanav_jax.envs.types import Observation, Trial
from seanav_jax.envs.visit_memory import FAR, drop_crumb, initial_crumbs, sector_of, visit_counts
from seanav_jax.ppo import networks
from seanav_jax.ppo.memory_inputs import add_memory_inputs

from env_rollout import open_room, physics_scan
from policy_files import ParamsOnlyTrainer, saved_policy

QUIET = RandomizationConfig(obs_noise=False, cmd_noise=False, dynamics=False)
SMALL = NetworkConfig(hidden=(16, 8), encoder_hidden=(8,), latent=4, init_log_std=-0.5)
K, RADIUS, HERE = 8, 2.5, 0.5


def test_counts_by_hand():
    crumbs = jnp.array([[1.0, 0.0],    # straight ahead: sector K/2 = 4
                        [1.5, 0.1],    # ahead too
                        [-1.0, 0.0],   # straight back: sector 0
                        [0.0, 1.0],    # left (+90 deg): sector 6
                        [0.0, -2.0],   # right (-90 deg): sector 2
                        [0.2, 0.1],    # within 0.5 m: "here", no sector
                        [3.0, 0.0],    # beyond the radius
                        [FAR, FAR]])   # an empty slot
    got = np.asarray(visit_counts(crumbs, jnp.array([0.0, 0.0, 0.0]), K, RADIUS, HERE))
    np.testing.assert_array_equal(got, [1, 0, 1, 0, 2, 0, 1, 0, 1])
    # the robot turned to face +y and moved to (0, -1): the crumb at (0, 1) is 2 m straight ahead
    # and (0.2, 0.1) 10 deg right of ahead (sector 4), the one at (0, -2) 1 m straight back,
    # those at (1, 0) and (1.5, 0.1) ahead-right (sector 3), the one at (-1, 0) ahead-left
    # (45 deg: sector 5), and none within 0.5 m
    got = np.asarray(visit_counts(crumbs, jnp.array([0.0, -1.0, math.pi / 2]), K, RADIUS, HERE))
    np.testing.assert_array_equal(got, [1, 0, 0, 2, 2, 1, 0, 0, 0])


def test_sectors_are_centred_and_wrap():
    width = 2 * math.pi / K
    bearings = jnp.array([0.0, math.pi, -math.pi, 0.49 * width, 0.51 * width, -0.51 * width, 1.5 * math.pi])
    np.testing.assert_array_equal(np.asarray(sector_of(bearings, K)), [4, 0, 0, 4, 5, 3, 2])


def _reference(crumbs, pose, sectors, radius, here):
    """Plain Python: the counts, crumb by crumb."""
    out = [0] * (sectors + 1)
    for cx, cy in crumbs:
        dx, dy = cx - pose[0], cy - pose[1]
        d = math.hypot(dx, dy)
        if d < here:
            out[-1] += 1
        elif d < radius:
            b = (math.atan2(dy, dx) - pose[2] + math.pi) % (2 * math.pi) - math.pi
            out[int(math.floor((b + math.pi) / (2 * math.pi / sectors) + 0.5)) % sectors] += 1
    return out


def test_matches_a_python_loop():
    rng = np.random.default_rng(0)
    fn = jax.jit(lambda c, p: visit_counts(c, p, 12, 3.0, 0.4))
    for _ in range(20):
        crumbs = rng.uniform(-4.0, 4.0, (40, 2)).astype(np.float32)
        pose = np.array([*rng.uniform(-1.0, 1.0, 2), rng.uniform(-4.0, 4.0)], np.float32)
        np.testing.assert_array_equal(np.asarray(fn(crumbs, pose)), _reference(crumbs.tolist(), pose.tolist(), 12, 3.0, 0.4))


def test_crumbs_ring_keeps_the_newest_last():
    c = initial_crumbs(3)
    assert np.all(np.asarray(c) == FAR)
    for x in (1.0, 2.0, 3.0, 4.0):
        c = drop_crumb(c, jnp.array([x, -x]))
    np.testing.assert_array_equal(np.asarray(c), [[2.0, -2.0], [3.0, -3.0], [4.0, -4.0]])


@pytest.mark.parametrize("change", [{"sensor.visit_sectors": 0}, {"sensor.visit_period": 2.5},
                                    {"sensor.visit_slots": True}, {"sensor.visit_here": 0.0},
                                    {"sensor.visit_here": 3.0}])
def test_bad_settings_are_refused(change):
    with pytest.raises(ValueError, match=next(iter(change)).split(".")[1]):
        replace(EnvConfig(), **change)


@functools.lru_cache(maxsize=None)
def _env(visits: bool):
    return BaseNavEnv(replace(EnvConfig(randomization=QUIET), **{"sensor.visit_memory": visits}))


@functools.lru_cache(maxsize=None)
def _rollout(visits: bool):
    """Jitted: reset_to the trial, then 150 steps of a command turning the robot in a circle
    -> (first state, stacked states)."""
    env = _env(visits)

    @chex.assert_max_traces(n=1)
    def run(key, trial, action):
        state = env.reset_to(key, open_room(), trial)
        return state, physics_scan(env, state, action, 150)[0]

    return jax.jit(run)


def test_off_by_default_and_no_new_leaves():
    state, states = _rollout(False)(jax.random.PRNGKey(0), Trial(jnp.array([-2.0, 0.0, 0.0]), jnp.array([2.0, 0.0])),
                                    jnp.zeros(3))
    assert state.crumbs is None and state.obs.visits is None and states.obs.visits is None


def test_step_drops_crumbs_and_observes_their_counts():
    env = _env(True)
    s = env.cfg.sensor
    run = _rollout(True)
    trial = Trial(jnp.array([-2.0, 0.0, 0.0]), jnp.array([2.0, 0.0]))
    # a circle of radius 1 m at 1 m/s: back past its own crumbs after about 6.3 s
    state, states = run(jax.random.PRNGKey(0), trial, jnp.array([1.0, 0.0, 1.0]))
    run(jax.random.PRNGKey(1), trial, jnp.array([0.5, 0.0, 0.0]))  # new values, no new trace
    assert np.all(np.asarray(state.crumbs) == FAR) and not np.asarray(state.obs.visits).any()
    qpos, crumbs, visits = (np.asarray(x) for x in (states.data.qpos, states.crumbs, states.obs.visits))
    steps = np.arange(1, 151)
    dropped = steps[steps % s.visit_period == 0]  # 25, 50, ..., 150
    np.testing.assert_allclose(crumbs[-1, -len(dropped):], qpos[dropped - 1, :2], atol=1e-6)
    assert np.all(crumbs[-1, :-len(dropped)] == FAR)
    # between refreshes the observation holds; at a refresh it counts the crumbs at that pose
    for t in (4, 49, 74, 124, 149):  # index t is the state after step t + 1, a multiple of ray_period
        want = visit_counts(jnp.asarray(crumbs[t]), jnp.asarray(qpos[t]), s.visit_sectors, s.visit_radius,
                            s.visit_here)
        np.testing.assert_array_equal(visits[t], np.asarray(want))
        if t + s.ray_period < 150:
            assert np.all(visits[t + 1 : t + s.ray_period] == visits[t])
    assert visits[-1].sum() >= 5  # the whole circle lies within 2.5 m


def test_auto_reset_empties_the_crumbs():
    env = _env(True)
    state = env.reset_to(jax.random.PRNGKey(0), open_room(), Trial(jnp.array([-2.0, 0.0, 0.0]), jnp.array([2.0, 0.0])))
    state = state._replace(step=jnp.int32(env.episode_steps - 1), crumbs=jnp.zeros_like(state.crumbs),
                           obs=state.obs._replace(visits=jnp.full_like(state.obs.visits, 7.0)))
    new, tr = jax.jit(env.step)(state, jnp.zeros(3))
    assert bool(tr.truncated) and float(tr.next_obs.visits.sum()) > 0
    assert np.all(np.asarray(new.crumbs) == FAR) and not np.asarray(new.obs.visits).any()


def _obs(rng, batch, visits: bool):
    return Observation(rays=jnp.asarray(rng.normal(size=batch + (5, 31)), jnp.float32),
                       proprio=jnp.asarray(rng.normal(size=batch + (10, 12)), jnp.float32),
                       goal=jnp.asarray(2.0 * rng.normal(size=batch + (2,)), jnp.float32),
                       visits=jnp.asarray(rng.integers(0, 9, batch + (K + 1,)), jnp.float32) if visits else None)


def test_visit_features_by_hand_and_floored():
    got = networks.visit_features(jnp.array([0.0, np.e - 1.0, -3.0]))
    np.testing.assert_allclose(np.asarray(got), [0.0, 1.0, 0.0], rtol=1e-6)
    # Eq. 4's extrapolated states reach below -1 crumbs: the loss stays finite
    grad = jax.grad(lambda v: jnp.sum(networks.visit_features(v)))(jnp.array([-3.0, 1.0]))
    assert np.all(np.isfinite(np.asarray(grad)))


def test_network_takes_the_visits_and_zero_rows_keep_the_old_policy():
    rng = np.random.default_rng(0)
    plain = jax.vmap(lambda k: networks.init_policy(k, _obs(rng, (), False), SMALL))(jax.random.split(jax.random.PRNGKey(1), 2))
    plain["actor"]["mlp"][-1]["w"] = plain["actor"]["mlp"][-1]["w"] * 100.0
    wide = jax.tree.map(jnp.asarray, add_memory_inputs(plain, K + 1))
    want = jax.eval_shape(lambda: networks.init_policy(jax.random.PRNGKey(0), _obs(rng, (), True), SMALL))
    assert jax.tree.map(lambda x: x.shape, want) == jax.tree.map(lambda x: x.shape[1:], wide)
    obs = _obs(rng, (2, 6), True)
    for fn in (networks.policy_mean, networks.value):
        before = jax.vmap(fn)(plain, obs._replace(visits=None))
        after = jax.vmap(fn)(wide, obs)
        assert float(jnp.max(jnp.abs(before))) > 0.1
        np.testing.assert_allclose(np.asarray(after), np.asarray(before), rtol=1e-5, atol=1e-5)
    fresh = networks.init_policy(jax.random.PRNGKey(2), _obs(rng, (), True), SMALL)
    v0 = networks.value(fresh, obs)
    v1 = networks.value(fresh, obs._replace(visits=obs.visits + 5.0))
    assert float(jnp.max(jnp.abs(v1 - v0))) > 1e-3


@pytest.mark.parametrize("file_memory", [False, True], ids=["plain_file", "progress_memory_file"])
def test_init_policy_adds_the_visits_to_a_file_without_them(tmp_path, file_memory):
    from seanav_jax.experiments.train import initial_params

    cfg = replace(PRESETS["tiny"], **{"env.sensor.progress_memory": file_memory})
    # the run has both memories: a plain file gets 2 + K + 1 zero rows, a progress-memory file K + 1
    run_cfg = replace(cfg, **{"env.sensor.progress_memory": True, "env.sensor.visit_memory": True})
    file_params, path = saved_policy(tmp_path, cfg)
    params, record = initial_params(str(path), ParamsOnlyTrainer(run_cfg), 1, run_cfg)
    n_new = K + 1 + (0 if file_memory else 2)
    assert record["added_memory_inputs"] == n_new
    w = np.asarray(params["actor"]["mlp"][0]["w"])
    np.testing.assert_array_equal(w[:, -n_new:], 0.0)
    np.testing.assert_array_equal(w[0, :-n_new], np.asarray(file_params["actor"]["mlp"][0]["w"][0]))


def test_init_policy_refuses_a_memory_it_cannot_append(tmp_path, capsys):
    from seanav_jax.experiments.train import initial_params

    # the progress memory's inputs go before the visits': a visits-only file cannot take them
    cfg = replace(PRESETS["tiny"], **{"env.sensor.visit_memory": True})
    run_cfg = replace(cfg, **{"env.sensor.progress_memory": True})
    _, path = saved_policy(tmp_path, cfg)
    with pytest.raises(SystemExit) as e:
        initial_params(str(path), ParamsOnlyTrainer(run_cfg), 1, run_cfg)
    assert e.value.code == 2 and "--init-policy" in capsys.readouterr().err


def test_legged_tier_refuses_the_visits():
    from seanav_jax.envs.legged_nav import LeggedNavEnv

    with pytest.raises(ValueError, match="visit_memory"):
        LeggedNavEnv(replace(EnvConfig(), **{"sensor.visit_memory": True}), loco_params={})


# ----------------------------------------------------------------------------- r_revisit


def test_old_crumbs_near_by_hand():
    from seanav_jax.envs.visit_memory import old_crumbs_near

    crumbs = jnp.array([[0.1, 0.0], [3.0, 0.0], [0.0, 0.3], [0.2, 0.2], [0.0, 0.0]])  # newest last
    pos = jnp.zeros(2)
    assert float(old_crumbs_near(crumbs, pos, 0.5, 0)) == 4.0
    assert float(old_crumbs_near(crumbs, pos, 0.5, 2)) == 2.0  # the two newest left out
    assert float(old_crumbs_near(crumbs, pos, 0.15, 0)) == 2.0
    assert float(old_crumbs_near(crumbs, pos, 0.5, 5)) == 0.0


def test_revisit_penalty_by_hand():
    from seanav_jax.rewards.terms import revisit_penalty

    got = revisit_penalty(jnp.array([0.0, 1.0, 3.0, 2.0]), jnp.array([2.0, 2.0, 0.6, 0.3]), d_sigma=0.5)
    np.testing.assert_array_equal(np.asarray(got), [0.0, -1.0, -1.0, 0.0])  # none at the goal


@pytest.mark.parametrize("change", [{"reward.revisit": -1.0}, {"reward.revisit_radius": 0.0},
                                    {"reward.revisit_age": -0.5}])
def test_bad_revisit_settings_are_refused(change):
    with pytest.raises(ValueError, match="revisit"):
        replace(EnvConfig(), **change)


def test_revisit_needs_the_crumbs():
    with pytest.raises(ValueError, match="visit_memory"):
        BaseNavEnv(replace(EnvConfig(), **{"reward.revisit": 1.0}))


def test_driving_a_circle_is_penalised_once_round():
    env = BaseNavEnv(replace(EnvConfig(randomization=QUIET), **{"sensor.visit_memory": True, "reward.revisit": 2.0}))
    plain = _env(True)

    def roll(e):
        state = e.reset_to(jax.random.PRNGKey(0), open_room(), Trial(jnp.array([-2.0, 0.0, 0.0]), jnp.array([3.0, 3.0])))

        def body(s, _):
            s, tr = e.physics_step(s, jnp.array([1.0, 0.0, 1.0]))  # a circle of about 1 m, 6.3 s round
            return s, tr.terms["r_revisit"]

        return jax.lax.scan(body, state, None, length=450)[1]

    r = np.asarray(jax.jit(lambda: roll(env))())
    t = np.arange(1, 451) * env.cfg.dt
    assert not r[t < 4.0].any()  # the trail just driven does not count
    assert (r[t > 6.5] < 0).mean() > 0.8  # once round, the robot is on its old trail
    np.testing.assert_allclose(r[r < 0], -2.0 * env.cfg.dt, rtol=1e-6)  # weight x dt per step
    assert not np.asarray(jax.jit(lambda: roll(plain))()).any()  # off by default
