"""The base tier behind ``brax.envs.Env``, so Brax's wrappers and trainers accept it.

The Brax ``State`` carries: ``pipeline_state`` our EnvState, ``obs`` the flattened
Observation (rays history, proprio history, goal), ``reward``, ``done`` (termination or
truncation, as float), ``metrics`` (every reward term and env metric of the step) and
``info`` (``truncation``: 1.0 where the time limit ended the episode, Brax's key for
bootstrapping). Resets are left to Brax's wrappers (``physics_step`` underneath). The
EnvState lives in ``pipeline_state`` because that is what Brax's ``AutoResetWrapper``
restores on ``done`` (with ``obs``): kept in ``info``, the episode would run on past its
end. That wrapper restarts each env in its first episode's room; our own trainer draws a
new room for every episode instead.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State

from seanav_jax.config import EnvConfig
from seanav_jax.envs.base import BaseNavEnv
from seanav_jax.envs.types import Observation


def flatten_observation(obs: Observation) -> jax.Array:
    """(..., H_rho*31 + H_i*12 + 2 [+ 2 with the progress memory] [+ K + 1 with the visit
    memory]) vector of an Observation."""
    lead = obs.goal.shape[:-1]
    extra = [x for x in (obs.memory, obs.visits) if x is not None]
    return jnp.concatenate([obs.rays.reshape(lead + (-1,)), obs.proprio.reshape(lead + (-1,)), obs.goal, *extra], axis=-1)


class BraxNavEnv(Env):
    """SEA-Nav's base tier as a Brax environment."""

    def __init__(self, cfg: EnvConfig = EnvConfig()):
        self.nav = BaseNavEnv(cfg)
        s = cfg.sensor
        self._obs_size = s.ray_history * s.n_rays + s.proprio_history * 12 + 2

    def _metrics(self, terms, metrics):
        return {**{k: jnp.asarray(v, jnp.float32) for k, v in terms.items()},
                **{k: jnp.asarray(v, jnp.float32) for k, v in metrics.items()}}

    def reset(self, rng: jax.Array) -> State:
        nav = self.nav.reset(rng)
        zero_tr = jax.eval_shape(self.nav.physics_step, nav, jnp.zeros(3))[1]
        metrics = {k: jnp.zeros((), jnp.float32) for k in list(zero_tr.terms) + list(zero_tr.metrics)}
        return State(pipeline_state=nav, obs=flatten_observation(nav.obs), reward=jnp.float32(0.0),
                     done=jnp.float32(0.0), metrics=metrics, info={"truncation": jnp.float32(0.0)})

    def step(self, state: State, action: jax.Array) -> State:
        nav, tr = self.nav.physics_step(state.pipeline_state, action)
        done = (tr.terminated | tr.truncated).astype(jnp.float32)
        info = {**state.info, "truncation": tr.truncated.astype(jnp.float32)}
        return state.replace(pipeline_state=nav, obs=flatten_observation(nav.obs), reward=tr.reward, done=done,
                             metrics=self._metrics(tr.terms, tr.metrics), info=info)

    @property
    def observation_size(self) -> int:
        return self._obs_size

    @property
    def action_size(self) -> int:
        return 3

    @property
    def backend(self) -> str:
        return "mjx"
