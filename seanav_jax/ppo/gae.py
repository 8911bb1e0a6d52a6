"""Generalised advantage estimation that keeps termination and truncation apart."""
from __future__ import annotations

import jax.numpy as jnp
from jax import lax


def gae(rewards, values, next_values, terminated, truncated, gamma: float, lam: float):
    """Advantages and returns, time-major (T, N).

    rewards: (T, N) reward of step t; values: (T, N) V(s_t); next_values: (T, N) V(s'_t) of the
    pre-reset next observation; terminated / truncated: (T, N) bool (or 0/1).
      delta_t = r_t + gamma (1 - terminated_t) V(s'_t) - V(s_t)
      A_t     = delta_t + gamma lam (1 - (terminated_t or truncated_t)) A_{t+1}
    A truncated step bootstraps from V(s'_t) but cuts the trace. Returns (A, A + V), each (T, N).
    """
    dtype = values.dtype
    not_term = 1.0 - jnp.asarray(terminated, bool).astype(dtype)
    not_done = 1.0 - jnp.logical_or(jnp.asarray(terminated, bool), jnp.asarray(truncated, bool)).astype(dtype)
    deltas = rewards + gamma * not_term * next_values - values

    def backward(adv_next, x):
        delta, keep = x
        adv = delta + gamma * lam * keep * adv_next
        return adv, adv

    _, advantages = lax.scan(backward, jnp.zeros_like(values[0]), (deltas, not_done), reverse=True)
    return advantages, advantages + values
