"""Shortest-path distances to the goal against octile distances and a Dijkstra, and the guide
direction around a wall."""
import heapq
import math

import chex
import jax
import jax.numpy as jnp
import numpy as np

from seanav_jax.envs import flood, path_guide

_dist = jax.jit(path_guide.distance_to_goal)
_direction = jax.jit(path_guide.path_direction)


def _octile(n: int, goal: tuple[int, int], cell: float) -> np.ndarray:
    r, c = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    dr, dc = np.abs(r - goal[0]), np.abs(c - goal[1])
    lo, hi = np.minimum(dr, dc), np.maximum(dr, dc)
    return cell * ((hi - lo) + math.sqrt(2.0) * lo)


def _dijkstra(free: np.ndarray, goal: tuple[int, int], cell: float, weight: np.ndarray | None = None) -> np.ndarray:
    """Plain 8-connected Dijkstra from the goal cell (which counts as free); with ``weight`` a
    step costs its length times the mean weight of its two cells."""
    n, m = free.shape
    passable = free.copy()
    passable[goal] = True
    dist = np.full((n, m), np.inf)
    dist[goal] = 0.0
    heap = [(0.0, goal)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if d > dist[r, c]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr or dc) and 0 <= rr < n and 0 <= cc < m and passable[rr, cc]:
                    w = 1.0 if weight is None else 0.5 * (weight[r, c] + weight[rr, cc])
                    nd = d + cell * (math.sqrt(2.0) if dr and dc else 1.0) * w
                    if nd < dist[rr, cc]:
                        dist[rr, cc] = nd
                        heapq.heappush(heap, (nd, (rr, cc)))
    return dist


def _centre(n: int, h: float, rc) -> np.ndarray:
    """World (x, y) of the centre of cell (row, col)."""
    cell = 2 * h / n
    return np.array([(rc[1] - (n - 1) / 2) * cell, (rc[0] - (n - 1) / 2) * cell], np.float32)


def test_cell_index_hand_values():
    # n = 4 over [-1, 1]^2: cell 0.5, columns split at x = -0.5, 0, 0.5
    assert path_guide.cell_index(jnp.array([0.1, -0.7]), 1.0, 4).tolist() == [0, 2]
    assert path_guide.cell_index(jnp.array([-0.9, 0.6]), 1.0, 4).tolist() == [3, 0]
    assert path_guide.cell_index(jnp.array([5.0, -5.0]), 1.0, 4).tolist() == [0, 3]  # clipped
    # every cell centre maps back to its own cell
    n, h = 7, 2.3
    centres = flood.cell_centers(n, h).reshape(-1, 2)
    rc = jax.vmap(lambda p: path_guide.cell_index(p, h, n))(centres)
    r, c = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    np.testing.assert_array_equal(np.asarray(rc), np.stack([r.ravel(), c.ravel()], -1))


def test_open_grid_is_octile_distance():
    n, cell, goal = 9, 0.5, (2, 5)
    d = _dist(jnp.ones((n, n), bool), jnp.array(goal), cell, 100)
    assert d.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(d), _octile(n, goal, cell), rtol=1e-6, atol=1e-6)
    assert float(d[goal]) == 0.0
    assert abs(float(d[0, 0]) - 0.5 * (3 + 2 * math.sqrt(2))) < 1e-6  # hand: 2 diagonal + 3 straight


def test_random_grid_matches_dijkstra():
    rng = np.random.default_rng(3)
    n, cell = 24, 0.37
    for _ in range(3):
        free = rng.random((n, n)) > 0.3
        goal = tuple(int(v) for v in rng.integers(0, n, 2))
        ref = _dijkstra(free, goal, cell)
        ours = np.asarray(_dist(jnp.asarray(free), jnp.array(goal), cell, n * n))
        np.testing.assert_array_equal(np.isinf(ours), np.isinf(ref))
        fin = np.isfinite(ref)
        assert fin.sum() > n * n // 3  # a sizeable reachable region, and some unreachable cells
        assert (~fin & free).any()
        np.testing.assert_allclose(ours[fin], ref[fin], rtol=1e-5, atol=1e-5)


def test_too_few_rounds_leave_far_cells_inf():
    n, cell, goal, k = 9, 0.5, (0, 0), 3
    d = np.asarray(_dist(jnp.ones((n, n), bool), jnp.array(goal), cell, k))
    r, c = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    near = np.maximum(r, c) <= k  # k rounds reach k steps
    np.testing.assert_allclose(d[near], _octile(n, goal, cell)[near], rtol=1e-6)
    assert np.all(np.isinf(d[~near]))


def test_blocked_goal_cell_still_counts_as_free():
    n, cell, goal = 6, 1.0, (3, 2)
    free = np.ones((n, n), bool)
    free[goal] = False
    d = np.asarray(_dist(jnp.asarray(free), jnp.array(goal), cell, 50))
    assert d[goal] == 0.0
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr or dc:
                expect = math.sqrt(2.0) if dr and dc else 1.0
                assert abs(d[goal[0] + dr, goal[1] + dc] - expect) < 1e-6
    np.testing.assert_allclose(d, _octile(n, goal, cell), rtol=1e-6)


def _wall_room(open_high: bool):
    """n = 20, h = 5 (cell 0.5): a 3-cell-thick vertical wall in columns 9..11, over all rows
    but the top (or bottom) four; goal on the right, robot just left of the wall's middle."""
    n, h = 20, 5.0
    free = np.ones((n, n), bool)
    rows = slice(0, 16) if open_high else slice(4, n)
    free[rows, 9:12] = False
    mid = 8 if open_high else 11
    goal = _centre(n, h, (mid, 15))
    pos = _centre(n, h, (mid, 8)) + np.array([0.05, -0.03], np.float32)
    return n, h, free, goal, pos


def test_direction_goes_around_the_wall():
    for open_high in (True, False):
        n, h, free, goal, pos = _wall_room(open_high)
        d = _dist(jnp.asarray(free), path_guide.cell_index(jnp.asarray(goal), h, n), 2 * h / n, n * n)
        to_goal = goal - pos
        assert abs(to_goal[1]) < 0.1 * to_goal[0]  # straight through the wall, +x
        g = np.asarray(_direction(d, h, jnp.asarray(pos), jnp.asarray(to_goal)))
        sign = 1.0 if open_high else -1.0
        assert sign * g[1] > 2 * abs(g[0])  # along the wall, towards its open end
        # the chosen cell is free and nearer the goal than the robot's own cell
        tip = pos + g
        rc = np.asarray(path_guide.cell_index(jnp.asarray(tip), h, n))
        here = np.asarray(path_guide.cell_index(jnp.asarray(pos), h, n))
        assert free[tuple(rc)] and d[tuple(rc)] < d[tuple(here)]


def test_direction_at_the_border_stays_in_the_room():
    """n = 10, h = 2.5 (cell 0.5): a wall in rows 3..5 leaves a gap only in column 0; from
    cell (1, 1) the best window cell is (3, 0), on the border, never a clipped cell beyond it."""
    n, h = 10, 2.5
    free = np.ones((n, n), bool)
    free[3:6, 1:] = False
    goal = _centre(n, h, (9, 5))
    pos = _centre(n, h, (1, 1)) + np.array([0.04, 0.02], np.float32)
    d = _dist(jnp.asarray(free), path_guide.cell_index(jnp.asarray(goal), h, n), 2 * h / n, n * n)
    g = np.asarray(_direction(d, h, jnp.asarray(pos), jnp.asarray(goal - pos)))
    np.testing.assert_allclose(pos + g, _centre(n, h, (3, 0)), atol=1e-6)


def test_open_room_direction_is_exactly_to_goal():
    n, h = 20, 5.0
    d_free = jnp.ones((n, n), bool)
    rng = np.random.default_rng(1)
    for _ in range(5):
        goal, pos = rng.uniform(-h, h, (2, 2)).astype(np.float32)
        d = _dist(d_free, path_guide.cell_index(jnp.asarray(goal), h, n), 2 * h / n, n * n)
        to_goal = goal - pos
        g = np.asarray(_direction(d, h, jnp.asarray(pos), jnp.asarray(to_goal)))
        np.testing.assert_array_equal(g, to_goal)


def test_direction_falls_back_without_finite_cells():
    n, h = 10, 2.0
    free = np.zeros((n, n), bool)
    free[:, 8:] = True  # only the right edge connects to the goal
    d = _dist(jnp.asarray(free), jnp.array([5, 9]), 2 * h / n, n * n)
    pos = _centre(n, h, (5, 1))  # window columns -1..3: all inf
    to_goal = np.array([1.5, -0.25], np.float32)
    g = np.asarray(_direction(d, h, jnp.asarray(pos), jnp.asarray(to_goal)))
    np.testing.assert_array_equal(g, to_goal)


def test_direction_falls_back_when_too_short():
    """A hand-made field whose least window cell is the robot's own, pos at its centre: the
    direction would be zero (cannot happen for distance_to_goal's fields, a safety net)."""
    n, h = 8, 2.0
    dist = np.full((n, n), 100.0, np.float32)
    dist[4, 3] = 50.0
    pos = _centre(n, h, (4, 3))
    to_goal = np.array([0.3, 0.1], np.float32)
    g = np.asarray(_direction(jnp.asarray(dist), h, jnp.asarray(pos), jnp.asarray(to_goal)))
    np.testing.assert_array_equal(g, to_goal)


def test_jit_vmap_matches_single_calls_and_does_not_retrace():
    n, b = 16, 3

    @jax.jit
    @chex.assert_max_traces(n=1)
    def batched(free, goal, h, pos):
        cell = 2 * h / n
        goal_rc = jax.vmap(path_guide.cell_index, in_axes=(0, 0, None))(goal, h, n)
        d = jax.vmap(path_guide.distance_to_goal, in_axes=(0, 0, 0, None))(free, goal_rc, cell, n * n)
        return d, jax.vmap(path_guide.path_direction)(d, h, pos, goal - pos)

    rng = np.random.default_rng(7)
    for _ in range(2):  # new values, same shapes: one trace
        free = rng.random((b, n, n)) > 0.25
        h = rng.uniform(2.0, 6.0, b).astype(np.float32)
        goal = (rng.uniform(-0.9, 0.9, (b, 2)) * h[:, None]).astype(np.float32)
        pos = (rng.uniform(-0.9, 0.9, (b, 2)) * h[:, None]).astype(np.float32)
        d, g = batched(jnp.asarray(free), jnp.asarray(goal), jnp.asarray(h), jnp.asarray(pos))
        for i in range(b):
            rc = path_guide.cell_index(jnp.asarray(goal[i]), h[i], n)
            di = _dist(jnp.asarray(free[i]), rc, 2 * h[i] / n, n * n)
            np.testing.assert_allclose(np.asarray(d[i]), np.asarray(di), rtol=1e-6)
            gi = _direction(di, h[i], jnp.asarray(pos[i]), jnp.asarray(goal[i] - pos[i]))
            np.testing.assert_allclose(np.asarray(g[i]), np.asarray(gi), rtol=1e-6, atol=1e-6)
            # and against the reference Dijkstra
            ref = _dijkstra(free[i], tuple(int(v) for v in rc), 2 * float(h[i]) / n)
            fin = np.isfinite(ref)
            np.testing.assert_array_equal(np.isfinite(np.asarray(d[i])), fin)
            np.testing.assert_allclose(np.asarray(d[i])[fin], ref[fin], rtol=1e-5, atol=1e-5)


def test_clearance_weight_hand_values():
    sdf = jnp.array([[0.0, 0.3, 0.6, 1.0]])
    np.testing.assert_allclose(np.asarray(path_guide.clearance_weight(sdf, 0.6)), [[3.0, 2.0, 1.0, 1.0]], atol=1e-6)
    np.testing.assert_array_equal(np.asarray(path_guide.clearance_weight(sdf, 0.0)), np.ones((1, 4)))


def test_weighted_distance_against_dijkstra_and_unit_weights():
    rng = np.random.default_rng(7)
    n, cell = 16, 0.25
    free = rng.random((n, n)) > 0.25
    goal = (3, 11)
    free[goal] = True
    weight = 1.0 + 2.0 * rng.random((n, n))
    got = np.asarray(path_guide.distance_to_goal(jnp.asarray(free), jnp.array(goal), cell, 4 * n,
                                                 weight=jnp.asarray(weight, jnp.float32)))
    dist = _dijkstra(free, goal, cell, weight)
    np.testing.assert_array_equal(np.isinf(got), np.isinf(dist))
    np.testing.assert_allclose(got[np.isfinite(got)], dist[np.isfinite(dist)], rtol=1e-5)
    unit = path_guide.distance_to_goal(jnp.asarray(free), jnp.array(goal), cell, 4 * n, weight=jnp.ones((n, n)))
    plain = path_guide.distance_to_goal(jnp.asarray(free), jnp.array(goal), cell, 4 * n)
    np.testing.assert_allclose(np.asarray(unit), np.asarray(plain), rtol=1e-6)
