"""Helpers for the ``train --init-policy`` tests of the memories and the critic's path distance:
a trainer stand-in that only initialises params, and a saved one-seed policy file."""
from typing import NamedTuple

import jax

from seanav_jax.io.policy import example_observation, save_policy
from seanav_jax.ppo import networks


class _State(NamedTuple):
    params: dict


class ParamsOnlyTrainer:
    """What ``train.initial_params`` reads of a Trainer: ``init(key).params`` for ``cfg``."""

    def __init__(self, cfg):
        self.cfg = cfg

    def init(self, key):
        return _State(networks.init_policy(key, example_observation(self.cfg), self.cfg.ppo.network))


def saved_policy(tmp_path, cfg):
    """(params with leaves (1, ...), path of the policy file of ``cfg`` holding them)."""
    params = jax.vmap(lambda k: networks.init_policy(k, example_observation(cfg), cfg.ppo.network))(
        jax.random.split(jax.random.PRNGKey(0), 1))
    return params, save_policy(tmp_path / "p.npz", params, cfg, {"commit": "test"})
