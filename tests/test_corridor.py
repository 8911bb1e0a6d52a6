"""The S corridor (§4.3): its geometry by hand, the case-study metrics on hand-made
trajectories, and the command line (smoke run, missing policies)."""
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import EnvConfig, SceneConfig
from seanav_jax.envs import geometry, occupancy
from seanav_jax.envs.corridor import CorridorConfig, centerline, corridor_boxes, corridor_length, corridor_scene
from seanav_jax.envs.scene_file import load_scene, scene_to_dict
from seanav_jax.experiments import corridor as case

SNAKE = CorridorConfig(width=1.0, turn_radius=1.0, turns=(math.pi / 2, -math.pi, math.pi / 2), straight=0.7,
                       segment_angle=math.pi / 7, start_offset=0.6)


_scene_sdf = jax.jit(geometry.scene_sdf)


def _sdf(points, scene):
    """geometry.scene_sdf at points (n, 2), padded to 2048 rows so that it compiles once."""
    pts = np.asarray(points, np.float32)
    pad = np.zeros((-len(pts) % 2048, 2), np.float32)
    return np.asarray(_scene_sdf(jnp.asarray(np.concatenate([pts, pad])), scene.obstacles))[:len(pts)]


@pytest.mark.parametrize("cfg", [CorridorConfig(), SNAKE], ids=["default", "snake"])
def test_centerline_clearance_is_half_the_width(cfg):
    scene, _ = corridor_scene(cfg)
    xy, _, arc = centerline(cfg, spacing=0.01)
    inside = (arc >= cfg.width / 2) & (arc <= arc[-1] - cfg.width / 2)  # away from the end caps
    sdf = _sdf(xy[inside], scene)
    # chord ends (inner walls) and tangent points (outer walls) sit exactly width/2 away
    assert sdf.min() >= cfg.width / 2 - 1e-5
    assert sdf.min() <= cfg.width / 2 + 1e-4
    assert sdf.max() < cfg.width / 2 + 0.05  # nowhere much wider: the sagittas are a few cm


def test_track_numbers_by_hand():
    cfg = CorridorConfig()
    # two straights of 1.5 m and two half circles of radius 1.25 m
    assert corridor_length(cfg) == pytest.approx(2 * 1.5 + 2 * math.pi * 1.25)
    xy, _, arc = centerline(cfg, spacing=0.005)
    assert np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)) == pytest.approx(corridor_length(cfg), abs=1e-4)
    # per side: entry straight, 10 chords of the inner turn, 9 full + 2 half tangent segments of the outer turn
    # with the last half merged into the exit straight -> 1 + 10 + 10 + 1; plus 2 caps
    assert len(corridor_boxes(cfg)[2]) == 2 * 22 + 2
    scene, trial = corridor_scene(cfg)
    start, goal = np.asarray(trial.start)[0], np.asarray(trial.goal)[0]
    np.testing.assert_allclose(start, [*xy[0] + [0.8, 0.0], 0.0], atol=1e-5)  # 0.8 m along the +x entry straight
    np.testing.assert_allclose(goal, xy[-1] - [0.8, 0.0], atol=1e-5)  # the exit straight runs along +x too
    assert _sdf(np.stack([start[:2], goal]), scene).min() >= 0.5  # the evaluator's start clearance
    # the S spans 4 R + width + 2 walls in y, and the arena adds 0.5 m on each side
    assert float(scene.half_size[1]) == pytest.approx((4 * 1.25 + 1.2 + 0.2) / 2 + 0.5, abs=1e-5)


@pytest.mark.parametrize("cfg", [CorridorConfig(), SNAKE], ids=["default", "snake"])
def test_walls_block_the_straight_line_and_seal_the_track(cfg):
    scene, trial = corridor_scene(cfg)
    start, goal = np.asarray(trial.start)[0, :2], np.asarray(trial.goal)[0]
    line = start + np.linspace(0, 1, 400)[:, None] * (goal - start)
    assert _sdf(line, scene).min() < 0  # a wall lies across the direct line
    half = np.asarray(scene.half_size)
    assert occupancy.reachable(scene.obstacles, half, start, goal, radius=0.3, resolution=0.025)  # the trunk fits
    # a 2 cm disc cannot leave the track: no gap between wall boxes
    corner = -half + 0.1
    assert not occupancy.reachable(scene.obstacles, half, start, corner, radius=0.02, resolution=0.01)
    free, info = occupancy.occupancy_grid(scene.obstacles, half, 0.02, 0.02)
    labels = occupancy.free_components(free)
    mine = labels == labels[occupancy.point_to_cell(info, start)]
    xs, ys = occupancy.cell_centers(info)
    iy, ix = np.nonzero(mine)
    pts = np.stack([xs[ix], ys[iy]], 1)
    path = centerline(cfg, spacing=0.02)[0]
    dist = np.min(np.linalg.norm(pts[::7, None] - path[None], axis=-1), axis=1)
    assert dist.max() < cfg.width / 2 + 0.06  # every reachable cell lies inside the track


def test_scene_file_round_trip_and_bad_geometry():
    scene, trial = corridor_scene()
    back, back_trial, name = load_scene(scene_to_dict(scene, trial, "s_corridor"))
    for a, b in zip(scene.obstacles, back.obstacles):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(np.asarray(back_trial.start), np.asarray(trial.start))
    assert name == "s_corridor"
    with pytest.raises(ValueError, match="turn_radius"):
        CorridorConfig(width=1.2, turn_radius=0.5)
    with pytest.raises(ValueError, match="segment_angle"):
        corridor_scene(CorridorConfig(segment_angle=0.05), SceneConfig())


# ----------------------------------------------------------------- case-study metrics

def _hand_trajectory():
    """Poses near a box whose left face is at x = 1.9 (arena 10 x 4 m), three commands."""
    scene, _, _ = load_scene({"arena": {"size": [10.0, 4.0]},
                              "obstacles": [{"shape": "box", "center": [2.0, 0.0], "size": [0.2, 1.0]}]})
    traj = {"pose": np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, math.pi / 2]]),
            "command": np.array([[1.0, 0.0, 0.0], [1.2, -0.3, 0.5], [3.0, 0.9, -2.5]]),
            "collision": np.array([False, False, True, False]), "success": True, "steps": 3}
    traj["clearance"] = case.footprint_clearance(traj["pose"], scene.obstacles, EnvConfig())
    return scene, traj


def test_case_study_metrics_by_hand():
    scene, traj = _hand_trajectory()
    env = EnvConfig()
    # footprint circles at x = -0.19, 0, 0.19 (r 0.165): facing the box, the front circle is
    # nearest (1.9 - x - 0.19 - 0.165); turned 90 degrees, the circles sit at x = 1.0
    np.testing.assert_allclose(traj["clearance"], [1.545, 1.045, 0.545, 0.735], atol=1e-5)
    m = case.case_study_metrics(traj, env)
    # sent: [3, 0.9, -2.5] saturates to [2, 0.9, -2]; steps: (0.2, 0.3, 0.5) then (0.8, 1.2, 2.5)
    assert m["peak_cy"] == pytest.approx(0.9)
    assert [m["peak_da"][k] for k in ("cx", "cy", "cyaw")] == pytest.approx([0.8, 1.2, 2.5])
    assert m["peak_da"]["norm"] == pytest.approx(math.sqrt(0.8 ** 2 + 1.2 ** 2 + 2.5 ** 2))
    assert m["min_clearance"] == pytest.approx(0.545, abs=1e-5) and m["contact_frames"] == 1
    # the l_reg ablation's env clips to Eq. 3's box first: [1.5, 0.8, -1.2]
    m = case.case_study_metrics(traj, EnvConfig(clip_to_safe_range=True))
    assert m["peak_cy"] == pytest.approx(0.8)
    assert [m["peak_da"][k] for k in ("cx", "cy", "cyaw")] == pytest.approx([0.3, 1.1, 1.7])


def test_case_study_summary_over_seeds_by_hand():
    _, traj = _hand_trajectory()
    slow = dict(traj, success=False, steps=3, collision=np.zeros(4, bool),
                command=np.array([[0.5, 0.1, 0.0], [0.5, 0.1, 0.0], [0.5, 0.1, 0.0]]))
    r = case.summarize_case_study([[traj], [slow]], EnvConfig(), horizon_s=30.0)
    assert (r["SR"], r["SR_std"], r["CR"], r["TR"], r["trials"], r["seeds"]) == (50.0, 50.0, 50.0, 50.0, 1, 2)
    # the one success: 1.0 m in 3 steps of 0.02 s
    assert r["avg_speed"] == pytest.approx(1.0 / 0.06, abs=1e-3)
    assert r["peak_cy"] == {"mean": pytest.approx(0.5), "worst": pytest.approx(0.9)}
    assert r["peak_da"]["cyaw"] == {"mean": pytest.approx(1.25), "worst": pytest.approx(2.5)}
    assert r["min_clearance"]["worst"] == pytest.approx(0.545, abs=1e-4)


# ----------------------------------------------------------------- command line

def test_missing_default_policy_is_a_one_line_error(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # no runs/ here
    with pytest.raises(SystemExit) as e:
        case.main(["--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and "\n" not in err
    assert "policy ABS: runs/baseline_abs/policy.npz does not exist" in err
    assert "python -m seanav_jax.experiments.ablate --baseline abs" in err and "--skip-missing" in err
    for bad in (["--policy", "SEA-Nav"], ["--policy", "A=shipped", "--policy", "A=shipped"], ["--trials", "0"]):
        with pytest.raises(SystemExit) as e:
            case.main(bad + ["--out", str(tmp_path / "out")])
        assert e.value.code == 2
    assert not (tmp_path / "out").exists()


def test_policy_specs_take_shipped_names():
    from seanav_jax.experiments.compare import policy_sources
    from seanav_jax.io.policy import FAN_POLICY, SHIPPED_POLICY

    fan, base, named, other = policy_sources(["F=seanav_fan", "B=shipped", "N=seanav_base", "R=runs/x/policy.npz"], ())
    assert (fan.path, base.path, named.path) == (str(FAN_POLICY), str(SHIPPED_POLICY), str(SHIPPED_POLICY))
    assert other.path == "runs/x/policy.npz"


def test_corridor_cli_smoke(tmp_path, monkeypatch, capsys):
    # in-process: the rollout's compile is then shared with test_dynamic's smoke run (same env and shapes)
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out"
    rc = case.main(["--policy", "SEA-Nav=shipped", "--policy", "ABS=runs/baseline_abs/policy.npz", "--skip-missing",
                    "--trials", "2", "--seeds", "1", "--horizon", "1", "--out", str(out)])
    assert rc == 0 and "not run" in capsys.readouterr().out
    res = json.loads((out / "corridor.json").read_text())
    assert set(res) == {"SEA-Nav", "ABS", "corridor", "provenance"}
    sea = res["SEA-Nav"]
    assert (sea["trials"], sea["seeds"], sea["SR"] + sea["TR"]) == (2, 1, 100.0)
    assert set(sea["peak_da"]) == {"cx", "cy", "cyaw", "norm"} and sea["min_clearance"]["mean"] > 0
    assert res["ABS"]["status"] == "not run" and "ablate --baseline abs" in res["ABS"]["reason"]
    assert {"commit", "command", "device", "wall_s", "date", "seed"} <= set(res["provenance"])
    for png in ("trajectories.png", "velocity.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    scene, trial, _ = load_scene(out / "corridor_scene.json")
    assert json.loads((out / "corridor_scene.json").read_text())["provenance"] == res["provenance"]
    np.testing.assert_allclose(np.asarray(trial.start), np.asarray(corridor_scene()[1].start), atol=1e-6)
