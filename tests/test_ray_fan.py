"""Widening a policy's ray fan (ppo.ray_fan, train --init-policy): the widened network computes
what the narrow one did from the shared rays, and ignores the new ones until trained."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import PRESETS, NetworkConfig, replace
from seanav_jax.envs.types import Observation
from seanav_jax.ppo import networks
from seanav_jax.ppo.ray_fan import ray_index_map, widen_ray_fan

SMALL = NetworkConfig(hidden=(16, 8), encoder_hidden=(8,), latent=4, init_log_std=-0.5)
PAPER_FOV = (-math.pi / 2, math.pi / 2)
ROUND_FOV = (-math.pi, math.pi)


def test_paper_fan_sits_in_the_middle_of_the_round_fan():
    # pi/30 spacing: -pi is ray 0 of 61, -pi/2 is ray 15, +pi/2 is ray 45.
    np.testing.assert_array_equal(ray_index_map(31, PAPER_FOV, 61, ROUND_FOV), np.arange(15, 46))
    # 41 rays over 360 deg are pi/20 apart: +-pi/2 are on it, -pi/2 + pi/30 is not.
    assert ray_index_map(31, PAPER_FOV, 41, ROUND_FOV) is None
    # the same fan is the identity
    np.testing.assert_array_equal(ray_index_map(31, PAPER_FOV, 31, PAPER_FOV), np.arange(31))


def _obs(rng, batch, h_rho, r):
    return Observation(rays=jnp.asarray(rng.normal(size=batch + (h_rho, r)), jnp.float32),
                       proprio=jnp.asarray(rng.normal(size=batch + (10, 12)), jnp.float32),
                       goal=jnp.asarray(2.0 * rng.normal(size=batch + (2,)), jnp.float32))


def test_widened_network_computes_the_narrow_one_from_the_shared_rays():
    h_rho, old_n, new_n = 5, 31, 61
    rng = np.random.default_rng(0)
    one = _obs(rng, (), h_rho, old_n)
    # two seeds, stacked as a policy file holds them
    params = jax.vmap(lambda k: networks.init_policy(k, one, SMALL))(jax.random.split(jax.random.PRNGKey(1), 2))
    # LeCun init gives the mean head gain 0.01; make outputs large enough for the comparison to bite
    params["actor"]["mlp"][-1]["w"] = params["actor"]["mlp"][-1]["w"] * 100.0
    index = ray_index_map(old_n, PAPER_FOV, new_n, ROUND_FOV)
    wide = widen_ray_fan(params, index, new_n, h_rho, SMALL.latent)

    want = jax.eval_shape(lambda: networks.init_policy(jax.random.PRNGKey(0), _obs(rng, (), h_rho, new_n), SMALL))
    assert jax.tree.map(lambda x: x.shape, want) == jax.tree.map(lambda x: x.shape[1:], wide)

    obs_new = _obs(rng, (2, 6), h_rho, new_n)
    obs_old = obs_new._replace(rays=obs_new.rays[..., index])
    for fn in (networks.policy_mean, networks.value):
        narrow = jax.vmap(fn)(params, obs_old)
        widened = jax.vmap(fn)(jax.tree.map(jnp.asarray, wide), obs_new)
        assert float(jnp.max(jnp.abs(narrow))) > 0.1
        np.testing.assert_allclose(np.asarray(widened), np.asarray(narrow), rtol=1e-5, atol=1e-5)
    # the new rays carry no weight yet: changing them changes nothing
    rear = np.setdiff1d(np.arange(new_n), index)
    moved = obs_new._replace(rays=obs_new.rays.at[..., rear].add(3.0))
    np.testing.assert_allclose(np.asarray(jax.vmap(networks.policy_mean)(jax.tree.map(jnp.asarray, wide), moved)),
                               np.asarray(jax.vmap(networks.policy_mean)(params, obs_old)), rtol=1e-5, atol=1e-5)
    # ... and the narrow params are left as they were
    assert params["actor"]["ray_encoder"][0]["w"].shape == (2, h_rho * old_n, 8)


def test_widen_rejects_params_of_another_fan():
    rng = np.random.default_rng(0)
    params = jax.vmap(lambda k: networks.init_policy(k, _obs(rng, (), 5, 31), SMALL))(
        jax.random.split(jax.random.PRNGKey(1), 1))
    with pytest.raises(ValueError, match="takes 155 inputs, not 5 x 21 rays"):
        widen_ray_fan(params, np.arange(21), 61, 5, SMALL.latent)


def _tiny_policy(tmp_path, cfg):
    from seanav_jax.io.policy import example_observation, save_policy

    params = jax.vmap(lambda k: networks.init_policy(k, example_observation(cfg), cfg.ppo.network))(
        jax.random.split(jax.random.PRNGKey(2), 1))
    return save_policy(tmp_path / "narrow.npz", params, cfg, {"note": "test"})


def _run_cfg(n_rays, fov):
    tiny = PRESETS["tiny"]
    return replace(tiny, env=replace(tiny.env, sensor=replace(tiny.env.sensor, n_rays=n_rays, fov=fov)))


def test_init_policy_widens_a_narrower_fan_and_records_it(tmp_path):
    from seanav_jax.envs.legged_nav import make_env
    from seanav_jax.experiments.train import initial_params
    from seanav_jax.ppo.train import make_train

    path = _tiny_policy(tmp_path, PRESETS["tiny"])
    cfg = _run_cfg(61, ROUND_FOV)
    trainer = make_train(cfg, make_env(cfg.env))
    params, record = initial_params(str(path), trainer, 2, cfg)
    assert record["widened_rays"]["index"] == list(range(15, 46))
    like = jax.eval_shape(trainer.init, jax.random.PRNGKey(0)).params
    assert jax.tree.map(lambda x: (2,) + x.shape, like) == jax.tree.map(lambda x: x.shape, params)


def test_init_policy_refuses_a_fan_it_cannot_widen(tmp_path, capsys):
    from seanav_jax.envs.legged_nav import make_env
    from seanav_jax.experiments.train import initial_params
    from seanav_jax.ppo.train import make_train

    path = _tiny_policy(tmp_path, PRESETS["tiny"])
    cfg = _run_cfg(41, ROUND_FOV)
    with pytest.raises(SystemExit) as e:
        initial_params(str(path), make_train(cfg, make_env(cfg.env)), 1, cfg)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "'actor/mlp/0/w' has shape (62, 32)" in err and "subset of the run's" in err
