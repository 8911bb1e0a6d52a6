"""The legged tier's Go2 model, its locomotion env and the train_locomotion CLI.

MJX compiles of the 12-DoF model are slow on a 2-core CPU (~35 s for one env step at XLA's
default optimisation), so the model's physics checks use MuJoCo C, in-process env checks
compile no MJX step (reset, eval_shape), and the MJX physics of the env runs once, in the CLI
smoke run, at XLA backend optimisation level 0 (~3x faster to build, same program).
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from seanav_jax.envs import go2
from seanav_jax.envs.locomotion import (LocomotionEnv, feet_air_time_step, rotate_inverse, sample_command,
                                        yaw_quaternion)
from seanav_jax.envs.locomotion_config import LOCO_PRESETS, LocoEnvConfig
from seanav_jax.config import replace

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def mj_model():
    return go2.go2_mj_model()


@pytest.fixture(scope="module")
def env():
    return LocomotionEnv(LOCO_PRESETS["loco_tiny"].env)


# ----------------------------------------------------------------------------- the MJCF


def test_mjcf_loads_in_mujoco_and_mjx(mj_model):
    assert (mj_model.nq, mj_model.nv, mj_model.nu) == (19, 18, 12)
    m = mjx.put_model(mj_model)
    assert m.nu == 12 and m.opt.timestep == pytest.approx(0.004)


def test_twelve_actuated_hinges_with_the_public_limits(mj_model):
    hinge = mujoco.mjtJoint.mjJNT_HINGE
    joints = [mj_model.joint(n) for n in go2.JOINTS]
    assert all(int(j.type[0]) == hinge for j in joints)
    assert all(mj_model.jnt_limited[j.id] for j in joints)
    lim = go2.joint_limits(mj_model)
    np.testing.assert_allclose(lim[0::3], [[-1.0472, 1.0472]] * 4)  # hips
    np.testing.assert_allclose(lim[[1, 4]], [[-1.5708, 3.4907]] * 2)  # front thighs
    np.testing.assert_allclose(lim[[7, 10]], [[-0.5236, 4.5379]] * 2)  # rear thighs
    np.testing.assert_allclose(lim[2::3], [[-2.7227, -0.83776]] * 4)  # calves
    # one position servo per joint, in JOINTS order, force-limited to the torque limits
    assert [int(mj_model.actuator_trnid[i, 0]) for i in range(12)] == [j.id for j in joints]
    np.testing.assert_allclose(mj_model.actuator_gainprm[:, 0], 35.0)
    np.testing.assert_allclose(mj_model.actuator_biasprm[:, 1:3], [[-35.0, -0.5]] * 12)
    np.testing.assert_allclose(go2.torque_limits(mj_model), [23.7, 23.7, 45.43] * 4)
    np.testing.assert_allclose(mj_model.actuator_ctrlrange, lim)


def test_masses_sum_to_the_public_total(mj_model):
    total = float(np.sum(mj_model.body_mass))
    assert total == pytest.approx(6.921 + 4 * (0.678 + 1.152 + 0.241352), abs=1e-6)  # menagerie's masses
    assert 14.5 < total < 15.5  # Unitree: about 15 kg
    assert mj_model.body_mass[mj_model.body("trunk").id] == pytest.approx(6.921)


def test_home_keyframe_stands_for_one_second_with_zero_action(mj_model):
    d = mujoco.MjData(mj_model)
    mujoco.mj_resetDataKeyframe(mj_model, d, mj_model.keyframe("home").id)
    heights, up = [], []
    for _ in range(int(round(1.0 / mj_model.opt.timestep))):
        mujoco.mj_step(mj_model, d)
        heights.append(d.qpos[2])
        up.append(d.xmat[mj_model.body("trunk").id].reshape(3, 3)[2, 2])
    assert 0.24 < min(heights) and max(heights) < 0.34
    assert min(up) > 0.98  # less than 11 degrees of tilt
    # only the four feet touch the floor
    touching = {mj_model.geom(int(g)).name for c in d.contact[:d.ncon] for g in (c.geom1, c.geom2)}
    assert touching == {"floor", *go2.FEET}


# ----------------------------------------------------------------------------- pure pieces


def test_rotate_inverse_matches_mujoco():
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        v = rng.normal(size=3)
        conj = q * np.array([1, -1, -1, -1])
        want = np.zeros(3)
        mujoco.mju_rotVecQuat(want, v, conj)
        np.testing.assert_allclose(rotate_inverse(jnp.asarray(q), jnp.asarray(v)), want, atol=1e-5)
    np.testing.assert_allclose(yaw_quaternion(jnp.float32(math.pi / 2)), [math.sqrt(0.5), 0, 0, math.sqrt(0.5)], atol=1e-6)


def test_feet_air_time_rewards_touchdowns_by_their_flight():
    air = jnp.array([0.3, 0.0, 0.1, 0.0])
    last = jnp.array([False, True, False, True])
    contact = jnp.array([True, True, False, False])
    term, new_air, remembered = feet_air_time_step(air, last, contact, 0.02, 0.2)
    # foot 0 lands after 0.32 s: 0.32 - 0.2; feet 1, 3 stand (filtered); foot 2 flies on
    assert float(term) == pytest.approx(0.12)
    np.testing.assert_allclose(new_air, [0.0, 0.0, 0.12, 0.0], atol=1e-7)
    assert remembered.tolist() == contact.tolist()


# ----------------------------------------------------------------------------- the env


def test_reset_shapes_determinism_and_table5_ranges(env):
    reset = jax.jit(jax.vmap(env.reset))
    keys = jax.random.split(jax.random.PRNGKey(3), 256)
    a, b = reset(keys), reset(keys)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert a.obs.rays.shape == (256, 1, 1)
    assert a.obs.proprio.shape == (256, env.cfg.proprio_history, 48)
    assert a.obs.goal.shape == (256, 2)
    np.testing.assert_array_equal(a.obs.goal, a.command[:, :2])
    assert len(np.unique(np.asarray(a.dynamics.friction))) == 256  # a fresh draw per env
    r = env.cfg.randomization
    f, dm = np.asarray(a.dynamics.friction), np.asarray(a.dynamics.mass_delta)
    assert f.min() >= r.friction_range[0] and f.max() <= r.friction_range[1]
    assert f.min() < 0.4 and f.max() > 1.05  # spans the range
    assert dm.min() >= -r.mass_delta and dm.max() <= r.mass_delta and dm.min() < -1.0 and dm.max() > 1.0
    cmd = np.asarray(a.command)
    c = env.cfg.commands
    for i, (lo, hi) in enumerate((c.lin_x, c.lin_y, c.yaw)):
        assert cmd[:, i].min() >= lo and cmd[:, i].max() <= hi
    assert 0.02 < np.mean(np.all(cmd == 0, -1)) < 0.25  # zero_prob = 0.1
    # the dynamics land in the model that physics_step uses
    m = jax.vmap(env.randomized_model)(a.dynamics)
    trunk = env.idx.trunk_body
    np.testing.assert_allclose(m.body_mass[:, trunk], 6.921 + dm, rtol=1e-6)
    for g in env.idx.friction_geoms:
        np.testing.assert_allclose(m.geom_friction[:, g, 0], f)
    np.testing.assert_allclose(m.body_mass[:, trunk + 1], env.mj_model.body_mass[trunk + 1])


def test_dynamics_randomization_switches_off():
    cfg = replace(LocoEnvConfig(), **{"randomization.dynamics": False})
    s = LocomotionEnv(cfg).reset(jax.random.PRNGKey(0))
    assert float(s.dynamics.friction) == 1.0 and float(s.dynamics.mass_delta) == 0.0


def test_commands_stay_in_the_issue_ranges():
    from seanav_jax.envs.locomotion_config import LocoCommandConfig

    cmds = np.asarray(jax.vmap(lambda k: sample_command(k, LocoCommandConfig()))(jax.random.split(jax.random.PRNGKey(0), 4000)))
    assert cmds[:, 0].min() >= -0.5 and cmds[:, 0].max() <= 1.75 and cmds[:, 0].max() > 1.7
    assert np.abs(cmds[:, 1]).max() <= 0.8 and np.abs(cmds[:, 2]).max() <= 1.2


def test_step_shapes(env):
    """Shapes of one step from jax.eval_shape (no compile; the CLI smoke run steps the physics)."""
    s = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
    s2, tr = jax.eval_shape(env.step, s, jnp.zeros(12))
    assert jax.tree.map(lambda x: x.shape, s2) == jax.tree.map(lambda x: x.shape, s)
    assert tr.action.shape == (12,) and tr.reward.shape == () and tr.terminated.shape == ()
    assert tr.next_obs.proprio.shape == (env.cfg.proprio_history, 48)
    assert set(tr.terms) >= {"tracking_lin_vel", "tracking_ang_vel", "lin_vel_z", "ang_vel_xy", "torques",
                             "action_rate", "joint_limits", "termination"}


# ----------------------------------------------------------------------------- the CLI


def _cli(args, tmp_path, timeout=240):
    env = dict(os.environ)
    # faster XLA compiles for the smoke run (same program, less optimised machine code)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0").strip()
    return subprocess.run([sys.executable, "-m", "seanav_jax.experiments.train_locomotion", *args],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=timeout)


def test_train_locomotion_cli_smoke_writes_metrics_policy_and_tracking(tmp_path):
    from seanav_jax.experiments.train_locomotion import load_locomotion_policy

    run_dir = tmp_path / "run"
    # loco_tiny plans 2 chunks of 2 updates; the deadline passes while the first compiles, so
    # exactly one chunk runs and --finish-early writes the policy and report from it.
    res = _cli(["--preset", "loco_tiny", "--run-dir", str(run_dir), "--quiet", "--eval-episodes", "4",
                "--minutes", "0.0001", "--finish-early"], tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "stopped at update 2/4" in res.stdout
    from seanav_jax.io.plots import read_metrics

    m = read_metrics(run_dir / "metrics.csv")
    assert len(m["update"]) == 2 and "reward/tracking_lin_vel" in m and "env/vel_err_x" in m
    # MJX physics of the env under the near-zero initial policy (std 0.25 rad): it stays up
    assert np.all(m["env/fell"] == 0.0) and np.all(m["env/n_blowups"] == 0.0)
    assert np.all((m["env/trunk_height"] > 0.22) & (m["env/trunk_height"] < 0.37))
    params, cfg, prov = load_locomotion_policy(run_dir / "policy.npz")
    assert params["actor"]["log_std"].shape == (1, 12)
    assert cfg == LOCO_PRESETS["loco_tiny"] and prov["task"] == "go2_velocity_tracking"
    assert (prov["updates"], prov["planned_updates"], prov["env_steps_per_seed"]) == (2, 4, 128)
    report = json.loads((run_dir / "tracking.json").read_text())
    assert report["episodes"] == 4 and set(report["mean_abs_err"]) == {"x", "y", "yaw"}
    assert report["fall_rate"][0] == 0.0 and "provenance" in report  # the policy mean is near zero: it stands
    assert all(np.isfinite(v[0]) for v in report["mean_abs_err"].values())


def test_train_locomotion_cli_errors_are_one_line(tmp_path, capsys):
    from seanav_jax.experiments.train_locomotion import main

    for argv, needle in ((["--preset", "nope"], "invalid choice"), (["--resume", str(tmp_path / "missing")], "no config.json"),
                         (["--set", "ppo.lr=abc"], "lr must be float"), (["--steps", "0"], "must be >= 1")):
        with pytest.raises(SystemExit) as e:
            main(argv)
        err = capsys.readouterr().err
        assert e.value.code == 2 and len(err.strip().splitlines()) == 1 and needle in err, (argv, err)
