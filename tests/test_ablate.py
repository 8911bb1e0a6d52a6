"""experiments.ablate: the ABS-style baseline, the speed presets and --full as config changes,
one-line errors for bad flags, and one tiny end-to-end run (the baseline)."""
import dataclasses
import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import PRESETS, ActionLossConfig, RewardConfig, ServoConfig, TrainConfig
from seanav_jax.experiments import ablate, train
from fast_compile import fast_compile_env
from seanav_jax.experiments.ablations import (ABLATIONS, apply_ablations, apply_variant, config_mismatches,
                                              variant_of)
from seanav_jax.rewards import terms
from seanav_jax.rewards.table import REWARD_TABLE, RewardInputs, weighted_terms


def _differing(a, b, prefix="") -> set:
    """Dotted paths of the leaves where two config dicts differ."""
    out = set()
    for k in a:
        if isinstance(a[k], dict):
            out |= _differing(a[k], b[k], f"{prefix}{k}.")
        elif a[k] != b[k]:
            out.add(prefix + k)
    return out


def test_abs_baseline_config():
    cfg = apply_variant(PRESETS["tiny"], variant_of(baseline="abs"))
    r = cfg.env.reward
    assert (r.clear, r.guide, r.stuck, r.reach, r.collision, r.track) == (0.0,) * 6
    assert (r.late_reach_soft, r.late_reach_tight, r.agile, r.no_move, r.collision_flat) == (60.0, 60.0, 10.0, 20.0, 100.0)
    assert cfg.env.termination == "fixed_timeout" and cfg.env.terminate_on_collision and cfg.env.episode_s == 20.0
    assert cfg.ppo.action_loss.reg_coef == 0.0 and cfg.ppo.action_loss.smth_coef == 0.0
    assert not cfg.env.clip_to_safe_range and not cfg.env.body.expansion
    assert (cfg.env.sensor.ray_history, cfg.env.sensor.proprio_history) == (1, 1)
    assert cfg.ppo.num_envs == PRESETS["tiny"].ppo.num_envs  # the learner's sizes stay the preset's
    expanded = apply_variant(PRESETS["tiny"], variant_of(baseline="abs", expansion=True))
    assert _differing(dataclasses.asdict(expanded), dataclasses.asdict(cfg)) == {"env.body.expansion"}
    assert expanded.env.body.expansion


def test_speed_presets_and_full():
    high = apply_variant(TrainConfig(), variant_of(speed="high"))
    low = apply_variant(TrainConfig(), variant_of(speed="low"))
    assert high.ppo.action_loss.a_max == (1.75, 0.8, 1.2) and low.ppo.action_loss.a_max == (0.75, 0.8, 1.2)
    np.testing.assert_allclose(high.ppo.action_loss.tau, (1.25 * 1.75 / 1.5, 0.6, 1.0))  # 1.4583
    np.testing.assert_allclose(low.ppo.action_loss.tau, (0.625, 0.6, 1.0))
    assert high.env.servo.cmd_high == (1.75, 1.0, 2.0) and low.env.servo.cmd_high == (0.75, 1.0, 2.0)
    changed = {"ppo.action_loss.a_max", "ppo.action_loss.tau", "env.servo.cmd_high"}
    assert _differing(dataclasses.asdict(high), dataclasses.asdict(TrainConfig())) == changed
    assert _differing(dataclasses.asdict(low), dataclasses.asdict(TrainConfig())) == changed
    assert apply_variant(TrainConfig(), variant_of(full=True)) == TrainConfig()


def test_seanav_defaults_untouched():
    """The new ABS terms weigh 0 and the collision termination is off, so SEA-Nav's reward and
    episodes are what they were; its Table 4 weights and Eq. 3 bounds are the paper's."""
    cfg = TrainConfig()
    r = cfg.env.reward
    assert (r.clear, r.collision, r.guide, r.stuck, r.reach, r.track) == (6.0, 300.0, 2.0, 1.0, 50.0, 0.1)
    assert (r.late_reach_soft, r.late_reach_tight, r.agile, r.no_move, r.collision_flat) == (0.0,) * 5
    assert not cfg.env.terminate_on_collision and cfg.env.termination == "goal_dwell" and cfg.env.episode_s == 60.0
    assert ActionLossConfig().a_max == (1.5, 0.8, 1.2) and ServoConfig().cmd_high == (2.0, 1.0, 2.0)
    x = RewardInputs(vx=jnp.float32(0.0), vz=jnp.float32(0.0), forward_xy=jnp.array([-1.0, 0.0]),
                     clear_dir_xy=jnp.array([0.0, 1.0]), goal_dir_xy=jnp.array([3.0, 0.0]), goal_dist=jnp.float32(3.0),
                     collision=jnp.bool_(True), stuck=jnp.bool_(False), mean_yaw_rate=jnp.float32(0.0),
                     speed=jnp.float32(0.0), ang_vel_xy=jnp.zeros(2), joint_pos=jnp.zeros(0), joint_pos_prev=jnp.zeros(0),
                     command=jnp.zeros(3), velocity=jnp.zeros(3), time_left=jnp.float32(0.5))
    terms_of = jax.jit(weighted_terms, static_argnums=(1, 2, 3))  # one compile instead of op-by-op dispatch
    out = terms_of(x, RewardConfig(), 0.5, 0.02)
    for name in ("r_late_reach_soft", "r_late_reach_tight", "r_agile", "r_no_move", "r_collision_flat"):
        assert name in REWARD_TABLE and float(out[name]) == 0.0
    abs_out = terms_of(x, apply_variant(TrainConfig(), variant_of(baseline="abs")).env.reward, 0.5, 0.02)
    # hand values: soft 1/(1+(3/2)^2)/2, tight 1/(1+36)/1, standing still facing away 3 m off, a collision
    np.testing.assert_allclose(abs_out["r_late_reach_soft"], 60 * 0.02 / 3.25 / 2, rtol=1e-6)
    np.testing.assert_allclose(abs_out["r_late_reach_tight"], 60 * 0.02 / 37, rtol=1e-6)
    np.testing.assert_allclose(abs_out["r_no_move"], -20 * 0.02, rtol=1e-6)
    np.testing.assert_allclose(abs_out["r_collision_flat"], -100 * 0.02, rtol=1e-6)
    assert float(abs_out["r_agile"]) == 0.0 and float(abs_out["r_collision"]) == 0.0


def test_abs_terms_hand_values():
    np.testing.assert_allclose(terms.late_reach_reward(1.0, 1.5, sigma=2.0, window=2.0), 0.4, rtol=1e-6)
    assert float(terms.late_reach_reward(1.0, 2.5, sigma=2.0, window=2.0)) == 0.0
    f = jnp.array([1.0, 0.0])
    np.testing.assert_allclose(terms.agile_velocity_reward(1.0, f, jnp.array([0.0, 2.0]), 2.0, v_max=2.0, d_tight=0.5), 0.5)
    assert float(terms.agile_velocity_reward(1.0, f, jnp.array([-2.0, 0.0]), 2.0, v_max=2.0, d_tight=0.5)) == 0.0
    assert float(terms.agile_velocity_reward(-1.0, f, jnp.array([2.0, 0.0]), 2.0, v_max=2.0, d_tight=0.5)) == 0.0
    assert float(terms.agile_velocity_reward(0.0, f, jnp.array([0.3, 0.0]), 0.3, v_max=2.0, d_tight=0.5)) == 1.0
    away = jnp.array([-3.0, 0.0])
    assert float(terms.no_move_penalty(jnp.zeros(3), f, away, 3.0, d_far=2.0)) == -1.0
    assert float(terms.no_move_penalty(jnp.zeros(3), f, away, 1.5, d_far=2.0)) == 0.0  # near the goal
    assert float(terms.no_move_penalty(jnp.array([0.0, 0.0, 0.5]), f, away, 3.0, d_far=2.0)) == 0.0  # turning


@pytest.mark.parametrize("flags, preset", [(["--baseline", "abs"], "tiny"), (["--baseline", "abs", "--expansion"], "cpu"),
                                           (["--speed", "low"], "tiny"), (["--full"], "paper"),
                                           (["--disable", "r_stuck", "l_smth"], "tiny")])
def test_train_receives_the_variant(flags, preset):
    """The argv ablate hands to train resolves, through train's own parser, to the variant's config."""
    args = ablate.build_parser().parse_args(flags + ["--preset", preset, "--seeds", "2"])
    variant = variant_of(args.disable, args.baseline, args.expansion, args.speed, args.full)
    argv, run_dir = ablate.train_arguments(variant, args)
    cfg, _ = train.resolve_config(train.build_parser().parse_args(argv))
    assert cfg == dataclasses.replace(apply_variant(PRESETS[preset], variant), seeds=2)
    assert str(run_dir) == f"runs/{variant.run_name}"
    assert "--tier" not in argv  # base is train's default: not forwarded
    legged = ablate.build_parser().parse_args(["--full", "--tier", "legged"])
    assert ablate.train_arguments(variant_of(full=True), legged)[0][-2:] == ["--tier", "legged"]


def test_budget_arguments_keep_steps_and_end_the_session():
    parse = lambda *a: ablate.build_parser().parse_args(["--full", *a])
    assert ablate.budget_arguments(parse("--budget", "2e7", "--minutes", "9", "--trials", "5")) == [
        "--steps", "20000000", "--minutes", "9.0", "--eval-trials", "5"]
    # a resumed run keeps its length from config.json; the session limit still applies
    assert ablate.budget_arguments(parse("--budget", "2e7", "--minutes", "9", "--resume", "runs/x")) == ["--minutes", "9.0"]
    assert ablate.budget_arguments(parse("--budget", "15m")) == ["--minutes", "15.0"]


def test_ablations_unchanged_and_mismatch_check():
    assert apply_ablations(TrainConfig(), ["l_reg"]).env.clip_to_safe_range
    assert set(ABLATIONS) >= {"r_guide", "r_clear", "r_stuck", "goal_dwell", "fixed_timeout", "l_reg", "l_smth",
                              "proprio", "history", "expansion"}
    saved = dataclasses.asdict(apply_variant(TrainConfig(), variant_of(speed="high")))
    assert config_mismatches(json.loads(json.dumps(saved)), variant_of(speed="high").changes) == []
    assert config_mismatches(dataclasses.asdict(TrainConfig()), variant_of(speed="high").changes) == [
        "ppo.action_loss.a_max", "ppo.action_loss.tau", "env.servo.cmd_high"]


def _one_line_error(capsys, argv, *needles):
    with pytest.raises(SystemExit) as e:
        ablate.main(argv)
    assert e.value.code == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1, err
    for n in needles:
        assert n in err[0], err[0]


@pytest.mark.parametrize("argv, needles", [
    ([], ["give exactly one of", "got none"]),
    (["--baseline", "abs", "--speed", "high"], ["got --baseline, --speed"]),
    (["--full", "--disable", "r_stuck"], ["got --disable, --full"]),
    (["--full", "--expansion"], ["--expansion only goes with --baseline abs"]),
    (["--baseline", "abz"], ["unknown baseline 'abz'; valid: abs"]),
    (["--speed", "fast"], ["unknown speed preset 'fast'; valid: high, low"]),
    (["--disable", "r_stuck", "bogus"], ["unknown ablation 'bogus'", "valid: r_guide"]),
    (["--baseline", "abs", "--tier", "legged"], ["needs --tier base"]),
    (["--full", "--tier", "wheeled"], ["invalid choice: 'wheeled'"]),
    (["--full", "--budget", "soon"], ["--budget 'soon' must be a step count"]),
    (["--full", "--budget", "0m"], ["must be positive"]),
    (["--full", "--trials", "0"], ["--trials 0"]),
    (["--full", "--minutes", "0"], ["--minutes 0.0: must be a positive number"]),
    (["--full", "--budget", "5m", "--minutes", "3"], ["give the budget in steps"]),
])
def test_bad_flags_are_one_line_errors(capsys, argv, needles):
    _one_line_error(capsys, argv, *needles)


def test_resume_of_another_variant_is_refused(tmp_path, capsys):
    (tmp_path / "config.json").write_text(json.dumps(dataclasses.asdict(PRESETS["tiny"])))
    _one_line_error(capsys, ["--baseline", "abs", "--resume", str(tmp_path)], "not trained as --baseline abs")
    _one_line_error(capsys, ["--speed", "low", "--resume", str(tmp_path)], "not trained as --speed low", "a_max")


def test_abs_baseline_trains_evaluates_and_writes_results(tmp_path, monkeypatch, capsys):
    """The one tiny end-to-end run of ablate (training dominates: ~1 min on 2 cores)."""
    proc = subprocess.run([sys.executable, "-m", "seanav_jax.experiments.ablate", "--baseline", "abs", "--preset", "tiny",
                           "--seeds", "1", "--trials", "2", "--out", str(tmp_path / "res")],
                          capture_output=True, text=True, timeout=900, cwd=tmp_path, env=fast_compile_env())
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = json.loads((tmp_path / "res" / "abs.json").read_text())
    assert {"easy", "medium", "hard", "provenance"} <= set(res)
    for d in ("easy", "medium", "hard"):
        assert res[d]["SR"] + res[d]["TR"] == pytest.approx(100.0) and res[d]["trials"] == 2 and res[d]["seeds"] == 1
    prov = res["provenance"]
    assert prov["variant"]["name"] == "abs" and prov["variant"]["run_dir"] == "runs/baseline_abs" and prov["seed"] == 0
    assert prov["training"]["env_steps_per_seed"] == PRESETS["tiny"].total_steps and prov["training"]["seeds"] == 1
    cfg = json.loads((tmp_path / "runs" / "baseline_abs" / "config.json").read_text())
    assert cfg["env"]["reward"]["late_reach_soft"] == 60.0 and cfg["env"]["reward"]["guide"] == 0.0
    assert cfg["env"]["terminate_on_collision"] is True and cfg["env"]["body"]["expansion"] is False
    assert (tmp_path / "runs" / "baseline_abs" / "policy.npz").exists()

    # --resume of that finished run trains nothing and writes the same results, saying who wrote them
    def no_training(argv):
        raise AssertionError(f"train.main({argv}) called for a finished run")

    monkeypatch.setattr(train, "main", no_training)
    monkeypatch.chdir(tmp_path)
    argv = ["--baseline", "abs", "--resume", "runs/baseline_abs", "--out", "res2"]
    monkeypatch.setattr(sys, "argv", ["ablate.py", *argv])  # what provenance reads the command from
    assert ablate.main(argv) == 0
    assert "writing its results only" in capsys.readouterr().out
    again = json.loads((tmp_path / "res2" / "abs.json").read_text())
    written = again["provenance"].pop("results_written_by")
    assert again == res and "--resume runs/baseline_abs" in written["command"] and written["commit"]


def _eval_json(run_dir, **training):
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "eval.json").write_text(json.dumps({"hard": {}, "provenance": {"training": training}}))
    return run_dir


def test_evaluated_run_needs_every_planned_update(tmp_path):
    assert ablate.evaluated_run(_eval_json(tmp_path / "a", updates=350, planned_updates=350))
    assert not ablate.evaluated_run(_eval_json(tmp_path / "b", updates=300, planned_updates=350))  # --finish-early
    assert not ablate.evaluated_run(_eval_json(tmp_path / "c", updates=0, planned_updates=0))
    assert not ablate.evaluated_run(_eval_json(tmp_path / "d"))  # an older eval.json without the counts
    assert not ablate.evaluated_run(tmp_path / "missing")
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "eval.json").write_text("{trunc")
    assert not ablate.evaluated_run(tmp_path / "e")
