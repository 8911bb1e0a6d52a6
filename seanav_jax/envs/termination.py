"""Episode ends (§3.5): goal-dwell, immediate reset, fixed timeout; timeouts truncate.

All functions are per environment and jittable; ``strategy`` is a static Python string.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from seanav_jax.config import TERMINATIONS


def dwell_steps_after(dwell_steps: jax.Array, inside: jax.Array) -> jax.Array:
    """Consecutive control steps spent within d_sigma of the goal; leaving resets it."""
    return jnp.where(inside, dwell_steps + 1, 0)


def goal_dwell_done(dwell_steps: jax.Array, dwell_needed: int) -> jax.Array:
    """True once the robot has stayed within d_sigma for ``dwell_needed`` steps (T_stay / dt)."""
    return dwell_steps >= dwell_needed


def goal_terminated(strategy: str, inside: jax.Array, dwell_steps: jax.Array, dwell_needed: int) -> jax.Array:
    """Task termination (not bootstrapped) for a termination strategy.

    goal_dwell: after T_stay inside the goal neighbourhood; immediate: on first entry;
    fixed_timeout: never (only the time limit ends the episode).
    """
    if strategy == "goal_dwell":
        return goal_dwell_done(dwell_steps, dwell_needed)
    if strategy == "immediate":
        return jnp.asarray(inside)
    if strategy == "fixed_timeout":
        return jnp.zeros_like(jnp.asarray(inside))
    raise ValueError(f"termination={strategy!r}; valid: {', '.join(TERMINATIONS)}")


def time_truncated(step: jax.Array, episode_steps: int) -> jax.Array:
    """True when the episode has run its ``episode_steps`` control steps (a truncation)."""
    return step >= episode_steps
