"""Training goals that need a detour (SceneConfig.detour_goal_*) and the training rooms'
obstacle sizes (SceneConfig.box_side, pillar_radius, box_fraction)."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import PRESETS, SceneConfig
from seanav_jax.envs import flood, scenes
from seanav_jax.experiments.failures import detour_ratios

EVAL_SIZES = dict(box_side=(0.5, 1.3), pillar_radius=(0.15, 0.35), box_fraction=0.75)


def _wall_grid(n: int = 8):
    """An 8 x 8 grid over [-4, 4]^2 m (1 m cells) with a wall in column 4 from row 0 to row 5:
    from the start cell (row 2, col 2) the cell (2, 6) lies behind it, (7, 2) does not."""
    free = np.ones((n, n), bool)
    free[:6, 4] = False
    centers = flood.cell_centers(n, 4.0)
    z = jnp.zeros((n, n))
    return flood.CellGrid(centers=centers, sdf=z, free=jnp.asarray(free), label=z.astype(jnp.int32),
                          size=z.astype(jnp.int32))


def _flat(r, c, n=8):
    return r * n + c


def _pick(share, d_min, cells, i_g=0, key=0):
    grid = _wall_grid()
    start = grid.centers[2, 2]
    d_cell = np.zeros(64, bool)
    for r, c in cells:
        d_cell[_flat(r, c)] = True
    cfg = SceneConfig(reach_cells=8, detour_goal_share=share, detour_goal_min=d_min)
    g_cell = jnp.zeros(64, bool).at[i_g].set(True)
    straight = jnp.linalg.norm(grid.centers.reshape(-1, 2) - start, axis=-1)
    i, found = scenes._detour_goal_cell(jax.random.PRNGKey(key), grid, 4.0, start, straight, jnp.asarray(d_cell),
                                        g_cell, jnp.int32(i_g), cfg)
    return int(i), np.asarray(found)


def test_detour_goal_cell_takes_the_cell_behind_the_wall():
    # (2, 6): straight 4 m; round the wall's end at row 6: 2 + 4 sqrt2 + ... > 1.5 x 4 m.
    # (7, 2): straight 5 m, path 5 m (ratio 1).
    for key in range(5):
        i, found = _pick(1.0, 1.5, [(2, 6), (7, 2)], key=key)
        assert i == _flat(2, 6)
        assert found[_flat(2, 6)] and found[_flat(7, 2)] and found.sum() == 2


def test_detour_goal_cell_without_a_cell_over_the_ratio_takes_the_largest_ratio():
    # nothing reaches 5x; (2, 6) still has the larger ratio of the two
    assert _pick(1.0, 5.0, [(2, 6), (7, 2)])[0] == _flat(2, 6)
    # a single open cell: it is the largest ratio
    assert _pick(1.0, 5.0, [(7, 2)])[0] == _flat(7, 2)


def test_detour_goal_cell_share_zero_and_no_cell_keep_the_plain_goal():
    i, found = _pick(0.0, 1.5, [(2, 6)], i_g=5)
    assert i == 5 and found.sum() == 1 and found[5]
    i, found = _pick(1.0, 1.5, [], i_g=5)
    assert i == 5 and found.sum() == 1 and found[5]


def test_detour_share_is_drawn_per_room():
    picks = [_pick(0.5, 1.5, [(2, 6)], i_g=_flat(7, 2), key=k)[0] for k in range(40)]
    took = np.mean([p == _flat(2, 6) for p in picks])
    assert 0.25 < took < 0.75, took


def _draw(cfg, n, seed=3):
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    return jax.device_get(jax.jit(jax.vmap(scenes.training_room, in_axes=(0, None)), static_argnums=1)(keys, cfg))


def test_detour_goals_need_longer_paths_by_the_reference_planner():
    # the goals' detour measured by occupancy.geodesic_length (5 cm grid), not the reach grid
    base = dataclasses.replace(PRESETS["fan"].env.scene, reachable_fallback=True, **EVAL_SIZES)
    plain = detour_ratios(*_draw(base, 40))
    detour = detour_ratios(*_draw(dataclasses.replace(base, detour_goal_share=1.0), 40))
    assert np.mean(np.isfinite(detour)) >= 0.95  # the goal lies in the start's component
    assert np.mean(detour >= 1.1) > np.mean(plain >= 1.1) + 0.25, (np.mean(detour >= 1.1), np.mean(plain >= 1.1))


def test_detour_settings_leave_rooms_unchanged_while_the_share_is_zero():
    cfg = PRESETS["fan"].env.scene
    a_rooms, a_trials = _draw(cfg, 4)
    b_rooms, b_trials = _draw(dataclasses.replace(cfg, detour_goal_min=2.0, detour_goal_distance=1.0), 4)
    for x, y in zip(jax.tree.leaves((a_rooms, a_trials)), jax.tree.leaves((b_rooms, b_trials))):
        np.testing.assert_array_equal(x, y)


def test_training_obstacles_take_the_configured_sizes():
    cfg = dataclasses.replace(SceneConfig(), **EVAL_SIZES)
    rooms, _ = _draw(cfg, 6)
    o = rooms.obstacles
    first = scenes.N_WALLS + 3 * 3  # walls, then the trap segments (max_traps = 3)
    on = o.active[:, first:]
    circle, half = o.is_circle[:, first:], o.half[:, first:]
    assert on.sum() > 20
    radii = half[on & circle][:, 0]
    boxes = half[on & ~circle]
    assert radii.size and boxes.size
    assert np.all((radii >= 0.15 - 1e-6) & (radii <= 0.35 + 1e-6))
    assert np.all((boxes >= 0.25 - 1e-6) & (boxes <= 0.65 + 1e-6))
    default = _draw(SceneConfig(), 6)[0].obstacles
    d_on = default.active[:, first:] & ~default.is_circle[:, first:]
    assert np.min(default.half[:, first:][d_on]) < 0.25  # the default boxes are smaller


@pytest.mark.parametrize("changes, word", [
    (dict(detour_goal_share=1.5), "detour_goal_share"),
    (dict(detour_goal_share=-0.1), "detour_goal_share"),
    (dict(detour_goal_min=0.9), "detour_goal_min"),
    (dict(detour_goal_distance=-1.0), "detour_goal_distance"),
    (dict(detour_goal_share=0.5, goal_reachable=False), "goal_reachable"),
    (dict(box_side=(1.0, 0.5)), "box_side"),
    (dict(pillar_radius=(0.0, 0.2)), "pillar_radius"),
    (dict(box_fraction=1.2), "box_fraction"),
])
def test_bad_settings_are_one_line_errors(changes, word):
    with pytest.raises(ValueError, match=word) as err:
        SceneConfig(**changes)
    msg = str(err.value)
    assert "\n" not in msg and ("valid" in msg or "needs" in msg)
