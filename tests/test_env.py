"""The base tier: blocking, collision shape, goal-dwell timing, sensor refresh, servo,
randomization, determinism, vmap and tracing."""
import dataclasses
import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import EnvConfig, RandomizationConfig, replace
from seanav_jax.envs import randomization
from seanav_jax.envs.base import BaseNavEnv, body_circles
from seanav_jax.envs.types import Scene, Trial, empty_obstacles

QUIET = RandomizationConfig(obs_noise=False, cmd_noise=False, dynamics=False)


def _scene(boxes=(), k=8):
    ob = empty_obstacles(k)
    for i, (cx, cy, hx, hy) in enumerate(boxes):
        ob = ob._replace(center=ob.center.at[i].set([cx, cy]), half=ob.half.at[i].set([hx, hy]),
                         active=ob.active.at[i].set(True))
    return Scene(ob, jnp.array([5.0, 5.0]), jnp.zeros(2))


@functools.lru_cache(maxsize=None)
def _compiled(cfg: EnvConfig):
    """An env and jitted reset_to / scanned physics rollout, shared by tests of one config."""
    env = BaseNavEnv(cfg)

    @jax.jit
    def rollout(state, actions):
        def body(s, a):
            s, tr = env.physics_step(s, a)
            return s, (s, tr)
        return jax.lax.scan(body, state, actions)

    return env, jax.jit(env.reset_to), rollout


def _env(**changes):
    return _compiled(replace(EnvConfig(randomization=QUIET), **changes))


RUN_CHUNK = 10  # steps per call of the scanned rollout: one compile per config, whatever n


def _run(compiled, state, action, n):
    """n physics steps of a constant action -> (final state, stacked states, stacked transitions).

    The rollout runs in chunks of RUN_CHUNK steps (the last one padded and cut), so that every
    test of one config shares one compiled program instead of compiling one per length n."""
    actions = jnp.broadcast_to(jnp.asarray(action, jnp.float32), (RUN_CHUNK, 3))
    chunks = []
    for _ in range(-(-n // RUN_CHUNK)):
        state, out = compiled[2](state, actions)
        chunks.append(out)
    states, trs = jax.tree.map(lambda *x: jnp.concatenate(x)[:n], *chunks)
    return jax.tree.map(lambda x: x[-1], states), states, trs


def test_robot_cannot_pass_through_a_wall():
    c = _env()
    scene = _scene([(2.0, 0.0, 0.05, 2.0)])  # a 10 cm wall across the path
    s = c[1](jax.random.PRNGKey(0), scene, Trial(jnp.zeros(3), jnp.array([4.0, 0.0])))
    s, states, trs = _run(c, s, [2.0, 0.0, 0.0], 200)
    centers, radii = body_circles(c[0].cfg, expanded=False)
    front = np.asarray(states.data.qpos[:, 0]) + centers[:, 0].max() + radii.max()
    assert front.max() <= 1.95 + 0.01  # never deeper than 1 cm into the wall's face
    assert float(s.data.qvel[0]) < 0.05
    assert float(trs.metrics["collision"][-1]) == 1.0


def test_tail_extra_grows_the_rear_circle_only():
    cfg = EnvConfig()
    _, base_r = body_circles(cfg, expanded=True)
    centers, radii = body_circles(replace(cfg, **{"body.tail_extra": 0.05}), expanded=True)
    rear = int(np.argmin(centers[:, 0]))
    np.testing.assert_allclose(radii - base_r, np.where(np.arange(len(radii)) == rear, 0.05, 0.0), atol=1e-7)
    _, phys_r = body_circles(replace(cfg, **{"body.tail_extra": 0.05}), expanded=False)
    np.testing.assert_allclose(phys_r, body_circles(cfg, expanded=False)[1])  # the footprint keeps its size


def test_pressing_into_a_wall_is_a_contact_on_every_step():
    """The push-out leaves the pressed footprint on the wall's face to within float rounding;
    every step of pressing counts, for the footprint (expansion off) and its zero-margin shape."""
    c = _env(**{"body.expansion": False, "body.expand_margin": 0.0, "body.head_extra": 0.0})
    scene = _scene([(2.0, 0.0, 0.05, 2.0)])
    s = c[1](jax.random.PRNGKey(0), scene, Trial(jnp.zeros(3), jnp.array([4.0, 0.0])))
    _, states, trs = _run(c, s, [1.0, 0.0, 0.0], 250)
    centers, radii = body_circles(c[0].cfg, expanded=False)
    front = np.asarray(states.data.qpos[:, 0]) + centers[:, 0].max() + radii.max()
    pressed = front > 1.95 - 1e-3  # at the face (the wall spans x 1.95-2.05)
    assert pressed.sum() > 100
    np.testing.assert_array_equal(np.asarray(trs.metrics["collision"])[pressed], 1.0)
    np.testing.assert_array_equal(np.asarray(trs.metrics["collision_expanded"])[pressed], 1.0)
    assert float(trs.metrics["collision"][0]) == 0.0  # 1.6 m from the wall at the start


def test_expanded_shape_collides_before_the_body_touches():
    centers, radii = body_circles(EnvConfig(), expanded=False)
    ex_c, ex_r = body_circles(EnvConfig(), expanded=True)
    front, front_exp = centers[:, 0].max() + radii.max(), (ex_c[:, 0] + ex_r).max()
    assert front_exp > front + 0.09  # the head grows the most
    gap = 0.5 * (front + front_exp)  # obstacle face between the two shapes
    scene = _scene([(gap + 0.5, 0.0, 0.5, 0.5)])
    trial = Trial(jnp.zeros(3), jnp.array([-3.0, 0.0]))
    for expansion, expected in [(True, 1.0), (False, 0.0)]:
        c = _env(**{"body.expansion": expansion})
        s = c[1](jax.random.PRNGKey(0), scene, trial)
        _, _, trs = _run(c, s, [0.0, 0.0, 0.0], 1)
        assert float(trs.metrics["collision"][0]) == expected
        assert float(trs.metrics["collision_expanded"][0]) == 1.0  # evaluation always uses the expanded shape


@pytest.mark.parametrize("strategy, expected_step", [("goal_dwell", 50), ("immediate", 1)])
def test_goal_termination_timing(strategy, expected_step):
    c = _env(termination=strategy)
    s = c[1](jax.random.PRNGKey(0), _scene(), Trial(jnp.zeros(3), jnp.array([0.2, 0.0])))
    _, _, trs = _run(c, s, [0.0, 0.0, 0.0], 60)
    done = np.asarray(trs.terminated)
    assert int(np.argmax(done)) + 1 == expected_step  # T_stay = 1 s = 50 steps at 50 Hz


def test_leaving_the_goal_resets_the_dwell_timer():
    c = _env()
    s = c[1](jax.random.PRNGKey(0), _scene(), Trial(jnp.zeros(3), jnp.array([0.45, 0.0])))
    s, _, trs = _run(c, s, [0.0, 0.0, 0.0], 30)
    assert int(s.dwell) == 30
    s, _, trs = _run(c, s, [-1.0, 0.0, 0.0], 10)  # back out of the 0.5 m disc
    assert int(s.dwell) == 0 and not bool(np.any(trs.terminated))


def test_fixed_timeout_never_terminates_and_truncates_at_the_limit():
    c = _env(termination="fixed_timeout", episode_s=0.5)
    s = c[1](jax.random.PRNGKey(0), _scene(), Trial(jnp.zeros(3), jnp.array([0.2, 0.0])))
    _, _, trs = _run(c, s, [0.0, 0.0, 0.0], 25)
    assert not bool(np.any(trs.terminated))
    assert int(np.argmax(np.asarray(trs.truncated))) == 24


def test_ray_refresh_at_10hz_proprio_at_50hz_newest_last():
    c = _env()
    s0 = c[1](jax.random.PRNGKey(0), _scene([(3.0, 0.0, 0.2, 2.0)]), Trial(jnp.zeros(3), jnp.array([-4.0, 0.0])))
    assert s0.obs.rays.shape == (5, 31) and s0.obs.proprio.shape == (10, 12) and s0.obs.goal.shape == (2,)
    _, states, _ = _run(c, s0, [1.0, 0.0, 0.3], 10)
    hist = [s0] + [jax.tree.map(lambda x: x[i], states) for i in range(10)]
    for i in range(1, 5):  # rays and goal held between 10 Hz refreshes
        np.testing.assert_array_equal(hist[i].obs.rays, s0.obs.rays)
        np.testing.assert_array_equal(hist[i].obs.goal, s0.obs.goal)
    assert not np.array_equal(hist[5].obs.rays[-1], s0.obs.rays[-1])
    np.testing.assert_array_equal(hist[5].obs.rays[:-1], s0.obs.rays[1:])  # shifted, newest last
    np.testing.assert_array_equal(hist[10].obs.rays[-2], hist[5].obs.rays[-1])
    for i in range(1, 11):  # proprio every step; previous action in slots 3:6
        np.testing.assert_allclose(hist[i].obs.proprio[-1, 3:6], [1.0, 0.0, 0.3], atol=1e-6)
        np.testing.assert_array_equal(hist[i].obs.proprio[:-1], hist[i - 1].obs.proprio[1:])
    np.testing.assert_allclose(hist[10].obs.proprio[-1, :3], [0.0, 0.0, -1.0])
    # the goal is in the robot frame: behind the robot, at the true distance (refreshed at step 10)
    g, true = hist[10].obs.goal, hist[10].goal - hist[10].data.qpos[:2]
    assert float(g[0]) < 0
    np.testing.assert_allclose(float(jnp.linalg.norm(g)), float(jnp.linalg.norm(true)), rtol=1e-5)


def test_servo_lag_and_mass_slows_the_response():
    c = _env()
    def speed_after(mass, n=5):
        s = c[1](jax.random.PRNGKey(0), _scene(), Trial(jnp.zeros(3), jnp.array([4.0, 0.0])))
        s = s._replace(dynamics=randomization.Dynamics(jnp.float32(1.0), jnp.float32(mass)))
        s, _, _ = _run(c, s, [0.2, 0.0, 0.0], n)
        return float(s.data.qvel[0])
    # first-order lag, tau = 0.1 s: after 0.1 s at 0.2 m/s (no accel limit hit) v = 0.2 (1 - 0.8^5)
    np.testing.assert_allclose(speed_after(15.0), 0.2 * (1 - 0.8**5), rtol=1e-3)
    assert speed_after(16.5) < speed_after(15.0) < speed_after(13.5)


def test_friction_caps_acceleration():
    c = _env()
    s = c[1](jax.random.PRNGKey(0), _scene(), Trial(jnp.zeros(3), jnp.array([4.0, 0.0])))
    s = s._replace(dynamics=randomization.Dynamics(jnp.float32(0.2), jnp.float32(15.0)))
    s, _, _ = _run(c, s, [2.0, 0.0, 0.0], 5)
    np.testing.assert_allclose(float(s.data.qvel[0]), 5 * 0.02 * 0.2 * 9.81, rtol=1e-3)


def test_randomization_ranges_and_switches():
    cfg = RandomizationConfig()
    keys = jax.random.split(jax.random.PRNGKey(3), 2000)
    dyn = jax.vmap(lambda k: randomization.sample_dynamics(k, cfg, EnvConfig().servo, EnvConfig().body))(keys)
    assert 0.2 <= float(dyn.friction.min()) and float(dyn.friction.max()) <= 1.25
    assert float(dyn.friction.max()) > 1.2 and float(dyn.friction.min()) < 0.25
    assert 13.5 <= float(dyn.mass.min()) and float(dyn.mass.max()) <= 16.5
    cmd = jax.vmap(lambda k: randomization.command_noise(k, cfg))(keys)
    np.testing.assert_array_less(jnp.abs(cmd).max(0), [0.2 + 1e-6, 0.2 + 1e-6, 0.3 + 1e-6])
    assert float(jnp.abs(cmd[:, 2]).max()) > 0.29
    prop = jax.vmap(lambda k: randomization.proprio_noise(k, cfg))(keys)
    np.testing.assert_array_less(jnp.abs(prop).max(0), np.repeat([0.05, 1e-9, 0.1, 0.2], 3) + 1e-6)
    rays = jax.vmap(lambda k: randomization.ray_noise(k, 31, cfg))(keys)
    assert 0.19 < float(jnp.abs(rays).max()) <= 0.2
    off = dataclasses.replace(cfg, obs_noise=False, cmd_noise=False, dynamics=False)
    assert float(jnp.abs(randomization.command_noise(keys[0], off)).max()) == 0.0
    assert float(randomization.sample_dynamics(keys[0], off, EnvConfig().servo, EnvConfig().body).mass) == 15.0


def _rollout(env, key, n, batch):
    states = jax.vmap(env.reset)(jax.random.split(key, batch))
    def body(s, k):
        a = jax.random.uniform(k, (batch, 3), minval=-1.0, maxval=1.5)
        s, tr = jax.vmap(env.step)(s, a)
        return s, (tr.reward, s.data.qpos)
    return jax.lax.scan(body, states, jax.random.split(jax.random.PRNGKey(7), n))


def test_same_key_same_rollout():
    env = BaseNavEnv()
    roll = jax.jit(lambda k: _rollout(env, k, 30, 4))
    (_, (r1, q1)), (_, (r2, q2)) = roll(jax.random.PRNGKey(1)), roll(jax.random.PRNGKey(1))
    np.testing.assert_array_equal(r1, r2)
    np.testing.assert_array_equal(q1, q2)
    _, (r3, _) = roll(jax.random.PRNGKey(2))
    assert not np.array_equal(r1, r3)


def test_vmap_equals_loop_over_single_envs():
    env = BaseNavEnv()
    keys = jax.random.split(jax.random.PRNGKey(5), 3)
    actions = jax.random.uniform(jax.random.PRNGKey(6), (3, 3), minval=-1.0, maxval=1.5)
    batched = jax.jit(jax.vmap(env.step))(jax.jit(jax.vmap(env.reset))(keys), actions)
    single_step, single_reset = jax.jit(env.step), jax.jit(env.reset)
    for i in range(3):
        s, tr = single_step(single_reset(keys[i]), actions[i])
        np.testing.assert_allclose(tr.reward, batched[1].reward[i], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(s.data.qpos, batched[0].data.qpos[i], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(tr.next_obs.rays, batched[1].next_obs.rays[i], rtol=1e-5, atol=1e-6)


def test_jitted_step_does_not_retrace():
    env = BaseNavEnv()

    @jax.jit
    @chex.assert_max_traces(n=1)
    def step(s, a):
        return jax.vmap(env.step)(s, a)

    s = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), 2))
    for i in range(3):
        s, _ = step(s, jnp.full((2, 3), 0.1 * i))


def test_auto_reset_keeps_pre_reset_observation():
    env, reset_to, _ = _env(termination="immediate")
    s = reset_to(jax.random.PRNGKey(0), _scene(), Trial(jnp.zeros(3), jnp.array([0.2, 0.0])))
    s2, tr = jax.jit(env.step)(s, jnp.zeros(3))
    assert bool(tr.terminated)
    assert int(s2.step) == 0  # a fresh episode
    np.testing.assert_allclose(tr.next_obs.goal, s.obs.goal, atol=1e-6)  # pre-reset: still 0.2 m ahead


def test_refresh_spares_redraws_used_spares_first():
    """A quarter of the spares per call, the used ones (spare_fresh False) first."""
    cfg = replace(EnvConfig(), spare_refresh_fraction=0.25)
    env = BaseNavEnv(cfg)
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), 8))
    states = states._replace(spare_fresh=jnp.array([True, False, True, True, True, True, False, True]))
    new = jax.jit(env.refresh_spares)(states, jax.random.PRNGKey(1))
    changed = np.any(np.asarray(new.spare_trial.goal) != np.asarray(states.spare_trial.goal), axis=-1)
    np.testing.assert_array_equal(changed, [False, True, False, False, False, False, True, False])
    assert np.asarray(new.spare_fresh).all()
    # an auto-reset starts the spare and marks it used
    stepped, _ = jax.jit(jax.vmap(env.step))(new._replace(step=jnp.full(8, env.episode_steps - 1)), jnp.zeros((8, 3)))
    assert not np.asarray(stepped.spare_fresh).any()
    np.testing.assert_array_equal(stepped.goal, new.spare_trial.goal)


@pytest.mark.parametrize("tie, expected", [("heading", 6.0 * 0.5 * 0.02), ("first", 0.0)])
def test_open_space_r_clear_pays_for_driving_ahead(tie, expected):
    # No obstacle within the 5 m ray range: every ray is capped. The "heading" tie-break takes
    # the ray straight ahead (r_clear = weight * v_sigma * dt); plain argmax took the rightmost
    # ray, perpendicular to the heading, and paid nothing.
    c = _env(**{"reward.clear_tie": tie})
    ob = empty_obstacles(8)
    scene = Scene(ob, jnp.array([20.0, 20.0]), jnp.zeros(2))
    s = c[1](jax.random.PRNGKey(0), scene, Trial(jnp.zeros(3), jnp.array([0.0, 15.0])))
    _, _, trs = _run(c, s, [0.5, 0.0, 0.0], 60)
    np.testing.assert_allclose(float(trs.terms["r_clear"][-1]), expected, atol=2e-3)


def test_ray_dropout_reads_the_range_at_the_set_rate():
    cfg = RandomizationConfig(ray_dropout=0.3)
    d = jnp.full((4000, 31), 1.0)
    out = randomization.drop_rays(jax.random.PRNGKey(0), d, 5.0, cfg)
    dropped = np.asarray(out == 5.0)
    assert np.all((out == 1.0) | dropped)
    assert abs(dropped.mean() - 0.3) < 0.01  # 124k Bernoulli(0.3) draws: std 0.0013
    assert randomization.drop_rays(jax.random.PRNGKey(0), d, 5.0, RandomizationConfig()) is d
    with pytest.raises(ValueError, match="ray_dropout"):
        RandomizationConfig(ray_dropout=1.0)


def test_ray_dropout_in_the_observation():
    # a wall 1 m ahead fills the forward rays; with dropout some of them read log(5 m)
    c = _env(**{"randomization.ray_dropout": 0.5})
    scene = _scene([(1.5, 0.0, 0.05, 4.0)])
    s = c[1](jax.random.PRNGKey(1), scene, Trial(jnp.zeros(3), jnp.array([-4.0, 0.0])))
    rays = np.exp(np.asarray(s.obs.rays[-1]))
    ahead = rays[10:21]
    assert np.any(ahead > 4.99) and np.any(ahead < 1.7)
