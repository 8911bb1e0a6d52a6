"""Policies whose mean command is fixed whatever the observation, shared by the evaluator's,
the recorder's and the failure and contact reports' tests."""
import jax
import jax.numpy as jnp

from seanav_jax.io.policy import example_observation, save_policy
from seanav_jax.ppo.networks import init_policy


def constant_policy(cfg, command):
    """One seed's params whose mean command is ``command`` (cx, cy, cyaw)."""
    p = init_policy(jax.random.PRNGKey(0), example_observation(cfg), cfg.ppo.network)
    last = p["actor"]["mlp"][-1]
    p["actor"]["mlp"][-1] = {"w": jnp.zeros_like(last["w"]), "b": jnp.asarray(command, jnp.float32)}
    return p


def seed_stack(*params):
    """Several seeds' params stacked on a leading seed axis: leaves (P, ...)."""
    return jax.tree.map(lambda *x: jnp.stack(x), *params)


def save_constant_policies(path, cfg, *commands):
    """Write a policy file whose training seed k commands ``commands[k]``; returns ``path``."""
    save_policy(path, seed_stack(*[constant_policy(cfg, c) for c in commands]), cfg, {"note": "test"})
    return path
