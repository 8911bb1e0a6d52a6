"""Scene generators, coverage and reachability: hand-checked cases and generator statistics."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import SceneConfig
from seanav_jax.envs import geometry, occupancy, scenes
from seanav_jax.envs.types import PARK_XY, Scene, Trial

CFG = SceneConfig()
K = CFG.max_obstacles
_room = jax.jit(scenes.training_room, static_argnums=1)
_rooms = jax.jit(jax.vmap(scenes.training_room, in_axes=(0, None)), static_argnums=1)


def _index(tree, i):
    return jax.tree.map(lambda x: x[i], tree)


def _arena(half, boxes=(), circles=()):
    """A walled arena from boxes [(cx, cy, sx, sy, yaw)] (full sides) and circles [(cx, cy, r)]."""
    center = [b[:2] for b in boxes] + [c[:2] for c in circles]
    half_ext = [(b[2] / 2, b[3] / 2) for b in boxes] + [(c[2], c[2]) for c in circles]
    yaw = [b[4] for b in boxes] + [0.0] * len(circles)
    circ = [False] * len(boxes) + [True] * len(circles)
    return scenes.assemble_scene(half, np.reshape(center, (-1, 2)), np.reshape(half_ext, (-1, 2)), yaw, circ, CFG)


def _wall_segments(scene):
    """Count active non-wall boxes that are 0.1 m thick and 1-3 m long."""
    o = scene.obstacles
    half = np.asarray(o.half)[4:]
    seg = np.asarray(o.active)[4:] & ~np.asarray(o.is_circle)[4:]
    thin = np.isclose(half.min(-1), 0.05, atol=1e-6)
    long = (2 * half.max(-1) >= 1.0 - 1e-6) & (2 * half.max(-1) <= 3.0 + 1e-6)
    return int(np.count_nonzero(seg & thin & long))


# ----------------------------------------------------------------- hand-checked geometry

def test_single_box_and_pillar_coverage_and_sdf():
    scene = _arena((5.0, 5.0), boxes=[(1.0, 1.0, 1.0, 2.0, 0.0)], circles=[(-2.0, -2.0, 0.5)])
    expected = (1.0 * 2.0 + math.pi * 0.25) / 100.0
    assert scenes.coverage(scene) == pytest.approx(expected, rel=0.02)
    pts = jnp.array([[1.0, 3.0], [-2.0, -2.0], [0.0, 0.0], [4.5, -4.8], [1.0, 1.0]])
    sdf = np.asarray(geometry.scene_sdf(pts, scene.obstacles))
    # above the box top face; pillar centre; nearest box corner (0.5, 0); walls at x=5, y=-5; box centre.
    np.testing.assert_allclose(sdf, [1.0, -0.5, 0.5, 0.2, -0.5], atol=1e-5)
    stats = scenes.scene_stats(scene)
    assert stats["obstacles"] == 2 and stats["coverage"] == pytest.approx(expected, rel=0.02)


def test_rotated_box_coverage_and_numpy_sdf_matches_geometry():
    scene = _arena((3.0, 2.0), boxes=[(0.5, -0.3, 1.2, 0.4, 0.7)], circles=[(-1.5, 1.0, 0.3)])
    assert scenes.coverage(scene, resolution=0.02) == pytest.approx((0.48 + math.pi * 0.09) / 24.0, rel=0.02)
    sdf_np, info = occupancy.sdf_grid(scene.obstacles, scene.half_size, 0.1)
    xs, ys = occupancy.cell_centers(info)
    pts = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    ref = np.asarray(geometry.scene_sdf(jnp.asarray(pts, jnp.float32), scene.obstacles)).reshape(sdf_np.shape)
    np.testing.assert_allclose(sdf_np, ref, atol=1e-5)
    capped, _ = occupancy.sdf_grid(scene.obstacles, scene.half_size, 0.1, max_distance=0.4)
    np.testing.assert_allclose(capped, np.minimum(ref, 0.4), atol=1e-5)


def test_empty_arena_has_zero_coverage_and_walls():
    scene = _arena((4.0, 3.0))
    assert scenes.coverage(scene) == 0.0
    _check_walls_and_slots(scene)


def _check_walls_and_slots(scene):
    o = scene.obstacles
    assert o.center.shape == (K, 2) and o.half.shape == (K, 2) and o.yaw.shape == (K,)
    assert o.center.dtype == jnp.float32 and o.half.dtype == jnp.float32 and o.active.dtype == jnp.bool_
    assert o.is_circle.dtype == jnp.bool_ and o.velocity.dtype == jnp.float32
    np.testing.assert_array_equal(scene.origin, [0.0, 0.0])
    np.testing.assert_array_equal(o.velocity, 0.0)
    assert bool(jnp.all(o.active[:4])) and not bool(jnp.any(o.is_circle[:4]))
    hx, hy = (float(v) for v in scene.half_size)
    walls = jax.tree.map(lambda x: x[:4], o)
    # Inner faces at +-half_size: zero distance on the border, the wall thickness behind it.
    on_border = jnp.array([[-hx, 0.0], [hx, 0.0], [0.0, -hy], [0.0, hy]])
    np.testing.assert_allclose(geometry.scene_sdf(on_border, walls), 0.0, atol=1e-5)
    np.testing.assert_allclose(geometry.scene_sdf(jnp.array([[hx - 0.3, hy - 0.2]]), walls), 0.2, atol=1e-5)
    thickness = 2 * np.asarray(walls.half).min(-1)
    np.testing.assert_allclose(thickness, CFG.wall_thickness, atol=1e-6)
    # Corners closed: a point just outside a corner is inside a wall.
    assert float(geometry.scene_sdf(jnp.array([[hx + 0.05, hy + 0.05]]), walls)[0]) < 0
    idle = ~np.asarray(o.active)
    np.testing.assert_array_equal(np.asarray(o.center)[idle], PARK_XY)


# ----------------------------------------------------------------- reachability

def _split_arena(gap):
    """A 10 x 6 m arena cut at x = 0 by a 0.1 m wall, with a centred opening of ``gap`` m."""
    if gap <= 0:
        return _arena((5.0, 3.0), boxes=[(0.0, 0.0, 0.1, 6.0, 0.0)])
    length = (6.0 - gap) / 2
    return _arena((5.0, 3.0), boxes=[(0.0, 3.0 - length / 2, 0.1, length, 0.0),
                                     (0.0, -3.0 + length / 2, 0.1, length, 0.0)])


@pytest.mark.parametrize("gap, expected", [(0.0, False), (0.4, False), (1.0, True)])
def test_reachable_on_split_arena(gap, expected):
    scene = _split_arena(gap)
    assert occupancy.reachable(scene.obstacles, scene.half_size, (-3.0, 1.0), (3.0, -1.0), radius=0.3) is expected
    # Same side is always reachable.
    assert occupancy.reachable(scene.obstacles, scene.half_size, (-3.0, 1.0), (-4.0, -2.0), radius=0.3)


def test_geodesic_length_by_hand():
    """Open floor: the straight distance. Through the 1 m opening of the split arena: the
    two straight legs via the opening's centre, (-3, 1) -> (0, 0) -> (3, -1). A closed wall:
    inf. The 16-connected grid may add a few per cent, never take any off."""
    open_floor = _arena((5.0, 3.0))
    assert occupancy.geodesic_length(open_floor.obstacles, open_floor.half_size, (-3.0, 1.0), (3.0, -1.0)) == \
        pytest.approx(math.hypot(6.0, 2.0), rel=0.03)
    split = _split_arena(1.0)
    # the legs touch the opening's centre line; a 0.3 m disc in a 1 m opening keeps to its middle 0.4 m
    legs = 2 * math.hypot(3.0, 1.0)
    got = occupancy.geodesic_length(split.obstacles, split.half_size, (-3.0, 1.0), (3.0, -1.0))
    assert legs <= got <= 1.03 * legs
    assert occupancy.geodesic_length(_split_arena(0.0).obstacles, split.half_size, (-3.0, 1.0), (3.0, -1.0)) == math.inf
    # around a wall: from (-2, 1) to (2, 1) past the wall end at y = 1.5 (+ 0.05 thickness + 0.3 radius)
    wall = _arena((5.0, 3.0), boxes=[(0.0, -0.75, 0.1, 4.5, 0.0)])
    around = 2 * math.hypot(2.0, 1.85 - 1.0)
    got = occupancy.geodesic_length(wall.obstacles, wall.half_size, (-2.0, 1.0), (2.0, 1.0))
    assert around <= got <= 1.03 * around + 0.1


def test_reachable_rejects_blocked_endpoints_and_grid_shape():
    scene = _arena((5.0, 5.0), boxes=[(0.0, 0.0, 2.0, 2.0, 0.0)])
    assert not occupancy.reachable(scene.obstacles, scene.half_size, (0.0, 0.0), (3.0, 3.0))
    assert not occupancy.reachable(scene.obstacles, scene.half_size, (6.0, 0.0), (3.0, 3.0))
    free, info = occupancy.occupancy_grid(scene.obstacles, scene.half_size, 0.05, inflate=0.3)
    assert free.shape == (200, 200) and info.shape == (200, 200)
    # Free area = interior minus the box and the wall band, both grown by 0.3 m.
    box_grown = 2.6 * 2.6 - (4 - math.pi) * 0.09
    expected = (9.4 * 9.4 - box_grown) / 100.0
    assert free.mean() == pytest.approx(expected, abs=0.01)


# ----------------------------------------------------------------- evaluation arenas

@pytest.mark.parametrize("difficulty", list(scenes.DIFFICULTIES))
def test_eval_suite_statistics(difficulty):
    n = 20
    suite, trials = scenes.eval_suite(difficulty, n, seed=1, scene_cfg=CFG)
    assert suite.obstacles.center.shape == (n, K, 2) and trials.start.shape == (n, 3) and trials.goal.shape == (n, 2)
    target = scenes.DIFFICULTIES[difficulty]
    for i in range(n):
        scene, trial = _index(suite, i), _index(trials, i)
        _check_walls_and_slots(scene)
        np.testing.assert_allclose(scene.half_size, [5.0, 5.0])
        cov = scenes.coverage(scene)
        assert abs(cov - target) <= 0.25 * target, (i, cov)
        o = scene.obstacles
        area = np.where(o.is_circle, np.pi * o.half[:, 0] ** 2, 4 * o.half[:, 0] * o.half[:, 1])[4:]
        summed = float(np.sum(area * np.asarray(o.active)[4:])) / 100.0
        assert summed == pytest.approx(cov, rel=0.06)  # no overlaps: summed area = measured coverage
        s, g = trial.start[:2], trial.goal
        assert float(jnp.linalg.norm(s - g)) >= 6.0
        clr = geometry.scene_sdf(jnp.stack([s, g]), o)
        assert float(clr.min()) >= 0.5
        assert bool(jnp.all(jnp.abs(jnp.stack([s, g])) < 5.0))
        assert occupancy.reachable(o, scene.half_size, s, g, radius=0.3)
        segments = _wall_segments(scene)
        if difficulty == "easy":
            assert segments == 0
        else:
            assert segments >= 4, (i, segments)  # >= 2 traps of >= 2 segments
    stats = scenes.scene_stats(suite)
    assert stats["coverage"] == pytest.approx(target, rel=0.1) and stats["obstacles"] > 3


def test_eval_arena_several_trials_and_determinism():
    a_scene, a_trial = scenes.eval_arena(7, "medium", CFG, n_trials=3)
    b_scene, b_trial = scenes.eval_arena(7, "medium", CFG, n_trials=3)
    assert a_trial.start.shape == (3, 3) and a_trial.goal.shape == (3, 2) and a_scene.half_size.shape == (2,)
    for a, b in zip(jax.tree.leaves((a_scene, a_trial)), jax.tree.leaves((b_scene, b_trial))):
        np.testing.assert_array_equal(a, b)
    c_scene, _ = scenes.eval_arena(8, "medium", CFG)
    assert not np.array_equal(a_scene.obstacles.center, c_scene.obstacles.center)
    s1, t1 = scenes.eval_suite("hard", 3, seed=5, scene_cfg=CFG)
    s2, t2 = scenes.eval_suite("hard", 3, seed=5, scene_cfg=CFG)
    for a, b in zip(jax.tree.leaves((s1, t1)), jax.tree.leaves((s2, t2))):
        np.testing.assert_array_equal(a, b)
    # Arena i of a suite is eval_arena(trial_seed(seed, i)).
    one, _ = scenes.eval_arena(scenes.trial_seed(5, 2), "hard", CFG)
    np.testing.assert_array_equal(one.obstacles.center, s1.obstacles.center[2])


def test_unknown_difficulty_names_valid_ones():
    for call in (lambda: scenes.eval_arena(0, "extreme", CFG), lambda: scenes.eval_suite("extreme", 2, 0, CFG)):
        with pytest.raises(ValueError) as e:
            call()
        msg = str(e.value)
        assert "\n" not in msg and "extreme" in msg and all(d in msg for d in ("easy", "medium", "hard"))


# ----------------------------------------------------------------- training rooms

def test_training_room_determinism_and_shapes():
    key = jax.random.PRNGKey(11)
    a, b = _room(key, CFG), _room(key, CFG)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(x, y)
    scene, trial = a
    assert isinstance(scene, Scene) and isinstance(trial, Trial)
    assert trial.start.shape == (3,) and trial.goal.shape == (2,) and trial.start.dtype == jnp.float32
    _check_walls_and_slots(scene)
    other, _ = _room(jax.random.PRNGKey(12), CFG)
    assert not np.array_equal(scene.obstacles.center, other.obstacles.center)


def test_training_room_vmap_equals_loop():
    keys = jax.random.split(jax.random.PRNGKey(0), 128)
    batch = _rooms(keys, CFG)
    for i, k in enumerate(keys[:4]):
        single = _room(k, CFG)
        for x, y in zip(jax.tree.leaves(_index(batch, i)), jax.tree.leaves(single)):
            if x.dtype == jnp.bool_:
                np.testing.assert_array_equal(x, y)
            else:
                np.testing.assert_allclose(x, y, atol=1e-5)


def test_training_rooms_sizes_and_clearance():
    keys = jax.random.split(jax.random.PRNGKey(1), 128)
    rooms, trials = _rooms(keys, CFG)
    sides = 2 * np.asarray(rooms.half_size)
    np.testing.assert_allclose(sides[:, 0], sides[:, 1])
    allowed = np.linspace(*CFG.room_size, CFG.grid[1])
    assert np.abs(sides[:, :1] - allowed[None]).min(-1).max() < 1e-4
    assert len(np.unique(np.round(sides[:, 0], 3))) >= 8  # columns are drawn uniformly
    s, g = trials.start[:, :2], trials.goal
    clr_s = jax.vmap(geometry.scene_sdf)(s, rooms.obstacles)
    clr_g = jax.vmap(geometry.scene_sdf)(g, rooms.obstacles)
    far = jnp.linalg.norm(s - g, axis=-1) >= CFG.min_goal_distance
    ok = (clr_s >= CFG.start_clearance) & (clr_g >= CFG.start_clearance) & far
    assert float(jnp.mean(ok)) >= 0.9
    half = rooms.half_size[:, :1]
    assert bool(jnp.all(jnp.abs(s) <= half)) and bool(jnp.all(jnp.abs(g) <= half))
    # Every obstacle lies inside its room.
    o = rooms.obstacles
    c, sn = np.cos(o.yaw), np.sin(o.yaw)
    hx, hy = np.asarray(o.half[..., 0]), np.asarray(o.half[..., 1])
    ext_x = np.where(o.is_circle, hx, np.abs(c) * hx + np.abs(sn) * hy)  # half extent of the footprint along x
    ext_y = np.where(o.is_circle, hx, np.abs(sn) * hx + np.abs(c) * hy)
    lim = np.asarray(half) + 1e-4
    inside = (np.abs(o.center[..., 0]) + ext_x <= lim) & (np.abs(o.center[..., 1]) + ext_y <= lim)
    assert np.all(inside | ~np.asarray(o.active) | (np.arange(K) < 4))


def test_training_room_coverage_budget_and_traps():
    # Two rows: 5 % (below trap_min_coverage, no traps) and 15 % (traps); rooms 8 m wide.
    cfg = SceneConfig(grid=(2, 1), coverage=(0.05, 0.15), room_size=(8.0, 8.0))
    rooms, _ = _rooms(jax.random.split(jax.random.PRNGKey(2), 128), cfg)
    np.testing.assert_allclose(rooms.half_size, 4.0)
    o = rooms.obstacles
    area = jnp.where(o.is_circle, jnp.pi * o.half[..., 0] ** 2, 4 * o.half[..., 0] * o.half[..., 1])
    summed = np.asarray(jnp.sum(jnp.where(o.active, area, 0.0)[:, 4:], -1))
    dense = summed > 6.0
    assert 0.3 < dense.mean() < 0.7  # rows drawn uniformly
    target = np.where(dense, 0.15, 0.05) * 64.0
    assert np.all(summed <= target + 1e-4)
    assert np.all(summed >= target - 1.0)  # the next candidate (<= 1 m^2) would have overshot
    trap_slots = np.asarray(o.active[:, 4:13])
    assert not trap_slots[~dense].any()
    assert trap_slots[dense, :2].all()  # trap 0: base and first arm (U traps add a second arm)
    segs = np.array([_wall_segments(_index(rooms, i)) for i in np.flatnonzero(dense)])
    assert segs.min() >= 2


def _placement_clearances(o, first: int):
    """For each active slot i >= first (placed in slot order): the distance from its centre to
    the exact shapes of the slots before it (walls excluded) minus its bounding radius (m)."""
    reach = np.where(o.is_circle, o.half[:, 0], np.linalg.norm(o.half, axis=-1))
    d = np.asarray(geometry.obstacle_sdf(o.center, o))  # (K, K): centre i to shape j
    idx = np.arange(K)
    before = (idx[None, :] < idx[:, None]) & (idx[None, :] >= 4)
    nearest = np.where(before, d, np.inf).min(-1)
    keep = np.asarray(o.active) & (idx >= first)
    return (nearest - reach)[keep]


def test_training_room_obstacle_gap_keeps_obstacles_apart():
    # With obstacle_gap, every box/pillar's bounding circle clears the traps and the obstacles
    # placed before it by the gap; the overlapping default does not (so the check can fail).
    gap = 0.05
    cfg = SceneConfig(grid=(1, 1), coverage=(0.15, 0.15), room_size=(8.0, 8.0), obstacle_gap=gap)
    keys = jax.random.split(jax.random.PRNGKey(5), 8)
    sep, _ = _rooms(keys, cfg)
    lap, _ = _rooms(keys, SceneConfig(grid=(1, 1), coverage=(0.15, 0.15), room_size=(8.0, 8.0)))
    first = 4 + 9  # after the walls and the trap segments
    sep_clr = np.concatenate([_placement_clearances(_index(sep, i).obstacles, first) for i in range(8)])
    lap_clr = np.concatenate([_placement_clearances(_index(lap, i).obstacles, first) for i in range(8)])
    assert sep_clr.min() >= gap - 1e-4 and lap_clr.min() < 0.0
    o = sep.obstacles
    area = jnp.where(o.is_circle, jnp.pi * o.half[..., 0] ** 2, 4 * o.half[..., 0] * o.half[..., 1])
    summed = np.asarray(jnp.sum(jnp.where(o.active, area, 0.0)[:, first:], -1))
    assert np.all(summed <= 0.15 * 64.0 + 1e-4) and summed.mean() > 0.5 * 0.15 * 64.0
    for x, y in zip(jax.tree.leaves(sep), jax.tree.leaves(_rooms(keys, cfg)[0])):  # same keys, same rooms
        np.testing.assert_array_equal(x, y)


def _boundary_points(o, i, n=64):
    """(n, 2) points on obstacle i's outline: a circle's rim or a box's four sides."""
    c, h, yaw = np.asarray(o.center[i]), np.asarray(o.half[i]), float(o.yaw[i])
    if bool(o.is_circle[i]):
        a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        return c + h[0] * np.stack([np.cos(a), np.sin(a)], -1)
    corners = h * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    t = np.linspace(0.0, 1.0, n // 4, endpoint=False)[:, None]
    local = np.concatenate([a + t * (b - a) for a, b in zip(corners, np.roll(corners, -1, axis=0))])
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    return c + local @ rot.T


def _nearest_neighbour_gaps(scene):
    """Per box or pillar of an arena: its distance (m) to the nearest other obstacle, arena walls aside."""
    o = scene.obstacles
    active, thin = np.asarray(o.active), np.asarray(o.half).min(-1) <= 0.05 + 1e-6
    gaps = []
    for i in np.flatnonzero(active & ~thin):
        if i < scenes.N_WALLS:
            continue
        others = o._replace(active=jnp.asarray(active & (np.arange(K) != i) & (np.arange(K) >= scenes.N_WALLS)))
        gaps.append(float(geometry.scene_sdf(jnp.asarray(_boundary_points(o, i)), others).min()))
    return np.array(gaps)


def test_eval_arena_gap_keeps_boxes_and_pillars_apart():
    # Placement works on a 0.05 m grid, so a gap holds to within one cell; the default 0.05 m
    # gap leaves neighbours closer than 0.4 m (so the check can fail). The coverage still
    # meets medium's target.
    wide = [scenes.eval_arena(s, "medium", CFG, min_gap=0.4)[0] for s in range(3)]
    default = [scenes.eval_arena(s, "medium", CFG)[0] for s in range(3)]
    assert min(_nearest_neighbour_gaps(a).min() for a in wide) >= 0.4 - 0.05 - 1e-3
    assert min(_nearest_neighbour_gaps(a).min() for a in default) < 0.4 - 0.05 and scenes.ARENA_GAP == 0.05
    for a in wide:
        assert abs(scenes.coverage(a) - 0.12) <= scenes.COVERAGE_TOLERANCE * 0.12 + 0.005, scenes.coverage(a)


def test_eval_arena_traps_override_keeps_the_coverage():
    # Hard arenas without traps: no 0.1 m wall segments, and boxes and pillars make up the
    # coverage; with 5 traps, at least 10 segments (U traps have 3, L traps 2). Outside
    # 0..TRAPS_MAX is an error.
    none = [scenes.eval_arena(s, "hard", CFG, n_traps=0)[0] for s in range(2)]
    many = [scenes.eval_arena(s, "hard", CFG, n_traps=5)[0] for s in range(2)]
    assert [_wall_segments(a) for a in none] == [0, 0]
    assert min(_wall_segments(a) for a in many) >= 10
    for a in none + many:
        assert abs(scenes.coverage(a) - 0.20) <= scenes.COVERAGE_TOLERANCE * 0.20 + 0.005, scenes.coverage(a)
    default, _ = scenes.eval_arena(0, "hard", CFG)
    same, _ = scenes.eval_arena(0, "hard", CFG, n_traps=scenes.TRAPS["hard"])
    np.testing.assert_array_equal(np.asarray(default.obstacles.center), np.asarray(same.obstacles.center))
    with pytest.raises(ValueError, match=f"valid: 0..{scenes.TRAPS_MAX}"):
        scenes.eval_arena(0, "hard", CFG, n_traps=scenes.TRAPS_MAX + 1)
