"""The command lines: smoke runs with tiny sizes and one-line errors (exit 2) on bad input."""
import json
import subprocess
import sys
from pathlib import Path

import pytest
from fast_compile import fast_compile_env

# the shipped policy has the paper network, hidden (512, 256, 128); the tiny preset's is (32, 32)
SHIPPED = str(Path(__file__).resolve().parent.parent / "seanav_jax" / "policies" / "seanav_base.npz")


def _run(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=timeout,
                          env=fast_compile_env())


def _one_line_error(proc, *needles):
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-1500:])
    _check_one_line(proc.stderr, needles)


def _check_one_line(stderr, needles):
    lines = [l for l in stderr.splitlines() if l.strip() and "warp" not in l]
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    for n in needles:
        assert n in lines[0], lines[0]


def _main_error(main, argv, capsys, *needles):
    """The same check in this process: main(argv) exits with code 2 and one line on stderr.
    One case of each command also runs as a real process (``_run``); the rest run here, as a
    subprocess spends ~5 s importing JAX and MuJoCo for each."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    _check_one_line(capsys.readouterr().err, needles)


def test_evaluate_bad_input_as_a_process():
    _one_line_error(_run("seanav_jax.experiments.evaluate", "--bogus"), "unrecognized arguments: --bogus")


@pytest.mark.parametrize("args, needles", [
    (["--difficulty", "extreme"], ["extreme", "valid: easy, medium, hard"]),
    (["--policy", "/nonexistent/p.npz"], ["does not exist"]),
    (["--bogus"], ["unrecognized arguments: --bogus"]),
    (["--trials", "0"], ["--trials"]),
])
def test_evaluate_bad_input(args, needles, capsys):
    from seanav_jax.experiments import evaluate

    _main_error(evaluate.main, args, capsys, *needles)


def test_evaluate_bad_scene_file_and_policy_file(tmp_path, capsys):
    from seanav_jax.experiments import evaluate

    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"arena": {"size": [10, 10]}, "obstacles": [{"shape": "sphere", "center": [0, 0]}]}))
    _main_error(evaluate.main, ["--scene", str(bad)], capsys, "obstacles[0]")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    _main_error(evaluate.main, ["--policy", str(junk)], capsys, "not a readable")


def test_train_smoke_then_refuses_to_overwrite(tmp_path):
    run = tmp_path / "run"
    proc = _run("seanav_jax.experiments.train", "--preset", "tiny", "--run-dir", str(run), "--no-eval", "--quiet")
    assert proc.returncode == 0, proc.stderr[-2000:]
    for name in ("config.json", "metrics.csv", "policy.npz", "policy.json", "learning_curves.png"):
        assert (run / name).exists(), name
    prov = json.loads((run / "policy.json").read_text())
    assert prov["env_steps_per_seed"] > 0 and prov["seeds"] == 1
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    again = _run("seanav_jax.experiments.train", "--preset", "tiny", "--run-dir", str(run), "--no-eval", "--quiet")
    _one_line_error(again, "already holds a run")
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()} == before


@pytest.mark.parametrize("args, needles", [
    (["--set", "ppo.nope=1"], ["nope", "valid:"]),
    (["--set", "novalue"], ["field.path=value"]),
    (["--set", "ppo.num_envs=lots"], ["PPOConfig.num_envs must be int"]),
    (["--set", "env.nope.x=1"], ["unknown field 'nope' of EnvConfig"]),
    (["--disable", "r_nothing"], ["r_nothing", "valid: r_guide"]),
    (["--preset", "huge"], ["invalid choice"]),
    (["--resume", "/nonexistent/run"], ["no config.json"]),
    (["--resume", "/nonexistent/run", "--set", "ppo.lr=1e-4"], ["drop --set"]),
    (["--steps", "0"], ["total_steps (--steps) = 0: must be >= 1"]),
    (["--set", "ppo.num_minibatches=3", "--preset", "tiny"], ["not divisible by ppo.num_minibatches = 3"]),
    (["--minutes", "-1"], ["--minutes -1.0: must be > 0"]),
    # the first leaf in tree order (actor/log_std (3,) fits) whose shape differs
    (["--preset", "tiny", "--init-policy", SHIPPED], ["--init-policy", "'actor/mlp/0/b' has shape (512,) in the file",
                                                      "needs (32,)"]),
    (["--preset", "tiny", "--init-policy", "/nonexistent/p.npz"], ["does not exist"]),
    (["--resume", "/nonexistent/run", "--init-policy", SHIPPED], ["drop --init-policy"]),
])
def test_train_bad_input(args, needles, tmp_path, capsys):
    from seanav_jax.experiments import train

    _main_error(train.main, ["--run-dir", str(tmp_path / "r"), *args], capsys, *needles)
    assert not (tmp_path / "r").exists()


def test_train_bad_input_as_a_process(tmp_path):
    _one_line_error(_run("seanav_jax.experiments.train", "--run-dir", str(tmp_path / "r"), "--set", "ppo.nope=1"),
                    "nope", "valid:")
    assert not (tmp_path / "r").exists()


def test_train_resume_with_an_unreadable_config(tmp_path, capsys):
    from seanav_jax.experiments import train

    (tmp_path / "config.json").write_text('{"ppo": {"nope": 1}}')
    _main_error(train.main, ["--resume", str(tmp_path)], capsys, "config.json", "nope")
    (tmp_path / "config.json").write_text("{trunc")
    _main_error(train.main, ["--resume", str(tmp_path)], capsys, "config.json", "JSONDecodeError")


def test_ablate_rejects_unknown_names():
    _one_line_error(_run("seanav_jax.experiments.ablate", "--disable", "r_stuck", "bogus"),
                    "bogus", "valid: r_guide, r_clear, r_stuck, goal_dwell")


# ablate's tiny end-to-end run is tests/test_ablate.py::test_abs_baseline_trains_evaluates_and_writes_results
