"""Free floor cells for a disc robot and their connected components, in JAX.

The jittable counterpart of ``occupancy.reachable`` (host numpy and scipy, used for the
evaluation arenas), for the training rooms drawn inside the compiled training loop. A cell
is free when the scene's SDF at its centre is >= the disc's radius; two free cells are
connected when a chain of 4-neighbouring free cells joins them. Lengths in metres.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from seanav_jax.envs import geometry
from seanav_jax.envs.types import Obstacles


class CellGrid(NamedTuple):
    """A square grid of n x n cells centred on the origin.

    centers: (n, n, 2) cell centres (x along axis 1, y along axis 0);
    sdf: (n, n) scene distance at each centre; free: (n, n) bool, sdf >= the disc radius;
    label: (n, n) int32, the 4-connected component of each free cell (the smallest flat
    index in it), n * n for occupied cells; size: (n, n) int32, cells in that component
    (0 for occupied cells).
    """

    centers: jax.Array
    sdf: jax.Array
    free: jax.Array
    label: jax.Array
    size: jax.Array


def cell_centers(n: int, half_extent) -> jax.Array:
    """(n, n, 2) centres of an n x n grid of cells covering [-half_extent, half_extent]^2 m
    (cells of side 2 half_extent / n; half_extent may be traced)."""
    res = 2.0 * jnp.asarray(half_extent, jnp.float32) / n
    c = (jnp.arange(n, dtype=jnp.float32) - (n - 1) / 2.0) * res
    return jnp.stack(jnp.meshgrid(c, c, indexing="xy"), axis=-1)


def _neighbour_min(label: jax.Array, fill) -> jax.Array:
    """Elementwise min of label (n, n) and its 4 neighbours (``fill`` beyond the borders)."""
    def shift(x, axis, d):
        pad = [(0, 0), (0, 0)]
        pad[axis] = (0, 1) if d > 0 else (1, 0)
        sl = [slice(None), slice(None)]
        sl[axis] = slice(1, None) if d > 0 else slice(None, -1)
        return jnp.pad(x[tuple(sl)], pad, constant_values=fill)

    return jnp.minimum(jnp.minimum(jnp.minimum(label, shift(label, 0, 1)), jnp.minimum(shift(label, 0, -1),
                                                                                         shift(label, 1, 1))),
                       shift(label, 1, -1))


def component_labels(free: jax.Array, max_iters: int) -> jax.Array:
    """4-connected components of ``free`` (n, n) bool by min-label propagation -> (n, n) int32:
    each free cell gets the smallest flat index of its component, occupied cells n * n.

    A round takes the neighbours' minimum, then follows labels twice (pointer jumping), so
    it converges in far fewer rounds than the longest path of a component; ``max_iters``
    rounds bound the loop under vmap (stopping early leaves a component split in parts,
    i.e. seen as smaller, never merged with another).
    """
    n2 = free.size
    init = jnp.where(free, jnp.arange(n2, dtype=jnp.int32).reshape(free.shape), n2)

    def cond(c):
        _, changed, i = c
        return changed & (i < max_iters)

    def body(c):
        label, _, i = c
        new = jnp.where(free, _neighbour_min(label, n2), n2)
        # Pointer jumping: a cell's label is the index of a cell of its component whose own
        # label is no larger, so taking that cell's label twice keeps the invariant and lets
        # labels cross long corridors in a few rounds instead of one cell per round.
        flat = jnp.append(new.reshape(-1), n2)
        for _ in range(2):
            flat = jnp.append(flat[flat[:-1]], n2)
        new = flat[:-1].reshape(free.shape)
        return new, jnp.any(new != label), i + 1

    label, _, _ = lax.while_loop(cond, body, (init, jnp.array(True), jnp.array(0)))
    return label


def grid_sdf(points: jax.Array, obstacles: Obstacles) -> jax.Array:
    """``geometry.scene_sdf`` of points (P, 2) m -> (P,) m, one obstacle at a time.

    The same values (up to the last bit of float32, which XLA's fusion may move). A scan
    over the K obstacles keeps a running minimum instead of the (P, K) table of every
    distance: vmapped over the 3 x 1280 training envs at reset, that table for the 64 x 64
    grid took 16 GiB.
    """
    def nearer(best, obstacle):
        one = jax.tree.map(lambda x: x[None], obstacle)
        return jnp.minimum(best, geometry.obstacle_sdf(points, one)[..., 0]), None

    best, _ = lax.scan(nearer, jnp.full(points.shape[:-1], jnp.inf, points.dtype), obstacles)
    return best


def free_space_grid(obstacles: Obstacles, half_extent, n: int, radius: float,
                    max_iters: int | None = None) -> CellGrid:
    """Free cells and their components, for a disc of ``radius`` m, on an n x n grid covering
    [-half_extent, half_extent]^2 m (half_extent may be traced: one grid per room size).
    ``max_iters`` defaults to n rounds, ample with pointer jumping."""
    centers = cell_centers(n, half_extent)
    sdf = grid_sdf(centers.reshape(-1, 2), obstacles).reshape(n, n)
    free = sdf >= radius
    label = component_labels(free, n if max_iters is None else max_iters)
    counts = jax.ops.segment_sum(free.reshape(-1).astype(jnp.int32), label.reshape(-1), num_segments=n * n + 1)
    size = jnp.where(free, counts[label], 0)
    return CellGrid(centers=centers, sdf=sdf, free=free, label=label, size=size)
