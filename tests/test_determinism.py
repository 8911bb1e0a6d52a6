"""Evaluation with a given seed is repeatable: the same arenas, the same noise, the same outcome.
(Training determinism and bitwise resume: tests/test_train.py in-process, tests/test_crash.py
across processes on the real env.)"""
import jax
import numpy as np

from seanav_jax.config import PRESETS
from seanav_jax.experiments.evaluate import difficulty_suites, make_trial_runner
from seanav_jax.io.policy import example_observation
from seanav_jax.ppo.networks import init_policy


def _arrays(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def test_evaluation_with_a_seed_is_repeatable_and_the_seed_matters():
    cfg = PRESETS["tiny"]  # observation and command noise on, as in evaluation
    params = init_policy(jax.random.PRNGKey(0), example_observation(cfg), cfg.ppo.network)
    params = jax.tree.map(lambda x: np.stack([x, x]), params)
    first, again = (difficulty_suites("medium", 3, 2, cfg.env.scene) for _ in range(2))
    for a, b in zip(_arrays(first[:2]), _arrays(again[:2])):
        np.testing.assert_array_equal(a, b)
    run = make_trial_runner(cfg, horizon_s=1.0)
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    outcome = run(params, first[0], first[1], keys)
    for a, b in zip(_arrays(outcome), _arrays(run(params, again[0], again[1], keys))):
        np.testing.assert_array_equal(a, b)
    other = run(params, first[0], first[1], jax.random.split(jax.random.PRNGKey(1), 2))
    assert not np.array_equal(np.asarray(outcome.path_length), np.asarray(other.path_length))
