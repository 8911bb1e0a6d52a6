"""experiments.oracle: the planned field, the follower's command by hand, the follower gets round a
wall where the straight line stays stuck, the joint counts, and the CLI (with ``--policy-seed``)."""
import json
import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from constant_policy import save_constant_policies
from fast_compile import fast_compile_env
from seanav_jax.config import PRESETS, TrainConfig, replace
from seanav_jax.envs.types import Scene, Trial, empty_obstacles
from seanav_jax.experiments import oracle
from seanav_jax.experiments.evaluate import TrialOutcome

OCFG = oracle.OracleConfig(cells=64)


def _wall_scene():
    """A 10 x 10 m room with a wall across y = 0 from x = -5 to x = 2.5: the straight line from
    (-2, -2.5) to (-2, 2.5) is blocked, the way round is through x > 2.5."""
    ob = empty_obstacles(8)
    boxes = [(0.0, 5.05, 5.1, 0.05), (0.0, -5.05, 5.1, 0.05), (5.05, 0.0, 0.05, 5.1), (-5.05, 0.0, 0.05, 5.1),
             (-1.25, 0.0, 3.75, 0.05)]
    for i, (cx, cy, hx, hy) in enumerate(boxes):
        ob = ob._replace(center=ob.center.at[i].set([cx, cy]), half=ob.half.at[i].set([hx, hy]),
                         active=ob.active.at[i].set(True))
    return Scene(ob, jnp.array([5.0, 5.0]), jnp.zeros(2))


def test_goal_field_goes_round_the_wall_and_respects_the_disc():
    scene, goal = _wall_scene(), jnp.array([-2.0, 2.5])
    plain = jax.jit(lambda s, g: oracle.goal_field(s, g, oracle.OracleConfig(cells=64, clearance=0.0)))(scene, goal)
    field = np.asarray(plain, np.float32)
    cell = 10.0 / 64
    at = lambda x, y: field[int(y / cell + 32), int(x / cell + 32)]
    assert at(-2.0, 2.5) == 0.0
    # beside the goal on its side of the wall: about the straight distance (octile overestimates <= 8.2 %)
    assert 2.0 - 2 * cell <= at(0.0, 2.5) <= 1.082 * 2.0 + 2 * cell
    # below the wall: round its end at x = 2.5 + 0.3, at least the two straight legs of that detour
    detour = math.hypot(2.8 + 2.0, 2.5) + math.hypot(2.8 + 2.0, 2.5)
    assert detour - 2 * cell <= at(-2.0, -2.5) <= 1.082 * detour + 4 * cell
    # cells closer than the 0.3 m disc to the wall are not passable
    assert np.isinf(at(-2.0, 0.1)) and np.isinf(at(-2.0, -0.2))
    # clearance weighting costs more, never less
    weighted = np.asarray(jax.jit(lambda s, g: oracle.goal_field(s, g, OCFG))(scene, goal), np.float32)
    finite = np.isfinite(field)
    np.testing.assert_array_equal(np.isfinite(weighted), finite)
    assert np.all(weighted[finite] >= field[finite] - 1e-2)


class _State:
    """The fields follow_command reads."""

    def __init__(self, x, y, yaw, goal, path):
        self.data = type("D", (), {"qpos": jnp.array([x, y, yaw])})()
        self.scene = Scene(empty_obstacles(1), jnp.array([5.0, 5.0]), jnp.zeros(2))
        self.goal = jnp.asarray(goal)
        self.path = path


def test_follow_command_by_hand():
    lo, hi = (-1.0, -1.0, -2.0), (2.0, 1.0, 2.0)
    none = jnp.full((64, 64), jnp.inf, jnp.float16)  # no field: the straight line to the goal
    ahead = oracle.follow_command(_State(0.0, 0.0, 0.0, [3.0, 0.0], none), OCFG, lo, hi)
    np.testing.assert_allclose(ahead, [1.0, 0.0, 0.0], atol=1e-6)
    # the goal 60 deg to the left: speed cos^2(60 deg) = 1/4 along it, yaw rate 2 x pi/3 clipped to 2
    left = oracle.follow_command(_State(0.0, 0.0, 0.0, [1.5, 1.5 * math.sqrt(3)], none), OCFG, lo, hi)
    np.testing.assert_allclose(left, [0.25 * 0.5, 0.25 * math.sqrt(3) / 2, 2.0], atol=1e-5)
    # behind (more than 90 deg off): turn in place, the other way for a goal to the right
    behind = oracle.follow_command(_State(0.0, 0.0, 0.0, [-1.0, -0.5], none), OCFG, lo, hi)
    np.testing.assert_allclose(behind, [0.0, 0.0, -2.0], atol=1e-6)
    # facing +y: the same world goal ahead-left reads in the body frame; gain 2 x (-pi/6) = -1.047
    facing = oracle.follow_command(_State(0.0, 0.0, math.pi / 2, [1.5, 1.5 * math.sqrt(3)], none), OCFG, lo, hi)
    c = math.cos(math.pi / 6) ** 2
    np.testing.assert_allclose(facing, [c * math.sqrt(3) / 2, -c * 0.5, -math.pi / 3], atol=1e-5)


def test_follower_goes_round_the_wall_where_the_straight_line_stays_stuck():
    cfg = replace(TrainConfig(), **{"env.randomization.obs_noise": False, "env.randomization.cmd_noise": False,
                                    "env.randomization.dynamics": False})
    scene, goal = _wall_scene(), jnp.array([-2.0, 2.5])
    field = oracle.goal_field(scene, goal, OCFG)
    scenes = jax.tree.map(lambda x: jnp.broadcast_to(x, (1, 2) + x.shape), scene)
    start = jnp.array([[[-2.0, -2.5, math.pi / 2]] * 2])
    trials = Trial(start, jnp.broadcast_to(goal, (1, 2, 2)), None)
    outcome, planned = oracle.make_oracle_runner(cfg, OCFG, horizon_s=20.0)(scenes, trials)
    assert planned.tolist() == [[True, True]]
    assert outcome.success.tolist() == [[True, True]]  # same trial twice: same outcome
    assert 11.0 < float(outcome.path_length[0, 0]) < 16.0  # the ~11 m detour, not the 5 m line
    # the same follower without the field drives the straight line into the wall
    blind = oracle.OracleConfig(cells=64, radius=100.0)  # no cell fits the disc: the field is all inf
    outcome, planned = oracle.make_oracle_runner(cfg, blind, horizon_s=20.0)(scenes, trials)
    assert planned.tolist() == [[False, False]]
    assert outcome.success.tolist() == [[False, False]]
    assert float(outcome.path_length[0, 0]) < 4.0


def test_joint_counts_by_hand():
    policy = np.array([[True, False, False, True], [False, True, True, True]])
    oracle_ = np.array([[True, True, False, False], [True, True, True, True]])
    assert oracle.joint_counts(policy, oracle_) == {"policy_failed": 3, "policy_failed_oracle_succeeded": 2,
                                                    "both_failed": 1, "oracle_failed_policy_succeeded": 1}


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="cells"):
        oracle.OracleConfig(cells=4)
    with pytest.raises(ValueError, match="speed"):
        oracle.OracleConfig(speed=0.0)


def _cli(*args, tmp_path):
    return subprocess.run([sys.executable, "-m", "seanav_jax.experiments.oracle", *args], capture_output=True,
                          text=True, cwd=tmp_path, env=fast_compile_env(), timeout=600)


def test_cli_bad_input_is_one_line(tmp_path):
    policy = save_constant_policies(tmp_path / "p.npz", PRESETS["tiny"], [0.0, 0.0, 0.0])
    for args, word in ((["--speed", "-1"], "speed"), (["--difficulty", "extreme"], "extreme"),
                       (["--policy", str(tmp_path / "missing.npz")], "missing"),
                       (["--policy-seed", "0"], "needs --policy"),
                       (["--policy", str(policy), "--policy-seed", "1"], "valid: 0 to 0")):
        r = _cli(*args, tmp_path=tmp_path)
        assert r.returncode == 2, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and word in r.stderr


def test_policy_seed_compares_one_training_seed(tmp_path):
    """A file whose seed 0 drives ahead at 1.5 m/s and seed 1 stands: in 8 s the driving seed
    touches something in every trial and the standing one nothing, whichever evaluation seed
    runs it (by default evaluation seed i would take training seed i: CR 50 ± 50)."""
    policy = save_constant_policies(tmp_path / "p.npz", PRESETS["tiny"], [1.5, 0.0, 0.0], [0.0, 0.0, 0.0])

    def compare(k):
        out = tmp_path / f"o{k}.json"
        oracle.main(["--policy", str(policy), "--policy-seed", str(k), "--difficulty", "easy", "--trials", "2",
                     "--seeds", "2", "--horizon", "8", "--cells", "32", "--randomization", "off", "--json", str(out)])
        return json.loads(out.read_text())

    drive, stand = compare(0), compare(1)
    assert (drive["easy"]["policy"]["CR"], stand["easy"]["policy"]["CR"]) == (100.0, 0.0)
    assert len(drive["easy"]["failed_trials"]) == round(4 * (100.0 - drive["easy"]["SR"]) / 100.0)
    assert drive["easy"]["policy"]["trials"] == 2 and drive["easy"]["policy"]["seeds"] == 2
    assert (drive["provenance"]["policy_seed"], stand["provenance"]["policy_seed"]) == (0, 1)


def test_cli_writes_results_with_provenance(tmp_path):
    out = tmp_path / "oracle.json"
    r = _cli("--difficulty", "easy", "--trials", "2", "--seeds", "1", "--horizon", "1", "--cells", "32",
             "--policy", "seanav_base", "--json", str(out), tmp_path=tmp_path)
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    easy = res["easy"]
    assert easy["trials"] == 2 and easy["seeds"] == 1 and 0.0 <= easy["SR"] <= 100.0
    assert easy["planned"] == 100.0  # evaluate's trials are reachable for the 0.3 m disc
    assert easy["policy"]["trials"] == 2 and easy["joint"]["policy_failed"] <= 2
    prov = res["provenance"]
    assert prov["oracle"]["cells"] == 32 and prov["policy"] == "seanav_base" and "commit" in prov
    # in 1 s no 6 m goal is reached: both trials are listed, on failures' fingerprint of the suite
    assert easy["SR"] == 0.0 and easy["failed_trials"] == [{"seed": 0, "trial": 0}, {"seed": 0, "trial": 1}]
    from seanav_jax.experiments import evaluate, failures
    from seanav_jax.io.policy import load_policy, policy_path
    cfg = load_policy(policy_path("seanav_base"))[1]
    scenes, trials, _ = evaluate.difficulty_suites("easy", 2, 1, cfg.env.scene)
    assert easy["suite_sha"] == failures.suite_fingerprint(*failures.flat_seeds(jax.device_get((scenes, trials))))
