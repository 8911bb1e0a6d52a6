"""Policy export: the NumPy module equals the JAX policy (one step, and its own histories
against the env's over a rollout, with and without the progress memory), ONNX equals it too,
and the command line refuses bad input."""
import ast
import importlib.util
import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import PRESETS, EnvConfig, RandomizationConfig, replace
from seanav_jax.envs import geometry
from seanav_jax.envs.progress_memory import SINCE_CAP
from seanav_jax.envs.scene_file import load_scene
from seanav_jax.envs.sensors import world_to_body
from seanav_jax.envs.types import Observation, Trial
from seanav_jax.envs.visit_memory import FAR
from seanav_jax.experiments import export
from seanav_jax.io.policy import DETOUR_POLICY, FAN_POLICY, SHIPPED_POLICY, example_observation, load_policy, save_policy
from seanav_jax.ppo.networks import init_policy, policy_mean

from env_rollout import STEPS, env_rollout

TOL = 1e-5
QUIET = RandomizationConfig(obs_noise=False, cmd_noise=False, dynamics=False)
CFG = replace(PRESETS["tiny"], env=EnvConfig(randomization=QUIET))


def import_module(path):
    """Import a .py file by path, as a deployment would."""
    spec = importlib.util.spec_from_file_location(f"exported_{abs(hash(str(path)))}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    params, cfg, _ = load_policy(SHIPPED_POLICY)
    out = tmp_path_factory.mktemp("shipped")
    export.export_policy(params, cfg, out, seed=1, with_onnx=export.onnx_available())
    return jax.tree.map(lambda x: x[1], params), cfg, out


def random_observations(cfg, n, seed=0):
    s = cfg.env.sensor
    rng = np.random.default_rng(seed)
    return Observation(
        rays=np.log(rng.uniform(0.1, 5.0, (n, s.ray_history, s.n_rays))).astype(np.float32),
        proprio=rng.normal(0, 1, (n, s.proprio_history, 12)).astype(np.float32),
        goal=np.concatenate([rng.normal(0, 4, (n - 1, 2)), [[0.0, 0.0]]]).astype(np.float32))  # one goal at 0


def test_numpy_module_equals_the_jax_policy_on_random_inputs(shipped):
    params, cfg, out = shipped
    mod = import_module(out / "seanav_policy.py")
    policy = mod.Policy.load(out / "policy_weights.npz")
    obs = random_observations(cfg, 64)
    want = np.asarray(policy_mean(params, jax.tree.map(jnp.asarray, obs)))
    got = policy.mean(obs.rays, obs.proprio, obs.goal)
    assert got.shape == (64, 3) and np.abs(want).max() > 0.1
    np.testing.assert_allclose(got, want, atol=TOL)
    np.testing.assert_allclose(policy.mean(obs.rays[3], obs.proprio[3], obs.goal[3]), want[3], atol=TOL)
    # it is seed 1's actor, not seed 0's
    seed0 = jax.tree.map(lambda x: x[0], load_policy(SHIPPED_POLICY)[0])
    assert np.abs(np.asarray(policy_mean(seed0, jax.tree.map(jnp.asarray, obs))) - got).max() > 1e-3
    np.testing.assert_allclose(policy.saturate(np.array([5.0, -5.0, 0.5])), [2.0, -1.0, 0.5])


@pytest.mark.parametrize("path", [FAN_POLICY, DETOUR_POLICY], ids=["seanav_fan", "seanav_detour"])
def test_numpy_module_equals_the_shipped_fan_policies(tmp_path, path):
    """The 61-ray, 360° fan policies export as the 31-ray one does and say which bearings they
    read; seanav_detour also takes the visit memory's crumb counts."""
    params, cfg, _ = load_policy(path)
    export.export_policy(params, cfg, tmp_path, seed=0, with_onnx=False)
    policy = import_module(tmp_path / "seanav_policy.py").Policy.load(tmp_path / "policy_weights.npz")
    assert policy.n_rays == 61 and np.allclose(policy.fov, (-np.pi, np.pi))
    assert policy.visit_memory == cfg.env.sensor.visit_memory == (path == DETOUR_POLICY)
    obs = random_observations(cfg, 16)
    if cfg.env.sensor.visit_memory:
        obs = obs._replace(visits=np.random.default_rng(3).integers(0, 12, (16, cfg.env.sensor.visit_sectors + 1))
                           .astype(np.float32))
    want = np.asarray(policy_mean(jax.tree.map(lambda x: x[0], params), jax.tree.map(jnp.asarray, obs)))
    np.testing.assert_allclose(policy.mean(obs.rays, obs.proprio, obs.goal, visits=obs.visits), want, atol=TOL)


def test_exported_module_imports_only_numpy(shipped):
    _, _, out = shipped
    tree = ast.parse((out / "seanav_policy.py").read_text())
    names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert names == {"numpy"}
    with np.load(out / "policy_weights.npz", allow_pickle=False) as z:
        assert not any(z[k].dtype == object for k in z.files)


MEMORY_CFG = replace(CFG, **{"env.sensor.progress_memory": True})
VISITS_CFG = replace(CFG, **{"env.sensor.visit_memory": True, "env.sensor.visit_radius": 1.0,
                             "env.sensor.visit_here": 0.05, "env.sensor.visit_period": 10})


HOLD_CFG = replace(CFG, **{"env.policy_period": 5})


@pytest.mark.parametrize("cfg", [CFG, MEMORY_CFG, VISITS_CFG, HOLD_CFG],
                         ids=["plain", "progress_memory", "visit_memory", "policy_period_5"])
def test_controller_keeps_the_envs_histories(tmp_path, cfg):
    p = init_policy(jax.random.PRNGKey(1), example_observation(cfg), cfg.ppo.network)
    p["actor"]["mlp"][-1]["w"] = p["actor"]["mlp"][-1]["w"] * 150.0  # O(1) commands, some saturated
    params = jax.tree.map(lambda x: x[None], p)
    export.export_policy(params, cfg, tmp_path, with_onnx=False)
    ctrl = import_module(tmp_path / "seanav_policy.py").Controller.load(tmp_path / "policy_weights.npz")
    assert ctrl.policy.progress_memory == cfg.env.sensor.progress_memory
    scene, _, _ = load_scene({"arena": {"size": [12.0, 5.0]},
                              "obstacles": [{"shape": "cylinder", "center": [-3.0, 0.8], "radius": 0.3},
                                            {"shape": "box", "center": [-2.0, -1.5], "size": [1.0, 0.5]}]},
                             cfg.env.scene)
    start, goal = jnp.array([-4.0, 0.0, 0.2]), jnp.array([3.0, 1.0])
    ref = env_rollout(cfg.env, p, jax.random.PRNGKey(2), scene, Trial(start, goal))
    qpos, obs = ref["qpos"], ref["obs"]
    s = cfg.env.sensor
    cast = jax.jit(jax.vmap(lambda q: geometry.ray_distances(
        q[:2], geometry.ray_directions(q[2], s.n_rays, s.fov), scene.obstacles, 50.0)))
    raw = np.asarray(cast(jnp.asarray(qpos)))  # raw metres, beyond ray_max too: the module clips
    assert raw.max() > s.ray_max and raw.min() < 1.5
    goal_body = np.asarray(world_to_body(goal[None] - qpos[:, :2], qpos[:, 2]))
    assert np.abs(ref["command"]).max() > 0.3 and np.ptp(qpos[:, 0]) > 0.2  # the robot moves
    ctrl.reset()
    for t in range(STEPS + 1):
        frame = obs.proprio[t, -1]
        built = ctrl.proprio_frame(frame[:3], frame[6:9], frame[9:12])  # previous command from the controller
        np.testing.assert_allclose(built, frame, atol=TOL)
        command = ctrl.act(raw[t], built, goal_body[t], pose=qpos[t] if s.visit_memory else None)
        rays, proprio, g, *memory = ctrl.observation()
        if s.progress_memory:
            np.testing.assert_allclose(memory[0], obs.memory[t], atol=TOL, err_msg=f"memory, step {t}")
        if s.visit_memory:
            np.testing.assert_array_equal(memory[-1], obs.visits[t], err_msg=f"visits, step {t}")
        np.testing.assert_allclose(rays, obs.rays[t], atol=TOL, err_msg=f"rays, step {t}")
        np.testing.assert_allclose(proprio, obs.proprio[t], atol=TOL, err_msg=f"proprio, step {t}")
        np.testing.assert_allclose(g, obs.goal[t], atol=TOL, err_msg=f"goal, step {t}")
        if t < STEPS:
            np.testing.assert_allclose(command, ref["command"][t], atol=TOL, err_msg=f"command, step {t}")
    k = cfg.env.policy_period
    assert ctrl.policy.policy_period == k
    assert json.loads((tmp_path / "export.json").read_text())["decide_every_control_steps"] == k
    blocks = ref["command"][: STEPS // 5 * 5].reshape(-1, 5, 3)  # the evaluator's commands in 5-step blocks
    assert np.array_equal(blocks, np.broadcast_to(blocks[:, :1], blocks.shape)) == (k == 5)
    # the histories did wrap: ray frames changed at the 10 Hz refreshes only
    assert not np.allclose(obs.rays[0], obs.rays[-1])
    assert np.array_equal(obs.rays[6], obs.rays[9]) and not np.array_equal(obs.rays[9], obs.rays[10])
    if cfg.env.sensor.progress_memory:  # the robot fell behind its best and the clock ran on
        assert obs.memory[:, 0].max() > 0.1 and obs.memory[-1, 1] > 1.0
    if s.visit_memory:  # crumbs were dropped and counted in more than one place
        assert obs.visits[-1, :-1].sum() >= 2 and len({tuple(v) for v in obs.visits}) >= 3
        with pytest.raises(ValueError, match="pose"):
            ctrl.act(raw[0], built, goal_body[0])
    ctrl.reset()
    assert ctrl.calls == 0 and not ctrl.last_command.any()


def test_onnx_model_equals_the_jax_policy(shipped):
    ort = pytest.importorskip("onnxruntime")
    params, cfg, out = shipped
    obs = random_observations(cfg, 32, seed=5)
    session = ort.InferenceSession(str(out / "policy.onnx"), providers=["CPUExecutionProvider"])
    mean, command = session.run(["mean", "command"], {"rays": obs.rays, "proprio": obs.proprio, "goal": obs.goal})
    want = np.asarray(policy_mean(params, jax.tree.map(jnp.asarray, obs)))
    np.testing.assert_allclose(mean, want, atol=TOL)
    low, high = export.command_range(cfg)
    np.testing.assert_allclose(command, np.clip(want, low, high), atol=TOL)
    one = session.run(["mean"], {"rays": obs.rays[:1], "proprio": obs.proprio[:1], "goal": obs.goal[:1]})[0]
    np.testing.assert_allclose(one, want[:1], atol=TOL)


def test_progress_memory_policy_exports(tmp_path):
    """A progress-memory policy: the NumPy module and ONNX take the memory as the JAX policy does."""
    p = init_policy(jax.random.PRNGKey(4), example_observation(MEMORY_CFG), MEMORY_CFG.ppo.network)
    p["actor"]["mlp"][-1]["w"] = p["actor"]["mlp"][-1]["w"] * 150.0
    params = jax.tree.map(lambda x: x[None], p)
    export.export_policy(params, MEMORY_CFG, tmp_path, with_onnx=export.onnx_available())
    mod = import_module(tmp_path / "seanav_policy.py")
    policy = mod.Policy.load(tmp_path / "policy_weights.npz")
    assert policy.progress_memory and policy.progress_eps == pytest.approx(0.05)
    assert mod.SINCE_CAP == SINCE_CAP  # the NumPy-only module keeps its own copy of the env's cap
    rng = np.random.default_rng(7)
    obs = random_observations(MEMORY_CFG, 32)._replace(
        memory=np.abs(rng.normal(0, [2.0, 8.0], (32, 2))).astype(np.float32))
    want = np.asarray(policy_mean(p, jax.tree.map(jnp.asarray, obs)))
    np.testing.assert_allclose(policy.mean(obs.rays, obs.proprio, obs.goal, obs.memory), want, atol=TOL)
    # the memory matters to this network, and leaving it out is an error
    other = policy.mean(obs.rays, obs.proprio, obs.goal, obs.memory + np.float32([1.0, 5.0]))
    assert np.abs(other - want).max() > 1e-3
    with pytest.raises(ValueError, match="progress memory"):
        policy.mean(obs.rays, obs.proprio, obs.goal)
    ort = pytest.importorskip("onnxruntime")
    session = ort.InferenceSession(str(tmp_path / "policy.onnx"), providers=["CPUExecutionProvider"])
    mean, = session.run(["mean"], {"rays": obs.rays, "proprio": obs.proprio, "goal": obs.goal, "memory": obs.memory})
    np.testing.assert_allclose(mean, want, atol=TOL)


def test_visit_memory_policy_exports(tmp_path):
    """A visit-memory policy: the NumPy module and ONNX take the crumb counts as the JAX policy does."""
    p = init_policy(jax.random.PRNGKey(4), example_observation(VISITS_CFG), VISITS_CFG.ppo.network)
    p["actor"]["mlp"][-1]["w"] = p["actor"]["mlp"][-1]["w"] * 150.0
    params = jax.tree.map(lambda x: x[None], p)
    export.export_policy(params, VISITS_CFG, tmp_path, with_onnx=export.onnx_available())
    mod = import_module(tmp_path / "seanav_policy.py")
    policy = mod.Policy.load(tmp_path / "policy_weights.npz")
    s = VISITS_CFG.env.sensor
    assert policy.visit_memory and (policy.visit_sectors, policy.visit_period, policy.visit_slots) == (
        s.visit_sectors, s.visit_period, s.visit_slots)
    assert (policy.visit_radius, policy.visit_here) == pytest.approx((s.visit_radius, s.visit_here))
    assert mod.FAR == FAR  # the NumPy-only module keeps its own copy of the env's empty slot
    rng = np.random.default_rng(7)
    obs = random_observations(VISITS_CFG, 32)._replace(
        visits=rng.integers(0, 12, (32, s.visit_sectors + 1)).astype(np.float32))
    want = np.asarray(policy_mean(p, jax.tree.map(jnp.asarray, obs)))
    np.testing.assert_allclose(policy.mean(obs.rays, obs.proprio, obs.goal, visits=obs.visits), want, atol=TOL)
    other = policy.mean(obs.rays, obs.proprio, obs.goal, visits=obs.visits + 4.0)
    assert np.abs(other - want).max() > 1e-3
    with pytest.raises(ValueError, match="visit memory"):
        policy.mean(obs.rays, obs.proprio, obs.goal)
    ort = pytest.importorskip("onnxruntime")
    session = ort.InferenceSession(str(tmp_path / "policy.onnx"), providers=["CPUExecutionProvider"])
    mean, = session.run(["mean"], {"rays": obs.rays, "proprio": obs.proprio, "goal": obs.goal, "visits": obs.visits})
    np.testing.assert_allclose(mean, want, atol=TOL)


def test_safe_range_clip_is_exported():
    cfg = replace(CFG, **{"env.clip_to_safe_range": True})
    low, high = export.command_range(cfg)
    np.testing.assert_allclose(low, [-0.5, -0.8, -1.2]) and np.testing.assert_allclose(high, [1.5, 0.8, 1.2])
    np.testing.assert_allclose(export.command_range(CFG)[1], [2.0, 1.0, 2.0])


# ----------------------------------------------------------------------------- command line


def test_cli_help_and_bad_input(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        export.main(["--help"])
    assert e.value.code == 0 and "--overwrite" in capsys.readouterr().out
    proc = subprocess.run([sys.executable, "-m", "seanav_jax.experiments.export", "--policy",
                           str(tmp_path / "none.npz"), "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and "does not exist" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not (tmp_path / "out").exists()
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "policy_weights.npz").write_bytes(b"keep")
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    for argv, words in [(["--out", str(busy)], "--overwrite"), (["--out", str(a_file)], "is a file"),
                        (["--out", str(tmp_path / "o2"), "--policy-seed", "7"], "--policy-seed"),
                        (["--out", str(tmp_path / "o3"), "--policy", str(a_file)], "not a readable .npz")]:
        with pytest.raises(SystemExit) as e:
            export.main(argv)
        err = capsys.readouterr().err
        assert e.value.code == 2 and words in err and len(err.strip().splitlines()) == 1, (argv, err)
    assert (busy / "policy_weights.npz").read_bytes() == b"keep"
    assert not (tmp_path / "o2").exists() and not (tmp_path / "o3").exists()


def test_cli_exports_and_overwrites(tmp_path, capsys):
    policy = tmp_path / "p.npz"
    p = init_policy(jax.random.PRNGKey(0), example_observation(CFG), CFG.ppo.network)
    save_policy(policy, jax.tree.map(lambda x: jnp.stack([x, x]), p), CFG, {"note": "test"})
    out = tmp_path / "deploy"
    assert export.main(["--policy", str(policy), "--out", str(out), "--no-onnx"]) == 0
    assert {f.name for f in out.iterdir()} == {"policy_weights.npz", "seanav_policy.py", "export.json"}
    (out / "notes.txt").write_text("mine")
    assert export.main(["--policy", str(policy), "--out", str(out), "--overwrite", "--policy-seed", "1"]) == 0
    names = {f.name for f in out.iterdir()}
    assert {"policy_weights.npz", "seanav_policy.py", "export.json", "notes.txt"} <= names
    assert ("policy.onnx" in names) == export.onnx_available()
    assert '"policy_seed": 1' in (out / "export.json").read_text()
    capsys.readouterr()
