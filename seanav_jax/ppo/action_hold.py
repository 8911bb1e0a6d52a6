"""One policy decision held over several control steps (``env.policy_period``).

``held_step(step, k)`` turns an env's auto-resetting ``step(state, action) -> (state,
Transition)`` (one control step, dt) into one of k dt: the same action for k control steps, one
Transition for the learner. Its reward and reward terms are the sums over the control steps up to
and including the first that ends the episode; its terminated, truncated and next_obs are that
step's (else the k-th's), so GAE bootstraps and cuts exactly as at k = 1. Metrics follow
``rollout_metrics``'s naming: ``episode_*`` as at that same step (the episode's outcome where it
ended), ``n_*`` counts summed, the rest averaged over the counted steps.

After an episode ends inside the k steps, the env has already reset into its next episode and
runs the remaining steps with the old action: at most k - 1 control steps (0.08 s at k = 5) of
each new episode that the policy did not choose, and that the learner does not see.
"""
from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
from jax import lax

from seanav_jax.envs.types import Transition

EPISODE_PREFIX = "episode_"  # metric at an episode's end: logged where the episode ended
COUNT_PREFIX = "n_"  # event count: summed


def combine_steps(trs: Transition) -> Transition:
    """k control steps' Transitions of one env (leaves with a leading axis k) -> the held step's
    Transition (vmap it for a batch)."""
    done = trs.terminated | trs.truncated  # (k,)
    k = done.shape[0]
    last = jnp.where(jnp.any(done), jnp.argmax(done), k - 1)  # the decision's last counted step
    w = (jnp.arange(k) <= last).astype(jnp.float32)  # (k,): the steps of the episode it was made in

    def at_last(x):
        return x[last]

    def masked_sum(x):
        return jnp.tensordot(w.astype(x.dtype), x, axes=1)

    def metric(name, x):
        if name.startswith(EPISODE_PREFIX):
            return at_last(x)
        if name.startswith(COUNT_PREFIX):
            return masked_sum(x)
        return masked_sum(x.astype(jnp.float32)) / jnp.sum(w)

    return Transition(
        obs=jax.tree.map(lambda x: x[0], trs.obs), action=trs.action[0], reward=masked_sum(trs.reward),
        next_obs=jax.tree.map(at_last, trs.next_obs), terminated=at_last(trs.terminated),
        truncated=at_last(trs.truncated), terms={n: masked_sum(v) for n, v in trs.terms.items()},
        metrics={n: metric(n, v) for n, v in trs.metrics.items()},
    )


def held_step(step: Callable, k: int) -> Callable:
    """``step(state, action) -> (state, Transition)`` (one control step, one env) -> the same
    for ``k`` control steps under one action (``combine_steps``); ``step`` itself for k = 1."""
    if k == 1:
        return step

    def held(state, action):
        state, trs = lax.scan(lambda s, _: step(s, action), state, None, length=k)
        return state, combine_steps(trs)

    return held
