"""Visit memory (beyond the paper): where around the robot it has already been this episode.

Most hard-scene failures of the trained policies are loops (``experiments.failures``: 389 of
588 failed trials of 13 policies drove >= 2 m over their last 10 s for a third of that in net
displacement): a reactive policy with half a second of ray history turns back into the
dead end it has just left. With ``sensor.visit_memory`` the base tier drops a breadcrumb, the
robot's position, every ``visit_period`` control steps into a ring of ``visit_slots``, and the
policy observes how many crumbs lie around it, by egocentric sector:

  crumbs (M, 2) m, world frame: the last M crumbs, newest last; FAR where none was dropped yet.
  visits (K + 1,) counts: crumbs within ``visit_radius`` m in each of K sectors around the
      heading (sector k is centred on the bearing -pi + 2 pi k / K counter-clockwise from the
      robot's x axis, so k = K / 2 looks straight ahead and k = 0 straight back), and last the
      crumbs within ``visit_here`` m of the robot, whose bearing says little.

On a robot the crumbs come from odometry: only the pose relative to the episode's start is
needed, and drift over a 20 s trial is small against the sectors' metres.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp

FAR = 1.0e4  # m: an empty slot, outside any radius


def initial_crumbs(slots: int) -> jax.Array:
    """(slots, 2) m, every slot empty (FAR)."""
    return jnp.full((slots, 2), FAR, jnp.float32)


def drop_crumb(crumbs: jax.Array, pos: jax.Array) -> jax.Array:
    """(M, 2) after dropping a crumb at ``pos`` (2,) m: the oldest slot goes, ``pos`` is newest."""
    return jnp.concatenate([crumbs[1:], jnp.asarray(pos, jnp.float32)[None]], axis=0)


def old_crumbs_near(crumbs: jax.Array, pos: jax.Array, radius: float, skip_newest: int) -> jax.Array:
    """float32 count of crumbs (M, 2) m within ``radius`` m of ``pos`` (2,), leaving out the
    ``skip_newest`` newest (the trail just driven)."""
    keep = crumbs.shape[0] - skip_newest
    if keep <= 0:
        return jnp.float32(0.0)
    return jnp.sum(jnp.linalg.norm(crumbs[:keep] - pos, axis=-1) < radius).astype(jnp.float32)


def sector_of(bearing: jax.Array, sectors: int) -> jax.Array:
    """Sector index (int32, 0..K-1) of a bearing in rad from the heading, counter-clockwise;
    sector k spans [-pi + (k - 1/2) 2 pi / K, -pi + (k + 1/2) 2 pi / K)."""
    width = 2.0 * math.pi / sectors
    return jnp.mod(jnp.floor((bearing + math.pi + 0.5 * width) / width), sectors).astype(jnp.int32)


def visit_counts(crumbs: jax.Array, pose: jax.Array, sectors: int, radius: float, here: float) -> jax.Array:
    """(K + 1,) float32: crumbs (M, 2) m within ``radius`` m of pose (x, y, yaw) per sector of
    the robot frame, and the crumbs within ``here`` m, last (those count in no sector)."""
    rel = crumbs - pose[:2]
    dist = jnp.linalg.norm(rel, axis=-1)
    bearing = jnp.arctan2(rel[:, 1], rel[:, 0]) - pose[2]
    in_ring = (dist < radius) & (dist >= here)
    per_sector = jax.nn.one_hot(sector_of(bearing, sectors), sectors) * in_ring[:, None]
    return jnp.concatenate([jnp.sum(per_sector, axis=0), jnp.sum(dist < here)[None]]).astype(jnp.float32)
