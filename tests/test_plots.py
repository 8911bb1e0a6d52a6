"""Plots: learning curves with every reward term and the success rate, trajectories over an
arena (Fig. 4) and velocity profiles (Fig. 6) write PNGs; bad input is refused."""
import csv

import numpy as np
import pytest

from seanav_jax.envs.scene_file import load_scene
from seanav_jax.io.plots import plot_learning_curves, plot_trajectories, plot_velocity_profiles

TERMS = ("r_clear", "r_collision", "r_guide", "r_reach", "r_stuck")


def _metrics(path, rows=6, seeds=2, drop=()):
    cols = ["update", "env_steps", "seed", "reward/mean", "env/episode_success", "env/episode_collided",
            "loss/policy", "loss/value"] + [f"reward/{t}" for t in TERMS]
    cols = [c for c in cols if c not in drop]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, cols)
        w.writeheader()
        for u in range(rows):
            for s in range(seeds):
                w.writerow({c: (u if c == "update" else 100 * (u + 1) if c == "env_steps" else s if c == "seed"
                                else 0.1 * u + s) for c in cols})
    return path


def _png(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, len(data)
    return data


def _trajectory(offset=0.0, n=40):
    t = np.linspace(0.0, 1.0, n + 1)
    pose = np.stack([-3 + 6 * t, offset + np.sin(3 * t), np.zeros_like(t)], 1)
    return {"pose": pose, "command": np.stack([np.ones(n), 0.2 * np.cos(t[:-1]), 0.1 * np.ones(n)], 1),
            "goal": np.array([3.0, offset]), "success": offset > 0, "collision": t > 0.9}


def test_learning_curves_have_a_panel_per_reward_term_and_the_success_rate(tmp_path, monkeypatch):
    import matplotlib.axes

    titles = []
    original = matplotlib.axes.Axes.set_title
    monkeypatch.setattr(matplotlib.axes.Axes, "set_title",
                        lambda self, label, *a, **k: (titles.append(label), original(self, label, *a, **k))[1])
    _png(plot_learning_curves(_metrics(tmp_path / "m.csv"), tmp_path / "lc.png"))
    assert any("success rate" in t for t in titles) and any(t.startswith("reward per step") for t in titles)
    for term in TERMS:
        assert any(t.startswith(term) for t in titles), (term, titles)


def test_learning_curves_refuse_a_metrics_file_without_the_needed_columns(tmp_path):
    with pytest.raises(ValueError, match="missing columns env/episode_success"):
        plot_learning_curves(_metrics(tmp_path / "m.csv", drop=("env/episode_success",)), tmp_path / "lc.png")
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(ValueError, match="no rows or missing columns"):
        plot_learning_curves(tmp_path / "empty.csv", tmp_path / "lc.png")
    assert not (tmp_path / "lc.png").exists()


def test_trajectory_and_velocity_plots_write_pngs(tmp_path):
    scene, _, _ = load_scene({"arena": {"size": [8.0, 6.0]},
                              "obstacles": [{"shape": "box", "center": [0.0, 1.5], "size": [1.0, 0.5], "yaw": 0.4},
                                            {"shape": "cylinder", "center": [1.0, -1.5], "radius": 0.3}]})
    trajs = [_trajectory(-1.0), _trajectory(1.0)]
    _png(plot_trajectories(scene, trajs, tmp_path / "traj.png", title="two trials"))
    _png(plot_velocity_profiles(trajs, tmp_path / "vel.png", labels=["a", "b"]))


@pytest.mark.parametrize("bad, message", [
    ([], "non-empty list"),
    ([{"pose": np.zeros((5, 2)), "command": np.zeros((4, 3)), "goal": [0, 0]}], r"pose must be \(T \+ 1, 3\)"),
    ([{"pose": np.zeros((5, 3)), "command": np.zeros((5, 3)), "goal": [0, 0]}], "command must be"),
    ([{"pose": np.full((5, 3), np.nan), "command": np.zeros((4, 3)), "goal": [0, 0]}], "finite"),
])
def test_trajectory_plots_reject_bad_trajectories(tmp_path, bad, message):
    scene, _, _ = load_scene({"arena": {"size": [4.0, 4.0]}})
    with pytest.raises(ValueError, match=message):
        plot_trajectories(scene, bad, tmp_path / "t.png")
    with pytest.raises(ValueError, match=message):
        plot_velocity_profiles(bad, tmp_path / "v.png")
    assert not list(tmp_path.iterdir())


def test_plots_reject_other_file_types_labels_and_batched_scenes(tmp_path):
    import jax

    scene, _, _ = load_scene({"arena": {"size": [4.0, 4.0]}})
    with pytest.raises(ValueError, match=r"\.png"):
        plot_velocity_profiles([_trajectory()], tmp_path / "v.jpg")
    with pytest.raises(ValueError, match="labels: 1 given for 2"):
        plot_velocity_profiles([_trajectory(), _trajectory()], tmp_path / "v.png", labels=["a"])
    batched = jax.tree.map(lambda x: np.stack([x, x]), scene)
    with pytest.raises(ValueError, match="one scene"):
        plot_trajectories(batched, [_trajectory()], tmp_path / "t.png")
