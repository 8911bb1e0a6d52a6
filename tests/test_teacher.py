"""ppo.teacher_coef: the privileged path follower (envs/path_follower.py) as a teacher in PPO's
loss on the base tier: it needs the rooms' field, and an update logs a finite teacher loss."""
import subprocess
import sys

import jax
import numpy as np
import pytest

from fast_compile import fast_compile_env
from seanav_jax.config import PRESETS, replace
from seanav_jax.envs.base import BaseNavEnv
from seanav_jax.ppo.train import make_train, teacher_problem

TINY = replace(PRESETS["tiny"], **{"env.reward.guide_path": True, "ppo.teacher_coef": 1.0})


def test_teacher_needs_the_rooms_field():
    assert teacher_problem(TINY) is None
    assert teacher_problem(PRESETS["tiny"]) is None  # off: nothing needed
    blind = replace(TINY, **{"env.reward.guide_path": False})
    assert "guide_path" in teacher_problem(blind)
    with pytest.raises(ValueError, match="guide_path"):
        make_train(blind, BaseNavEnv(blind.env))


def test_update_logs_a_finite_teacher_loss():
    trainer = make_train(TINY, BaseNavEnv(TINY.env))
    state = trainer.init(jax.random.PRNGKey(0))
    _, metrics = jax.jit(trainer.update)(state)
    loss = float(metrics["loss/teacher"])
    # a fresh policy commands about 0 while the teacher walks at up to 1 m/s and turns at up to 2 rad/s
    assert np.isfinite(loss) and 0.0 < loss < 3.0 ** 2 + 2.0 ** 2
    off = make_train(PRESETS["tiny"], BaseNavEnv(PRESETS["tiny"].env))
    # the metrics' names need a trace, not a compile
    _, metrics_off = jax.eval_shape(off.update, off.init(jax.random.PRNGKey(0)))
    assert "loss/policy" in metrics_off and "loss/teacher" not in metrics_off


def test_train_cli_refuses_a_teacher_without_the_field(tmp_path):
    r = subprocess.run([sys.executable, "-m", "seanav_jax.experiments.train", "--preset", "tiny", "--set",
                        "ppo.teacher_coef=1.0", "--run-dir", str(tmp_path / "run")], capture_output=True, text=True,
                       env=fast_compile_env(), timeout=300)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "guide_path" in r.stderr
    assert not (tmp_path / "run").exists()
