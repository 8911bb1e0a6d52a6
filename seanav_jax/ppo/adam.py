"""Hand-written Adam (Kingma & Ba 2015, eps outside the square root as in optax),
global-norm gradient clipping, a linear learning-rate schedule and a KL-adaptive one.
Pytrees in, pytrees out."""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp


class AdamState(NamedTuple):
    """count: () int32, steps taken; mu, nu: first/second moment pytrees shaped like params."""

    count: jax.Array
    mu: Any
    nu: Any


def adam_init(params) -> AdamState:
    """Zero moments, count 0."""
    zeros = jax.tree.map(jnp.zeros_like, params)
    return AdamState(count=jnp.zeros((), jnp.int32), mu=zeros, nu=jax.tree.map(jnp.zeros_like, params))


def adam_update(grads, state: AdamState, params, lr, b1: float = 0.9, b2: float = 0.999, eps: float = 1e-8):
    """One Adam step: returns (new_params, new_state).

    m_t = b1 m + (1 - b1) g;  v_t = b2 v + (1 - b2) g^2;
    p <- p - lr * (m_t / (1 - b1^t)) / (sqrt(v_t / (1 - b2^t)) + eps).
    """
    count = state.count + 1
    t = count.astype(jnp.float32)
    mu = jax.tree.map(lambda m, g: b1 * m + (1.0 - b1) * g, state.mu, grads)
    nu = jax.tree.map(lambda v, g: b2 * v + (1.0 - b2) * g * g, state.nu, grads)
    c1 = 1.0 - b1**t
    c2 = 1.0 - b2**t

    def step(p, m, v):
        upd = (m / c1) / (jnp.sqrt(v / c2) + eps)
        return (p - lr * upd).astype(p.dtype)

    new_params = jax.tree.map(step, params, mu, nu)
    return new_params, AdamState(count=count, mu=mu, nu=nu)


def global_norm(tree) -> jax.Array:
    """sqrt of the sum of squares of every leaf."""
    return jnp.sqrt(sum(jnp.sum(jnp.square(x)) for x in jax.tree.leaves(tree)))


def clip_by_global_norm(grads, max_norm: float):
    """Scale grads so their global norm is at most ``max_norm``: returns (grads, norm before clipping)."""
    norm = global_norm(grads)
    scale = jnp.where(norm > max_norm, max_norm / jnp.maximum(norm, 1e-30), 1.0)
    return jax.tree.map(lambda g: (g * scale).astype(g.dtype), grads), norm


def linear_schedule(step, total, lr: float, final_frac: float):
    """lr * (1 - (1 - final_frac) * min(step / total, 1)): lr at step 0, lr * final_frac at step >= total."""
    frac = jnp.minimum(jnp.asarray(step, jnp.float32) / jnp.maximum(total, 1), 1.0)
    return lr * (1.0 - (1.0 - final_frac) * frac)


def kl_adaptive_lr(lr, kl, desired_kl: float, lr_min: float, lr_max: float, factor: float = 1.5):
    """The learning rate after a step whose policy moved by ``kl`` (rsl_rl's adaptive rule).

    lr / factor if kl > 2 desired_kl; lr * factor if 0 < kl < desired_kl / 2; else lr;
    the result clipped to [lr_min, lr_max]. kl == 0 (the first minibatch of an update,
    where the policy has not moved yet) leaves lr unchanged.
    """
    lr = jnp.asarray(lr, jnp.float32)
    lr = jnp.where(kl > 2.0 * desired_kl, lr / factor, jnp.where((kl > 0.0) & (kl < 0.5 * desired_kl), lr * factor, lr))
    return jnp.clip(lr, lr_min, lr_max)
