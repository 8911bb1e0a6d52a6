"""experiments.contacts: circle clearances and bearings by hand, the summary by hand, and its
contacts are the ones evaluate's CR counts."""
import dataclasses
import json

import jax
import numpy as np
import pytest

from seanav_jax.config import PRESETS
from seanav_jax.envs.types import Obstacles
from seanav_jax.experiments import contacts, evaluate
from seanav_jax.io.policy import SHIPPED_POLICY, load_policy

from constant_policy import save_constant_policies

CENTERS = np.array([[-0.19, 0.0], [0.0, 0.0], [0.19, 0.0]], np.float32)
RADII = np.full(3, 0.165, np.float32)


def _pillar(x, y, r=0.1):
    return Obstacles(center=np.array([[x, y]], np.float32), half=np.array([[r, r]], np.float32),
                     yaw=np.zeros(1, np.float32), is_circle=np.array([True]), active=np.array([True]),
                     velocity=np.zeros((1, 2), np.float32))


def test_circle_names_follow_body_x():
    assert contacts.circle_names((-0.19, 0.0, 0.19)) == ["rear", "middle", "head"]
    assert contacts.circle_names((0.2, -0.2)) == ["head", "rear"]


def test_clearance_and_bearing_by_hand():
    # a 0.1 m pillar 0.5 m behind the trunk centre: the rear circle's edge (0.355 m back) is
    # 0.045 m from the pillar's surface (0.4 m back), the head's 0.425 m; both see it at 180 deg
    clearance, bearing = contacts.circle_contacts(np.array([[0.0, 0.0, 0.0]], np.float32), _pillar(-0.5, 0.0),
                                                  CENTERS, RADII)
    np.testing.assert_allclose(np.asarray(clearance)[0], [0.045, 0.235, 0.425], atol=1e-5)
    np.testing.assert_allclose(np.abs(np.asarray(bearing)[0]), np.pi, atol=1e-5)
    # the same pillar and robot turned to face +y (yaw 90 deg) with the pillar now on its right:
    # the middle circle is nearest (0.5 - 0.1 - 0.165), at -90 deg off the heading
    clearance, bearing = contacts.circle_contacts(np.array([[0.0, 0.0, np.pi / 2]], np.float32), _pillar(0.5, 0.0),
                                                  CENTERS, RADII)
    c = np.asarray(clearance)[0]
    assert np.argmin(c) == 1 and c[1] == pytest.approx(0.235, abs=1e-5)
    assert np.asarray(bearing)[0, 1] == pytest.approx(-np.pi / 2, abs=1e-5)
    # a pillar 0.3 m left of the head circle's centre: 0.035 m clear, its nearest point (0.19, 0.2)
    clearance, bearing = contacts.circle_contacts(np.array([[0.0, 0.0, 0.0]], np.float32), _pillar(0.19, 0.3),
                                                  CENTERS, RADII)
    assert np.asarray(clearance)[0, 2] == pytest.approx(0.3 - 0.1 - 0.165, abs=1e-5)
    assert np.degrees(np.asarray(bearing)[0, 2]) == pytest.approx(np.degrees(np.arctan2(0.2, 0.19)), abs=1e-3)


def test_first_contact_summary_by_hand():
    n, t, c = 3, 5, 3
    clearance = np.ones((n, t, c))
    bearing = np.zeros((n, t, c))
    clearance[0, 2, 0] = -0.01  # trial 0: the rear circle at step 2, 170 deg off the heading (outside the fan)
    bearing[0, 2, 0] = np.radians(170.0)
    clearance[0, 3, 0] = -0.02  # ... still in contact at step 3
    clearance[1, 1, 1] = 0.005  # trial 1 passes 5 mm clear: no contact
    clearance[2, 4, 2] = -0.01  # trial 2: the head at step 4, after it reached the goal: not counted
    active = np.ones((n, t), bool)
    active[2, 3:] = False
    vel = np.zeros((n, t, 3))
    vel[0, 2] = [0.3, -0.1, 0.8]
    cmd = np.zeros((n, t, 3))
    cmd[0, 1] = [0.2, 0.4, -0.9]
    ray = np.full((n, t), 2.0)
    ray[0, 0] = 0.35
    s = contacts.first_contact_summary(clearance, bearing, active, vel, cmd, ray, np.array([False, False, True]),
                                       names=np.array(["rear", "middle", "head"]), fov=(-np.pi / 2, np.pi / 2),
                                       dt=0.02, look_back=3)
    assert (s["trials"], s["touched"], s["touched_and_succeeded"]) == (3, 33.33, 0.0)
    assert s["circle"] == {"rear": 1, "middle": 0, "head": 0}
    assert s["bearing_deg"]["150-180"] == 1 and sum(s["bearing_deg"].values()) == 1 and s["outside_fan"] == 1
    assert s["at_contact"] == {"vx": 0.3, "abs_vy": 0.1, "abs_yaw_rate": 0.8, "cx": 0.2, "abs_cy": 0.4, "abs_cyaw": 0.9}
    assert s["nearest_ray_m"] == 0.35  # step max(2 - 3, 0)
    assert s["contact_s"] == pytest.approx(0.04)


def test_its_contacts_are_evaluates_collisions():
    """With a shape grown by 0.12 m, half of these hard trials touch (the footprint none); touched (%)
    equals the CR that evaluate's runner counts for the same trials, shape and noise."""
    params, cfg, _ = load_policy(SHIPPED_POLICY)
    cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, body=dataclasses.replace(cfg.env.body,
                                                                                             expand_margin=0.12)))
    p = jax.tree.map(lambda x: x[:1], params)
    report = contacts.contact_report(p, cfg, ["hard"], ["policy", "footprint"], trials=8, seeds=1, horizon_s=4.0,
                                     seed=5)["hard"]
    scenes, trials, _ = evaluate.difficulty_suites("hard", 8, 1, cfg.env.scene)
    ref = evaluate.make_trial_runner(cfg, 4.0)(p, scenes, trials, jax.random.split(jax.random.PRNGKey(5), 1))
    cr = round(100.0 * float(np.mean(np.asarray(ref.collided))), 2)
    assert report["policy"]["touched"] == cr and 0 < cr < 100
    assert report["SR"] == round(100.0 * float(np.mean(np.asarray(ref.success))), 2)
    assert sum(report["policy"]["circle"].values()) == round(8 * cr / 100)
    assert report["footprint"]["touched"] < cr  # the footprint is 0.12 m smaller all round
    assert report["footprint"]["shape_m"] == {"expand_margin": 0.0, "head_extra": 0.0, "head_shift": 0.0, "tail_extra": 0.0}


def test_policy_seed_replays_one_training_seed(tmp_path):
    """A file whose seed 0 stands and seed 1 drives straight ahead through a hard arena: with
    --policy-seed 0 nothing is touched, with 1 some trials are, on both evaluation seeds."""
    policy = save_constant_policies(tmp_path / "p.npz", PRESETS["tiny"], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0])

    def report(k):
        out = tmp_path / f"r{k}.json"
        contacts.main(["--policy", str(policy), "--policy-seed", str(k), "--shapes", "footprint", "--trials", "4",
                       "--seeds", "2", "--horizon", "4", "--randomization", "off", "--json", str(out)])
        return json.loads(out.read_text())

    stand, drive = report(0), report(1)
    assert stand["hard"]["footprint"]["touched"] == 0.0 < drive["hard"]["footprint"]["touched"]
    assert (stand["provenance"]["policy_seed"], drive["provenance"]["policy_seed"]) == (0, 1)


@pytest.mark.parametrize("argv, says", [
    (["--shapes", "footprint,nope"], "valid: policy, default, footprint"),
    (["--difficulty", "extreme"], "valid: easy, medium, hard"),
    (["--seeds", "0"], "positive integer"),
    (["--horizon", "-2"], "positive number"),
    (["--arena-gap", "2"], "in [0, 1] m"),
    (["--policy", "/nonexistent.npz"], "does not exist"),
    (["--policy-seed", "3"], "valid: 0 to 2"),
    (["--randomization", "maybe"], "choose from 'on', 'off'"),
])
def test_bad_input_is_one_line_and_exit_2(argv, says, capsys):
    with pytest.raises(SystemExit) as e:
        contacts.main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and says in err and err.count("\n") == 1
