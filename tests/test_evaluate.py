"""The evaluator: outcome bookkeeping by hand, a scripted policy in a known arena, JSON shape."""
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import PRESETS, EnvConfig, RandomizationConfig, replace
from seanav_jax.envs.scene_file import load_scene
from seanav_jax.envs.types import Trial
from seanav_jax.experiments.evaluate import TrialOutcome, evaluate_policy, summarize
from seanav_jax.io.policy import example_observation
from seanav_jax.ppo.networks import init_policy

from constant_policy import constant_policy, save_constant_policies, seed_stack

QUIET = RandomizationConfig(obs_noise=False, cmd_noise=False, dynamics=False)


def test_summary_rates_by_hand():
    # seed 0: 3 of 4 succeed, 1 collides (a success); seed 1: 1 of 4 succeeds, 2 collide.
    success = np.array([[1, 1, 1, 0], [0, 0, 1, 0]], bool)
    collided = np.array([[1, 0, 0, 0], [1, 1, 0, 0]], bool)
    t = np.array([[5.0, 10.0, 4.0, 20.0], [20.0, 20.0, 8.0, 20.0]])
    path = np.array([[5.0, 5.0, 4.0, 3.0], [1.0, 1.0, 8.0, 1.0]])
    r = summarize(TrialOutcome(success, collided, t, path))
    assert (r["SR"], r["SR_std"], r["TR"], r["CR"], r["CR_std"]) == (50.0, 25.0, 50.0, 37.5, 12.5)
    assert r["SR"] + r["TR"] == 100.0
    np.testing.assert_allclose(r["avg_speed"], np.mean([1.0, 0.5, 1.0, 1.0]), atol=1e-3)
    assert (r["trials"], r["seeds"]) == (4, 2)


def test_scripted_policy_in_a_known_arena():
    cfg = replace(PRESETS["tiny"], env=EnvConfig(randomization=QUIET))
    scene, _, _ = load_scene({"arena": {"size": [12.0, 4.0]}, "obstacles": []}, cfg.env.scene)
    # trial 0: goal 6 m straight ahead -> success at about 6 s (0.5 m early, 1 m/s after the lag);
    # trial 1: goal behind -> drives into the wall: collision and timeout.
    start = jnp.array([[-3.0, 0.0, 0.0], [-3.0, 0.0, 0.0]])
    goal = jnp.array([[3.0, 0.0], [-5.0, 0.0]])
    scenes = jax.tree.map(lambda x: jnp.broadcast_to(x, (1, 2) + x.shape), scene)
    suite = {"line": (scenes, Trial(start[None], goal[None]), {})}
    res = evaluate_policy(seed_stack(constant_policy(cfg, [1.0, 0.0, 0.0])), cfg, suite, horizon_s=10.0)["line"]
    assert (res["SR"], res["TR"], res["CR"]) == (50.0, 50.0, 50.0)
    # the successful trial: 5.5 m at ~1 m/s after a 0.1 s lag
    assert 0.9 < res["avg_speed"] < 1.01


def test_policy_seed_runs_one_training_seed_on_every_evaluation_seed():
    from seanav_jax.io.policy import one_policy_seed

    cfg = replace(PRESETS["tiny"], env=EnvConfig(randomization=QUIET))
    scene, _, _ = load_scene({"arena": {"size": [12.0, 4.0]}, "obstacles": []}, cfg.env.scene)
    # two evaluation seeds of one trial each: the goal 6 m straight ahead
    scenes = jax.tree.map(lambda x: jnp.broadcast_to(x, (2, 1) + x.shape), scene)
    suite = {"line": (scenes, Trial(jnp.array([[[-3.0, 0.0, 0.0]]] * 2), jnp.array([[[3.0, 0.0]]] * 2)), {})}
    ahead, still = constant_policy(cfg, [1.0, 0.0, 0.0]), constant_policy(cfg, [0.0, 0.0, 0.0])
    both = seed_stack(ahead, still)  # training seed 0 drives, 1 stands
    run = lambda p: evaluate_policy(p, cfg, suite, horizon_s=10.0)["line"]
    assert (run(both)["SR"], run(both)["SR_std"]) == (50.0, 50.0)  # evaluation seed i takes training seed i
    assert (run(one_policy_seed(both, 0))["SR"], run(one_policy_seed(both, 1))["SR"]) == (100.0, 0.0)
    assert jax.tree.leaves(one_policy_seed(both, 1))[0].shape[0] == 1


def test_policy_seed_the_file_lacks_is_a_one_line_error(capsys, tmp_path):
    from seanav_jax.experiments import evaluate

    policy = save_constant_policies(tmp_path / "p.npz", PRESETS["tiny"], [0.5, 0.0, 0.0], [0.5, 0.0, 0.0])
    out = tmp_path / "r.json"
    for bad in ("2", "-1"):
        with pytest.raises(SystemExit) as e:
            evaluate.main(["--difficulty", "easy", "--policy", str(policy), "--policy-seed", bad, "--json", str(out)])
        assert e.value.code == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and f"--policy-seed {bad}" in err and "valid: 0 to 1" in err, err
    assert not out.exists()


def test_collision_shapes_score_own_default_and_footprint():
    # A pillar 0.23 m to the side of a straight run: clear of the trunk (0.165 m) and of a
    # policy's shape without the head's extra 7 cm (0.195 m), inside the default head (0.265 m).
    from seanav_jax.config import BodyConfig
    from seanav_jax.experiments.evaluate import with_collision_shape

    quiet = replace(PRESETS["tiny"], env=EnvConfig(randomization=QUIET))
    cfg = replace(quiet, **{"env.body.head_extra": 0.0})
    scene, _, _ = load_scene({"arena": {"size": [12.0, 4.0]},
                              "obstacles": [{"shape": "cylinder", "center": [0.0, 0.43], "radius": 0.2}]}, cfg.env.scene)
    scenes = jax.tree.map(lambda x: jnp.broadcast_to(x, (1, 1) + x.shape), scene)
    suite = {"pass": (scenes, Trial(jnp.array([[[-3.0, 0.0, 0.0]]]), jnp.array([[[3.0, 0.0]]])), {})}
    params = seed_stack(constant_policy(cfg, [1.0, 0.0, 0.0]))
    own = evaluate_policy(params, cfg, suite, horizon_s=8.0)["pass"]
    default_cfg = with_collision_shape(cfg, "default")
    default = evaluate_policy(params, default_cfg, suite, horizon_s=8.0)["pass"]
    assert (own["SR"], own["CR"]) == (100.0, 0.0) and (default["SR"], default["CR"]) == (100.0, 100.0)
    assert default_cfg.env.body == BodyConfig() and with_collision_shape(cfg, "policy") is cfg
    assert replace(default_cfg, env=cfg.env) == cfg  # nothing else changed
    # the default head (0.265 m) touches the pillar; the physical footprint (0.165 m) does not
    footprint_cfg = with_collision_shape(default_cfg, "footprint")
    footprint = evaluate_policy(params, footprint_cfg, suite, horizon_s=8.0)["pass"]
    assert (footprint["SR"], footprint["CR"]) == (100.0, 0.0)
    assert with_collision_shape(footprint_cfg, "default").env.body == BodyConfig()


def test_evaluate_cli_writes_the_json_shape(tmp_path):
    import subprocess
    import sys

    policy = save_constant_policies(tmp_path / "p.npz", PRESETS["tiny"], [0.5, 0.0, 0.0], [0.5, 0.0, 0.0])
    out = tmp_path / "r.json"
    proc = subprocess.run([sys.executable, "-m", "seanav_jax.experiments.evaluate", "--difficulty", "easy,hard",
                           "--trials", "3", "--seeds", "2", "--horizon", "1", "--policy", str(policy),
                           "--randomization", "off", "--json", str(out)], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = json.loads(out.read_text())
    assert res["provenance"]["randomization"] == "off" and res["provenance"]["policy_seed"] is None
    assert set(res) == {"easy", "hard", "provenance"}
    for d in ("easy", "hard"):
        r = res[d]
        assert {"SR", "SR_std", "CR", "CR_std", "TR", "TR_std", "avg_speed", "trials", "seeds", "scene_stats"} <= set(r)
        assert r["trials"] == 3 and r["seeds"] == 2 and r["SR"] + r["TR"] == 100.0
        assert set(r["scene_stats"]) == {"coverage", "obstacles"}
    assert {"commit", "command", "device", "wall_s", "date"} <= set(res["provenance"])
    assert res["provenance"]["training"] == {"note": "test"}  # the policy file's own provenance
    assert res["hard"]["scene_stats"]["coverage"] > res["easy"]["scene_stats"]["coverage"]


def test_action_noise_draws_that_many_policy_stds_around_the_mean():
    from types import SimpleNamespace

    from seanav_jax.experiments.evaluate import evaluation_action
    from seanav_jax.ppo.networks import policy_log_std, policy_mean

    cfg = PRESETS["tiny"]
    params = init_policy(jax.random.PRNGKey(3), example_observation(cfg), cfg.ppo.network)
    params["actor"]["log_std"] = jnp.log(jnp.array([0.5, 0.2, 1.0]))
    obs = jax.tree.map(lambda x: x + 0.3, example_observation(cfg))
    state = SimpleNamespace(obs=obs, key=jax.random.PRNGKey(7))
    mean = policy_mean(params, obs)
    assert jnp.array_equal(evaluation_action(params, state, 0), mean)  # the default is the mean itself
    draws = lambda scale: jax.vmap(lambda t: evaluation_action(params, state, t, scale))(jnp.arange(4000))
    one, two = draws(1.0), draws(2.0)
    np.testing.assert_allclose(two - mean, 2.0 * (one - mean), rtol=1e-5, atol=1e-6)  # the same draw, scaled
    z = (one - mean) / jnp.exp(policy_log_std(params))
    assert np.all(np.abs(np.asarray(z.mean(0))) < 0.06) and np.all(np.abs(np.asarray(z.std(0)) - 1.0) < 0.05)
    assert abs(float(jnp.corrcoef(z[1:, 0], z[:-1, 0])[0, 1])) < 0.06  # a fresh draw each step
    other = evaluation_action(params, SimpleNamespace(obs=obs, key=jax.random.PRNGKey(8)), 0, 1.0)
    assert not jnp.allclose(other, one[0])  # the env's key decides the draw ...
    assert jnp.array_equal(evaluation_action(params, state, 0, 1.0), one[0])  # ... and the same key repeats it


def test_action_noise_out_of_range_is_a_one_line_error(capsys):
    from seanav_jax.experiments import evaluate

    for bad in ("-0.5", "nan", "11"):
        with pytest.raises(SystemExit) as e:
            evaluate.main(["--difficulty", "easy", "--action-noise", bad])
        assert e.value.code == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "--action-noise" in err and "[0, 10]" in err, err


def test_arena_gap_or_traps_out_of_range_is_a_one_line_error(capsys, tmp_path):
    from seanav_jax.experiments import evaluate

    out = tmp_path / "r.json"
    for flag, bad, says in (("--arena-gap", "-0.1", "[0, 1] m"), ("--arena-gap", "nan", "[0, 1] m"),
                            ("--arena-gap", "0.9", "use a smaller --arena-gap"), ("--traps", "-1", "[0, 6]"),
                            ("--traps", "7", "[0, 6]")):
        with pytest.raises(SystemExit) as e:
            evaluate.main(["--difficulty", "hard", "--trials", "1", "--seeds", "1", flag, bad, "--json", str(out)])
        assert e.value.code == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and says in err, err
    assert not out.exists()


def test_randomization_off_makes_the_rollout_independent_of_the_noise_key(capsys):
    from seanav_jax.experiments import evaluate
    from seanav_jax.experiments.evaluate import make_trial_runner, with_randomization

    cfg = PRESETS["tiny"]
    assert with_randomization(cfg, "on") is cfg
    sparse = replace(cfg, **{"env.randomization.ray_dropout": 0.2})
    off = with_randomization(sparse, "off")
    assert off.env.randomization == replace(QUIET, ray_dropout=0.2)  # --ray-dropout's share stays
    assert replace(off, env=sparse.env) == sparse  # nothing else changed
    # the line arena of test_scripted_policy_in_a_known_arena, goal 6 m ahead, two noise keys
    scene, _, _ = load_scene({"arena": {"size": [12.0, 4.0]}, "obstacles": []}, cfg.env.scene)
    scenes = jax.tree.map(lambda x: jnp.broadcast_to(x, (2, 1) + x.shape), scene)
    trials = Trial(jnp.full((2, 1, 3), jnp.array([-3.0, 0.0, 0.0])), jnp.full((2, 1, 2), jnp.array([3.0, 0.0])))
    keys = jnp.stack([jax.random.PRNGKey(0), jax.random.PRNGKey(5)])
    paths = lambda c: np.asarray(make_trial_runner(c, horizon_s=8.0)(
        seed_stack(*[constant_policy(c, [1.0, 0.0, 0.0])] * 2), scenes, trials, keys).path_length)[:, 0]
    noisy, quiet = paths(cfg), paths(with_randomization(cfg, "off"))
    assert noisy[0] != noisy[1]  # command noise and friction differ between the keys ...
    assert quiet[0] == quiet[1]  # ... and without them the keys do not matter
    with pytest.raises(SystemExit) as e:
        evaluate.main(["--difficulty", "easy", "--randomization", "none"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--randomization" in err and "'off'" in err, err


@pytest.mark.parametrize("mode", ["on", "off"])
@pytest.mark.parametrize("tool, report", [("failures", "failure_report"), ("contacts", "contact_report")])
def test_the_diagnostics_take_evaluates_randomization(tool, report, mode, tmp_path, monkeypatch):
    """failures and contacts --randomization: the config their report rolls out has Table 5's
    draws switched as evaluate's flag switches them (ray dropout untouched), and the JSON says which."""
    import importlib

    from seanav_jax.experiments.evaluate import with_randomization
    from seanav_jax.io.policy import SHIPPED_POLICY, load_policy

    module, seen = importlib.import_module(f"seanav_jax.experiments.{tool}"), {}

    def keep_config(params, cfg, *args, **kwargs):
        seen["cfg"] = cfg
        return {}

    monkeypatch.setattr(module, report, keep_config)
    out = tmp_path / "r.json"
    assert module.main(["--randomization", mode, "--json", str(out)]) == 0
    _, trained, _ = load_policy(SHIPPED_POLICY)
    r = seen["cfg"].env.randomization
    assert r == with_randomization(trained, mode).env.randomization
    assert (r.obs_noise, r.cmd_noise, r.dynamics) == ((True,) * 3 if mode == "on" else (False,) * 3)
    assert r.ray_dropout == trained.env.randomization.ray_dropout
    assert json.loads(out.read_text())["provenance"]["randomization"] == mode


def test_training_rows_are_the_training_draws_of_those_rows(tmp_path, capsys):
    from seanav_jax.experiments.evaluate import TRAINING_ROOM_SEED, _training_room_draw, training_row_suites

    sc = PRESETS["tiny"].env.scene
    suites = training_row_suites([0, 9], 3, 2, sc)
    assert set(suites) == {"train_row_0", "train_row_9"}
    scenes, trials, stats = suites["train_row_9"]
    assert trials.goal.shape == (2, 3, 2) and stats["row"] == 9
    # seed 1's trial 2 is training_room's draw from that seed's key, at that row
    key = jax.random.split(jax.random.PRNGKey(TRAINING_ROOM_SEED + 1), 3)[2]
    want_scene, want_trial = _training_room_draw(sc)(key[None], jnp.int32(9))  # training_room, jitted
    np.testing.assert_allclose(np.asarray(trials.goal[1, 2]), np.asarray(want_trial.goal[0]), atol=1e-6)
    np.testing.assert_allclose(np.asarray(scenes.obstacles.center[1, 2]), np.asarray(want_scene.obstacles.center[0]),
                               atol=1e-6)
    assert stats["coverage"] > suites["train_row_0"][2]["coverage"]

    from seanav_jax.experiments import evaluate

    policy = save_constant_policies(tmp_path / "p.npz", PRESETS["tiny"], [0.5, 0.0, 0.0])
    out = tmp_path / "r.json"
    # in this process, so that the rooms' draw compiled above serves the command too
    assert evaluate.main(["--training-rows", "9,0", "--trials", "3", "--seeds", "2", "--first-seed", "1",
                          "--horizon", "1", "--policy", str(policy), "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert set(res) == {"train_row_0", "train_row_9", "provenance"}  # rows alone: no difficulties
    assert res["train_row_9"]["trials"] == 3 and res["provenance"]["training_room_seed"] == TRAINING_ROOM_SEED
    assert res["provenance"]["first_seed"] == 1
    out.unlink()

    for bad in ("10", "x", "-1", ","):
        with pytest.raises(SystemExit) as e:
            evaluate.main(["--training-rows", bad, "--trials", "2", "--seeds", "1", "--policy", str(policy),
                           "--json", str(out)])
        err = capsys.readouterr().err.strip()
        assert e.value.code == 2 and not out.exists()
        assert len(err.splitlines()) == 1 and "--training-rows" in err and "0-9" in err, err


def test_first_seed_starts_the_sweep_at_a_later_evaluation_seed():
    from seanav_jax.experiments.evaluate import difficulty_suites, training_row_suites

    sc = PRESETS["tiny"].env.scene
    leaves = lambda suite: jax.tree.leaves(suite[:2])  # noqa: E731  (scenes, trials)
    whole, later = difficulty_suites("medium", 2, 3, sc), difficulty_suites("medium", 2, 2, sc, first_seed=1)
    for a, b in zip(leaves(whole), leaves(later)):
        np.testing.assert_array_equal(np.asarray(a[1:]), np.asarray(b))  # seeds 1, 2 of the whole sweep
    assert not np.array_equal(np.asarray(whole[1].goal[0]), np.asarray(later[1].goal[0]))
    rows, rows_later = training_row_suites([5], 2, 2, sc), training_row_suites([5], 2, 1, sc, first_seed=1)
    np.testing.assert_array_equal(np.asarray(rows["train_row_5"][1].goal[1]),
                                  np.asarray(rows_later["train_row_5"][1].goal[0]))


@pytest.mark.parametrize("tool", ["evaluate", "failures"])
def test_negative_first_seed_is_a_one_line_error(tool, capsys, tmp_path):
    import importlib

    main = importlib.import_module(f"seanav_jax.experiments.{tool}").main
    out = tmp_path / "r.json"
    with pytest.raises(SystemExit) as e:
        main(["--difficulty", "easy", "--first-seed", "-2", "--json", str(out)])
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and not out.exists()
    assert len(err.splitlines()) == 1 and "--first-seed -2" in err and "valid: a whole number >= 0" in err, err
