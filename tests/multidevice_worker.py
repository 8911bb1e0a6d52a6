"""The multi-device half of tests/test_multidevice.py, run in a subprocess that has two
simulated CPU devices (XLA_FLAGS=--xla_force_host_platform_device_count=2, set before jax is
imported). It trains, resumes and refreshes; the test process compares what it wrote.

    python tests/multidevice_worker.py OUT_DIR

OUT_DIR/one:        1 device, the whole run
OUT_DIR/two:        2 devices, the whole run
OUT_DIR/two_split:  2 devices, one chunk, then resumed on 2 devices
OUT_DIR/mixed:      2 devices, one chunk, then resumed on 1 device
OUT_DIR/refresh.npz spare rooms after BaseNavEnv.refresh_spares and after its sharded form
OUT_DIR/info.json   devices seen, and the shardings the 2-device state had
"""
import os
import sys

os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"

import json  # noqa: E402
import types  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any, NamedTuple  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from jax.sharding import PartitionSpec as P  # noqa: E402

from seanav_jax.config import NetworkConfig, PPOConfig, TrainConfig, replace  # noqa: E402
from seanav_jax.envs.trivial import PointGoalEnv  # noqa: E402
from seanav_jax.ppo import sharding  # noqa: E402
from seanav_jax.ppo.loop import run_training  # noqa: E402
from seanav_jax.ppo.train import make_train  # noqa: E402



class WithEmptyLeaf(NamedTuple):
    """PointGoalEnv's state and a zero-size leaf, as MJX's Data holds some (JAX gives such
    outputs a replicated sharding unless told otherwise, and the next chunk compiled again)."""

    inner: Any
    empty: jax.Array

    @property
    def obs(self):
        return self.inner.obs


class EmptyLeafEnv(PointGoalEnv):
    def reset(self, key):
        return WithEmptyLeaf(super().reset(key), jnp.zeros((0, 3)))

    def step(self, state, action):
        inner, tr = super().step(state.inner, action)
        return WithEmptyLeaf(inner, state.empty), tr


# 8 envs x 8 steps, 2 minibatches of 32 (16 a device), 2 epochs, 2 seeds, 4 updates in 2 chunks;
# 6-step episodes, so that resets and episode metrics happen inside every rollout
ENV = EmptyLeafEnv(episode_steps=6)
CFG = TrainConfig(total_steps=8 * 8 * 4, seeds=2, chunk_updates=2,
                  ppo=PPOConfig(num_envs=8, unroll=8, num_minibatches=2, epochs=2, lr=1e-3,
                                network=NetworkConfig(hidden=(16,), encoder_hidden=(8,), latent=4)))


class SpareStates(NamedTuple):
    """The fields of an env state that BaseNavEnv.refresh_spares reads and writes."""

    step: jax.Array
    spare_fresh: jax.Array
    spare_scene: jax.Array
    spare_trial: jax.Array
    level: jax.Array


def fake_room(key, scene_cfg, row=None, path_field=False, path_clearance=0.0):
    """A stand-in for scenes.training_room, cheap to compile: two arrays from the key, the
    first shifted by ``row`` where the curriculum fixes one."""
    shift = 0.0 if row is None else jnp.asarray(row, jnp.float32)
    return jax.random.normal(key, (3,)) + shift, jax.random.uniform(key, (2,))


def refresh_check(out: Path, n_envs: int = 12, fraction: float = 0.25, draws: int = 4) -> None:
    """BaseNavEnv.refresh_spares on all envs, and refresh_spares_sharded on 2 shards, for
    ``draws`` random spare_fresh patterns and levels, without and with the curriculum (results
    prefixed "cur_"); m = ceil(0.25 x 12) = 3 rooms, not a multiple of the 2 devices, so the
    padded key is exercised."""
    import seanav_jax.envs.scenes as scenes
    from seanav_jax.envs.base import BaseNavEnv

    scenes.training_room = fake_room  # both functions import it from the module when called
    mesh = sharding.mesh_of(2)
    results = {}
    for tag, on in (("", False), ("cur_", True)):
        env = types.SimpleNamespace(cfg=types.SimpleNamespace(spare_refresh_fraction=fraction,
                                                              scene=types.SimpleNamespace(curriculum=on, arena_bank=0),
                                                              reward=types.SimpleNamespace(guide_path=False, guide_clearance=0.0),
                                                              sensor=types.SimpleNamespace(critic_path=False)))

        def sharded(states, key, env=env):
            return jax.shard_map(lambda s, k: sharding.refresh_spares_sharded(env, s, k, 2), mesh=mesh,
                                 in_specs=(P(sharding.AXIS), P()), out_specs=P(sharding.AXIS), check_vma=False)(states, key)

        ref_fn = jax.jit(lambda s, k, env=env: BaseNavEnv.refresh_spares(env, s, k))
        got_fn = jax.jit(sharded)
        for i in range(draws):
            k_state, k_refresh = jax.random.split(jax.random.PRNGKey(100 + i))
            states = SpareStates(step=jnp.zeros(n_envs, jnp.int32),
                                 spare_fresh=jax.random.bernoulli(k_state, 0.6, (n_envs,)),
                                 spare_scene=jnp.zeros((n_envs, 3)), spare_trial=jnp.zeros((n_envs, 2)),
                                 level=jax.random.randint(k_state, (n_envs,), 1, 10, jnp.int32))
            for name, fn in (("ref", ref_fn), ("sharded", got_fn)):
                s = jax.device_get(fn(states, k_refresh))
                for field in ("spare_fresh", "spare_scene", "spare_trial"):
                    results[f"{tag}{name}_{i}_{field}"] = np.asarray(getattr(s, field))
            results[f"{tag}before_{i}_spare_fresh"] = np.asarray(states.spare_fresh)
            results[f"{tag}before_{i}_level"] = np.asarray(states.level)
    np.savez(out / "refresh.npz", **results)


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    quiet = dict(progress=False, log_every_chunk=False, tensorboard=False, keep_checkpoints=None)
    one, two = make_train(CFG, ENV), make_train(replace(CFG, devices=2), ENV)
    state = run_training(CFG, ENV, out / "one", trainer=one, **quiet)
    run_training(replace(CFG, devices=2), ENV, out / "two", trainer=two, **quiet)
    run_training(replace(CFG, devices=2), ENV, out / "two_split", trainer=two, max_chunks=1, **quiet)
    run_training(replace(CFG, devices=2), ENV, out / "two_split", trainer=two, resume=True, **quiet)
    run_training(replace(CFG, devices=2), ENV, out / "mixed", trainer=two, max_chunks=1, **quiet)
    run_training(CFG, ENV, out / "mixed", trainer=one, resume=True, **quiet)
    placed = two.place_state(state)
    info = {"device_count": jax.device_count(), "trainer_devices": [one.devices, two.devices],
            "env_state_devices": len(jax.tree.leaves(placed.env_state)[0].sharding.device_set),
            "env_state_shard_shape": list(jax.tree.leaves(placed.env_state)[0].addressable_shards[0].data.shape),
            "chunk_compiles": [one.train_chunk._cache_size(), two.train_chunk._cache_size()]}
    refresh_check(out)
    (out / "info.json").write_text(json.dumps(info))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
