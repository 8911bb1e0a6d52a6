"""Reward terms against hand-derived values (paper Table 4, Eq. 1-2)."""
from dataclasses import replace

import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import RewardConfig
from seanav_jax.rewards import terms
from seanav_jax.rewards.table import REWARD_TABLE, RewardInputs, disable_terms, weighted_terms


def test_directional_exploration_far_branch_caps_speed_and_projects():
    # vx = 1.2 capped at v_sigma = 0.5; heading 60 deg off the target: cos = 0.5.
    f = jnp.array([np.cos(np.pi / 3), np.sin(np.pi / 3)])
    r = terms.directional_exploration(1.2, f, jnp.array([3.0, 0.0]), 4.0, v_sigma=0.5, d_sigma=0.5, w=0.7)
    np.testing.assert_allclose(r, 0.5 * 0.5, rtol=1e-6)


def test_directional_exploration_slow_and_backwards():
    # vx below the cap is used as is; facing away gives a negative reward; target unnormalised.
    r = terms.directional_exploration(0.3, jnp.array([-1.0, 0.0]), jnp.array([0.0001, 0.0]), 2.0, w=0.7)
    np.testing.assert_allclose(r, -0.3, rtol=1e-5)


def test_directional_exploration_near_branch_is_w():
    r = terms.directional_exploration(1.0, jnp.array([1.0, 0.0]), jnp.array([1.0, 0.0]), 0.49, w=0.7)
    np.testing.assert_allclose(r, 0.7)
    # exactly at d_sigma the far branch applies (1(d >= d_sigma))
    r = terms.directional_exploration(1.0, jnp.array([1.0, 0.0]), jnp.array([1.0, 0.0]), 0.5, w=0.7)
    np.testing.assert_allclose(r, 0.5)


def test_directional_exploration_broadcasts():
    vx = jnp.array([[0.1, 0.2, 0.9]])
    f = jnp.broadcast_to(jnp.array([1.0, 0.0]), (1, 3, 2))
    r = terms.directional_exploration(vx, f, f * 2.0, jnp.array([[1.0, 1.0, 0.1]]), w=0.25)
    np.testing.assert_allclose(r, [[0.1, 0.2, 0.25]], rtol=1e-6)


def test_stuck_penalty_branches():
    # stuck and far: -1/(1 + 2^2) = -0.2
    np.testing.assert_allclose(terms.stuck_penalty(True, 2.0, 0.3, 3.0), -0.2, rtol=1e-6)
    # not stuck and far: 0
    np.testing.assert_allclose(terms.stuck_penalty(False, 2.0, 0.3, 3.0), 0.0)
    # near the goal: -|v|, stuck or not
    np.testing.assert_allclose(terms.stuck_penalty(True, 2.0, 0.3, 0.2), -0.3, rtol=1e-6)
    np.testing.assert_allclose(terms.stuck_penalty(False, 0.0, 0.8, 0.2, d_sigma=0.5), -0.8, rtol=1e-6)


def test_collision_reach_and_locomotion_terms():
    np.testing.assert_allclose(terms.collision_penalty(True, 0.5), -1.5)
    np.testing.assert_allclose(terms.collision_penalty(False, 0.5), 0.0)
    np.testing.assert_allclose(terms.reach_reward(0.3), 1 / 1.09, rtol=1e-6)
    np.testing.assert_allclose(terms.reach_reward(0.6), 0.0)
    np.testing.assert_allclose(terms.lin_vel_z_penalty(0.3), -0.09, rtol=1e-6)
    np.testing.assert_allclose(terms.ang_vel_xy_penalty(jnp.array([0.3, 0.4])), -0.25, rtol=1e-6)
    np.testing.assert_allclose(terms.joint_rate_penalty(jnp.array([1.0, 2.0]), jnp.array([0.5, 2.5])), -0.5)
    np.testing.assert_allclose(terms.tracking_penalty(jnp.array([1.0, 0.0, 0.5]), jnp.array([0.5, 0.1, 0.5])), -0.26, rtol=1e-6)


def _inputs(**kw):
    base = dict(vx=jnp.float32(0.4), vz=jnp.float32(0.0), forward_xy=jnp.array([1.0, 0.0]),
                clear_dir_xy=jnp.array([0.0, 1.0]), goal_dir_xy=jnp.array([1.0, 0.0]),
                goal_dist=jnp.float32(3.0), collision=jnp.bool_(True), stuck=jnp.bool_(False),
                mean_yaw_rate=jnp.float32(0.0), speed=jnp.float32(0.4), ang_vel_xy=jnp.zeros(2),
                joint_pos=jnp.zeros(0), joint_pos_prev=jnp.zeros(0),
                command=jnp.array([0.4, 0.0, 0.0]), velocity=jnp.array([0.4, 0.0, 0.0]))
    base.update(kw)
    return RewardInputs(**base)


def test_weighted_terms_use_table4_weights_and_dt():
    out = weighted_terms(_inputs(), RewardConfig(), d_sigma=0.5, dt=0.02)
    assert set(out) == set(REWARD_TABLE)
    np.testing.assert_allclose(out["r_guide"], 2.0 * 0.02 * 0.4, rtol=1e-6)
    np.testing.assert_allclose(out["r_clear"], 0.0, atol=1e-7)  # clear path at 90 deg
    np.testing.assert_allclose(out["r_collision"], -300.0 * 0.02 * 1.4, rtol=1e-6)
    np.testing.assert_allclose(out["r_reach"], 0.0)


def test_disable_terms_zeroes_weight_and_rejects_unknown():
    cfg = disable_terms(RewardConfig(), ["r_stuck", "r_guide"])
    assert cfg.stuck == 0.0 and cfg.guide == 0.0 and cfg.clear == 6.0
    out = weighted_terms(_inputs(stuck=jnp.bool_(True)), cfg, 0.5, 0.02)
    assert float(out["r_stuck"]) == 0.0 and float(out["r_guide"]) == 0.0
    with pytest.raises(ValueError, match="valid: r_clear"):
        disable_terms(RewardConfig(), ["r_nope"])


def _fan(n=31):
    ang = jnp.linspace(-jnp.pi / 2, jnp.pi / 2, n)
    return ang, jnp.stack([jnp.cos(ang), jnp.sin(ang)], -1)


def test_clear_direction_ties_go_to_the_heading():
    from seanav_jax.envs.sensors import clear_direction
    ang, dirs = _fan()
    fwd = jnp.array([1.0, 0.0])
    # open space: every ray capped at 5 m -> straight ahead (plain argmax would give ray 0, -90 deg)
    np.testing.assert_allclose(clear_direction(jnp.full(31, 5.0), dirs, fwd), [1.0, 0.0], atol=1e-6)
    # blocked ahead (rays 10..20 at 1 m), free to both sides: the free ray nearest the heading,
    # ray 9 at -36 deg or ray 21 at +36 deg (equally near the heading)
    d = jnp.full(31, 5.0).at[10:21].set(1.0)
    got = clear_direction(d, dirs, fwd)
    assert min(float(jnp.abs(got - dirs[i]).max()) for i in (9, 21)) < 1e-6
    # one longest ray wins whatever the heading; a near-tie within 5 cm still counts as a tie
    d = jnp.full(31, 2.0).at[3].set(4.0)
    np.testing.assert_allclose(clear_direction(d, dirs, fwd), dirs[3], atol=1e-6)
    d = d.at[14].set(3.97)
    np.testing.assert_allclose(clear_direction(d, dirs, fwd), dirs[14], atol=1e-6)


def test_clear_tie_is_validated():
    with pytest.raises(ValueError, match="clear_tie"):
        RewardConfig(clear_tie="last")


def test_clear_direction_ignores_rays_behind_the_robot():
    """With a 360° fan (a departure from the paper's ±90°), r_clear's û_{i*} stays in front."""
    from types import SimpleNamespace

    from seanav_jax.config import EnvConfig, SensorConfig
    from seanav_jax.envs.base import BaseNavEnv
    from seanav_jax.envs.geometry import ray_directions
    from seanav_jax.envs.sensors import front_rays

    fwd = jnp.array([1.0, 0.0])
    assert bool(jnp.all(front_rays(_fan()[1], fwd)))  # the paper's fan: every ray competes
    dirs = ray_directions(jnp.float32(0.0), 61, (-np.pi, np.pi))
    assert int(jnp.sum(front_rays(dirs, fwd))) == 31  # -90..90 deg of a pi/30 fan over 360 deg
    # the longest ray points straight back (index 0, -180 deg); the front's longest is ray 40 (+30 deg)
    d = jnp.full(61, 1.0).at[0].set(5.0).at[40].set(3.0)
    for tie in ("heading", "first"):
        env = SimpleNamespace(cfg=replace(EnvConfig(), sensor=replace(SensorConfig(), n_rays=61, fov=(-np.pi, np.pi)),
                                          reward=replace(RewardConfig(), clear_tie=tie)))
        got = BaseNavEnv._clear_dir(env, d, dirs, fwd)
        np.testing.assert_allclose(got, dirs[40], atol=1e-6)
