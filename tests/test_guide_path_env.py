"""``reward.guide_path`` in the base tier: training rooms carry a distance-to-goal field, r_guide
follows the path around a wall, and rooms without a field fall back to the straight line."""
import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import EnvConfig, RandomizationConfig, SceneConfig, replace
from seanav_jax.envs import flood, path_guide, scenes
from seanav_jax.envs.base import BaseNavEnv
from seanav_jax.envs.types import Scene, Trial, empty_obstacles

QUIET = RandomizationConfig(obs_noise=False, cmd_noise=False, dynamics=False)
N = 64  # SceneConfig.reach_cells


def _wall_scene():
    """A 10 x 10 m room (its four walls) with a wall across x = 0 from y = -5 to y = 2.5: the
    straight line from (-2, 0) to (2, 0) is blocked, the way round is through y > 2.5."""
    ob = empty_obstacles(8)
    boxes = [(0.0, 5.05, 5.1, 0.05), (0.0, -5.05, 5.1, 0.05), (5.05, 0.0, 0.05, 5.1), (-5.05, 0.0, 0.05, 5.1),
             (0.0, -1.25, 0.05, 3.75)]
    for i, (cx, cy, hx, hy) in enumerate(boxes):
        ob = ob._replace(center=ob.center.at[i].set([cx, cy]), half=ob.half.at[i].set([hx, hy]),
                         active=ob.active.at[i].set(True))
    return Scene(ob, jnp.array([5.0, 5.0]), jnp.zeros(2))


def _field(scene, goal):
    grid = flood.free_space_grid(scene.obstacles, 5.0, N, 0.3)
    return path_guide.distance_to_goal(grid.free, path_guide.cell_index(goal, 5.0, N), 10.0 / N,
                                       max_iters=4 * N).astype(jnp.float16)


@functools.lru_cache(maxsize=None)
def _envs():
    off = EnvConfig(randomization=QUIET)
    return BaseNavEnv(off), BaseNavEnv(replace(off, **{"reward.guide_path": True}))


@functools.lru_cache(maxsize=None)
def _rollout(guided: bool):
    """A jitted reset_to and a jitted 20-step rollout of one action -> (state, last transition)."""
    env = _envs()[guided]

    def run(state, action):
        def body(s, _):
            s, tr = env.physics_step(s, action)
            return s, tr
        state, trs = jax.lax.scan(body, state, None, length=20)
        return state, jax.tree.map(lambda x: x[-1], trs)

    return jax.jit(env.reset_to), jax.jit(run)


def test_training_room_carries_a_field_only_when_asked():
    key = jax.random.PRNGKey(3)
    cfg = SceneConfig()
    scene, trial = jax.jit(lambda k: scenes.training_room(k, cfg, path_field=True))(key)
    _, plain = jax.jit(lambda k: scenes.training_room(k, cfg))(key)
    assert plain.path is None
    # the same room and trial either way: the field is drawn from no randomness
    np.testing.assert_array_equal(np.asarray(plain.goal), np.asarray(trial.goal))
    path = np.asarray(trial.path, np.float32)
    assert path.shape == (N, N) and trial.path.dtype == jnp.float16
    h = float(scene.half_size[0])
    cell = 2 * h / N
    rc = np.asarray(path_guide.cell_index(trial.goal, h, N))
    assert path[rc[0], rc[1]] == 0.0
    # the start lies in the goal's component, and no path is shorter than the straight line
    sc = np.asarray(path_guide.cell_index(trial.start[:2], h, N))
    straight = float(np.linalg.norm(np.asarray(trial.start[:2]) - np.asarray(trial.goal)))
    assert np.isfinite(path[sc[0], sc[1]])
    assert path[sc[0], sc[1]] >= straight - 2 * cell


def test_r_guide_follows_the_path_round_a_wall():
    """Robot at (-1, 0) facing +y (along the wall, towards its open end), goal at (2, 0) beyond
    the wall. Driving on: the straight line pays nothing (heading ⟂ goal), the path pays."""
    (reset_off, run_off), (reset_on, run_on) = _rollout(False), _rollout(True)
    scene, goal = _wall_scene(), jnp.array([2.0, 0.0])
    start = jnp.array([-1.0, 0.0, np.pi / 2])
    key = jax.random.PRNGKey(0)
    action = jnp.array([1.0, 0.0, 0.0])
    s_off, t_off = run_off(reset_off(key, scene, Trial(start, goal)), action)
    s_on, t_on = run_on(reset_on(key, scene, Trial(start, goal, _field(scene, goal))), action)
    np.testing.assert_allclose(np.asarray(s_on.data.qpos), np.asarray(s_off.data.qpos), atol=1e-6)
    # heading almost square to the straight line (a few degrees off as the robot moves on)
    assert float(t_on.terms["r_guide"]) > 5 * abs(float(t_off.terms["r_guide"])) > 0.0
    # driving the other way along the wall, away from its open end, costs with the path
    s_on, t_on = run_on(reset_on(key, scene, Trial(start.at[2].set(-np.pi / 2), goal, _field(scene, goal))), action)
    assert float(t_on.terms["r_guide"]) < 0.0


def test_rooms_without_a_field_use_the_straight_line():
    (reset_off, run_off), (reset_on, run_on) = _rollout(False), _rollout(True)
    scene, goal = _wall_scene(), jnp.array([2.0, 0.0])
    start = jnp.array([-1.0, 0.0, 0.3])
    key = jax.random.PRNGKey(1)
    s_off, s_on = reset_off(key, scene, Trial(start, goal)), reset_on(key, scene, Trial(start, goal))
    assert s_off.path is None and bool(jnp.all(jnp.isinf(s_on.path)))
    action = jnp.array([0.8, 0.1, 0.2])
    (s_off, t_off), (s_on, t_on) = run_off(s_off, action), run_on(s_on, action)
    for name in t_off.terms:
        np.testing.assert_allclose(np.asarray(t_on.terms[name]), np.asarray(t_off.terms[name]), rtol=1e-6)


def test_auto_reset_starts_the_spare_room_with_its_field():
    _, on = _envs()
    n = 4
    states = jax.jit(jax.vmap(on.reset))(jax.random.split(jax.random.PRNGKey(2), n))
    states = jax.jit(on.refresh_spares)(states, jax.random.PRNGKey(5))
    # end every episode now: the next step starts the spares
    states = states._replace(step=jnp.full(n, on.episode_steps - 1, jnp.int32))

    @chex.assert_max_traces(n=1)
    def step(s, a):
        return jax.vmap(on.step)(s, a)

    step_jit = jax.jit(step)
    new, tr = step_jit(states, jnp.zeros((n, 3)))
    assert bool(jnp.all(tr.truncated | tr.terminated))
    np.testing.assert_array_equal(np.asarray(new.path), np.asarray(states.spare_trial.path))
    np.testing.assert_array_equal(np.asarray(new.goal), np.asarray(states.spare_trial.goal))
    step_jit(new, jnp.ones((n, 3)))  # same shapes: no second trace


def test_legged_tier_refuses_guide_path():
    from seanav_jax.envs.legged_nav import LeggedNavEnv

    with pytest.raises(ValueError, match="guide_path"):
        LeggedNavEnv(replace(EnvConfig(), **{"reward.guide_path": True}), loco_params={})


def test_clearance_costs_more_and_reaches_the_same_cells():
    key = jax.random.PRNGKey(3)
    cfg = SceneConfig()
    _, plain = jax.jit(lambda k: scenes.training_room(k, cfg, path_field=True))(key)
    _, kept = jax.jit(lambda k: scenes.training_room(k, cfg, path_field=True, path_clearance=0.6))(key)
    a, b = np.asarray(plain.path, np.float32), np.asarray(kept.path, np.float32)
    np.testing.assert_array_equal(np.isinf(a), np.isinf(b))
    fin = np.isfinite(a)
    assert np.all(b[fin] >= a[fin] * (1 - 1e-3))  # float16 rounding
    assert np.mean(b[fin] > a[fin] * 1.05) > 0.05  # the weight takes effect (0.19 in this room)
    with pytest.raises(ValueError, match="guide_clearance"):
        replace(EnvConfig(), **{"reward.guide_clearance": -0.1})
