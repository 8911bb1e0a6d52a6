"""Actor/critic of Fig. 2: shapes under any batch dims, features, init, Gaussian helpers, gradients."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from seanav_jax.config import NetworkConfig
from seanav_jax.envs.types import Observation
from seanav_jax.ppo import networks

SMALL = NetworkConfig(hidden=(16, 8), encoder_hidden=(8,), latent=4, init_log_std=-0.5)


def init(key, obs_example, cfg, dtype=jnp.float32):
    """Jitted init_policy (tests compile once instead of dispatching op by op)."""
    return jax.jit(lambda k, o: networks.init_policy(k, o, cfg, dtype=dtype))(key, obs_example)


def make_obs(seed, batch=(), h_rho=3, r=7, h_i=4, dtype=np.float32):
    """Random observation from numpy (jax.random outside jit would compile a kernel per shape)."""
    rng = np.random.default_rng(int(np.asarray(seed).ravel()[-1]))
    return Observation(
        rays=jnp.asarray(rng.normal(size=batch + (h_rho, r)), dtype),
        proprio=jnp.asarray(rng.normal(size=batch + (h_i, 12)), dtype),
        goal=jnp.asarray(2.0 * rng.normal(size=batch + (2,)), dtype),
    )


def test_param_count_default_real_sizes():
    obs = Observation(jnp.zeros((5, 31)), jnp.zeros((10, 12)), jnp.zeros((2,)))
    params = jax.eval_shape(lambda: networks.init_policy(jax.random.PRNGKey(0), obs, NetworkConfig()))

    def dense(a, b):
        return a * b + b

    enc = dense(5 * 31, 64) + dense(64, 16) + dense(10 * 12, 64) + dense(64, 16)
    feat = 16 + 16 + 31 + 12 + 3
    trunk = dense(feat, 512) + dense(512, 256) + dense(256, 128)
    actor = enc + trunk + dense(128, 3) + 3
    critic = enc + trunk + dense(128, 1)
    assert networks.param_count(params["actor"]) == actor
    assert networks.param_count(params["critic"]) == critic
    assert networks.param_count(params) == actor + critic == 449_479


@pytest.mark.parametrize("batch", [(), (5,), (2, 3)])
def test_any_leading_batch_dims(batch):
    key = jax.random.PRNGKey(1)
    obs = make_obs(key, batch)
    params = init(key, jax.tree.map(lambda x: x.reshape((-1,) + x.shape[len(batch):])[0], obs), SMALL)

    @jax.jit
    def run(params, obs, key):
        out = (networks.policy_mean(params, obs), networks.value(params, obs), *networks.sample_action(params, obs, key))
        vm = jax.vmap(lambda o: networks.policy_mean(params, o))(obs) if batch else out[0]
        return out, vm

    (mean, val, a, lp), vm = run(params, obs, key)
    assert mean.shape == batch + (3,)
    assert val.shape == batch
    assert a.shape == batch + (3,) and lp.shape == batch
    np.testing.assert_allclose(vm, mean, rtol=1e-5, atol=1e-6)  # batched call == vmap over the first axis


def test_goal_features_hand_values():
    f = networks.goal_features(jnp.array([[3.0, 4.0], [0.0, 0.0], [0.0, -2.0]]))
    np.testing.assert_allclose(f[0], [0.6, 0.8, math.log(6.0)], rtol=1e-6)
    np.testing.assert_allclose(f[1], [0.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(f[2], [0.0, -1.0, math.log(3.0)], rtol=1e-6)


def test_init_layout_and_scales():
    obs = make_obs(jax.random.PRNGKey(2), (256,))
    one = jax.tree.map(lambda x: x[0], obs)
    params = init(jax.random.PRNGKey(3), one, NetworkConfig())
    actor = params["actor"]
    np.testing.assert_array_equal(networks.policy_log_std(params), jnp.full((3,), -0.5))
    assert [l["w"].shape for l in actor["mlp"]] == [(3 + 32 + 12 + 7, 512), (512, 256), (256, 128), (128, 3)]
    # LeCun normal: std(W) = gain / sqrt(fan_in); the mean head is 100x smaller.
    w = actor["mlp"][1]["w"]
    assert abs(float(jnp.std(w)) * math.sqrt(512) - 1.0) < 0.02
    assert abs(float(jnp.std(actor["mlp"][-1]["w"])) * math.sqrt(128) - 0.01) < 0.002
    assert all(float(jnp.abs(l["b"]).max()) == 0.0 for l in actor["mlp"])
    # near-zero initial commands
    assert float(jnp.abs(jax.jit(networks.policy_mean)(params, obs)).max()) < 0.1
    # actor and critic are independent networks
    assert not np.allclose(params["actor"]["ray_encoder"][0]["w"], params["critic"]["ray_encoder"][0]["w"])


def test_log_prob_entropy_and_sampling():
    mean = jnp.array([0.5, -1.0, 2.0])
    log_std = jnp.array([-0.5, 0.0, 0.3])
    a = jnp.array([0.0, 0.0, 0.0])
    std = np.exp(np.asarray(log_std))
    ref = np.sum(-0.5 * ((np.asarray(a) - np.asarray(mean)) / std) ** 2 - np.log(std * math.sqrt(2 * math.pi)))
    np.testing.assert_allclose(networks.log_prob(mean, log_std, a), ref, rtol=1e-6)
    np.testing.assert_allclose(networks.entropy(log_std), np.sum(0.5 + 0.5 * math.log(2 * math.pi) + np.asarray(log_std)), rtol=1e-6)

    key = jax.random.PRNGKey(4)
    obs = make_obs(key, (4000,))
    params = init(key, jax.tree.map(lambda x: x[0], obs), SMALL)

    @jax.jit
    def run(params, obs, key):
        act, lp = networks.sample_action(params, obs, key)
        mu = networks.policy_mean(params, obs)
        return act, lp, mu, networks.log_prob(mu, networks.policy_log_std(params), act)

    act, lp, mu, lp_ref = run(params, obs, jax.random.PRNGKey(5))
    np.testing.assert_allclose(lp, lp_ref, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(jnp.std(act - mu, axis=0), np.exp(-0.5), rtol=0.05)


def test_mlp_gradients_float64():
    with jax.enable_x64(True):
        key = jax.random.PRNGKey(6)
        obs = make_obs(key, (3,), dtype=np.float64)
        params = init(key, jax.tree.map(lambda x: x[0], obs), SMALL, dtype=jnp.float64)
        # a larger mean head so the actor's gradients are not all ~0.01-scaled
        params["actor"]["mlp"][-1]["w"] = params["actor"]["mlp"][-1]["w"] * 50.0

        @jax.jit
        def f(p):  # actor and critic in one scalar
            return jnp.sum(jnp.tanh(networks.policy_mean(p, obs))) + jnp.sum(networks.value(p, obs) ** 2)

        check_grads(f, (params,), order=1, modes=["rev"], atol=1e-5, rtol=1e-5)
        check_grads(jax.jit(lambda x: jnp.sum(networks.mlp(params["critic"]["mlp"], x))), (jnp.ones((2, 4 * 2 + 7 + 12 + 3)),),
                    order=2, modes=["rev", "fwd"], atol=1e-5, rtol=1e-5)
