"""Training in a bank of evaluation-style arenas (``scene.arena_bank``, ``envs/arena_bank.py``)."""
import functools

import jax
import numpy as np
import pytest

from seanav_jax.config import PRESETS, EnvConfig, RandomizationConfig, SceneConfig, replace
from seanav_jax.envs.arena_bank import arena_bank, bank_file, draw_from_bank
from seanav_jax.envs.base import BaseNavEnv
from seanav_jax.envs.scenes import ARENA_GAP, eval_arena, eval_suite, trial_seed

QUIET = RandomizationConfig(obs_noise=False, cmd_noise=False, dynamics=False)
BANK = SceneConfig(arena_bank=3, arena_bank_mix="easy,hard", arena_bank_trials=2)


@pytest.mark.parametrize("change, word", [({"arena_bank": -1}, "arena_bank"), ({"arena_bank_trials": 0}, "trials"),
                                          ({"arena_bank_mix": "hard,tough"}, "arena_bank_mix"),
                                          ({"arena_bank_mix": ""}, "arena_bank_mix"),
                                          ({"arena_bank_seed": 1001}, "evaluation draws"),
                                          ({"arena_bank_share": 0.0}, "arena_bank_share"),
                                          ({"arena_bank_share": 1.5}, "arena_bank_share")])
def test_bad_settings_are_refused(change, word):
    with pytest.raises(ValueError, match=word) as e:
        replace(SceneConfig(), **change)
    assert "\n" not in str(e.value)


def test_off_by_default():
    assert SceneConfig().arena_bank == 0


def test_the_bank_is_the_evaluations_generator_at_its_own_seeds():
    scenes, trials = arena_bank(BANK)
    assert scenes.obstacles.center.shape == (3, BANK.max_obstacles, 2) and trials.start.shape == (3, 2, 3)
    for i, difficulty in enumerate(("easy", "hard", "easy")):  # the mix in turn
        want_scene, want_trial = eval_arena(trial_seed(BANK.arena_bank_seed, i), difficulty, BANK, 2, min_gap=ARENA_GAP)
        np.testing.assert_array_equal(scenes.obstacles.center[i], np.asarray(want_scene.obstacles.center))
        np.testing.assert_array_equal(trials.goal[i], np.asarray(want_trial.goal))
    # none of them is an arena of the evaluation's own seeds (evaluate draws seed s from 1000 + s)
    eval_scenes, _ = eval_suite("hard", 3, seed=1000, scene_cfg=BANK)
    for i in range(3):
        for k in range(3):
            assert not np.array_equal(scenes.obstacles.center[i], np.asarray(eval_scenes.obstacles.center[k]))


def test_draw_from_bank_takes_an_arena_and_one_of_its_trials():
    bank = arena_bank(BANK)
    draw = jax.jit(jax.vmap(lambda k: draw_from_bank(bank, k)))
    scenes, trials = draw(jax.random.split(jax.random.PRNGKey(0), 64))
    again, _ = draw(jax.random.split(jax.random.PRNGKey(0), 64))
    np.testing.assert_array_equal(np.asarray(scenes.obstacles.center), np.asarray(again.obstacles.center))
    seen = set()
    for n in range(64):
        i = next(i for i in range(3) if np.array_equal(np.asarray(scenes.obstacles.center[n]), bank[0].obstacles.center[i]))
        j = next(j for j in range(2) if np.array_equal(np.asarray(trials.goal[n]), bank[1].goal[i, j]))
        np.testing.assert_array_equal(np.asarray(trials.start[n]), bank[1].start[i, j])
        seen.add((i, j))
    assert len(seen) == 6 and trials.path is None  # every arena and trial comes up


@functools.lru_cache(maxsize=None)
def _env():
    return BaseNavEnv(EnvConfig(scene=BANK, randomization=QUIET))


def test_env_reset_and_spares_come_from_the_bank():
    env = _env()
    bank = arena_bank(BANK)
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(1), 8))
    states = jax.jit(env.refresh_spares)(states, jax.random.PRNGKey(2))
    for scene_of, trial_of in ((states.scene, lambda n: (states.data.qpos[n], states.goal[n])),
                               (states.spare_scene, lambda n: (states.spare_trial.start[n], states.spare_trial.goal[n]))):
        for n in range(8):
            i = [i for i in range(3) if np.array_equal(np.asarray(scene_of.obstacles.center[n]), bank[0].obstacles.center[i])]
            start, goal = (np.asarray(x) for x in trial_of(n))
            assert len(i) == 1 and any(np.allclose(goal, bank[1].goal[i[0], j]) and np.allclose(start, bank[1].start[i[0], j])
                                       for j in range(2))


@pytest.mark.parametrize("other", ["scene.curriculum", "reward.guide_path", "sensor.critic_path"])
def test_settings_that_need_training_rooms_are_refused(other):
    with pytest.raises(ValueError, match=other):
        BaseNavEnv(replace(EnvConfig(scene=BANK), **{other: True}))
    shared = replace(EnvConfig(scene=replace(BANK, arena_bank_share=0.5)), **{other: True})
    if other == "scene.curriculum":  # a share keeps the rooms, and with them the density rows
        assert BaseNavEnv(shared).cfg.scene.curriculum
    else:  # the bank's arenas still have no distance fields
        with pytest.raises(ValueError, match=other):
            BaseNavEnv(shared)


def test_a_share_of_the_episodes_in_the_bank_and_the_rest_in_rooms():
    scene_cfg = replace(BANK, arena_bank_share=0.25, curriculum=True)
    env = BaseNavEnv(EnvConfig(scene=scene_cfg, randomization=QUIET))
    bank = arena_bank(scene_cfg)
    assert bank_file(scene_cfg) == bank_file(replace(scene_cfg, arena_bank_share=1.0))  # the share draws nothing

    def from_bank(centers):
        return np.array([any(np.array_equal(c, bank[0].obstacles.center[i]) for i in range(3)) for c in centers])

    n = 256
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(3), n))
    states = jax.jit(env.refresh_spares)(states, jax.random.PRNGKey(4))
    for centers in (np.asarray(states.scene.obstacles.center), np.asarray(states.spare_scene.obstacles.center)):
        share = from_bank(centers).mean()
        assert 0.15 < share < 0.35, share  # 0.25 of 256: sd 0.027
    assert int(states.level.max()) < scene_cfg.curriculum_start_rows  # the curriculum's start rows


def test_legged_tier_refuses_it():
    from seanav_jax.envs.legged_nav import LeggedNavEnv

    with pytest.raises(ValueError, match="arena_bank"):
        LeggedNavEnv(EnvConfig(scene=BANK), loco_params={})


def test_several_devices_are_refused_with_it():
    from seanav_jax.ppo.sharding import devices_problem

    cfg = replace(PRESETS["tiny"], devices=2, **{"env.scene": BANK})
    assert "arena_bank" in devices_problem(cfg)
    assert devices_problem(replace(cfg, devices=1)) is None


def test_the_bank_folder_keeps_a_drawn_bank_and_gives_it_back(tmp_path, monkeypatch):
    from seanav_jax.envs import arena_bank as bank_module

    monkeypatch.setenv(bank_module.BANK_DIR_ENV, str(tmp_path))
    cfg = replace(BANK, arena_bank=2)
    bank_module.bank_in.cache_clear()
    drawn = bank_module.arena_bank(cfg)
    path = tmp_path / bank_module.bank_file(cfg)
    assert path.exists() and bank_module.bank_file(replace(cfg, arena_bank_seed=7_000_001)) != path.name
    bank_module.bank_in.cache_clear()
    monkeypatch.setattr(bank_module, "_draw", lambda _: pytest.fail("drew again instead of reading the file"))
    loaded = bank_module.arena_bank(cfg)
    for a, b in zip(jax.tree.leaves(drawn), jax.tree.leaves(loaded)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    bank_module.bank_in.cache_clear()
    path.write_bytes(b"not a bank")
    with pytest.raises(ValueError, match="not an arena bank") as e:
        bank_module.arena_bank(cfg)
    assert "\n" not in str(e.value)
    bank_module.bank_in.cache_clear()


def test_draw_bank_writes_the_file_a_run_of_the_same_arguments_reads(tmp_path, capsys):
    from seanav_jax.envs.arena_bank import bank_file
    from seanav_jax.experiments import draw_bank
    from seanav_jax.experiments.train import parse_overrides

    sets = ["env.scene.arena_bank=2", "env.scene.arena_bank_trials=1", "env.scene.arena_bank_mix=easy"]
    argv = ["--preset", "tiny", "--dir", str(tmp_path)] + [x for s in sets for x in ("--set", s)]
    assert draw_bank.main(argv) == 0
    cfg = parse_overrides(PRESETS["tiny"], sets)
    assert (tmp_path / bank_file(cfg.env.scene)).exists() and "wrote" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        draw_bank.main(["--preset", "tiny", "--dir", str(tmp_path)])
    assert e.value.code == 2 and "arena_bank" in capsys.readouterr().err
