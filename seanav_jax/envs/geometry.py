"""Planar geometry against obstacles: signed distances, push-out normals and ray casting.

All obstacles are vertical extrusions of an oriented box or a circle, so the height of
the lidar and of the collision shape drops out and every query is 2-D. Functions work on
one environment; vmap them for batches.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from seanav_jax.envs.types import Obstacles

_FAR = 1.0e6  # distance reported for inactive slots and missed rays (m)


def _safe_norm(v: jax.Array) -> jax.Array:
    """Euclidean norm over the last axis whose gradient at 0 is 0, not NaN."""
    sq = jnp.sum(v * v, axis=-1)
    pos = sq > 0.0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def _to_local(points: jax.Array, obstacles: Obstacles) -> jax.Array:
    """Points (..., 2) in each obstacle's frame -> (..., K, 2)."""
    c, s = jnp.cos(obstacles.yaw), jnp.sin(obstacles.yaw)
    d = points[..., None, :] - obstacles.center
    return jnp.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def _rounded_box(obstacles: Obstacles) -> tuple[jax.Array, jax.Array]:
    """Every obstacle as a box grown by a radius: boxes (half, 0), circles (0, r).

    One formula then serves both shapes (and costs one square root per pair)."""
    half = jnp.where(obstacles.is_circle[..., None], 0.0, obstacles.half)
    grow = jnp.where(obstacles.is_circle, obstacles.radius, 0.0)
    return half, grow


def obstacle_sdf(points: jax.Array, obstacles: Obstacles) -> jax.Array:
    """Signed distance (m) from points (..., 2) to each obstacle -> (..., K); < 0 inside."""
    half, grow = _rounded_box(obstacles)
    d = jnp.abs(_to_local(points, obstacles)) - half
    sdf = _safe_norm(jnp.maximum(d, 0.0)) + jnp.minimum(jnp.max(d, axis=-1), 0.0) - grow
    return jnp.where(obstacles.active, sdf, _FAR)


def scene_sdf(points: jax.Array, obstacles: Obstacles) -> jax.Array:
    """Distance (m) from points (..., 2) to the nearest obstacle -> (...)."""
    return jnp.min(obstacle_sdf(points, obstacles), axis=-1)


def obstacle_normals(points: jax.Array, obstacles: Obstacles) -> jax.Array:
    """Unit outward normal of each obstacle's surface nearest to points (..., 2) -> (..., K, 2).

    It is the gradient of ``obstacle_sdf``: the direction that pushes a point out fastest.
    """
    half, _ = _rounded_box(obstacles)
    q = _to_local(points, obstacles)
    d = jnp.abs(q) - half
    outside = jnp.maximum(d, 0.0)
    out_len = jnp.linalg.norm(outside, axis=-1, keepdims=True)
    inside_axis = jax.nn.one_hot(jnp.argmax(d, axis=-1), 2)
    n_local = jnp.where(out_len > 1e-9, outside / jnp.maximum(out_len, 1e-9), inside_axis)
    n_local = n_local * jnp.where(q >= 0.0, 1.0, -1.0)
    c, s = jnp.cos(obstacles.yaw), jnp.sin(obstacles.yaw)
    return jnp.stack([c * n_local[..., 0] - s * n_local[..., 1], s * n_local[..., 0] + c * n_local[..., 1]], -1)


def ray_directions(yaw: jax.Array, n_rays: int, fov: tuple[float, float]) -> jax.Array:
    """World-frame unit ray directions for a body at heading ``yaw`` -> (..., n_rays, 2)."""
    rel = jnp.linspace(fov[0], fov[1], n_rays)
    ang = jnp.asarray(yaw)[..., None] + rel
    return jnp.stack([jnp.cos(ang), jnp.sin(ang)], axis=-1)


def ray_distances(origin: jax.Array, directions: jax.Array, obstacles: Obstacles, max_range: float) -> jax.Array:
    """Distance (m) along each ray to the first obstacle surface, capped at ``max_range``.

    origin: (2,); directions: (R, 2) unit vectors; returns (R,). A ray that starts inside
    an obstacle reads 0.
    """
    # Boxes: slab test in each box's frame.
    c, s = jnp.cos(obstacles.yaw), jnp.sin(obstacles.yaw)  # (K,)
    rel = origin - obstacles.center  # (K, 2)
    o_loc = jnp.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], -1)  # (K, 2)
    ux, uy = directions[:, None, 0], directions[:, None, 1]  # (R, 1)
    u_loc = jnp.stack([c * ux + s * uy, -s * ux + c * uy], -1)  # (R, K, 2)
    safe_u = jnp.where(jnp.abs(u_loc) < 1e-9, 1e-9, u_loc)
    inv = 1.0 / safe_u
    t1 = (-obstacles.half - o_loc) * inv
    t2 = (obstacles.half - o_loc) * inv
    t_near = jnp.max(jnp.minimum(t1, t2), axis=-1)  # (R, K)
    t_far = jnp.min(jnp.maximum(t1, t2), axis=-1)
    box_inside = jnp.all(jnp.abs(o_loc) <= obstacles.half, axis=-1)  # (K,)
    box_hit = (t_far >= t_near) & (t_far >= 0.0)
    t_box = jnp.where(box_inside, 0.0, jnp.where(box_hit & (t_near >= 0.0), t_near, _FAR))
    # Circles: smallest non-negative root of |rel + t u|^2 = r^2.
    b = jnp.einsum("rd,kd->rk", directions, rel)  # (R, K)
    cc = jnp.sum(rel * rel, axis=-1) - obstacles.radius**2  # (K,)
    disc = b * b - cc
    t_c = -b - jnp.sqrt(jnp.maximum(disc, 0.0))
    circ_inside = cc <= 0.0
    t_circ = jnp.where(circ_inside, 0.0, jnp.where((disc >= 0.0) & (t_c >= 0.0), t_c, _FAR))
    t = jnp.where(obstacles.is_circle, t_circ, t_box)
    t = jnp.where(obstacles.active, t, _FAR)
    return jnp.minimum(jnp.min(t, axis=-1), max_range)
