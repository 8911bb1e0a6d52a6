"""Data-parallel PPO over a 1-D device mesh (``TrainConfig.devices``).

The mesh has one axis, ``AXIS``. Inside the compiled update (``jax.shard_map`` over the
mesh, built by ``ppo.train.make_train``) each device holds ``num_envs / devices``
consecutive envs of every seed; parameters, Adam state, key and counters are replicated.
A device steps its envs and computes their values and GAE. Then the rollout is all-gathered
along the env axis, so that every device holds the whole batch in the single-device layout.
Each device takes its equal share of every minibatch (positions ``[d b, (d + 1) b)`` of the
single-device minibatch, ``b = minibatch / devices``). Its gradient is the mean over that
share, and ``lax.pmean`` over the mesh turns it into the single-device minibatch gradient.
The randomness is drawn for all envs (or all samples) and each device takes its slice, so a
run on D devices is the single-device run with the same total batch, to float rounding.

Why the whole batch is gathered: one device's minibatch is a uniformly random subset of
all (step, env) samples (``argsort`` of random bits), so a device that kept only its own envs
could not form its share of it. The gather costs one all-gather of the batch per update (about
2.2 kB a sample for the base tier), and every device holds the whole batch, as one device
does today.
"""
from __future__ import annotations

import math
import os

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.sharding import Mesh, NamedSharding

AXIS = "envs"  # the mesh axis that the envs of every seed are split over


def resolved_devices(devices: int) -> int:
    """The device count that ``TrainConfig.devices`` asks for: 0 means every device JAX sees
    (over all processes after ``jax.distributed.initialize``)."""
    return jax.device_count() if devices == 0 else devices


def devices_of(cfg) -> int:
    """``cfg.devices``; 1 for a config without the field (LocoTrainConfig)."""
    return getattr(cfg, "devices", 1)


def devices_problem(cfg) -> str | None:
    """A one-line complaint about ``cfg.devices`` for this config and machine, or None.

    The divisibility of the batch is checked before the devices present, so that the same
    config gives the same complaint on every machine.
    """
    ppo, n = cfg.ppo, devices_of(cfg)
    if n < 0:
        return f"devices = {n}: must be >= 1, or 0 for every device JAX sees"
    count = jax.device_count()
    d = resolved_devices(n)
    named = f"devices = {n}" + (f" (all {d})" if n == 0 else "")
    if ppo.num_envs % d:
        return f"ppo.num_envs = {ppo.num_envs} is not divisible by {named}: each device steps num_envs / devices envs"
    batch = ppo.num_envs * ppo.unroll
    if ppo.num_minibatches and batch % ppo.num_minibatches == 0 and (batch // ppo.num_minibatches) % d:
        return (f"a minibatch of {batch // ppo.num_minibatches} samples (ppo.num_envs * ppo.unroll / "
                f"ppo.num_minibatches) is not divisible by {named}")
    if d > 1 and cfg.env.scene.arena_bank:
        return (f"{named} with env.scene.arena_bank = {cfg.env.scene.arena_bank}: the sharded spare refresh "
                "draws training rooms only; train the arena bank on one device")
    if d > count:
        kind = jax.devices()[0].platform
        return f"{named} but JAX sees {count} {kind} device{'s' if count > 1 else ''}; valid: 1 to {count}, or 0 for all"
    if jax.process_count() > 1 and d != count:
        return f"{named}: with {jax.process_count()} processes, train on every device (devices = 0 or {count})"
    return None


def mesh_of(n: int) -> Mesh:
    """The 1-D mesh of the first n devices, axis ``AXIS``."""
    return Mesh(np.asarray(jax.devices()[:n]), (AXIS,))


def my_block(x: jax.Array, dim: int) -> jax.Array:
    """Inside shard_map: this device's block of ``x`` along ``dim`` (its size / devices
    consecutive entries, in device order)."""
    size = x.shape[dim] // lax.axis_size(AXIS)
    return lax.dynamic_slice_in_dim(x, lax.axis_index(AXIS) * size, size, axis=dim)


def gather_envs(tree, dim: int = 1):
    """Inside shard_map: every leaf all-gathered along ``dim`` (the env axis of time-major
    (T, N_local, ...) arrays), in device order, so that it is laid out as on one device."""
    return jax.tree.map(lambda x: lax.all_gather(x, AXIS, axis=dim, tiled=True), tree)


def shardable_refresh(env) -> bool:
    """Whether ``refresh_spares_sharded`` reproduces ``env.refresh_spares``: the env is a
    BaseNavEnv (or a subclass that keeps its refresh_spares, as LeggedNavEnv does)."""
    from seanav_jax.envs.base import BaseNavEnv

    return isinstance(env, BaseNavEnv) and type(env).refresh_spares is BaseNavEnv.refresh_spares


def refresh_spares_sharded(env, states, key, n_devices: int):
    """``BaseNavEnv.refresh_spares`` of all envs, run on the env shards (inside shard_map).

    ``states``: this device's envs (leading axis N / n_devices). The picks are the unsharded
    ones: the priority is computed over the all-gathered ``spare_fresh`` with the same key,
    and ``top_k`` picks the same m = ceil(spare_refresh_fraction N) global envs. The m rooms
    are drawn with the same keys, ceil(m / n_devices) per device (the drawing is spread, not
    repeated), all-gathered, and each device writes the ones that land in its shard. Mirrors
    base.py line by line; tests/test_multidevice.py compares the two.
    """
    from seanav_jax.envs.base import room_field
    from seanav_jax.envs.scenes import training_room

    n_local = states.step.shape[0]
    n = n_local * n_devices
    m = min(n, max(1, math.ceil(env.cfg.spare_refresh_fraction * n)))
    k_pick, k_rooms = jax.random.split(key)
    fresh = lax.all_gather(states.spare_fresh, AXIS, tiled=True)
    priority = (~fresh).astype(jnp.float32) + 0.5 * jax.random.uniform(k_pick, (n,))
    _, idx = lax.top_k(priority, m)
    per = math.ceil(m / n_devices)
    padded = jnp.minimum(jnp.arange(per * n_devices), m - 1)  # padded with the last room; dropped below
    room_keys = jax.random.split(k_rooms, m)[padded]
    sc = env.cfg.scene
    field = room_field(env.cfg)
    if sc.curriculum:  # each room from its env's level, as base.py
        levels = lax.all_gather(states.level, AXIS, tiled=True)[idx][padded]
        rooms = jax.vmap(lambda k, r: training_room(k, sc, row=r, **field))(my_block(room_keys, 0),
                                                                           my_block(levels, 0))
    else:
        rooms = jax.vmap(lambda k: training_room(k, sc, **field))(my_block(room_keys, 0))
    scenes, trials = jax.tree.map(lambda x: x[:m], gather_envs(rooms, dim=0))
    start = lax.axis_index(AXIS) * n_local
    local = jnp.where((idx >= start) & (idx < start + n_local), idx - start, n_local)  # n_local: not mine, dropped
    put = lambda old, new: old.at[local].set(new, mode="drop")  # noqa: E731
    return states._replace(spare_scene=jax.tree.map(put, states.spare_scene, scenes),
                           spare_trial=jax.tree.map(put, states.spare_trial, trials),
                           spare_fresh=states.spare_fresh.at[local].set(True, mode="drop"))


def host_state(tree):
    """Every leaf as one NumPy array on this host (all-gathered over processes when a leaf
    is not fully addressable, as in a multi-host run)."""
    from jax.experimental import multihost_utils

    def one(x):
        if isinstance(x, jax.Array) and not x.is_fully_addressable:
            return np.asarray(multihost_utils.process_allgather(x, tiled=True))
        return np.asarray(jax.device_get(x))

    return jax.tree.map(one, tree)


def place_state(tree, shardings):
    """``tree`` (host or device arrays of the global shapes) placed with ``shardings`` (a
    tree prefix of ``tree`` with NamedSharding leaves), through the host: strong-typed
    arrays, the same for a fresh and a resumed state, so that both hit one compiled chunk."""
    def put(x, s):
        return jax.make_array_from_callback(x.shape, s, lambda i: x[i])

    return jax.tree.map(lambda s, sub: jax.tree.map(lambda x: put(x, s), sub), shardings, host_state(tree))


def shardings_of(mesh: Mesh, specs):
    """A NamedSharding for every PartitionSpec leaf of ``specs``."""
    return jax.tree.map(lambda s: NamedSharding(mesh, s), specs)


def initialize_distributed() -> None:
    """``jax.distributed.initialize`` for a multi-host run; call it before anything touches JAX.

    The coordinator's address comes from JAX_COORDINATOR_ADDRESS (host:port of process 0),
    the process count and this process's index from JAX_NUM_PROCESSES and JAX_PROCESS_ID;
    when those are not set, JAX detects them itself under Slurm, Open MPI or on TPU pods.
    """
    def env_int(name):
        text = os.environ.get(name)
        if text is None:
            return None
        try:
            return int(text)
        except ValueError:
            raise ValueError(f"{name}={text!r} must be an integer") from None

    jax.distributed.initialize(num_processes=env_int("JAX_NUM_PROCESSES"), process_id=env_int("JAX_PROCESS_ID"))
