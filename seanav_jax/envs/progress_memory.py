"""Progress memory (beyond the paper): how long the robot has gone without getting closer.

A reactive policy with half a second of ray history cannot tell a detour it has just begun
from one it has circled in for ten seconds. Bug-style planners escape such local minima by
remembering the distance to the goal at which they last made progress; this module keeps
that memory for the policy (``sensor.progress_memory``):

  progress (2,) = (best m, since s): the goal distance at the last step that beat the
      previous best by more than ``eps``, and the time since that step;
  memory (2,) = (excess m, since s): how far the robot now is behind that best (>= 0),
      and the time since, capped at SINCE_CAP. This is what the policy observes.

Both need only the goal vector the policy already observes, so a robot can compute them.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

SINCE_CAP = 30.0  # s: longer than any evaluation trial (20 s), so the cap is never the signal
MEMORY_SIZE = 2  # values per memory observation


def initial_progress(goal_dist: jax.Array) -> jax.Array:
    """(2,) = (goal_dist m, 0 s) at the start of an episode."""
    return jnp.stack([jnp.asarray(goal_dist, jnp.float32), jnp.float32(0.0)])


def update_progress(progress: jax.Array, goal_dist: jax.Array, dt: float, eps: float) -> jax.Array:
    """progress (2,) after a step of dt s that ends goal_dist m from the goal: the best
    distance moves (and the clock restarts) only when goal_dist < best - eps m."""
    best, since = progress[0], progress[1]
    improved = goal_dist < best - eps
    return jnp.stack([jnp.where(improved, goal_dist, best),
                      jnp.where(improved, 0.0, jnp.minimum(since + dt, SINCE_CAP))]).astype(jnp.float32)


def memory_observation(progress: jax.Array, goal_dist: jax.Array) -> jax.Array:
    """(2,) = (max(goal_dist - best, 0) m, since s), what the policy sees."""
    return jnp.stack([jnp.maximum(goal_dist - progress[0], 0.0), progress[1]]).astype(jnp.float32)
