"""Scene generators: the training rooms (pure JAX) and the evaluation arenas (host numpy).

Every scene is centred on the origin and holds ``SceneConfig.max_obstacles`` (K) slots:
slots 0-3 are the border walls (boxes whose inner faces lie at +-half_size), the others
obstacles or inactive slots parked at ``types.PARK_XY`` (evaluation arenas and loaded
files pack their obstacles first; training rooms keep fixed candidate slots). Lengths are metres, angles
radians, coverage a fraction of the interior floor.
"""
from __future__ import annotations

import math
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from seanav_jax.config import SceneConfig
from seanav_jax.envs import flood, geometry, path_guide
from seanav_jax.envs.occupancy import obstacle_sdf_window, grid_info, sample_reachable_trials, sdf_grid
from seanav_jax.envs.types import PARK_XY, Obstacles, Scene, Trial, empty_obstacles

N_WALLS = 4
DIFFICULTIES = {"easy": 0.05, "medium": 0.12, "hard": 0.20}  # target floor coverage
TRAPS = {"easy": 0, "medium": 2, "hard": 3}  # concave U/L wall traps per evaluation arena
TRAPS_MAX = 6  # traps an arena may be asked for (evaluate --traps); each takes up to 3 of the K slots
# OPEN: the paper gives no arena parameters. Boxes and pillars of the evaluation arenas keep at
# least this many m from each other, so neighbours can close a passage (evaluate --arena-gap).
ARENA_GAP = 0.05
COVERAGE_TOLERANCE = 0.05  # relative: an arena's coverage is within +-5 % of its difficulty's target


# --------------------------------------------------------------------------- shared parts

def arena_walls(half_size, thickness: float, xp=np):
    """The 4 border walls of an arena of half size (2,) m -> center (4, 2), half (4, 2).

    Order: -x, +x, -y, +y. Inner faces at +-half_size; the walls overlap at the corners.
    ``xp`` is numpy or jax.numpy (the latter for traced half sizes).
    """
    hx, hy = half_size[0], half_size[1]
    t = thickness
    zero = hx * 0.0
    center = xp.stack([xp.stack([-(hx + t / 2), zero]), xp.stack([hx + t / 2, zero]),
                       xp.stack([zero, -(hy + t / 2)]), xp.stack([zero, hy + t / 2])])
    half = xp.stack([xp.stack([zero + t / 2, hy + t]), xp.stack([zero + t / 2, hy + t]),
                     xp.stack([hx + t, zero + t / 2]), xp.stack([hx + t, zero + t / 2])])
    return center, half


def trap_segments(xp, center, theta, base, arm1, arm2, is_u, thickness: float):
    """Wall segments of concave traps: a base with one (L) or two (U) arms at its ends.

    center (..., 2) m is the centre of the trap's bounding box, theta (...) rad its
    orientation, base/arm1/arm2 (...) m the segment lengths, is_u (...) bool.
    Returns center (..., 3, 2), half (..., 3, 2), yaw (..., 3), used (..., 3) bool
    (segment 2 is the second arm, used by U traps only). Segments touch, never overlap.
    """
    t = thickness
    arm_max = xp.where(is_u, xp.maximum(arm1, arm2), arm1)
    oy = -(arm_max + t) / 2 + t / 2  # shifts the bounding box centre to the origin
    xa = base / 2 - t / 2
    lx = xp.stack([0.0 * base, xa, -xa], axis=-1)
    ly = xp.stack([0.0 * base, t / 2 + arm1 / 2, t / 2 + arm2 / 2], axis=-1) + oy[..., None]
    c, s = xp.cos(theta)[..., None], xp.sin(theta)[..., None]
    seg_c = xp.stack([c * lx - s * ly, s * lx + c * ly], axis=-1) + center[..., None, :]
    seg_h = xp.stack([xp.stack([base / 2, arm1 * 0 + t / 2, arm2 * 0 + t / 2], axis=-1),
                      xp.stack([base * 0 + t / 2, arm1 / 2, arm2 / 2], axis=-1)], axis=-1)
    seg_yaw = xp.broadcast_to(theta[..., None], seg_c.shape[:-1])
    used = xp.stack([is_u | True, is_u | True, is_u], axis=-1)
    return seg_c, seg_h, seg_yaw, used


def trap_bounding_radius(base, arm_max, thickness: float):
    """Radius (m) of the circle about a trap's bounding-box centre that holds the trap."""
    return ((base / 2) ** 2 + ((arm_max + thickness) / 2) ** 2) ** 0.5


def assemble_scene(half_size, center, half, yaw, is_circle, scene_cfg: SceneConfig = SceneConfig()) -> Scene:
    """A walled Scene from host obstacle lists (n <= K - 4 of them): center (n, 2), half (n, 2),
    yaw (n,), is_circle (n,); half_size (2,) m. Leaves are jax float32 / bool arrays."""
    k = scene_cfg.max_obstacles
    n = len(yaw)
    if n > k - N_WALLS:
        raise ValueError(f"{n} obstacles do not fit {k - N_WALLS} slots (SceneConfig.max_obstacles - 4 walls)")
    hs = np.asarray(half_size, np.float64).reshape(2)
    wc, wh = arena_walls(hs, scene_cfg.wall_thickness)
    o = {f: np.array(v) for f, v in empty_obstacles(k)._asdict().items()}
    sl = slice(N_WALLS, N_WALLS + n)
    o["center"][:N_WALLS], o["half"][:N_WALLS], o["active"][:N_WALLS] = wc, wh, True
    if n:
        o["center"][sl] = np.asarray(center, np.float64).reshape(n, 2)
        o["half"][sl] = np.asarray(half, np.float64).reshape(n, 2)
        o["yaw"][sl] = np.asarray(yaw, np.float64).reshape(n)
        o["is_circle"][sl] = np.asarray(is_circle, bool).reshape(n)
        o["active"][sl] = True
        o["yaw"][sl] = np.where(o["is_circle"][sl], 0.0, o["yaw"][sl])
    obstacles = Obstacles(**{f: jnp.asarray(v) for f, v in o.items()})
    return Scene(obstacles=obstacles, half_size=jnp.asarray(hs, jnp.float32), origin=jnp.zeros(2, jnp.float32))


def _stack(trees):
    """Stack a list of pytrees with numpy leaves into one with a leading axis (jax arrays)."""
    return jax.tree.map(lambda *xs: jnp.asarray(np.stack([np.asarray(x) for x in xs])), *trees)


# --------------------------------------------------------------------------- training rooms

def training_room(key: jax.Array, scene_cfg: SceneConfig = SceneConfig(), *, row: jax.Array | None = None,
                  path_field: bool = False, path_clearance: float = 0.0, n_candidates: int = 32,
                  trap_segment=(1.0, 3.0), max_traps: int = 3, trap_thickness: float = 0.1) -> tuple[Scene, Trial]:
    """One training room and its trial, drawn in JAX (jittable, vmappable over ``key``).

    A cell (row, col) of ``scene_cfg.grid`` is drawn uniformly (``row``, an int in
    [0, grid rows), fixes the row, as the curriculum does; the draw is the same): the row sets the target
    coverage (``scene_cfg.coverage``, linear), the column the square room side
    (``scene_cfg.room_size``, linear). Rooms with coverage >= ``trap_min_coverage`` get
    1..max_traps U/L traps of 0.1 m wall segments 1-3 m long. Then K - 4 - 3 max_traps
    candidate boxes (sides ``scene_cfg.box_side`` m, random yaw; a share ``box_fraction``, raised in
    rooms whose target the default mix could not reach) and pillars (radius
    ``pillar_radius`` m) are drawn, and the leading ones whose cumulative area (traps
    included) stays <= the target are switched on; they may overlap. Obstacles stay
    inside the room. The largest dense rooms can run out of slots (K = 64 gives ~23 m^2).
    With ``goal_reachable`` the start (x, y, yaw) is a uniform cell centre of the largest
    free component for a disc of ``reach_radius`` m (``flood.free_space_grid``) with scene
    sdf >= ``start_clearance``, and the goal one of the same component also >=
    ``min_goal_distance`` from the start. Otherwise, or where there is no such cell, they are
    the first of ``n_candidates`` uniform points with that clearance (and distance), else
    the one of largest clearance (the goal preferring points far enough from the start).
    With ``detour_goal_share`` > 0 that share of goals is drawn among the component's clear cells
    ``detour_goal_distance`` m away by its detour (``_detour_goal_cell``).
    With ``path_field`` the trial also carries the shortest-path distance from every cell of
    that grid to the goal (``Trial.path``, for ``reward.guide_path``), steps within
    ``path_clearance`` m of an obstacle costing more (``path_guide.clearance_weight``).
    """
    k = scene_cfg.max_obstacles
    t = scene_cfg.wall_thickness
    n_trap_slots = 3 * max_traps
    n_free = k - N_WALLS - n_trap_slots
    if n_free < 1:
        raise ValueError(f"max_obstacles={k} leaves no slot for obstacles beside 4 walls and {n_trap_slots} trap segments")
    f32 = jnp.float32
    box_side, pillar_radius, box_fraction = scene_cfg.box_side, scene_cfg.pillar_radius, scene_cfg.box_fraction
    n_u = 3 + max_traps * 7 + n_free * 7 + 4 * n_candidates + 1
    key, k_goal = jax.random.split(key)
    if scene_cfg.obstacle_gap >= 0.0:
        k_goal, k_sep = jax.random.split(k_goal)
    u = jax.random.uniform(key, (n_u,), f32)  # one draw, sliced below: cheap under vmap
    pos = [0]

    def take(*shape):
        n = math.prod(shape)
        out = u[pos[0]:pos[0] + n].reshape(shape)
        pos[0] += n
        return out

    def between(lo_hi, *shape):
        return lo_hi[0] + (lo_hi[1] - lo_hi[0]) * take(*shape)

    gr, gc = scene_cfg.grid
    row_drawn = jnp.minimum(jnp.floor(take() * gr), gr - 1)
    row = row_drawn if row is None else jnp.clip(jnp.asarray(row, f32), 0, gr - 1)
    col = jnp.minimum(jnp.floor(take() * gc), gc - 1)
    c0, c1 = scene_cfg.coverage
    s0, s1 = scene_cfg.room_size
    cov = c0 + (c1 - c0) * row / max(gr - 1, 1)
    side = s0 + (s1 - s0) * col / max(gc - 1, 1)
    h = side / 2
    target = cov * side * side
    half_size = jnp.stack([h, h])

    # Concave traps.
    n_traps = jnp.where(cov >= scene_cfg.trap_min_coverage - 1e-6,
                        1 + jnp.minimum(jnp.floor(take() * max_traps), max_traps - 1), 0)
    trap_on = jnp.arange(max_traps) < n_traps
    base, arm1, arm2 = between(trap_segment, 3, max_traps)
    is_u = take(max_traps) < 0.5
    theta = between((-math.pi, math.pi), max_traps)
    arm_max = jnp.where(is_u, jnp.maximum(arm1, arm2), arm1)
    lim = jnp.maximum(h - trap_bounding_radius(base, arm_max, trap_thickness), 0.0)
    t_center = between((-1.0, 1.0), max_traps, 2) * lim[:, None]
    seg_c, seg_h, seg_yaw, used = trap_segments(jnp, t_center, theta, base, arm1, arm2, is_u, trap_thickness)
    seg_on = (used & trap_on[:, None]).reshape(-1)
    seg_c, seg_h, seg_yaw = seg_c.reshape(-1, 2), seg_h.reshape(-1, 2), seg_yaw.reshape(-1)
    trap_area = jnp.sum(jnp.where(seg_on, 4.0 * seg_h[:, 0] * seg_h[:, 1], 0.0))

    # Boxes and pillars.
    # Where n_free candidates of the default mix could not reach the target (large dense
    # rooms), raise the share of boxes (the larger shapes) just enough.
    mean_box = ((box_side[0] + box_side[1]) / 2) ** 2
    mean_pillar = math.pi * (((pillar_radius[0] + pillar_radius[1]) / 2) ** 2 + (pillar_radius[1] - pillar_radius[0]) ** 2 / 12)
    need = 1.15 * jnp.maximum(target - trap_area, 0.0) / n_free
    p_box = jnp.clip(jnp.maximum(box_fraction, (need - mean_pillar) / (mean_box - mean_pillar)), 0.0, 1.0)
    circle = take(n_free) >= p_box
    sides = between(box_side, n_free, 2)
    r = between(pillar_radius, n_free)
    b_half = jnp.where(circle[:, None], r[:, None] * jnp.ones((1, 2), f32), sides / 2)
    area = jnp.where(circle, jnp.pi * r * r, sides[:, 0] * sides[:, 1])
    reach = jnp.where(circle, r, jnp.linalg.norm(b_half, axis=-1))
    b_center = between((-1.0, 1.0), n_free, 2) * jnp.maximum(h - reach, 0.0)[:, None]
    b_yaw = jnp.where(circle, 0.0, between((-math.pi, math.pi), n_free))
    b_on = trap_area + jnp.cumsum(area) <= target
    if scene_cfg.obstacle_gap >= 0.0:
        b_center, b_half, b_yaw, circle, b_on = _separated_obstacles(
            k_sep, scene_cfg.obstacle_gap, n_free, h, jnp.maximum(target - trap_area, 0.0), p_box,
            box_side, pillar_radius, Obstacles(seg_c, seg_h, seg_yaw, jnp.zeros_like(seg_on), seg_on,
                                               jnp.zeros_like(seg_c)))

    w_c, w_h = arena_walls(half_size, t, jnp)
    active = jnp.concatenate([jnp.ones(N_WALLS, bool), seg_on, b_on])
    center = jnp.concatenate([w_c, seg_c, b_center])
    obstacles = Obstacles(
        center=jnp.where(active[:, None], center, PARK_XY).astype(f32),
        half=jnp.where(active[:, None], jnp.concatenate([w_h, seg_h, b_half]), 0.1).astype(f32),
        yaw=jnp.where(active, jnp.concatenate([jnp.zeros(N_WALLS, f32), seg_yaw, b_yaw]), 0.0).astype(f32),
        is_circle=active & jnp.concatenate([jnp.zeros(N_WALLS + n_trap_slots, bool), circle]),
        active=active,
        velocity=jnp.zeros((k, 2), f32),
    )

    # Start and goal.
    clr = scene_cfg.start_clearance
    span = jnp.maximum(h - clr, 0.0)
    s_pts = between((-1.0, 1.0), n_candidates, 2) * span
    g_pts = between((-1.0, 1.0), n_candidates, 2) * span
    sdf = geometry.scene_sdf(jnp.concatenate([s_pts, g_pts]), obstacles)  # one call: 2-3x faster than two
    s_sdf, g_sdf = sdf[:n_candidates], sdf[n_candidates:]
    s_ok = s_sdf >= clr
    start_xy = s_pts[jnp.where(jnp.any(s_ok), jnp.argmax(s_ok), jnp.argmax(s_sdf))]
    far = jnp.linalg.norm(g_pts - start_xy, axis=-1) >= scene_cfg.min_goal_distance
    g_ok = (g_sdf >= clr) & far
    g_fallback = jnp.argmax(jnp.where(far, g_sdf, g_sdf - 1e3))
    goal = g_pts[jnp.where(jnp.any(g_ok), jnp.argmax(g_ok), g_fallback)]
    grid = None
    if scene_cfg.goal_reachable or path_field:
        grid = flood.free_space_grid(obstacles, h, scene_cfg.reach_cells, scene_cfg.reach_radius)
    if scene_cfg.goal_reachable:
        # Start: a uniform clear cell of the largest free component (no start sealed in a
        # pocket); goal: a uniform clear cell of the same component far enough away. Where
        # there is no such cell, the candidate point above stands in (which may be cut off),
        # or with reachable_fallback the component's farthest clear cell.
        centers = grid.centers.reshape(-1, 2)
        inside = jnp.all(jnp.abs(centers) <= span, axis=-1)  # the free ring outside the walls is no floor
        clear = (grid.sdf >= clr).reshape(-1) & inside
        size = grid.size.reshape(-1)
        label = grid.label.reshape(-1)
        k_s, k_g = jax.random.split(k_goal)
        s_cell = clear & (size == jnp.max(jnp.where(clear, size, 0)))
        i_s = jnp.argmax(jnp.where(s_cell, jax.random.uniform(k_s, clear.shape), -1.0))
        has_start = jnp.any(s_cell)
        start_xy = jnp.where(has_start, centers[i_s], start_xy)
        same = clear & (label == label[i_s]) & has_start  # clear cells of the start's component
        dist = jnp.linalg.norm(centers - start_xy, axis=-1)
        g_cell = same & (dist >= scene_cfg.min_goal_distance)
        i_g = jnp.argmax(jnp.where(g_cell, jax.random.uniform(k_g, clear.shape), -1.0))
        if scene_cfg.detour_goal_share > 0.0:
            d_cell = same & (dist >= scene_cfg.detour_goal_distance)
            i_g, g_cell = _detour_goal_cell(k_g, grid, h, start_xy, dist, d_cell, g_cell, i_g, scene_cfg)
        fallback = goal
        if scene_cfg.reachable_fallback:  # the component's farthest clear cell, nearer than asked but reachable
            i_far = jnp.argmax(jnp.where(same, dist, -1.0))
            fallback = jnp.where(jnp.any(same), centers[i_far], goal)
        goal = jnp.where(jnp.any(g_cell), centers[i_g], fallback)
    yaw0 = between((-math.pi, math.pi))
    assert pos[0] == n_u, (pos[0], n_u)
    path = None
    if path_field:
        n = scene_cfg.reach_cells
        weight = path_guide.clearance_weight(grid.sdf, path_clearance) if path_clearance > 0.0 else None
        path = path_guide.distance_to_goal(grid.free, path_guide.cell_index(goal, h, n), 2.0 * h / n,
                                           max_iters=4 * n, weight=weight).astype(jnp.float16)
    trial = Trial(start=jnp.concatenate([start_xy, yaw0[None]]).astype(f32), goal=goal.astype(f32), path=path)
    scene = Scene(obstacles=obstacles, half_size=half_size.astype(f32), origin=jnp.zeros(2, f32))
    return scene, trial


def _detour_goal_cell(key: jax.Array, grid, h, start_xy: jax.Array, straight: jax.Array, d_cell: jax.Array,
                      g_cell: jax.Array, i_g: jax.Array, scene_cfg: SceneConfig) -> tuple[jax.Array, jax.Array]:
    """The goal's flat cell index () and the mask (n*n,) bool of the cells it was drawn from.

    With probability ``detour_goal_share`` (where ``d_cell`` (n*n,) bool, the start component's
    clear cells ``detour_goal_distance`` m away, has any): a uniform cell of ``d_cell`` whose
    shortest path from ``start_xy`` over ``grid.free`` is at least ``detour_goal_min`` x its
    straight distance (``straight`` (n*n,) m), or, where none is, the cell of ``d_cell`` with the
    largest such ratio. Else ``i_g`` and ``g_cell`` unchanged."""
    n = scene_cfg.reach_cells
    k_pick, k_cell = jax.random.split(jax.random.fold_in(key, 1))
    path = path_guide.distance_to_goal(grid.free, path_guide.cell_index(start_xy, h, n), 2.0 * h / n,
                                       max_iters=4 * n).reshape(-1)
    ratio = jnp.where(d_cell, path / jnp.maximum(straight, 1e-6), 0.0)  # d_cell: path finite
    detour = d_cell & (ratio >= scene_cfg.detour_goal_min)
    score = jnp.where(detour, 1e3 + jax.random.uniform(k_cell, detour.shape), jnp.where(d_cell, ratio, -1.0))
    take = jnp.any(d_cell) & (jax.random.uniform(k_pick) < scene_cfg.detour_goal_share)
    return jnp.where(take, jnp.argmax(score), i_g), jnp.where(take, d_cell, g_cell)


def _separated_obstacles(key: jax.Array, gap: float, n_slots: int, h, budget, p_box, box_side, pillar_radius,
                         fixed: Obstacles, candidates_per_slot: int = 3):
    """Boxes and pillars that keep ``gap`` m from each other and from ``fixed`` (the traps),
    placed one candidate at a time (random sequential adsorption, as the evaluation arenas),
    until their area reaches ``budget`` m^2 or the ``n_slots`` slots are full.

    A candidate's bounding circle must clear the exact shapes already placed by ``gap``.
    Returns center (n, 2), half (n, 2), yaw (n,), is_circle (n,), on (n,) for n = n_slots.
    """
    f32 = jnp.float32
    m = candidates_per_slot * n_slots
    ku = jax.random.uniform(key, (m, 7), f32)
    circle = ku[:, 0] >= p_box
    sides = box_side[0] + (box_side[1] - box_side[0]) * ku[:, 1:3]
    r = pillar_radius[0] + (pillar_radius[1] - pillar_radius[0]) * ku[:, 3]
    half = jnp.where(circle[:, None], r[:, None] * jnp.ones((1, 2), f32), sides / 2)
    area = jnp.where(circle, jnp.pi * r * r, sides[:, 0] * sides[:, 1])
    reach = jnp.where(circle, r, jnp.linalg.norm(half, axis=-1))
    center = (2.0 * ku[:, 4:6] - 1.0) * jnp.maximum(h - reach, 0.0)[:, None]
    yaw = jnp.where(circle, 0.0, math.pi * (2.0 * ku[:, 6] - 1.0))

    def place(carry, cand):
        slots, n, used = carry
        c, hh, y, circ, a, rr = cand
        placed = Obstacles(*(jnp.concatenate([f, s]) for f, s in zip(fixed, slots)))
        fits = geometry.scene_sdf(c, placed) >= rr + gap
        take = fits & (used + a <= budget) & (n < n_slots)
        new = (c, hh, y, circ, jnp.bool_(True), jnp.zeros(2, f32))
        slots = Obstacles(*(jnp.where(take, f.at[n].set(v), f) for f, v in zip(slots, new)))
        return (slots, n + take, used + jnp.where(take, a, 0.0)), None

    empty = Obstacles(jnp.full((n_slots, 2), PARK_XY, f32), jnp.full((n_slots, 2), 0.1, f32),
                      jnp.zeros(n_slots, f32), jnp.zeros(n_slots, bool), jnp.zeros(n_slots, bool),
                      jnp.zeros((n_slots, 2), f32))
    (slots, _, _), _ = jax.lax.scan(place, (empty, jnp.int32(0), jnp.float32(0.0)),
                                    (center, half, yaw, circle, area, reach))
    return slots.center, slots.half, slots.yaw, slots.is_circle, slots.active


# --------------------------------------------------------------------------- evaluation arenas

def _difficulty_coverage(difficulty: str) -> float:
    if difficulty not in DIFFICULTIES:
        raise ValueError(f"unknown difficulty {difficulty!r}; valid: {', '.join(DIFFICULTIES)}")
    return DIFFICULTIES[difficulty]


def _place(occ, info, parts, gap: float, budget: int | None):
    """Rasterize parts [(center, half, yaw, is_circle)] and add them to ``occ`` unless one comes
    within ``gap`` m of an occupied cell or the new cells exceed ``budget``. Returns cells added or None."""
    wins = []
    for c, hh, y, circ in parts:
        win = obstacle_sdf_window(info, c, hh, y, circ, gap)
        if win is None:
            return None
        rows, cols, d = win
        if np.any(occ[rows, cols] & (d < gap)):
            return None
        wins.append((rows, cols, d < 0.0))
    added = np.zeros_like(occ)
    for rows, cols, inside in wins:
        added[rows, cols] |= inside
    n = int(np.count_nonzero(added))
    if budget is not None and n > budget:
        return None
    occ |= added
    return n


def _eval_layout(rng: np.random.Generator, target: float, n_traps: int, scene_cfg: SceneConfig, half: float,
                 resolution: float, box_side, pillar_radius, box_fraction: float, min_gap: float,
                 trap_gap: float, trap_segment, trap_thickness: float, tolerance: float, max_attempts: int):
    """Non-overlapping obstacles filling ``target`` of a square interior of half side ``half`` m.

    Returns lists center, half, yaw, is_circle (traps first, then boxes and pillars).
    """
    info = grid_info((half, half), resolution)
    occ = np.zeros(info.shape, bool)
    total = occ.size
    lo_cells, hi_cells = (1 - tolerance) * target * total, (1 + tolerance) * target * total
    out = []
    covered = 0
    slots = scene_cfg.max_obstacles - N_WALLS
    for _ in range(n_traps):
        for _ in range(200):
            base, arm1, arm2 = rng.uniform(*trap_segment, 3)
            is_u = bool(rng.random() < 0.5)
            theta = rng.uniform(-math.pi, math.pi)
            arm_max = max(arm1, arm2) if is_u else arm1
            lim = half - trap_bounding_radius(base, arm_max, trap_thickness) - trap_gap
            if lim <= 0:
                continue
            c = rng.uniform(-lim, lim, 2)
            sc, sh, sy, used = trap_segments(np, c, np.float64(theta), np.float64(base), np.float64(arm1),
                                             np.float64(arm2), np.bool_(is_u), trap_thickness)
            parts = [(sc[i], sh[i], float(sy[i]), False) for i in range(3) if used[i]]
            if len(out) + len(parts) > slots:
                break
            n = _place(occ, info, parts, trap_gap, None)
            if n is not None:
                covered += n
                out.extend(parts)
                break
    attempts = 0
    while covered < lo_cells and len(out) < slots and attempts < max_attempts:
        attempts += 1
        if rng.random() < box_fraction:
            hh = rng.uniform(*box_side, 2) / 2
            part = (None, hh, float(rng.uniform(-math.pi, math.pi)), False)
        else:
            r = rng.uniform(*pillar_radius)
            part = (None, np.array([r, r]), 0.0, True)
        reach = part[1][0] if part[3] else float(np.hypot(*part[1]))
        c = rng.uniform(-(half - reach), half - reach, 2)
        part = (c,) + part[1:]
        n = _place(occ, info, [part], min_gap, int(hi_cells - covered))
        if n is not None:
            covered += n
            out.append(part)
    if not out:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0, bool)
    return (np.array([p[0] for p in out]), np.array([p[1] for p in out]), np.array([p[2] for p in out]),
            np.array([p[3] for p in out]))


def eval_arena(seed: int, difficulty: str, scene_cfg: SceneConfig = SceneConfig(), n_trials: int = 1, *,
               size: float = 10.0, min_distance: float = 6.0, clearance: float = 0.5, radius: float = 0.3,
               resolution: float = 0.05, box_side=(0.5, 1.3), pillar_radius=(0.15, 0.35),
               box_fraction: float = 0.75, min_gap: float = ARENA_GAP, trap_gap: float = 0.3,
               trap_segment=(1.0, 3.0), trap_thickness: float = 0.1, tolerance: float = COVERAGE_TOLERANCE,
               max_attempts: int = 3000, max_resamples: int = 20, n_traps: int | None = None) -> tuple[Scene, Trial]:
    """One evaluation arena of ``difficulty`` (easy/medium/hard) and n_trials trials, from an int seed.

    A walled ``size`` x ``size`` m arena: ``n_traps`` (default TRAPS[difficulty]) U/L traps of 0.1 m wall
    segments 1-3 m long (``trap_gap`` m from everything), then boxes (sides ``box_side``
    m) and pillars (radius ``pillar_radius`` m), at least ``min_gap`` m apart, until the
    measured coverage is within ``tolerance`` of DIFFICULTIES[difficulty]. Each trial's
    start (x, y, yaw) and goal are >= ``min_distance`` m apart, have scene sdf >=
    ``clearance`` m and are connected for a disc of ``radius`` m on a ``resolution`` m grid;
    an arena without such pairs is drawn again. Returns the Scene (no leading axis) and a
    Trial with leaves (n_trials, 3) and (n_trials, 2).
    """
    target = _difficulty_coverage(difficulty)
    n_traps = TRAPS[difficulty] if n_traps is None else n_traps
    if not 0 <= n_traps <= TRAPS_MAX:
        raise ValueError(f"n_traps={n_traps}; valid: 0..{TRAPS_MAX}")
    rng = np.random.default_rng(seed)
    half = size / 2
    for _ in range(max_resamples):
        layout = _eval_layout(rng, target, n_traps, scene_cfg, half, resolution, box_side,
                              pillar_radius, box_fraction, min_gap, trap_gap, trap_segment, trap_thickness,
                              tolerance, max_attempts)
        scene = assemble_scene((half, half), *layout, scene_cfg)
        pairs = sample_reachable_trials(scene.obstacles, (half, half), n_trials, rng, min_distance, clearance,
                                        radius, resolution)
        if pairs is not None:
            return scene, Trial(start=jnp.asarray(pairs[0]), goal=jnp.asarray(pairs[1]))
    raise RuntimeError(f"no {difficulty} arena with reachable trials after {max_resamples} draws (seed {seed})")


def trial_seed(seed: int, index: int) -> int:
    """The arena seed of trial ``index`` of a suite drawn with ``seed``."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def eval_suite(difficulty: str, n_trials: int, seed: int = 0, scene_cfg: SceneConfig = SceneConfig(),
               **arena_kwargs) -> tuple[Scene, Trial]:
    """n_trials evaluation arenas with one trial each -> (Scene, Trial) with leading axis n_trials.

    Arena i is ``eval_arena(trial_seed(seed, i), difficulty, scene_cfg)``.
    """
    _difficulty_coverage(difficulty)
    scenes, trials = [], []
    for i in range(n_trials):
        scene, trial = eval_arena(trial_seed(seed, i), difficulty, scene_cfg, 1, **arena_kwargs)
        scenes.append(scene)
        trials.append(Trial(start=trial.start[0], goal=trial.goal[0]))
    return _stack(scenes), _stack(trials)


# --------------------------------------------------------------------------- statistics

def coverage(scene: Scene, resolution: float = 0.05) -> float:
    """Fraction of the interior floor (inside the walls) whose grid cell centres lie inside an
    obstacle; the 4 border walls are excluded. ``scene`` has no leading axis."""
    o = scene.obstacles
    active = np.asarray(o.active, bool).copy()
    active[:N_WALLS] = False
    inner = o._replace(active=active)
    sdf, _ = sdf_grid(inner, np.asarray(scene.half_size), resolution, resolution, np.asarray(scene.origin))
    return float(np.mean(sdf < 0.0))


def _unstack(scenes) -> list[Scene]:
    if isinstance(scenes, Scene):
        if np.ndim(scenes.half_size) == 1:
            return [scenes]
        n = np.shape(scenes.half_size)[0]
        return [jax.tree.map(lambda x, i=i: np.asarray(x)[i], scenes) for i in range(n)]
    return list(scenes)


def scene_stats(scenes: Scene | Sequence[Scene], resolution: float = 0.05) -> dict[str, float]:
    """Mean coverage and mean count of active non-wall obstacles over scenes (a Scene with
    a leading axis, a single Scene, or a sequence of Scenes)."""
    items = _unstack(scenes)
    covs = [coverage(s, resolution) for s in items]
    counts = [int(np.count_nonzero(np.asarray(s.obstacles.active)[N_WALLS:])) for s in items]
    return {"coverage": float(np.mean(covs)), "obstacles": float(np.mean(counts))}
