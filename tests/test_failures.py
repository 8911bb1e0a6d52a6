"""experiments.failures: the sorting of failed trials by hand, and its trials are evaluate's."""
import dataclasses
import json

import jax
import numpy as np
import pytest

from seanav_jax.config import PRESETS
from seanav_jax.envs.types import Obstacles
from seanav_jax.experiments import evaluate, failures
from seanav_jax.io.policy import SHIPPED_POLICY, load_policy

from constant_policy import save_constant_policies


def _obstacles():
    # slots: 4 arena walls, a 0.1 m trap segment, a 0.8 m box, a pillar, an inactive slot
    half = np.array([[5, 0.05], [5, 0.05], [0.05, 5], [0.05, 5], [1.0, 0.05], [0.4, 0.4], [0.2, 0.2], [0.05, 1.0]])
    return Obstacles(center=np.zeros((8, 2)), half=half, yaw=np.zeros(8),
                     is_circle=np.array([0, 0, 0, 0, 0, 0, 1, 0], bool), active=np.array([1] * 7 + [0], bool),
                     velocity=np.zeros((8, 2)))


def test_obstacle_kinds_by_hand():
    np.testing.assert_array_equal(failures.obstacle_kinds(_obstacles(), n_walls=4), [2, 2, 2, 2, 0, 1, 1, -1])


def test_end_kind_prefers_trap_then_obstacle_then_wall():
    kinds = failures.obstacle_kinds(_obstacles(), n_walls=4)
    far = np.full(8, 3.0)
    at = lambda slot, d: np.where(np.arange(8) == slot, d, far)
    assert failures.end_kind(far, kinds, 0.6) == "open"
    assert failures.end_kind(at(0, 0.2), kinds, 0.6) == "arena_wall"
    assert failures.end_kind(np.minimum(at(0, 0.2), at(6, 0.5)), kinds, 0.6) == "obstacle"
    assert failures.end_kind(np.minimum(at(5, 0.1), at(4, 0.5)), kinds, 0.6) == "trap"
    assert failures.end_kind(at(7, 0.0), kinds, 0.6) == "open"  # an inactive slot is nothing


def test_classify_by_hand():
    kinds = np.tile(failures.obstacle_kinds(_obstacles(), n_walls=4), (3, 1))
    still, moving = np.zeros((5, 2)), np.stack([np.arange(5.0), np.zeros(5)], -1)
    positions = np.stack([moving, still, moving])  # (3 trials, 5 samples, 2)
    end_sdf = np.full((3, 8), 3.0)
    end_sdf[1, 4] = 0.3  # trial 1 ends beside the trap wall
    r = failures.classify([True, False, False], [True, True, False], positions, end_sdf, kinds, freeze_steps=2, near=0.6,
                          fell=[True, True, False])  # a fall counts only where the trial failed
    assert (r["trials"], r["failures"], r["frozen"], r["collided"], r["fell"]) == (3, 2, 1, 1, 1)
    assert r["end_near"] == {"trap": 1, "obstacle": 0, "arena_wall": 0, "open": 1}
    assert r["frozen_end_near"] == {"trap": 1, "obstacle": 0, "arena_wall": 0, "open": 0}


def test_frozen_view_by_hand():
    # 5 rays at -90, -45, 0, 45, 90 deg; trial 1 is not frozen and must not count
    rays = np.array([[3.0, 0.6, 0.8, 0.9, 0.3], [0.1, 0.1, 0.1, 0.1, 0.1], [2.0, 1.0, 1.2, 0.5, 4.0]])
    goal = np.array([[1.0, 1.0], [5.0, 0.0], [0.0, -2.0]])  # 45 deg off at sqrt(2) m; 90 deg off at 2 m
    commands = np.zeros((3, 4, 3))
    commands[0, 2] = [0.05, -0.02, 0.08]
    commands[2, 0] = [-0.01, 0.0, -0.04]
    v = failures.frozen_view([True, False, True], rays, goal, commands, head_sweep_m=0.455)
    assert (v["frozen"], v["head_sweep_m"]) == (2, 0.455)
    # centre rays (the 3 nearest the heading): mean(0.6, 0.8, 0.9) and mean(1.0, 1.2, 0.5), median of the two
    assert v["centre_rays_m"] == pytest.approx(np.median([2.3 / 3, 2.7 / 3]), abs=1e-3)
    assert v["nearest_front_ray_m"] == pytest.approx(0.55)  # within 45 deg: 0.6 and 0.5
    assert v["nearest_ray_m"] == pytest.approx(0.4)  # 0.3 and 0.5
    assert v["goal_dist_m"] == pytest.approx((np.sqrt(2) + 2) / 2, abs=1e-3)
    assert v["goal_off_heading_deg"] == pytest.approx(67.5) and v["goal_within_45deg_share"] == 0.5
    assert v["max_abs_command"] == {"cx": 0.03, "cy": 0.01, "cyaw": 0.06}
    assert v["mean_abs_command"] == pytest.approx({"cx": 0.0075, "cy": 0.0025, "cyaw": 0.015}, abs=1e-3)
    none = failures.frozen_view([False, False, False], rays, goal, commands)
    assert none["frozen"] == 0
    assert all(none[k] is None for k in ("centre_rays_m", "goal_off_heading_deg", "mean_abs_command", "max_abs_command"))


def test_head_sweep_is_the_expanded_head():
    _, cfg, _ = load_policy(SHIPPED_POLICY)
    assert failures.head_sweep(cfg) == pytest.approx(0.19 + 0.165 + 0.03 + 0.07)  # head centre + radius + margins
    bigger = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, body=dataclasses.replace(cfg.env.body, head_extra=0.2)))
    assert failures.head_sweep(bigger) == pytest.approx(0.585)


def test_sr_by_detour_bins_by_hand():
    ratios = [1.0, 1.05, 1.2, 1.3, 2.5, np.inf]
    success = [True, False, True, False, False, False]
    r = failures.sr_by_detour(success, ratios)
    assert list(r) == ["<1.1", "1.1-1.3", "1.3-1.6", ">=1.6"]
    assert r["<1.1"] == {"trials": 2, "SR": 50.0}
    assert r["1.1-1.3"] == {"trials": 1, "SR": 100.0}
    assert r["1.3-1.6"] == {"trials": 1, "SR": 0.0}  # 1.3 falls in the upper bin
    assert r[">=1.6"] == {"trials": 2, "SR": 0.0}  # no path counts as the longest detour
    assert failures.sr_by_detour([True], [1.0])["1.3-1.6"] == {"trials": 0, "SR": None}


def test_its_trials_are_evaluates():
    """Same arenas, policy seeds and noise: per trial, the outcomes equal evaluate's runner's."""
    params, cfg, _ = load_policy(SHIPPED_POLICY)
    scenes, trials, _ = evaluate.difficulty_suites("easy", 4, 2, cfg.env.scene)
    p = jax.tree.map(lambda x: x[:2], params)
    keys = jax.random.split(jax.random.PRNGKey(7), 2)
    ours, xy, cmd, end, obs = failures.failure_runner(cfg, 8.0)(p, scenes, trials, keys)
    ref = evaluate.make_trial_runner(cfg, 8.0)(p, scenes, trials, keys)
    np.testing.assert_array_equal(np.asarray(ours.success), np.asarray(ref.success))
    np.testing.assert_array_equal(np.asarray(ours.collided), np.asarray(ref.collided))
    assert np.asarray(ref.success).any()  # 8 s is long enough for some of the 6 m trials
    assert xy.shape == (2, 4, 400 // failures.SAMPLE_EVERY, 2)
    np.testing.assert_array_equal(np.asarray(xy[:, :, -1]), np.asarray(end))  # the last sample is the end
    assert cmd.shape == (2, 4, 400 // failures.SAMPLE_EVERY, 3) and obs.rays.shape[:2] == (2, 4)
    report = failures.failure_report(params, cfg, ["easy"], trials=4, seeds=2, horizon_s=8.0, seed=7,
                                     freeze_s=1.0, near=0.6)["easy"]
    assert report["SR"] == 100 * float(np.mean(np.asarray(ref.success))) and report["trials"] == 8
    assert sum(report["end_near"].values()) == report["failures"] >= report["frozen"]
    assert sum(b["trials"] for b in report["by_detour"].values()) == 8
    assert report["frozen_view"]["frozen"] == report["frozen"]
    ratios = failures.detour_ratios(*failures.flat_seeds(jax.device_get((scenes, trials))))
    assert ratios.shape == (8,) and np.all(ratios >= 0.99)  # a path is never shorter than the straight line


def test_with_action_noise_its_trials_are_still_evaluates():
    params, cfg, _ = load_policy(SHIPPED_POLICY)
    scenes, trials, _ = evaluate.difficulty_suites("easy", 4, 1, cfg.env.scene)
    p = jax.tree.map(lambda x: x[:1], params)
    keys = jax.random.split(jax.random.PRNGKey(3), 1)
    ours, xy, cmd, _, _ = failures.failure_runner(cfg, 2.0, 1.0)(p, scenes, trials, keys)
    ref, ref_states, _ = jax.vmap(evaluate.seed_rollout(cfg, 2.0, action_noise=1.0))(p, scenes, trials, keys)
    # the same draws and steps; jitted and unjitted programs fuse differently, so up to float rounding
    np.testing.assert_allclose(np.asarray(ours.path_length), np.asarray(ref.path_length), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(xy[:, :, -1]), np.asarray(ref_states.data.qpos[..., :2]), rtol=1e-5, atol=1e-5)
    _, _, cmd0, _, _ = failures.failure_runner(cfg, 2.0)(p, scenes, trials, keys)
    assert not np.allclose(np.asarray(cmd), np.asarray(cmd0))  # the noise reaches the executed command


def test_policy_seed_sorts_one_training_seeds_failures(tmp_path):
    """A file whose seed 0 drives ahead and seed 1 stands: with --policy-seed 1 every failure is
    frozen, with 0 none is (by default evaluation seed i would take training seed i: half and half)."""
    policy = save_constant_policies(tmp_path / "p.npz", PRESETS["tiny"], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    def report(k):
        out = tmp_path / f"r{k}.json"
        failures.main(["--policy", str(policy), "--policy-seed", str(k), "--difficulty", "easy", "--trials", "2",
                       "--seeds", "2", "--horizon", "2", "--freeze-s", "1", "--randomization", "off", "--json", str(out)])
        return json.loads(out.read_text())

    drive, stand = report(0), report(1)
    assert drive["easy"]["failures"] == stand["easy"]["failures"] == 4  # 2 s is too short for the 6 m goals
    assert (drive["easy"]["frozen"], stand["easy"]["frozen"]) == (0, 4)
    assert (drive["provenance"]["policy_seed"], stand["provenance"]["policy_seed"]) == (0, 1)
    assert drive["provenance"]["training"] == {"note": "test"}  # the policy file's own provenance


@pytest.mark.parametrize("argv, says", [
    (["--difficulty", "extreme"], "valid: easy, medium, hard"),
    (["--trials", "0"], "positive integer"),
    (["--near", "-1"], "positive number"),
    (["--freeze-s", "30"], "longer than --horizon"),
    (["--action-noise", "-1"], "in [0, 10]"),
    (["--arena-gap", "2"], "in [0, 1] m"),
    (["--traps", "9"], "trap count in [0, 6]"),
    (["--policy", "/nonexistent.npz"], "does not exist"),
    (["--policy-seed", "3"], "valid: 0 to 2"),
    (["--randomization", "maybe"], "choose from 'on', 'off'"),
])
def test_bad_input_is_one_line_and_exit_2(argv, says, capsys):
    with pytest.raises(SystemExit) as e:
        failures.main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and says in err and err.count("\n") == 1
