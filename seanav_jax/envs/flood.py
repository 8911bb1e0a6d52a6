"""Free floor cells for a disc robot and their connected components, in JAX.

The jittable counterpart of ``occupancy.reachable`` (host numpy and scipy, used for the
evaluation arenas), for the training rooms drawn inside the compiled training loop. A cell
is free when the scene's SDF at its centre is >= the disc's radius; two free cells are
connected when a chain of 4-neighbouring free cells joins them. Lengths in metres.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from seanav_jax.envs import geometry
from seanav_jax.envs.types import Obstacles


class CellGrid(NamedTuple):
    """A square grid of n x n cells of side ``resolution`` centred on the origin.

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


def grid_cells(extent: float, resolution: float) -> int:
    """Cells per side of a grid covering a square of side ``extent`` m."""
    return int(math.ceil(extent / resolution))


def cell_centers(n: int, resolution: float) -> jax.Array:
    """(n, n, 2) centres of an n x n grid of ``resolution`` m cells centred on the origin."""
    c = (jnp.arange(n, dtype=jnp.float32) - (n - 1) / 2.0) * resolution
    return jnp.stack(jnp.meshgrid(c, c, indexing="xy"), axis=-1)


def point_cell(xy: jax.Array, n: int, resolution: float) -> jax.Array:
    """(row, col) int32 of the cell holding point xy (2,) m, clipped to the grid."""
    return jnp.clip(jnp.round(xy[::-1] / resolution + (n - 1) / 2.0).astype(jnp.int32), 0, n - 1)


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

    A round lets labels travel one cell, so it converges within the longest shortest path
    of a component; ``max_iters`` rounds bound the loop under vmap (longer paths than that
    leave a component split in parts, i.e. seen as smaller, never merged with another).
    """
    n2 = free.size
    init = jnp.where(free, jnp.arange(n2, dtype=jnp.int32).reshape(free.shape), n2)

    def cond(c):
        _, changed, i = c
        return changed & (i < max_iters)

    def body(c):
        label, _, i = c
        new = jnp.where(free, _neighbour_min(label, n2), n2)
        return new, jnp.any(new != label), i + 1

    label, _, _ = lax.while_loop(cond, body, (init, jnp.array(True), jnp.array(0)))
    return label


def free_space_grid(obstacles: Obstacles, extent: float, resolution: float, radius: float,
                    max_iters: int | None = None) -> CellGrid:
    """Free cells and their components, for a disc of ``radius`` m, on a grid covering a
    square of side ``extent`` m. ``max_iters`` defaults to 4 n (n cells a side), enough for
    the winding paths of a room."""
    n = grid_cells(extent, resolution)
    centers = cell_centers(n, resolution)
    sdf = geometry.scene_sdf(centers.reshape(-1, 2), obstacles).reshape(n, n)
    free = sdf >= radius
    label = component_labels(free, 4 * n if max_iters is None else max_iters)
    counts = jax.ops.segment_sum(free.reshape(-1).astype(jnp.int32), label.reshape(-1), num_segments=n * n + 1)
    size = jnp.where(free, counts[label], 0)
    return CellGrid(centers=centers, sdf=sdf, free=free, label=label, size=size)
