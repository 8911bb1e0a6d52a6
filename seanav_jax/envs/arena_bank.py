"""Training in the evaluation's own kind of arena: a bank drawn once by ``scenes.eval_arena``.

With ``scene.arena_bank`` = B > 0, B arenas are drawn on the host by the generator that
``evaluate`` uses (10 m walled arenas, U/L traps, 0.5-1.3 m boxes and 0.15-0.35 m pillars
5 cm apart, starts and goals >= 6 m apart), at the difficulties of ``scene.arena_bank_mix`` (comma-separated)
in turn, each with ``scene.arena_bank_trials`` trials, from the seeds
``trial_seed(scene.arena_bank_seed, i)``: streams apart from the evaluation's
``trial_seed(1000 + s, i)``, so no evaluation arena is in the bank. Every training episode then
takes a uniform arena and one of its trials (``draw_from_bank``, jittable). The bank lives in
the compiled program as constants (B x 64 obstacles: small).
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from seanav_jax.config import SceneConfig
from seanav_jax.envs.types import Scene, Trial


@functools.lru_cache(maxsize=2)
def arena_bank(scene_cfg: SceneConfig) -> tuple[Scene, Trial]:
    """The bank of ``scene_cfg``: Scene leaves (B, ...) and Trial leaves (B, T, ...), numpy
    float32/bool. Takes about 0.1 s per arena on one CPU core."""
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
