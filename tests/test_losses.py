"""Eq. 3 and Eq. 4 against hand values and an independent numpy re-implementation; PPO loss pieces."""
import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import ActionLossConfig, NetworkConfig, PPOConfig
from seanav_jax.envs.types import Observation
from seanav_jax.ppo import networks
from seanav_jax.ppo.losses import (PPOBatch, interpolate_observation, lipschitz_smoothness, ppo_loss,
                                   velocity_regularization)

SMALL = NetworkConfig(hidden=(16, 8), encoder_hidden=(8,), latent=4)


def jit_loss(cfg, clip_value=True):
    """ppo_loss compiled for one config (tests compile once instead of dispatching op by op)."""
    cfg = dataclasses.replace(cfg, clip_value=clip_value)
    return jax.jit(lambda p, b, k: ppo_loss(p, b, k, cfg))


# ----------------------------------------------------------------------------- Eq. 3


@pytest.mark.parametrize("a, expected", [
    ((1.0, 0.5, 0.5), 0.0),  # inside the safe range, no pair above both thresholds
    ((-0.4, -0.5, 0.9), 0.0),  # inside the range, every |a_j| below tau_j
    ((-0.4, -0.7, 1.1), 0.1 * 0.1 * 0.7 * 1.1),  # inside the range, risky (y, yaw) pair
    ((2.0, 0.0, 0.0), 0.25),  # cx above 1.5: (2 - 1.5)^2; only one axis above tau
    ((-1.0, 0.0, 0.0), 0.25),  # cx below -0.5: (-1 + 0.5)^2
    ((1.4, 0.7, 0.0), 0.15 * 0.1 * 1.4 * 0.7),  # risky (x, y) pair inside the range
    ((2.0, -1.0, 1.5), 0.25 + 0.04 + 0.09 + 0.75 * 0.4 * 2.0 + 0.75 * 0.5 * 3.0 + 0.4 * 0.5 * 1.5),
])
def test_velocity_regularization_hand_values(a, expected):
    np.testing.assert_allclose(velocity_regularization(jnp.array(a)), expected, rtol=1e-5, atol=1e-7)


def test_velocity_regularization_batch_and_no_pairs():
    a = jnp.array([[[2.0, -1.0, 1.5]], [[1.4, 0.7, 0.0]]])  # (2, 1, 3)
    out = velocity_regularization(a)
    assert out.shape == (2, 1)
    np.testing.assert_allclose(velocity_regularization(a, pairs=())[:, 0], [0.38, 0.0], rtol=1e-5, atol=1e-7)
    cfg = ActionLossConfig()
    np.testing.assert_allclose(out, velocity_regularization(a, cfg.a_min, cfg.a_max, cfg.tau, cfg.pairs))


# ----------------------------------------------------------------------------- Eq. 4


def _obs(key, batch):
    """Random observation from numpy (jax.random outside jit would compile a kernel per shape)."""
    rng = np.random.default_rng(int(np.asarray(key).ravel()[-1]))
    return Observation(*(jnp.asarray(rng.normal(size=batch + s), jnp.float32) for s in ((2, 5), (3, 12), (2,))))


def _np_mlp(layers, x):
    for i, l in enumerate(layers):
        x = x @ np.asarray(l["w"], np.float64) + np.asarray(l["b"], np.float64)
        if i < len(layers) - 1:
            x = np.where(x > 0, x, np.expm1(np.minimum(x, 0)))  # ELU
    return x


def _np_net(net, rays, proprio, goal):
    """Independent numpy forward of one network (Fig. 2), float64."""
    b = rays.shape[0]
    z_r = _np_mlp(net["ray_encoder"], rays.reshape(b, -1))
    z_i = _np_mlp(net["proprio_encoder"], proprio.reshape(b, -1))
    d = np.maximum(np.linalg.norm(goal, axis=-1, keepdims=True), 1e-6)
    feat = np.concatenate([z_r, z_i, rays[:, -1], proprio[:, -1], goal / d, np.log1p(d)], -1)
    return _np_mlp(net["mlp"], feat)


def test_interpolation_uses_one_u_per_sample():
    obs = _obs(jax.random.PRNGKey(0), (6,))
    nxt = jax.tree.map(lambda x: x + 1.0, obs)
    u = jnp.linspace(-0.9, 0.8, 6)
    bar = interpolate_observation(obs, nxt, u)
    assert len(jax.tree.leaves(bar)) == 3  # rays, proprio, goal (memory is None)
    for leaf_bar, leaf in zip(jax.tree.leaves(bar), jax.tree.leaves(obs)):
        diff = np.asarray(leaf_bar - leaf).reshape(6, -1)
        np.testing.assert_allclose(diff, np.repeat(np.asarray(u)[:, None], diff.shape[1], 1), rtol=1e-5, atol=1e-6)


def test_lipschitz_smoothness_against_numpy():
    key = jax.random.PRNGKey(2)
    obs = _obs(key, (8,))
    nxt = _obs(jax.random.PRNGKey(3), (8,))
    params = _params(key, head_scale=100.0)  # non-trivial means
    k = jax.random.PRNGKey(4)
    smooth = jax.jit(lipschitz_smoothness, static_argnames=("lambda_pi", "lambda_v"))
    got = smooth(params, obs, nxt, k, lambda_pi=1.0, lambda_v=0.1)

    u = np.asarray(jax.random.uniform(k, (8,), minval=-1.0, maxval=1.0), np.float64)
    o = [np.asarray(x, np.float64) for x in jax.tree.leaves(obs)]
    n = [np.asarray(x, np.float64) for x in jax.tree.leaves(nxt)]
    bar = [x + u.reshape((8,) + (1,) * (x.ndim - 1)) * (y - x) for x, y in zip(o, n)]
    mu, mu_bar = _np_net(params["actor"], *o), _np_net(params["actor"], *bar)
    v, v_bar = _np_net(params["critic"], *o)[:, 0], _np_net(params["critic"], *bar)[:, 0]
    expected = 1.0 * np.mean((mu - mu_bar) ** 2) + 0.1 * np.mean((v - v_bar) ** 2)
    assert expected > 1e-4
    np.testing.assert_allclose(got, expected, rtol=1e-4)
    # s' = s gives s_bar = s: zero loss
    assert float(smooth(params, obs, obs, k)) == 0.0


# ----------------------------------------------------------------------------- PPO loss


def _batch_jit(key, params):
    b = 64
    obs = _obs(key, (b,))
    nxt = _obs(np.asarray(key) + 1000, (b,))
    act, lp, val = _act_value(params, obs, key)
    rng = np.random.default_rng(int(np.asarray(key).ravel()[-1]) + 7)
    adv = jnp.asarray(rng.normal(size=(b,)), jnp.float32)
    ret = val + jnp.asarray(rng.normal(size=(b,)), jnp.float32)
    return PPOBatch(obs=obs, next_obs=nxt, action=act, log_prob=lp, value=val, advantage=adv, ret=ret)


@jax.jit
def _act_value(params, obs, key):
    return (*networks.sample_action(params, obs, key), networks.value(params, obs))


def _batch(key, params, ratio=1.0):
    """64 samples whose behaviour log-prob makes the current/behaviour ratio equal ``ratio``."""
    batch = _batch_jit(key, params)
    return batch._replace(log_prob=batch.log_prob - math.log(ratio))


def _params(key, head_scale=1.0):
    one = jax.tree.map(lambda x: x[0], _obs(key, (1,)))
    params = jax.jit(lambda k, o: networks.init_policy(k, o, SMALL))(key, one)
    params["actor"]["mlp"][-1]["w"] = params["actor"]["mlp"][-1]["w"] * head_scale
    return params


def test_ppo_loss_clipped_surrogate_by_hand():
    key = jax.random.PRNGKey(5)
    params = _params(key)
    cfg = PPOConfig(network=SMALL)
    batch = _batch(key, params, ratio=1.5)  # behaviour prob 1/1.5 of the current: r = 1.5 everywhere
    loss = jit_loss(cfg)
    _, pieces = loss(params, batch, key)
    adv = np.asarray(batch.advantage, np.float64)
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    expected = -np.mean(np.minimum(1.5 * adv, 1.2 * adv))
    np.testing.assert_allclose(pieces["policy"], expected, rtol=1e-5)
    np.testing.assert_allclose(pieces["clip_frac"], 1.0)
    np.testing.assert_allclose(pieces["approx_kl"], 0.5 - math.log(1.5), rtol=1e-5)
    # on-policy: ratio 1, no clipping, zero KL, zero-mean normalised advantages
    _, pieces = loss(params, _batch(key, params), key)
    assert abs(float(pieces["policy"])) < 1e-6 and float(pieces["clip_frac"]) == 0.0
    assert abs(float(pieces["approx_kl"])) < 1e-6


def test_value_loss_clipping_by_hand():
    key = jax.random.PRNGKey(6)
    params = _params(key)
    batch = _batch(key, params)
    v = batch.value
    batch = batch._replace(value=v - 1.0, ret=v + 0.5)  # V moved +1 from V_old; clip to +0.2
    cfg = PPOConfig(network=SMALL)
    _, clipped = jit_loss(cfg)(params, batch, key)
    _, plain = jit_loss(cfg, clip_value=False)(params, batch, key)
    np.testing.assert_allclose(plain["value"], 0.25, rtol=1e-5)  # (V - R)^2 = 0.5^2
    np.testing.assert_allclose(clipped["value"], 1.3**2, rtol=1e-5)  # max(0.25, (V_old + 0.2 - R)^2)


def test_action_losses_enter_total_and_ablate_to_zero():
    key = jax.random.PRNGKey(7)
    params = _params(key, head_scale=300.0)  # large commands: Eq. 3 active
    batch = _batch(key, params)
    base = PPOConfig(network=SMALL, action_loss=ActionLossConfig(reg_coef=2.0, smth_coef=3.0))
    total, p = jit_loss(base)(params, batch, key)
    assert float(p["l_reg"]) > 0.1 and float(p["l_smth"]) > 0.0
    ppo_only = p["policy"] + base.value_coef * p["value"] - base.entropy_coef * p["entropy"]
    np.testing.assert_allclose(total, ppo_only + 2.0 * p["l_reg"] + 3.0 * p["l_smth"], rtol=1e-5)

    off = dataclasses.replace(base, action_loss=ActionLossConfig(reg_coef=0.0, smth_coef=0.0))
    total_off, p_off = jit_loss(off)(params, batch, key)
    np.testing.assert_allclose(total_off, ppo_only, rtol=1e-6)
    np.testing.assert_allclose(p_off["l_reg"], p["l_reg"], rtol=1e-6)  # still reported

    def ppo_part(prm):
        _, q = ppo_loss(prm, batch, key, off)
        return q["policy"] + off.value_coef * q["value"] - off.entropy_coef * q["entropy"]

    g_off = jax.jit(jax.grad(lambda prm: ppo_loss(prm, batch, key, off)[0]))(params)
    g_ref = jax.jit(jax.grad(ppo_part))(params)
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-7), g_off, g_ref)
    g_on = jax.jit(jax.grad(lambda prm: ppo_loss(prm, batch, key, base)[0]))(params)
    assert not np.allclose(g_on["actor"]["mlp"][-1]["w"], g_off["actor"]["mlp"][-1]["w"])

    # compute_disabled=False: the zero-weight terms are not computed (reported 0); total and
    # gradient are the same
    skip = dataclasses.replace(off, action_loss=dataclasses.replace(off.action_loss, compute_disabled=False))
    total_skip, p_skip = jit_loss(skip)(params, batch, key)
    assert float(p_skip["l_reg"]) == 0.0 and float(p_skip["l_smth"]) == 0.0
    np.testing.assert_allclose(total_skip, total_off, rtol=1e-6)
    g_skip = jax.jit(jax.grad(lambda prm: ppo_loss(prm, batch, key, skip)[0]))(params)
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-7), g_skip, g_off)


def test_teacher_term_by_hand_enters_total_and_pulls_the_mean():
    key = jax.random.PRNGKey(8)
    params = _params(key)
    batch = _batch(key, params)
    # a teacher that commands one velocity everywhere: reachable by the network's output bias
    teacher = jnp.broadcast_to(jnp.array([1.0, -0.5, 0.3], jnp.float32), batch.action.shape)
    batch = batch._replace(teacher=teacher)
    off = PPOConfig(network=SMALL)
    on = dataclasses.replace(off, teacher_coef=0.5)
    total_off, p_off = jit_loss(off)(params, batch, key)
    total_on, p_on = jit_loss(on)(params, batch, key)
    assert "teacher" not in p_off  # off: not computed, not logged
    mean = np.asarray(networks.policy_mean(params, batch.obs), np.float64)
    expected = np.mean(np.sum((mean - np.asarray(teacher, np.float64)) ** 2, axis=-1))
    np.testing.assert_allclose(p_on["teacher"], expected, rtol=1e-5)
    np.testing.assert_allclose(total_on, total_off + 0.5 * expected, rtol=1e-5)
    # descending the total with a strong teacher term moves the mean towards the teacher
    strong = dataclasses.replace(off, teacher_coef=10.0)
    grad = jax.jit(jax.grad(lambda prm: ppo_loss(prm, batch, key, strong)[0]))
    stepped = params
    for _ in range(20):
        stepped = jax.tree.map(lambda p, g: p - 1e-3 * g, stepped, grad(stepped))
    assert float(jit_loss(strong)(stepped, batch, key)[1]["teacher"]) < 0.5 * expected


def test_teacher_settings_are_checked():
    with pytest.raises(ValueError, match="teacher_coef"):
        PPOConfig(teacher_coef=-1.0)
    with pytest.raises(ValueError, match="teacher_speed"):
        PPOConfig(teacher_speed=0.0)
