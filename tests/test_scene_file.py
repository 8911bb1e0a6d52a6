"""The JSON scene format: good files, round trips, sampled trials and bad files."""
import copy
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import SceneConfig
from seanav_jax.envs import geometry, occupancy, scenes
from seanav_jax.envs.scene_file import SceneFormatError, load_scene, sample_trials, save_scene, scene_to_dict

CFG = SceneConfig()
EXAMPLE = {"name": "my_room",
           "arena": {"size": [10.0, 8.0]},
           "obstacles": [{"shape": "box", "center": [1.0, 2.0], "size": [0.6, 1.2], "yaw": 0.3},
                         {"shape": "cylinder", "center": [-2.0, 0.5], "radius": 0.25}],
           "trials": [{"start": [-4.0, -3.0, 0.0], "goal": [4.0, 3.0]}]}


def _assert_trees_equal(a, b):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_example_file_loads(tmp_path):
    path = tmp_path / "room.json"
    path.write_text(json.dumps(EXAMPLE))
    scene, trials, name = load_scene(path, CFG)
    assert name == "my_room"
    np.testing.assert_allclose(scene.half_size, [5.0, 4.0])
    o = scene.obstacles
    assert o.center.shape == (CFG.max_obstacles, 2) and o.center.dtype == jnp.float32
    assert np.asarray(o.active).sum() == 6 and bool(jnp.all(o.active[:6]))
    np.testing.assert_allclose(o.center[4:6], [[1.0, 2.0], [-2.0, 0.5]])
    np.testing.assert_allclose(o.half[4:6], [[0.3, 0.6], [0.25, 0.25]])
    np.testing.assert_allclose(o.yaw[4:6], [0.3, 0.0], atol=1e-7)
    assert list(np.asarray(o.is_circle[4:6])) == [False, True]
    np.testing.assert_allclose(trials.start, [[-4.0, -3.0, 0.0]])
    np.testing.assert_allclose(trials.goal, [[4.0, 3.0]])
    # The walls' inner faces are on the arena border.
    np.testing.assert_allclose(geometry.scene_sdf(jnp.array([[4.9, 0.0], [0.0, -3.8]]), o), [0.1, 0.2], atol=1e-5)
    # Pillar: sdf -r at its centre.
    np.testing.assert_allclose(geometry.scene_sdf(jnp.array([[-2.0, 0.5]]), o), [-0.25], atol=1e-6)


def test_optional_fields_default():
    data = {"arena": {"size": [6.0, 6.0]},
            "obstacles": [{"shape": "box", "center": [0.0, 0.0], "size": [1.0, 1.0]}],
            "trials": [{"start": [-2.0, -2.0], "goal": [2.0, 2.0]}]}
    scene, trials, name = load_scene(data, CFG)
    assert name == "scene"
    assert float(scene.obstacles.yaw[4]) == 0.0 and float(trials.start[0, 2]) == 0.0
    scene, trials, _ = load_scene({"arena": {"size": [6.0, 6.0]}}, CFG)
    assert trials is None and int(np.asarray(scene.obstacles.active).sum()) == 4


def test_round_trip_eval_arena(tmp_path):
    scene, trials = scenes.eval_arena(3, "hard", CFG, n_trials=2)
    data = scene_to_dict(scene, trials, "hard_3")
    json.dumps(data)  # JSON-ready
    scene2, trials2, name = load_scene(copy.deepcopy(data), CFG)
    assert name == "hard_3"
    _assert_trees_equal((scene, trials), (scene2, trials2))
    save_scene(tmp_path / "a.json", scene, trials, "hard_3")
    scene3, trials3, _ = load_scene(str(tmp_path / "a.json"), CFG)
    _assert_trees_equal((scene, trials), (scene3, trials3))
    assert scene_to_dict(scene3, trials3, "hard_3") == data
    prov = {"commit": "abc1234", "command": "evaluate.py --export-scene a.json"}
    save_scene(tmp_path / "b.json", scene, trials, "hard_3", provenance=prov)
    assert json.loads((tmp_path / "b.json").read_text())["provenance"] == prov
    _assert_trees_equal((scene, trials), load_scene(str(tmp_path / "b.json"), CFG)[:2])


def test_round_trip_training_room_and_single_trial():
    # Training rooms leave idle slots between obstacles; a file packs them, so compare the files.
    scene, trial = jax.jit(scenes.training_room, static_argnums=1)(jax.random.PRNGKey(5), CFG)
    data = scene_to_dict(scene, trial, "room")
    scene2, trials2, _ = load_scene(data, CFG)
    assert scene_to_dict(scene2, trials2, "room") == data
    assert int(np.asarray(scene2.obstacles.active).sum()) == int(np.asarray(scene.obstacles.active).sum())
    np.testing.assert_allclose(scene2.obstacles.center[:4], scene.obstacles.center[:4], atol=1e-6)
    np.testing.assert_array_equal(trials2.start, trial.start[None])


def test_sampled_trials_are_reachable():
    data = {k: v for k, v in EXAMPLE.items() if k != "trials"}
    scene, trials, _ = load_scene(data, CFG, n_trials=5, seed=2)
    assert trials.start.shape == (5, 3) and trials.goal.shape == (5, 2)
    for s, g in zip(trials.start[:, :2], trials.goal):
        assert float(jnp.linalg.norm(s - g)) >= 6.0
        assert float(geometry.scene_sdf(jnp.stack([s, g]), scene.obstacles).min()) >= 0.5
        assert occupancy.reachable(scene.obstacles, scene.half_size, s, g, radius=0.3)
    again = sample_trials(scene, 5, seed=2)
    _assert_trees_equal(trials, again)


def test_small_arena_lowers_distance_and_impossible_arena_raises():
    scene, _, _ = load_scene({"arena": {"size": [3.0, 3.0]}}, CFG)
    with pytest.warns(UserWarning, match="too small"):
        trials = sample_trials(scene, 3, seed=0)
    d = np.linalg.norm(np.asarray(trials.start[:, :2] - trials.goal), axis=-1)
    assert np.all(d > 0.5)
    tiny, _, _ = load_scene({"arena": {"size": [0.8, 0.8]}}, CFG)
    with pytest.raises(SceneFormatError, match="no start/goal pair"):
        sample_trials(tiny, 1, seed=0)


def _with(**changes):
    """EXAMPLE with dotted-path changes; a value of ... deletes the key."""
    data = copy.deepcopy(EXAMPLE)
    for path, value in changes.items():
        *head, last = path.split("__")
        node = data
        for p in head:
            node = node[int(p)] if isinstance(node, list) else node[p]
        key = int(last) if isinstance(node, list) else last
        if value is ...:
            del node[key]
        else:
            node[key] = value
    return data


BAD = {
    "unknown top key": ({**EXAMPLE, "obstacle": []}, "obstacle", "valid keys"),
    "top level list": ([EXAMPLE], "top level", "object"),
    "missing arena": (_with(arena=...), "arena", "missing"),
    "arena size negative": (_with(arena__size=[-1.0, 8.0]), "arena.size[0]", "positive number"),
    "arena size length": (_with(arena__size=[10.0]), "arena.size", "[width, height]"),
    "arena size huge": (_with(arena__size=[1e5, 8.0]), "arena.size[0]", "at most"),
    "arena unknown key": (_with(arena__height=3.0), "arena.height", "valid keys"),
    "obstacles not list": (_with(obstacles={"shape": "box"}), "obstacles", "list"),
    "unknown shape": (_with(obstacles__0__shape="sphere"), "obstacles[0].shape", "box, cylinder"),
    "negative radius": (_with(obstacles__1__radius=-0.25), "obstacles[1].radius", "positive number"),
    "radius string": (_with(obstacles__1__radius="big"), "obstacles[1].radius", "positive number"),
    "radius bool": (_with(obstacles__1__radius=True), "obstacles[1].radius", "positive number"),
    "nan center": (_with(obstacles__0__center=[float("nan"), 1.0]), "obstacles[0].center[0]", "finite"),
    "inf yaw": (_with(obstacles__0__yaw=float("inf")), "obstacles[0].yaw", "finite"),
    "zero box size": (_with(obstacles__0__size=[0.0, 1.0]), "obstacles[0].size[0]", "positive number"),
    "missing center": (_with(obstacles__1__center=...), "obstacles[1].center", "missing"),
    "unknown obstacle key": (_with(obstacles__0__colour="red"), "obstacles[0].colour", "valid keys"),
    "radius on box": (_with(obstacles__0__radius=1.0), "obstacles[0].radius", "valid keys"),
    "obstacle outside": (_with(obstacles__0__center=[4.9, 0.0]), "obstacles[0]", "outside the arena"),
    "too many obstacles": (_with(obstacles=[{"shape": "cylinder", "center": [0.0, 0.0], "radius": 0.1}] * 61),
                           "obstacles", "at most 60"),
    "start in obstacle": (_with(trials__0__start=[1.0, 2.0, 0.0]), "trials[0].start", "inside obstacles[0]"),
    "goal outside": (_with(trials__0__goal=[6.0, 0.0]), "trials[0].goal", "outside the arena"),
    "start wrong length": (_with(trials__0__start=[1.0]), "trials[0].start", "[x, y, yaw]"),
    "trials empty": (_with(trials=[]), "trials", "non-empty list"),
    "trial missing goal": (_with(trials__0__goal=...), "trials[0].goal", "missing"),
    "name not string": (_with(name=3), "name", "string"),
    "provenance not object": (_with(provenance="me"), "provenance", "object"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_scene_dicts(case):
    data, field, hint = BAD[case]
    with pytest.raises(SceneFormatError) as e:
        load_scene(data, CFG)
    msg = str(e.value)
    assert "\n" not in msg
    assert field in msg and hint in msg, msg


@pytest.mark.parametrize("text, hint", [
    ('{"arena": {"size": [10, 8]},', "not valid JSON (line 1"),
    ('{"arena": {"size": [Infinity, 8]}}', "arena.size[0]: must be a finite number"),
    ('{"arena": {"size": [10, 8]}, "obstacles": [{"shape": "cylinder", "center": [0, 0], "radius": 1e999}]}',
     "obstacles[0].radius: must be a finite number"),
])
def test_bad_scene_files(tmp_path, text, hint):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(SceneFormatError) as e:
        load_scene(path, CFG)
    msg = str(e.value)
    assert "\n" not in msg and hint in msg and str(path) in msg, msg


def test_missing_and_binary_files(tmp_path):
    with pytest.raises(SceneFormatError, match="file not found"):
        load_scene(tmp_path / "nope.json", CFG)
    path = tmp_path / "bin.json"
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(SceneFormatError, match="not UTF-8"):
        load_scene(path, CFG)
    with pytest.raises(SceneFormatError, match="cannot read"):
        load_scene(tmp_path, CFG)
    with pytest.raises(SceneFormatError, match="path or a parsed JSON dict"):
        load_scene(42, CFG)
    assert issubclass(SceneFormatError, ValueError)
