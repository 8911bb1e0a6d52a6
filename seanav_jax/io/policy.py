"""Policy files: the trained actor-critic of S seeds plus the config it was trained with.

A policy file is an ``.npz`` holding one array per parameter leaf (leading axis = seed),
keyed by its path in the params tree, and ``__meta__``: JSON with the TrainConfig and the
provenance of the run. Loading rebuilds the tree from the config and checks every shape.
"""
from __future__ import annotations

import dataclasses
import io
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from seanav_jax.config import TrainConfig, from_dict
from seanav_jax.envs.progress_memory import MEMORY_SIZE
from seanav_jax.envs.types import Observation
from seanav_jax.io.checkpoint import atomic_write_bytes

SHIPPED_POLICY = Path(__file__).resolve().parent.parent / "policies" / "seanav_base.npz"
# A 360° ray fan (train --preset fan): the fewest contacts of the fan-family policies; not the
# default, because the committed results that name no policy were written with seanav_base.
FAN_POLICY = SHIPPED_POLICY.with_name("seanav_fan.npz")
# The highest hard SR trained so far (train --preset detour --seed 1), with more contacts than the fan's.
DETOUR_POLICY = SHIPPED_POLICY.with_name("seanav_detour.npz")
SHIPPED_POLICIES = {p.stem: p for p in (SHIPPED_POLICY, FAN_POLICY, DETOUR_POLICY)}
# The help of every --policy flag that takes one policy file.
POLICY_HELP = (f"policy .npz, or a shipped policy by name: {SHIPPED_POLICY.stem} (the default), "
               f"{FAN_POLICY.stem} or {DETOUR_POLICY.stem}")


def policy_path(name_or_path) -> Path:
    """The file of a shipped policy named by its stem (``seanav_base``, ``seanav_fan``,
    ``seanav_detour``), unless a file of that name exists here; otherwise the path itself."""
    key = str(name_or_path)
    return SHIPPED_POLICIES[key] if key in SHIPPED_POLICIES and not Path(key).exists() else Path(key)


class PolicyFileError(ValueError):
    """A policy file that is missing, unreadable, or does not fit the network it declares."""


def _key(path) -> str:
    return "/".join(str(getattr(p, "key", getattr(p, "idx", p))) for p in path)


def params_mismatch(params, like) -> str | None:
    """Where seed-stacked ``params`` (leaves (S, ...), e.g. a policy file's) do not fit one seed's
    params ``like`` (arrays or ShapeDtypeStructs, e.g. ``jax.eval_shape(trainer.init, key).params``):
    a one-line phrase naming the first leaf whose key or shape differs, or None if all fit."""
    have = {_key(p): tuple(x.shape[1:]) for p, x in jax.tree_util.tree_flatten_with_path(params)[0]}
    need = {_key(p): tuple(x.shape) for p, x in jax.tree_util.tree_flatten_with_path(like)[0]}
    for k, shape in need.items():
        if k not in have:
            return f"parameter {k!r} of the run's network (shape {shape}) is not in the file"
        if have[k] != shape:
            return f"parameter {k!r} has shape {have[k]} in the file, the run's network needs {shape}"
    extra = [k for k in have if k not in need]
    return f"the file's parameter {extra[0]!r} (shape {have[extra[0]]}) is not in the run's network" if extra else None


def example_observation(cfg: TrainConfig) -> Observation:
    """A zero observation with the shapes the env of ``cfg`` produces (unbatched)."""
    s = cfg.env.sensor
    return Observation(rays=jnp.zeros((s.ray_history, s.n_rays)), proprio=jnp.zeros((s.proprio_history, 12)),
                       goal=jnp.zeros(2), memory=jnp.zeros(MEMORY_SIZE) if s.progress_memory else None,
                       visits=jnp.zeros(s.visit_sectors + 1) if s.visit_memory else None,
                       critic=jnp.zeros(3) if s.critic_path else None)


def save_policy(path, params, cfg: TrainConfig, provenance: dict) -> Path:
    """Write seed-stacked ``params`` (leaves (S, ...)) with their config, atomically."""
    path = Path(path)
    arrays = {_key(p): np.asarray(x) for p, x in jax.tree_util.tree_flatten_with_path(params)[0]}
    meta = {"config": dataclasses.asdict(cfg), "provenance": provenance}
    arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())
    return path


def one_policy_seed(params, seed: int):
    """A policy file's training seed ``seed`` alone: leaves (S, ...) -> (1, ...), so that every
    evaluation seed runs it (the one seed that ``export`` and ``record`` take to a robot)."""
    return jax.tree.map(lambda x: x[seed:seed + 1], params)


def load_policy(path, config_cls=TrainConfig, example=example_observation, action_size: int = 3) -> tuple[dict, TrainConfig, dict]:
    """Read a policy file -> (params with leaves (S, ...), config, provenance).

    The defaults read navigation policies; another task passes its config class, its
    ``example(cfg) -> Observation`` and its action size (the locomotion policy:
    ``experiments.train_locomotion.load_locomotion_policy``)."""
    from seanav_jax.ppo.networks import init_policy

    path = policy_path(path)
    if not path.exists():
        raise PolicyFileError(f"policy file {path} does not exist (shipped policies by name: {', '.join(SHIPPED_POLICIES)})")
    if path.is_dir():
        raise PolicyFileError(f"policy path {path} is a directory; expected an .npz policy file")
    try:
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as e:  # zip/npz errors come in many types
        raise PolicyFileError(f"policy file {path} is not a readable .npz ({type(e).__name__})") from None
    if "__meta__" not in arrays:
        raise PolicyFileError(f"policy file {path} has no __meta__ entry; write it with seanav_jax.io.policy.save_policy")
    try:
        meta = json.loads(arrays.pop("__meta__").tobytes().decode())
        cfg = from_dict(config_cls, meta["config"])
    except Exception as e:
        raise PolicyFileError(f"policy file {path} has an unreadable config: {' '.join(str(e).split())}") from None
    try:
        template = jax.eval_shape(lambda: init_policy(jax.random.PRNGKey(0), example(cfg), cfg.ppo.network, action_size))
    except Exception as e:  # a config that parses but declares no buildable network
        raise PolicyFileError(f"policy file {path} declares a network that cannot be built ({type(e).__name__})") from None
    leaves, treedef = jax.tree_util.tree_flatten_with_path(template)
    out = []
    seeds = None
    for p, spec in leaves:
        k = _key(p)
        if k not in arrays:
            raise PolicyFileError(f"policy file {path} lacks parameter {k!r} of its declared network")
        a = arrays.pop(k)
        if a.ndim != len(spec.shape) + 1 or a.shape[1:] != spec.shape:
            raise PolicyFileError(f"policy file {path}: parameter {k!r} has shape {a.shape[1:]}, the network needs {spec.shape}")
        seeds = a.shape[0] if seeds is None else seeds
        if a.shape[0] != seeds or seeds == 0:
            raise PolicyFileError(f"policy file {path}: parameter {k!r} holds {a.shape[0]} seeds, others {seeds}")
        if a.dtype.kind not in "fiu" or not np.all(np.isfinite(a)):
            raise PolicyFileError(f"policy file {path}: parameter {k!r} is not all finite numbers (dtype {a.dtype})")
        out.append(jnp.asarray(a, spec.dtype))
    if arrays:
        raise PolicyFileError(f"policy file {path} has parameters its network does not use: {sorted(arrays)[:3]}")
    return jax.tree_util.tree_unflatten(treedef, out), cfg, meta.get("provenance", {})
