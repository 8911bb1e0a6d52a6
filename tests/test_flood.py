"""JAX free-space components against scipy's labelling, and training rooms whose goals are reachable."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from scipy import ndimage

from seanav_jax.config import PRESETS, SceneConfig
from seanav_jax.envs import flood, path_guide, scenes
from seanav_jax.envs.occupancy import reachable

_labels = jax.jit(flood.component_labels, static_argnums=1)


def _same_partition(ours: np.ndarray, ref: np.ndarray, free: np.ndarray) -> bool:
    """Both labellings split the free cells into the same sets."""
    pairs = {(a, b) for a, b in zip(ours[free], ref[free])}
    return len(pairs) == len({a for a, _ in pairs}) == len({b for _, b in pairs})


def test_component_labels_match_scipy():
    rng = np.random.default_rng(0)
    for density in (0.3, 0.45, 0.6):  # around the percolation threshold: many components
        free = rng.random((40, 40)) > density
        ours = np.asarray(_labels(jnp.asarray(free), 4 * 40 * 40))
        ref, _ = ndimage.label(free)  # 4-connectivity by default
        assert _same_partition(ours, ref, free)
        assert np.all(ours[~free] == free.size)
        # each label is the smallest flat index of its component
        flat = np.arange(free.size).reshape(free.shape)
        for lab in np.unique(ours[free]):
            assert lab == flat[ours == lab].min()


def test_component_labels_hand_example():
    free = np.array([[1, 1, 0, 1],
                     [0, 1, 0, 1],
                     [1, 0, 0, 1]], bool)
    expect = np.array([[0, 0, 12, 3],
                       [12, 0, 12, 3],
                       [8, 12, 12, 3]])
    np.testing.assert_array_equal(_labels(jnp.asarray(free), 100), expect)


def test_free_space_grid_sizes_and_walls():
    cfg = SceneConfig(grid=(1, 1), coverage=(0.0, 0.0), room_size=(6.0, 6.0))
    scene, _ = jax.jit(scenes.training_room, static_argnums=1)(jax.random.PRNGKey(0), cfg)
    g = jax.jit(flood.free_space_grid, static_argnums=(2, 3))(scene.obstacles, 4.0, 80, 0.3)  # 0.1 m cells
    assert g.free.shape == (80, 80)
    np.testing.assert_allclose(np.asarray(g.centers)[0, :2], [[-3.95, -3.95], [-3.85, -3.95]], atol=1e-6)
    inside = np.all(np.abs(np.asarray(g.centers)) < 3.0 - 0.05 - 0.3, axis=-1)  # empty room's interior
    lab = np.asarray(g.label)
    assert len(np.unique(lab[inside])) == 1  # one component inside the walls
    outside = np.any(np.abs(np.asarray(g.centers)) > 3.0 + 0.1 + 0.3 + 0.05, axis=-1)
    assert not set(np.unique(lab[outside])) & set(np.unique(lab[inside]))  # walls separate them
    assert int(np.asarray(g.size)[inside][0]) == int(np.sum(lab == lab[inside][0]))


def test_training_goals_are_reachable():
    cfg = SceneConfig()
    rooms, trials = jax.jit(jax.vmap(scenes.training_room, in_axes=(0, None)), static_argnums=1)(
        jax.random.split(jax.random.PRNGKey(3), 64), cfg)
    rooms, trials = jax.tree.map(np.asarray, rooms), jax.tree.map(np.asarray, trials)
    ok = [reachable(jax.tree.map(lambda x: x[i], rooms).obstacles, rooms.half_size[i], trials.start[i, :2],
                    trials.goal[i], radius=0.3, resolution=0.05) for i in range(64)]
    assert np.mean(ok) >= 0.94  # the scene-file reachability, at 0.05 m; 0.78 without goal_reachable


def _component_reach(cfg: SceneConfig, n: int) -> np.ndarray:
    """(n,) whether each training room's start and goal share a free component of the room's grid."""
    def one(k):
        scene, trial = scenes.training_room(k, cfg)
        h, m = scene.half_size[0], cfg.reach_cells
        grid = flood.free_space_grid(scene.obstacles, h, m, cfg.reach_radius)
        s, g = path_guide.cell_index(trial.start[:2], h, m), path_guide.cell_index(trial.goal, h, m)
        return grid.label[s[0], s[1]] == grid.label[g[0], g[1]]

    return np.asarray(jax.jit(jax.vmap(one))(jax.random.split(jax.random.PRNGKey(0), n)))


def test_reachable_fallback_keeps_far_goals_in_the_start_component():
    # the fan preset's rooms: obstacles 5 cm apart and goals >= 5 m away; many rooms' largest
    # component holds no cell that far, and the candidate point that stands in is often cut off
    fan = PRESETS["fan"].env.scene
    assert np.mean(_component_reach(fan, 48)) < 0.9
    assert np.all(_component_reach(dataclasses.replace(fan, reachable_fallback=True), 48))


def _rooms(n: int):
    rooms, _ = jax.jit(jax.vmap(scenes.training_room, in_axes=(0, None)), static_argnums=1)(
        jax.random.split(jax.random.PRNGKey(5), n), SceneConfig())
    return rooms


def test_grid_sdf_equals_scene_sdf():
    from seanav_jax.envs import geometry

    rooms = _rooms(4)
    pts = jax.random.uniform(jax.random.PRNGKey(1), (4, 500, 2), minval=-6.0, maxval=6.0)
    ours = jax.jit(jax.vmap(flood.grid_sdf))(pts, rooms.obstacles)
    ref = jax.jit(jax.vmap(geometry.scene_sdf))(pts, rooms.obstacles)
    np.testing.assert_allclose(np.asarray(ours), np.asarray(ref), rtol=0, atol=1e-6)  # fusion moves the last bit
    assert np.any(np.asarray(ref) < 0) and np.any(np.asarray(ref) > 1)  # points inside and far from obstacles


def test_free_space_grid_needs_no_cell_by_obstacle_table():
    """Vmapped over envs, the grid's scratch memory stays below one (envs, cells, K) float table:
    the reset of the paper preset's 3 x 1280 envs once needed 16 GiB for it."""
    envs, n = 256, 64
    obstacles = _rooms(envs).obstacles
    grid = jax.jit(jax.vmap(lambda o: flood.free_space_grid(o, 5.0, n, 0.3).size))
    temp = grid.lower(obstacles).compile().memory_analysis().temp_size_in_bytes
    table = envs * n * n * obstacles.active.shape[-1] * 4
    assert temp < table / 4, (temp, table)
