"""Scenes from meshes (trimesh): known rooms cut at the rays' height come back as the boxes
and pillars they were built from; scenes export to JSON and GLB and load back; bad meshes
get a one-line error."""
import json
import math

import numpy as np
import pytest
import trimesh

from seanav_jax.config import SceneConfig
from seanav_jax.envs.mesh_scene import MeshSceneError, mesh_scene_dict, ray_height, y_up_to_z_up
from seanav_jax.envs.scene_file import SceneFormatError, load_scene, scene_to_dict
from seanav_jax.envs.scene_io import export_scene, load_any_scene
from seanav_jax.envs.scenes import eval_arena

OFFSET = np.array([3.0, -2.0])  # the room's interior centre in mesh coordinates
PILLAR = {"center": [-2.0, 1.0], "radius": 0.3}
BOX = {"center": [1.5, -1.0], "size": [1.2, 0.6], "yaw": 0.4}


def _box(extents, center, yaw=0.0):
    b = trimesh.creation.box(extents=extents)
    b.apply_transform(trimesh.transformations.rotation_matrix(yaw, (0, 0, 1)))
    b.apply_translation(center)
    return b


def _room_mesh():
    """An 8 x 6 m room (0.2 m walls, 1.2 m high) centred at OFFSET, on a floor slab, holding a
    pillar, a rotated box, and a 0.2 m step that stays below the rays."""
    ox, oy = OFFSET
    parts = [_box((0.2, 6.4, 1.2), (ox + sx * 4.1, oy, 0.6)) for sx in (-1, 1)]
    parts += [_box((8.4, 0.2, 1.2), (ox, oy + sy * 3.1, 0.6)) for sy in (-1, 1)]
    pillar = trimesh.creation.cylinder(radius=PILLAR["radius"], height=1.0, sections=48)
    pillar.apply_translation((ox + PILLAR["center"][0], oy + PILLAR["center"][1], 0.5))
    parts.append(pillar)
    parts.append(_box((*BOX["size"], 0.8), (ox + BOX["center"][0], oy + BOX["center"][1], 0.4), BOX["yaw"]))
    parts.append(_box((1.0, 1.0, 0.2), (ox + 2.5, oy + 2.0, 0.1)))
    parts.append(_box((9.0, 7.0, 0.05), (ox, oy, -0.025)))
    return trimesh.util.concatenate(parts)


def _same_box(got, want, tol=1e-3):
    """Boxes equal up to the symmetries of a rectangle (turned by pi, or by pi/2 with sides swapped)."""
    np.testing.assert_allclose(got["center"], want["center"], atol=tol)
    a, b = got["size"]
    yaw = got["yaw"]
    if abs(a - want["size"][0]) > abs(b - want["size"][0]):
        a, b, yaw = b, a, yaw + math.pi / 2
    np.testing.assert_allclose([a, b], want["size"], atol=tol)
    d = (yaw - want.get("yaw", 0.0) + math.pi / 2) % math.pi - math.pi / 2
    assert abs(d) < 2e-3, (got, want)


@pytest.mark.parametrize("ext", ["obj", "stl", "ply", "glb"])
def test_room_mesh_comes_back_as_its_boxes_and_pillar(tmp_path, ext):
    path = tmp_path / f"room.{ext}"
    mesh = _room_mesh()
    if ext == "glb":  # glTF is y-up: the loader turns it back
        mesh.apply_transform(np.linalg.inv(y_up_to_z_up()))
    mesh.export(path)
    data, fit = mesh_scene_dict(path)
    assert fit.walled and abs(fit.height - ray_height()) < 1e-9 and fit.floor == pytest.approx(-0.05)
    np.testing.assert_allclose(data["arena"]["size"], [8.0, 6.0], atol=1e-4)
    np.testing.assert_allclose(fit.offset, OFFSET, atol=1e-4)
    kinds = sorted(o["shape"] for o in data["obstacles"])
    assert kinds == ["box", "cylinder"], data["obstacles"]  # the low step is below the rays
    pillar = next(o for o in data["obstacles"] if o["shape"] == "cylinder")
    box = next(o for o in data["obstacles"] if o["shape"] == "box")
    np.testing.assert_allclose(pillar["center"], PILLAR["center"], atol=1e-3)
    assert abs(pillar["radius"] - PILLAR["radius"]) < 2e-3
    _same_box(box, BOX)
    assert len(fit.parts) == 2 and max(p["area_error"] for p in fit.parts) < 0.01
    scene, trials, name, fit2 = load_any_scene(path, n_trials=2)
    assert name == "room" and trials.goal.shape == (2, 2) and fit2 == fit
    assert "2 parts -> 2 boxes/pillars" in fit.summary()


def test_concave_part_becomes_several_boxes_and_open_floor_plans_use_the_mesh_extent(tmp_path):
    # a U (base 2 m, arms 1.5 m, 0.2 m thick) on a 6 x 5 m floor without walls
    parts = [_box((2.0, 0.2, 1.0), (0.0, -0.65, 0.5)), _box((0.2, 1.5, 1.0), (-0.9, 0.0, 0.5)),
             _box((0.2, 1.5, 1.0), (0.9, 0.0, 0.5)), _box((6.0, 5.0, 0.02), (1.0, 0.5, -0.01))]
    path = tmp_path / "u.stl"
    trimesh.util.concatenate(parts).export(path)
    data, fit = mesh_scene_dict(path)
    assert not fit.walled
    np.testing.assert_allclose(data["arena"]["size"], [6.0, 5.0], atol=1e-6)
    np.testing.assert_allclose(fit.offset, [1.0, 0.5], atol=1e-6)
    assert len(fit.parts) == 1 and len(fit.parts[0]["shapes"]) == 3, fit.parts
    assert fit.parts[0]["area_error"] < 0.02
    area = sum(o["size"][0] * o["size"][1] for o in data["obstacles"])
    assert area == pytest.approx(2.0 * 0.2 + 2 * 0.2 * 1.3, rel=0.02)  # one box per segment, not the U's hull


def test_json_to_glb_to_scene_roundtrip(tmp_path):
    src = {"name": "rt", "arena": {"size": [9.0, 7.0]},
           "obstacles": [{"shape": "box", "center": [1.0, 2.0], "size": [0.6, 1.4], "yaw": 0.3},
                         {"shape": "box", "center": [-3.0, -2.0], "size": [1.0, 0.5], "yaw": 0.0},
                         {"shape": "cylinder", "center": [2.5, -1.5], "radius": 0.35}],
           "trials": [{"start": [-4.0, 3.0, 0.0], "goal": [4.0, -3.0]}]}
    scene, trials, _ = load_scene(src)
    export_scene(tmp_path / "rt.json", scene, trials, "rt")
    again = json.loads((tmp_path / "rt.json").read_text())
    assert again == scene_to_dict(scene, trials, "rt") and len(again["obstacles"]) == 3
    export_scene(tmp_path / "rt.glb", scene, trials, "rt")
    raw = trimesh.load(tmp_path / "rt.glb", force="mesh")
    np.testing.assert_allclose(raw.bounds[:, 1], [0.0, 1.0], atol=1e-6)  # written y-up, as glTF specifies
    back, _, _, fit = load_any_scene(tmp_path / "rt.glb")
    got = scene_to_dict(back)
    np.testing.assert_allclose(got["arena"]["size"], [9.0, 7.0], atol=1e-5)
    np.testing.assert_allclose(fit.offset, [0.0, 0.0], atol=1e-5)
    assert len(got["obstacles"]) == 3
    for want in src["obstacles"]:
        match = min(got["obstacles"], key=lambda o: np.hypot(*np.subtract(o["center"], want["center"])))
        assert match["shape"] == want["shape"]
        if want["shape"] == "box":
            _same_box(match, want)
        else:
            np.testing.assert_allclose(match["center"], want["center"], atol=1e-3)
            assert abs(match["radius"] - want["radius"]) < 1e-3


def test_generated_arena_exports_to_glb_and_loads_back(tmp_path):
    scene, trial = eval_arena(7, "easy", SceneConfig(), 1)
    export_scene(tmp_path / "easy.glb", scene, None, "easy")
    back, _, _, fit = load_any_scene(tmp_path / "easy.glb")
    want, got = scene_to_dict(scene)["obstacles"], scene_to_dict(back)["obstacles"]
    assert len(got) == len(want) > 3
    for w in want:
        g = min(got, key=lambda o: np.hypot(*np.subtract(o["center"], w["center"])))
        assert g["shape"] == w["shape"]
        _same_box(g, w, tol=2e-3) if w["shape"] == "box" else np.testing.assert_allclose(g["radius"], w["radius"], atol=2e-3)
    scene_file = tmp_path / "easy.json"
    export_scene(scene_file, scene, trial, "easy")
    assert load_any_scene(scene_file)[3] is None and len(json.loads(scene_file.read_text())["trials"]) == 1


def _error(path) -> str:
    with pytest.raises(MeshSceneError) as e:
        mesh_scene_dict(path)
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg and isinstance(e.value, SceneFormatError)
    return msg


def test_bad_meshes_get_a_one_line_error_naming_the_problem(tmp_path):
    junk = tmp_path / "junk.glb"
    junk.write_bytes(b"\x00not a mesh at all" * 10)
    assert "cannot read as a GLB mesh" in _error(junk)
    empty = tmp_path / "empty.obj"
    empty.write_text("# nothing here\nv 0 0 0\nv 1 0 0\n")
    assert "no triangles" in _error(empty)
    flat = tmp_path / "flat.stl"
    _box((4.0, 4.0, 0.1), (0.0, 0.0, 0.05)).export(flat)
    assert "nothing rises to the rays' height" in _error(flat)
    assert "file not found" in _error(tmp_path / "missing.ply")
    (tmp_path / "folder.obj").mkdir()
    assert "is a directory; give a mesh file" in _error(tmp_path / "folder.obj")
    crowd = tmp_path / "crowd.ply"
    pillars = []
    for i in range(9):
        for j in range(8):
            c = trimesh.creation.cylinder(radius=0.1, height=1.0, sections=12)
            c.apply_translation((i * 0.6, j * 0.6, 0.5))
            pillars.append(c)
    trimesh.util.concatenate(pillars + [_box((6.0, 5.0, 0.02), (2.4, 2.1, -0.01))]).export(crowd)
    msg = _error(crowd)
    assert "72 boxes/pillars" in msg and "at most 60 fit" in msg
    with pytest.raises(SceneFormatError, match="valid: .json, .obj"):
        load_any_scene(tmp_path / "scene.usd")


def test_evaluate_takes_a_mesh_writes_plots_and_exports_and_rejects_a_bad_one(tmp_path, capsys):
    from seanav_jax.experiments import evaluate
    from test_replay import _forward_policy

    room = tmp_path / "room.obj"
    _room_mesh().export(room)
    out, plots = tmp_path / "r.json", tmp_path / "plots"
    policy = str(_forward_policy(tmp_path / "p.npz"))
    # one trial of 1.5 s, as in test_replay: the trajectory runner compiled there is reused (lru_cache)
    assert evaluate.main(["--scene", str(room), "--trials", "1", "--seeds", "1", "--horizon", "1.5", "--policy", policy,
                          "--json", str(out), "--plots", str(plots), "--export-scene", str(tmp_path / "room_out.glb")]) == 0
    assert "2 parts -> 2 boxes/pillars" in capsys.readouterr().out
    fit = json.loads(out.read_text())["room"]["scene_stats"]["mesh_fit"]
    assert len(fit["parts"]) == 2 and fit["walled"]
    for name in ("trajectories_room.png", "velocity_room.png"):
        assert (plots / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(scene_to_dict(load_any_scene(tmp_path / "room_out.glb")[0])["obstacles"]) == 2

    flat = tmp_path / "flat.stl"
    _box((4.0, 4.0, 0.1), (0.0, 0.0, 0.05)).export(flat)
    with pytest.raises(SystemExit) as e:
        evaluate.main(["--scene", str(flat), "--policy", policy, "--json", str(tmp_path / "bad.json")])
    lines = [l for l in capsys.readouterr().err.splitlines() if l.strip()]
    assert e.value.code == 2 and len(lines) == 1 and "nothing rises to the rays' height" in lines[0], lines
    assert not (tmp_path / "bad.json").exists()
