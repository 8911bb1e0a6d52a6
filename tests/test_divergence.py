"""A diverging run stops with a diagnostic and keeps the last good checkpoint."""
import pytest

from seanav_jax.config import NetworkConfig, PPOConfig, TrainConfig, replace
from seanav_jax.envs.trivial import PointGoalEnv
from seanav_jax.io.checkpoint import list_checkpoints
from seanav_jax.ppo.loop import DivergenceError, run_training

CFG = TrainConfig(total_steps=16 * 8 * 4, seeds=1, chunk_updates=2,
                  ppo=PPOConfig(num_envs=16, unroll=8, num_minibatches=2, epochs=1,
                                network=NetworkConfig(hidden=(16,), encoder_hidden=(8,), latent=4)))


def test_nan_learning_rate_stops_at_the_first_update_without_saving(tmp_path):
    with pytest.raises(DivergenceError, match=r"non-finite \S+.* at update 1 \(seed 0\).*last good checkpoint: none"):
        run_training(replace(CFG, **{"ppo.lr": float("nan")}), PointGoalEnv(), tmp_path / "run", progress=False,
                     log_every_chunk=False, tensorboard=False)
    assert list_checkpoints(tmp_path / "run") == []


def test_healthy_run_reports_finite_updates(tmp_path):
    run_training(CFG, PointGoalEnv(), tmp_path / "run", progress=False, log_every_chunk=False, tensorboard=False)
    assert len(list_checkpoints(tmp_path / "run")) == 2
