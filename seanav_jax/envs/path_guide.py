"""Shortest-path distance to the goal over a room's free cells, and the direction in which it falls.

For the r_guide reward in the training rooms: instead of the straight line to the goal, which
runs into any obstacle in between, the guide points along the shortest 8-connected path over
the free cells of ``flood.free_space_grid`` (an n x n grid over [-h, h]^2, cell side 2h/n;
x along axis 1, y along axis 0). Pure jittable functions, vmappable over rooms; h may be
traced, n is static. Lengths in metres.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

_SQRT2 = float(np.sqrt(2.0))
# The 8 neighbour offsets (drow, dcol) and their step lengths in cells.
_STEPS = tuple((dr, dc, _SQRT2 if dr and dc else 1.0)
               for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc)


def _cell_size(n: int, half_extent) -> jax.Array:
    """Side in m of the cells of an n x n grid over [-half_extent, half_extent]^2."""
    return 2.0 * jnp.asarray(half_extent, jnp.float32) / n


def cell_index(xy: jax.Array, half_extent, n: int) -> jax.Array:
    """(2,) int32 row, col of the cell of the n x n grid over [-half_extent, half_extent]^2 m
    containing the point xy (2,) m (x picks the column, y the row; clipped into the grid)."""
    cell = _cell_size(n, half_extent)
    xy = jnp.asarray(xy, jnp.float32)
    col_row = jnp.floor(xy / cell + n / 2.0).astype(jnp.int32)
    return jnp.clip(col_row[::-1], 0, n - 1)


def _shifted(d: jax.Array, dr: int, dc: int) -> jax.Array:
    """out[r, c] = d[r + dr, c + dc] for d (n, m), inf beyond the borders."""
    n, m = d.shape
    p = jnp.pad(d, 1, constant_values=jnp.inf)
    return p[1 + dr:1 + dr + n, 1 + dc:1 + dc + m]


def clearance_weight(sdf: jax.Array, clearance) -> jax.Array:
    """Per-cell step-cost factor (n, n) from the scene distance ``sdf`` (n, n) m at the cells:
    1 at ``clearance`` m or more from every obstacle, rising linearly to 3 at the obstacle's
    surface, so that shortest paths keep their distance from corners the robot's expanded
    shape would clip. ``clearance`` <= 0: 1 everywhere (plain path length)."""
    c = jnp.asarray(clearance, jnp.float32)
    short = jnp.clip((c - sdf) / jnp.maximum(c, 1e-6), 0.0, 1.0)
    return jnp.where(c > 0.0, 1.0 + 2.0 * short, jnp.ones_like(sdf))


def distance_to_goal(free: jax.Array, goal_rc: jax.Array, cell, max_iters, weight: jax.Array | None = None) -> jax.Array:
    """Shortest 8-connected path length in m from each cell of ``free`` (n, n) bool to the goal
    cell ``goal_rc`` (2,) int row, col -> (n, n) float32.

    Steps join free cells: orthogonal ones are ``cell`` m long, diagonal ones sqrt(2) cell
    (corner cells are not checked), times the mean of the two cells' ``weight`` (n, n) where
    given (``clearance_weight``; the result is then a cost in weighted metres). The goal cell
    counts as free whatever ``free`` says. inf for occupied cells, cells not connected to the goal, and cells not reached within
    ``max_iters`` rounds of Jacobi (Bellman-Ford) relaxation; the loop stops earlier once a
    round changes nothing, which takes about as many rounds as the longest path has steps.
    """
    free = jnp.asarray(free, bool)
    is_goal = jnp.zeros(free.shape, bool).at[goal_rc[0], goal_rc[1]].set(True)
    passable = free | is_goal
    cell = jnp.asarray(cell, jnp.float32)
    init = jnp.where(is_goal, 0.0, jnp.inf).astype(jnp.float32)
    # step cost factor towards each neighbour: the mean weight of the two cells (static unrolled)
    if weight is None:
        factors = [jnp.float32(1.0)] * len(_STEPS)
    else:
        w = jnp.asarray(weight, jnp.float32)
        factors = [0.5 * (w + _shifted(w, dr, dc)) for dr, dc, _ in _STEPS]

    def cond(c):
        _, changed, i = c
        return changed & (i < max_iters)

    def body(c):
        d, _, i = c
        best = d
        for (dr, dc, length), f in zip(_STEPS, factors):
            best = jnp.minimum(best, _shifted(d, dr, dc) + length * cell * f)
        new = jnp.where(passable, best, jnp.inf)
        return new, jnp.any(new != d), i + 1

    d, _, _ = lax.while_loop(cond, body, (init, jnp.array(True), jnp.array(0)))
    return d


def _window(dist: jax.Array, half_extent, pos: jax.Array, reach: int) -> tuple[jax.Array, jax.Array]:
    """The (2 reach + 1)^2 cells around ``pos``'s cell: their distances (K,) float32 (inf beyond
    the grid; only the window is cast from ``dist``'s dtype) and centres (K, 2) x, y m."""
    n = dist.shape[0]
    cell = _cell_size(n, half_extent)
    span = np.arange(-reach, reach + 1)
    offsets = jnp.asarray(np.stack(np.meshgrid(span, span, indexing="ij"), -1).reshape(-1, 2), jnp.int32)
    idx = cell_index(pos, half_extent, n)[None, :] + offsets  # (K, 2) row, col
    inside = jnp.all((idx >= 0) & (idx < n), axis=-1)
    safe = jnp.clip(idx, 0, n - 1)
    window = jnp.where(inside, dist[safe[:, 0], safe[:, 1]].astype(jnp.float32), jnp.inf)
    return window, (idx[:, ::-1].astype(jnp.float32) - (n - 1) / 2.0) * cell


def path_direction(dist: jax.Array, half_extent, pos: jax.Array, to_goal: jax.Array,
                   reach: int = 2, straight_ratio: float = 1.09) -> jax.Array:
    """World-frame direction (2,) (not unit) for the guide reward at ``pos`` (2,) m, given
    ``dist`` (n, n) m from ``distance_to_goal`` (any float dtype, e.g. the float16 of ``Trial.path``)
    and ``to_goal`` = goal - pos (2,) m.

    Points from pos to the centre of the cell of least distance among the (2 reach + 1)^2
    cells around pos's cell (cells beyond the grid count as inf). Falls back to ``to_goal``
    when no such cell has a finite distance, when the path is nearly straight (its length
    via that cell, dist + |centre - pos|, is within ``straight_ratio`` |to_goal| + one cell:
    the 8-connected metric overestimates a straight line by up to 8.2 %, so there the exact
    goal direction serves better), or when the direction is shorter than 1e-6 m. With a
    clearance-weighted ``dist`` the test compares cost with length, so the straight line is
    taken only where the path also keeps clear of obstacles. The window can see past a wall
    thinner than ``reach`` cells.
    """
    pos = jnp.asarray(pos, jnp.float32)
    to_goal = jnp.asarray(to_goal, jnp.float32)
    window, centres = _window(dist, half_extent, pos, reach)
    k = jnp.argmin(window)
    d_best = window[k]
    direction = centres[k] - pos
    step = jnp.linalg.norm(direction)
    straight = d_best + step <= straight_ratio * jnp.linalg.norm(to_goal) + _cell_size(dist.shape[0], half_extent)
    use_goal = ~jnp.isfinite(d_best) | straight | (step < 1e-6)
    return jnp.where(use_goal, to_goal, direction)


def path_distance(dist: jax.Array, half_extent, pos: jax.Array, reach: int = 2) -> jax.Array:
    """Shortest-path distance () m from ``pos`` (2,) m to the goal over ``dist`` (n, n) m from
    ``distance_to_goal``: the least dist[cell] + |centre - pos| over the (2 reach + 1)^2 cells
    around pos's cell, so that a position whose own cell is occupied (the robot beside an
    obstacle) still reads the path of the free cells next to it. inf when none is finite."""
    pos = jnp.asarray(pos, jnp.float32)
    window, centres = _window(dist, half_extent, pos, reach)
    return jnp.min(window + jnp.linalg.norm(centres - pos, axis=-1))
