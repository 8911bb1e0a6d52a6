"""A diverging run stops with a diagnostic naming the quantity (loss, gradient, parameters),
the update and the seed, and keeps the last good checkpoint."""
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import pytest

from seanav_jax.config import NetworkConfig, PPOConfig, TrainConfig, replace
from seanav_jax.envs.trivial import PointGoalEnv
from seanav_jax.io.checkpoint import list_checkpoints, verify_checkpoint
from seanav_jax.ppo.loop import DivergenceError, run_training
from seanav_jax.ppo.train import NONFINITE, first_nonzero, make_train, nonfinite_code

CFG = TrainConfig(total_steps=16 * 8 * 4, seeds=1, chunk_updates=2,
                  ppo=PPOConfig(num_envs=16, unroll=8, num_minibatches=2, epochs=1,
                                network=NetworkConfig(hidden=(16,), encoder_hidden=(8,), latent=4)))


def _run(cfg, run_dir, trainer):
    return run_training(cfg, ENV, run_dir, progress=False, log_every_chunk=False, tensorboard=False, trainer=trainer)


class Counted(NamedTuple):
    inner: Any
    n: jax.Array  # steps since the env's first reset
    nan_after: jax.Array  # rewards are NaN from step nan_after + 1 on

    @property
    def obs(self):
        return self.inner.obs


class NaNRewardsAfter:
    """PointGoalEnv whose rewards turn NaN after ``state.nan_after`` steps (never, unless a test
    sets it: data, so one compiled trainer serves the healthy and the failing run)."""

    action_size = 3
    inner = PointGoalEnv()

    def reset(self, key):
        return Counted(self.inner.reset(key), jnp.int32(0), jnp.int32(2**30))

    def step(self, state, action):
        inner, tr = self.inner.step(state.inner, action)
        n = state.n + 1
        return state._replace(inner=inner, n=n), tr._replace(reward=jnp.where(n > state.nan_after, jnp.nan, tr.reward))


ENV = NaNRewardsAfter()


@pytest.fixture(scope="module")
def trainer():
    return make_train(CFG, ENV)


def test_nan_learning_rate_stops_at_the_first_update_without_saving(tmp_path):
    with pytest.raises(DivergenceError, match=r"non-finite parameters at update 1 \(seed 0\);.*last good checkpoint: none"):
        run_training(replace(CFG, **{"ppo.lr": float("nan")}), PointGoalEnv(), tmp_path / "run", progress=False,
                     log_every_chunk=False, tensorboard=False)
    assert list_checkpoints(tmp_path / "run") == []


def test_healthy_run_reports_finite_updates(tmp_path, trainer):
    _run(CFG, tmp_path / "run", trainer)
    assert len(list_checkpoints(tmp_path / "run")) == 2


def test_nan_reward_names_the_loss_and_the_rollout_and_keeps_the_last_checkpoint(tmp_path, trainer):
    def nan_after_16_steps(keys):
        s = trainer.init_seeds(keys)
        return s._replace(env_state=s.env_state._replace(nan_after=jnp.full_like(s.env_state.nan_after, 16)))

    # unroll 8: update 3 (the second chunk's first) is the first to see NaN rewards
    with pytest.raises(DivergenceError, match=r"non-finite loss at update 3 \(seed 0\), after non-finite rollout "
                                              r"metrics .*reward/mean.*last good checkpoint: \S*ckpt_000000002.npz"):
        _run(CFG, tmp_path / "run", trainer._replace(init_seeds=nan_after_16_steps))
    kept = list_checkpoints(tmp_path / "run")
    assert [p.name for p in kept] == ["ckpt_000000002.npz"] and verify_checkpoint(kept[0])


def test_nonfinite_code_names_the_first_bad_quantity_of_an_sgd_step():
    ok, nan = jnp.float32(1.0), jnp.float32(jnp.nan)
    good, bad = {"w": jnp.ones(3)}, {"w": jnp.array([1.0, jnp.inf, 0.0])}
    codes = [int(nonfinite_code(*args)) for args in
             [(ok, ok, good), (nan, nan, bad), (ok, nan, bad), (ok, ok, bad), (ok, jnp.float32(jnp.inf), good)]]
    assert [NONFINITE[c] for c in codes] == ["nothing", "loss", "gradient", "parameters", "gradient"]
    assert int(first_nonzero(jnp.array([[0, 0], [3, 1]]))) == 3 and int(first_nonzero(jnp.zeros((2, 2), int))) == 0
