"""PPO loss with the two action losses of SEA-Nav §3.4: Eq. 3 (velocity regularization)
and Eq. 4 (Lipschitz smoothness)."""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from seanav_jax.config import PPOConfig
from seanav_jax.envs.types import Observation
from seanav_jax.ppo import networks

ADV_EPS = 1e-8  # floor of the advantage std in the normalisation


class PPOBatch(NamedTuple):
    """A (mini)batch of rollout samples, leading dims (B,).

    obs, next_obs: Observation of s_t and the pre-reset s_{t+1}; action: (B, A) sampled command;
    log_prob: (B,) behaviour log-prob; value: (B,) V_old(s_t); advantage, ret: (B,) from GAE.
    """

    obs: Observation
    next_obs: Observation
    action: jax.Array
    log_prob: jax.Array
    value: jax.Array
    advantage: jax.Array
    ret: jax.Array
    teacher: jax.Array | None = None  # (B, A) the teacher's command at s_t (ppo.teacher_coef > 0), else None


def teacher_loss(mean: jax.Array, teacher: jax.Array) -> jax.Array:
    """Mean over the batch of the squared distance |mean - teacher|^2 between the policy's mean
    command and the teacher's, both (B, A) in the command's units -> scalar."""
    return jnp.mean(jnp.sum(jnp.square(mean - teacher), axis=-1))


def velocity_regularization(
    actions,
    a_min=(-0.5, -0.8, -1.2),
    a_max=(1.5, 0.8, 1.2),
    tau=(1.25, 0.6, 1.0),
    pairs=((0, 1), (0, 2), (1, 2)),
):
    """Eq. 3 per sample, actions (..., 3) in (m/s, m/s, rad/s) -> (...,).

    sum_j (a_j - clip(a_j, a_min_j, a_max_j))^2
      + sum_{(i,j) in pairs} ReLU(|a_i| - tau_i) ReLU(|a_j| - tau_j) |a_i a_j|.
    """
    actions = jnp.asarray(actions)
    lo = jnp.asarray(a_min, actions.dtype)
    hi = jnp.asarray(a_max, actions.dtype)
    th = jnp.asarray(tau, actions.dtype)
    excess = actions - jnp.clip(actions, lo, hi)
    range_penalty = jnp.sum(excess * excess, axis=-1)
    over = jax.nn.relu(jnp.abs(actions) - th)
    combo = jnp.zeros_like(range_penalty)
    for i, j in pairs:
        combo = combo + over[..., i] * over[..., j] * jnp.abs(actions[..., i] * actions[..., j])
    return range_penalty + combo


def interpolate_observation(obs: Observation, next_obs: Observation, u: jax.Array) -> Observation:
    """s + u (s' - s) leaf by leaf, with one u (batch shape) per sample shared by all leaves."""

    def lerp(s, s1):
        uu = u.reshape(u.shape + (1,) * (s.ndim - u.ndim)).astype(s.dtype)
        return s + uu * (s1 - s)

    return jax.tree.map(lerp, obs, next_obs)


def _smoothness(params, mean, val, obs, next_obs, key, lambda_pi, lambda_v, axis_name=None):
    """Eq. 4 given the policy mean (..., A) and value (...,) already computed at s.

    axis_name (inside shard_map): ``obs`` is this device's share (B,) of a minibatch of
    B x devices; u is this share's slice of the draw for the whole minibatch."""
    if axis_name is None:
        u = jax.random.uniform(key, obs.goal.shape[:-1], obs.goal.dtype, minval=-1.0, maxval=1.0)
    else:
        b = obs.goal.shape[0]
        u = jax.random.uniform(key, (b * lax.axis_size(axis_name),), obs.goal.dtype, minval=-1.0, maxval=1.0)
        u = lax.dynamic_slice_in_dim(u, lax.axis_index(axis_name) * b, b)
    s_bar = interpolate_observation(obs, next_obs, u)
    d_pi = jnp.mean(jnp.square(mean - networks.policy_mean(params, s_bar)))
    d_v = jnp.mean(jnp.square(val - networks.value(params, s_bar)))
    return lambda_pi * d_pi + lambda_v * d_v


def lipschitz_smoothness(params, obs: Observation, next_obs: Observation, key, lambda_pi=1.0, lambda_v=0.1):
    """Eq. 4: lambda_pi MSE(mu(s), mu(s_bar)) + lambda_v MSE(V(s), V(s_bar)), a scalar.

    s_bar = s + u (s' - s), u ~ U(-1, 1) drawn per sample (leading batch dims of ``obs``).
    MSE averages over the batch and (for the policy) over the action components.
    """
    mean = networks.policy_mean(params, obs)
    val = networks.value(params, obs)
    return _smoothness(params, mean, val, obs, next_obs, key, lambda_pi, lambda_v)


def clipped_surrogate(ratio, advantage, clip_eps: float, axis_name: str | None = None):
    """PPO's policy loss -mean(min(r A, clip(r, 1 -+ eps) A)) for ratios and advantages (B,),
    with the advantages normalised over the minibatch (over the whole one across ``axis_name``
    inside ``jax.shard_map``, see ``ppo_loss``)."""
    adv = advantage
    if axis_name is None:
        adv = (adv - jnp.mean(adv)) / (jnp.std(adv) + ADV_EPS)
    else:  # jnp.std's two passes over the whole minibatch
        adv_mean = lax.pmean(jnp.mean(adv), axis_name)
        adv_std = jnp.sqrt(lax.pmean(jnp.mean(jnp.square(adv - adv_mean)), axis_name))
        adv = (adv - adv_mean) / (adv_std + ADV_EPS)
    return -jnp.mean(jnp.minimum(ratio * adv, jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * adv))


def clipped_value_loss(val, old_value, ret, clip_eps: float, clip_value: bool):
    """Mean squared error of V(s) (B,) to the returns, clipped around V_old by clip_eps when
    ``clip_value`` (rsl_rl's default: the larger of the two errors)."""
    v_err = jnp.square(val - ret)
    if clip_value:
        v_clipped = old_value + jnp.clip(val - old_value, -clip_eps, clip_eps)
        v_err = jnp.maximum(v_err, jnp.square(v_clipped - ret))
    return jnp.mean(v_err)


def ppo_loss(params, batch: PPOBatch, key, ppo_cfg: PPOConfig, axis_name: str | None = None):
    """Total loss and its pieces for one minibatch.

    total = policy + value_coef * value - entropy_coef * entropy
            + reg_coef * l_reg + smth_coef * l_smth
    policy: clipped surrogate on advantages normalised over the minibatch;
    value: MSE to the GAE returns, clipped around V_old by clip_eps when ``ppo_cfg.clip_value``
    (rsl_rl's default);
    l_reg: mean Eq. 3 of the policy mean; l_smth: Eq. 4.
    A zero reg_coef / smth_coef drops the term from the total (it is still computed without
    gradient and reported, so ablations log how large it grows, unless
    ``action_loss.compute_disabled`` is False: then it is not computed and reported as 0).
    approx_kl: mean((r - 1) - log r), Schulman's k3 estimator; clip_frac: share of |r - 1| > clip_eps.
    With ``ppo_cfg.teacher_coef`` > 0 the total adds teacher_coef x ``teacher_loss`` of the mean
    and ``batch.teacher``.
    Returns (total, pieces) with pieces = policy, value, entropy, l_reg, l_smth, approx_kl,
    clip_frac, total (all scalars), and teacher when the teacher term is on.
    axis_name: inside ``jax.shard_map`` over that mesh axis, ``batch`` is this device's equal
    share of the minibatch. The advantages are normalised with the whole minibatch's mean and
    std (lax.pmean), Eq. 4's u is this share's slice of the whole draw, and the loss and pieces
    are means over the share: their pmean over the axis, and that of the gradient, are the
    whole minibatch's (the caller takes it).
    """
    al = ppo_cfg.action_loss
    eps = ppo_cfg.clip_eps
    mean = networks.policy_mean(params, batch.obs)
    log_std = networks.policy_log_std(params)
    logp = networks.log_prob(mean, log_std, batch.action)
    log_ratio = logp - batch.log_prob
    ratio = jnp.exp(log_ratio)

    policy = clipped_surrogate(ratio, batch.advantage, eps, axis_name)
    val = networks.value(params, batch.obs)
    value_loss = clipped_value_loss(val, batch.value, batch.ret, eps, ppo_cfg.clip_value)

    ent = networks.entropy(log_std)

    zero = jnp.zeros((), jnp.float32)
    l_reg = (jnp.mean(velocity_regularization(mean, al.a_min, al.a_max, al.tau, al.pairs))
             if al.reg_coef or al.compute_disabled else zero)
    l_smth = (_smoothness(params, mean, val, batch.obs, batch.next_obs, key, al.lambda_pi, al.lambda_v, axis_name)
              if al.smth_coef or al.compute_disabled else zero)

    total = policy + ppo_cfg.value_coef * value_loss - ppo_cfg.entropy_coef * ent
    if al.reg_coef:
        total = total + al.reg_coef * l_reg
    else:
        l_reg = jax.lax.stop_gradient(l_reg)
    if al.smth_coef:
        total = total + al.smth_coef * l_smth
    else:
        l_smth = jax.lax.stop_gradient(l_smth)

    if ppo_cfg.teacher_coef:
        l_teacher = teacher_loss(mean, batch.teacher)
        total = total + ppo_cfg.teacher_coef * l_teacher

    pieces = {
        "policy": policy,
        "value": value_loss,
        "entropy": ent,
        "l_reg": l_reg,
        "l_smth": l_smth,
        "approx_kl": jax.lax.stop_gradient(jnp.mean((ratio - 1.0) - log_ratio)),
        "clip_frac": jnp.mean((jnp.abs(ratio - 1.0) > eps).astype(jnp.float32)),
        "total": total,
    }
    if ppo_cfg.teacher_coef:
        pieces["teacher"] = l_teacher
    return total, pieces
