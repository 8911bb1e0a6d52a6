"""Training in the evaluation's own kind of arena: a bank drawn once by ``scenes.eval_arena``.

With ``scene.arena_bank`` = B > 0, B arenas are drawn on the host by the generator that
``evaluate`` uses (10 m walled arenas, U/L traps, 0.5-1.3 m boxes and 0.15-0.35 m pillars
5 cm apart, starts and goals >= 6 m apart), at the difficulties of ``scene.arena_bank_mix`` (comma-separated)
in turn, each with ``scene.arena_bank_trials`` trials, from the seeds
``trial_seed(scene.arena_bank_seed, i)``: streams apart from the evaluation's
``trial_seed(1000 + s, i)``, so no evaluation arena is in the bank. Every training episode then
takes a uniform arena and one of its trials (``draw_from_bank``, jittable), or, with
``scene.arena_bank_share`` < 1, that share of them does and the rest are training rooms
(``bank_or_room``). The bank lives in the compiled program as constants (B x 64 obstacles: small).

Drawing 2048 arenas of 8 trials took 26 s on one CPU core. With the environment variable
``SEANAV_ARENA_BANK_DIR`` set, ``arena_bank`` first looks there for the bank of its scene
config (``bank_file``: a name from a hash of the SceneConfig's fields but the share), and
writes a bank it drew there; ``python -m seanav_jax.experiments.draw_bank`` draws one ahead, so
that a GPU piece can carry the folder instead of spending its minutes on the host.
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import io
import json
import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from seanav_jax.config import SceneConfig
from seanav_jax.envs.types import Scene, Trial, empty_obstacles


BANK_DIR_ENV = "SEANAV_ARENA_BANK_DIR"
_BANK_FORMAT = 1  # part of the file name's hash: a change to the generator's output bumps it


def bank_file(scene_cfg: SceneConfig) -> str:
    """The cache file name of ``scene_cfg``'s bank: ``arena_bank_<B>_<16 hex>.npz``, the hex a
    sha256 of the config (any field may change what eval_arena draws, but not
    ``arena_bank_share``, which only splits the episodes) and the format."""
    fields = {k: v for k, v in dataclasses.asdict(scene_cfg).items() if k != "arena_bank_share"}
    text = json.dumps({"format": _BANK_FORMAT, "scene": fields}, sort_keys=True)
    return f"arena_bank_{scene_cfg.arena_bank}_{hashlib.sha256(text.encode()).hexdigest()[:16]}.npz"


def _save(path: Path, bank: tuple[Scene, Trial]) -> None:
    leaves = jax.tree_util.tree_flatten_with_path(bank)[0]
    arrays = {jax.tree_util.keystr(k): np.asarray(x) for k, x in leaves}
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(buf.getvalue())
    os.replace(tmp, path)


def _load(path: Path, scene_cfg: SceneConfig) -> tuple[Scene, Trial]:
    """The bank saved at ``path``; a one-line ValueError if it is not one of ``scene_cfg``'s shape."""
    b, t = scene_cfg.arena_bank, scene_cfg.arena_bank_trials
    like = (Scene(empty_obstacles(scene_cfg.max_obstacles), np.zeros(2), np.zeros(2)),
            Trial(np.zeros((t, 3)), np.zeros((t, 2))))
    try:
        with np.load(path) as f:
            arrays = dict(f)
        leaves, treedef = jax.tree_util.tree_flatten_with_path(like)
        values = [arrays[jax.tree_util.keystr(k)] for k, _ in leaves]
        if any(v.shape != (b,) + np.shape(x) for v, (_, x) in zip(values, leaves)):
            raise ValueError(f"shapes differ from {b} arenas of {t} trials")
        return jax.tree_util.tree_unflatten(treedef, values)
    except (OSError, ValueError, KeyError) as e:
        raise ValueError(f"{path}: not an arena bank of this config ({type(e).__name__}: {e}); "
                         "delete it to draw again") from e


def arena_bank(scene_cfg: SceneConfig) -> tuple[Scene, Trial]:
    """The bank of ``scene_cfg``: Scene leaves (B, ...) and Trial leaves (B, T, ...), numpy
    float32/bool; read from and written to ``$SEANAV_ARENA_BANK_DIR`` when that is set."""
    return bank_in(scene_cfg, os.environ.get(BANK_DIR_ENV) or None)


@functools.lru_cache(maxsize=2)
def bank_in(scene_cfg: SceneConfig, folder: str | None) -> tuple[Scene, Trial]:
    """``arena_bank`` with the cache folder given (None: draw, keep nothing on disk)."""
    path = Path(folder) / bank_file(scene_cfg) if folder else None
    if path is not None and path.exists():
        return _load(path, scene_cfg)
    bank = _draw(scene_cfg)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        _save(path, bank)
    return bank


def _draw(scene_cfg: SceneConfig) -> tuple[Scene, Trial]:
    """Draws the bank (see ``arena_bank``)."""
    from seanav_jax.envs.scenes import ARENA_GAP, eval_arena, trial_seed

    mix = scene_cfg.arena_bank_mix.split(",")
    scenes, trials = [], []
    for i in range(scene_cfg.arena_bank):
        scene, trial = eval_arena(trial_seed(scene_cfg.arena_bank_seed, i), mix[i % len(mix)], scene_cfg,
                                  scene_cfg.arena_bank_trials, min_gap=ARENA_GAP)
        scenes.append(scene)
        trials.append(Trial(np.asarray(trial.start, np.float32), np.asarray(trial.goal, np.float32)))
    stack = lambda items: jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *items)  # noqa: E731
    return stack(scenes), stack(trials)


def draw_from_bank(bank: tuple[Scene, Trial], key: jax.Array) -> tuple[Scene, Trial]:
    """A uniform arena of ``bank`` and a uniform one of its trials: (Scene, Trial) without a
    leading axis, as ``scenes.training_room`` returns them (``Trial.path`` None)."""
    scenes, trials = bank
    k_arena, k_trial = jax.random.split(key)
    n_arenas, n_trials = trials.goal.shape[:2]
    i = jax.random.randint(k_arena, (), 0, n_arenas)
    j = jax.random.randint(k_trial, (), 0, n_trials)
    scene = jax.tree.map(lambda x: jnp.asarray(x)[i], scenes)
    return scene, Trial(jnp.asarray(trials.start)[i, j], jnp.asarray(trials.goal)[i, j])


def bank_or_room(bank: tuple[Scene, Trial], share: float, key: jax.Array,
                 room: tuple[Scene, Trial]) -> tuple[Scene, Trial]:
    """With probability ``share`` a draw of ``bank`` (``draw_from_bank``), else ``room``, the
    training room drawn from the same ``key``; both of the same shapes (``Trial.path`` None)."""
    k_bank, k_pick = jax.random.split(jax.random.fold_in(key, 1))
    in_bank = jax.random.uniform(k_pick) < share
    return jax.tree.map(lambda b, r: jnp.where(in_bank, b, r), draw_from_bank(bank, k_bank), room)
