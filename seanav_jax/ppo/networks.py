"""Actor and critic of Fig. 2 as plain functions over nested dicts of arrays.

Each network has its own two history encoders:
  external encoder: flattened ray history (H_rho * R) -> z_rho (latent, 16)
  internal encoder: flattened proprio history (H_i * 12) -> z_i (latent, 16)
and an MLP (``hidden`` = [512, 256, 128], ELU) on
  concat(z_rho, z_i, newest ray frame (R), newest proprio frame (12), goal features (3)),
  plus the progress memory's features (2) where the observation has one (``obs.memory``),
  then the visit memory's (K + 1) where it has one (``obs.visits``),
  and in the critic alone the path distance's (3) where it has one (``obs.critic``).
The actor MLP outputs the mean of the 3 velocity commands (cx m/s, cy m/s, cyaw rad/s);
its log-std is a state-independent vector. The critic MLP outputs a scalar value.

Initialisation: LeCun normal, W ~ N(0, gain^2 / fan_in), with gain 1 for every layer except
the actor's mean head (0.01, near-zero initial commands); zero biases. (Not orthogonal: a
vmapped QR deadlocks jaxlib's CPU LAPACK kernels on 2-core machines, and LeCun-normal needs
one random draw and no LAPACK, which also keeps compile times short.)

Params layout::

    {"actor":  {"ray_encoder": [layer...], "proprio_encoder": [...], "mlp": [...], "log_std": (A,)},
     "critic": {"ray_encoder": [...], "proprio_encoder": [...], "mlp": [...]}}

with ``layer = {"w": (n_in, n_out), "b": (n_out,)}``. Every function takes an
``Observation`` with any leading batch dims (...) and broadcasts over them.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from seanav_jax.config import NetworkConfig
from seanav_jax.envs.types import Observation

HIDDEN_GAIN = 1.0  # LeCun-normal gain of ELU hidden layers
LATENT_GAIN = 1.0  # encoder output layer
VALUE_GAIN = 1.0  # critic output layer
MEAN_GAIN = 0.01  # actor output layer: near-zero initial commands
GOAL_EPS = 1e-6  # m, floor of |goal| in the direction features


# ----------------------------------------------------------------------------- MLP


def _n_weights(sizes) -> int:
    return sum(a * b for a, b in zip(sizes[:-1], sizes[1:]))


def _mlp_from_normal(flat: jax.Array, sizes, out_gain: float, dtype) -> list[dict]:
    """Layers for widths ``sizes`` from standard-normal numbers ``flat`` (_n_weights(sizes),)."""
    layers, start = [], 0
    shapes = list(zip(sizes[:-1], sizes[1:]))
    for i, (n_in, n_out) in enumerate(shapes):
        gain = out_gain if i == len(shapes) - 1 else HIDDEN_GAIN
        g = flat[start:start + n_in * n_out].reshape(n_in, n_out)
        start += n_in * n_out
        w = g * (gain / math.sqrt(n_in))
        layers.append({"w": w.astype(dtype), "b": jnp.zeros((n_out,), dtype)})
    return layers


def init_mlp(key: jax.Array, sizes, out_gain: float, dtype=jnp.float32) -> list[dict]:
    """Layers for widths ``sizes`` = (n_in, h1, ..., n_out): LeCun-normal W (gain 1 hidden,
    ``out_gain`` last), zero b."""
    return _mlp_from_normal(jax.random.normal(key, (_n_weights(sizes),)), sizes, out_gain, dtype)


def mlp(layers: list[dict], x: jax.Array) -> jax.Array:
    """ELU after every layer but the last (linear). x: (..., n_in) -> (..., n_out)."""
    for layer in layers[:-1]:
        x = jax.nn.elu(x @ layer["w"] + layer["b"])
    last = layers[-1]
    return x @ last["w"] + last["b"]


# ----------------------------------------------------------------------------- features


def goal_features(goal: jax.Array) -> jax.Array:
    """(..., 2) m -> (..., 3) = (goal / max(|goal|, 1e-6), log1p(|goal|))."""
    dist = jnp.sqrt(jnp.maximum(jnp.sum(goal * goal, axis=-1, keepdims=True), GOAL_EPS**2))
    return jnp.concatenate([goal / dist, jnp.log1p(dist)], axis=-1)


def memory_features(memory: jax.Array) -> jax.Array:
    """(..., 2) = (m behind the best goal distance, s since) -> (..., 2) = (log1p(m), s / 10)."""
    return jnp.concatenate([jnp.log1p(memory[..., :1]), memory[..., 1:] / 10.0], axis=-1)


def visit_features(visits: jax.Array) -> jax.Array:
    """(..., K + 1) crumb counts -> (..., K + 1) log1p(max(counts, 0)).

    The floor matters only to Eq. 4's states s + u (s' - s), u in (-1, 1), which extrapolate
    past s: from 0 crumbs to 3 they reach -3, and log1p(-3) is NaN."""
    return jnp.log1p(jnp.maximum(visits, 0.0))


def critic_features(critic: jax.Array) -> jax.Array:
    """(..., 3) = (path m, straight m, known) -> (..., 3) = (log1p(path), log(path / max(straight,
    0.1)) in [0, 3], known). Floors at 0 for Eq. 4's extrapolated states, as in visit_features."""
    path = jnp.maximum(critic[..., :1], 0.0)
    straight = jnp.maximum(critic[..., 1:2], 0.1)
    detour = jnp.clip(jnp.log(jnp.maximum(path, straight) / straight), 0.0, 3.0)
    return jnp.concatenate([jnp.log1p(path), detour, critic[..., 2:3]], axis=-1)


def _flat_history(x: jax.Array) -> jax.Array:
    """(..., H, D) -> (..., H * D), newest frame last."""
    return x.reshape(x.shape[:-2] + (x.shape[-2] * x.shape[-1],))


def encode(net: dict, obs: Observation, critic: bool = False) -> jax.Array:
    """Encoders + newest frames + goal features (+ memory features) (+ visit features)
    (+ with ``critic`` the path features): (..., 2 * latent + R + 12 + 3 [+ 2] [+ K + 1] [+ 3])."""
    z_rho = mlp(net["ray_encoder"], _flat_history(obs.rays))
    z_i = mlp(net["proprio_encoder"], _flat_history(obs.proprio))
    parts = [z_rho, z_i, obs.rays[..., -1, :], obs.proprio[..., -1, :], goal_features(obs.goal)]
    if obs.memory is not None:
        parts.append(memory_features(obs.memory))
    if obs.visits is not None:
        parts.append(visit_features(obs.visits))
    if critic and obs.critic is not None:
        parts.append(critic_features(obs.critic))
    return jnp.concatenate(parts, axis=-1)


def _net_sizes(obs_example: Observation, net_cfg: NetworkConfig, n_out: int, critic: bool = False) -> dict:
    """Layer widths of one network's three MLPs for a single, unbatched observation example
    (``critic``: the critic's, which also reads ``obs.critic``)."""
    h_rho, r = obs_example.rays.shape[-2:]
    h_i, p = obs_example.proprio.shape[-2:]
    g = obs_example.goal.shape[-1]
    enc = tuple(net_cfg.encoder_hidden)
    n_feat = 2 * net_cfg.latent + r + p + (g + 1) + sum(
        x.shape[-1] for x in (obs_example.memory, obs_example.visits, obs_example.critic if critic else None)
        if x is not None)
    return {
        "ray_encoder": (h_rho * r, *enc, net_cfg.latent),
        "proprio_encoder": (h_i * p, *enc, net_cfg.latent),
        "mlp": (n_feat, *tuple(net_cfg.hidden), n_out),
    }


# ----------------------------------------------------------------------------- public API


def init_policy(
    key: jax.Array, obs_example: Observation, net_cfg: NetworkConfig, action_size: int = 3, dtype=jnp.float32
) -> dict:
    """Actor and critic params for observations shaped like ``obs_example`` (batch dims ignored)."""
    # One normal draw for every weight (one random kernel in the compiled program), then slices.
    plan = []
    for net, n_out, out_gain in (("actor", action_size, MEAN_GAIN), ("critic", 1, VALUE_GAIN)):
        for part, sizes in _net_sizes(obs_example, net_cfg, n_out, critic=net == "critic").items():
            plan.append((net, part, sizes, out_gain if part == "mlp" else LATENT_GAIN))
    flat = jax.random.normal(key, (sum(_n_weights(sizes) for *_, sizes, _ in plan),))
    nets: dict = {"actor": {}, "critic": {}}
    start = 0
    for net, part, sizes, gain in plan:
        n = _n_weights(sizes)
        nets[net][part] = _mlp_from_normal(flat[start:start + n], sizes, gain, dtype)
        start += n
    actor, critic = nets["actor"], nets["critic"]
    actor["log_std"] = jnp.full((action_size,), net_cfg.init_log_std, dtype)
    return {"actor": actor, "critic": critic}


def policy_mean(params: dict, obs: Observation) -> jax.Array:
    """Mean command (..., A): (cx m/s, cy m/s, cyaw rad/s), unbounded."""
    actor = params["actor"]
    return mlp(actor["mlp"], encode(actor, obs))


def policy_log_std(params: dict) -> jax.Array:
    """State-independent log standard deviation (A,) of the Gaussian policy."""
    return params["actor"]["log_std"]


def value(params: dict, obs: Observation) -> jax.Array:
    """Critic value (...,) in (scaled) reward units."""
    critic = params["critic"]
    return mlp(critic["mlp"], encode(critic, obs, critic=True))[..., 0]


def log_prob(mean: jax.Array, log_std: jax.Array, action: jax.Array) -> jax.Array:
    """Log-density (...,) of a diagonal Gaussian at ``action`` (..., A), summed over A."""
    z = (action - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z * z - log_std - 0.5 * math.log(2.0 * math.pi), axis=-1)


def entropy(log_std: jax.Array) -> jax.Array:
    """Differential entropy (nats) of a diagonal Gaussian, summed over the last axis."""
    return jnp.sum(log_std + 0.5 * math.log(2.0 * math.pi * math.e), axis=-1)


def action_from_noise(params: dict, obs: Observation, noise: jax.Array) -> tuple[jax.Array, jax.Array]:
    """a = mean(obs) + exp(log_std) * noise for standard-normal noise (..., A): (action, log_prob (...,))."""
    mean = policy_mean(params, obs)
    log_std = policy_log_std(params)
    action = mean + jnp.exp(log_std) * noise
    logp = jnp.sum(-0.5 * noise * noise - log_std - 0.5 * math.log(2.0 * math.pi), axis=-1)
    return action, logp


def sample_action(params: dict, obs: Observation, key: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Draw a ~ N(mean(obs), exp(log_std)^2): returns (action (..., A), log_prob (...,))."""
    batch = obs.goal.shape[:-1]
    noise = jax.random.normal(key, batch + policy_log_std(params).shape, obs.goal.dtype)
    return action_from_noise(params, obs, noise)


def param_count(params) -> int:
    """Total number of scalars in a params pytree."""
    return int(sum(x.size for x in jax.tree.leaves(params)))
