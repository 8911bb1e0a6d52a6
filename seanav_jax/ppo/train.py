"""PPO as one pure program (PureJaxRL's pattern, with named pytrees).

``make_train(cfg, env)`` returns a ``Trainer``:
  init(key, params=None) -> TrainState       one seed; params (one seed's tree), if given,
                                             replace the fresh initialisation (fine-tuning);
                                             Adam state, env state and key stay fresh
  init_seeds(keys[, params]) -> TrainState   jitted vmap of init over keys (S, 2) (and params,
                                             leaves (S, ...), e.g. ``seed_params``)
  update(state) -> (state, metrics)          one PPO update
  train_chunk(states, n_updates) -> (states, metrics)
      jitted ``lax.scan`` of ``update`` over n_updates (static), vmapped over a leading seed
      axis; the update counter lives in the state, so the same executable serves every
      chunk of a run
  train(key) -> (state, metrics)             the whole run; ``jax.vmap(train)(keys)`` for seeds
                                             (on several devices: one seed, run as a chunk)

One update: ``lax.scan`` over ``ppo.unroll`` steps of ``ppo.num_envs`` vmapped envs (only the
actor and the env run in the scan; values of s and s' are computed after it, batched), GAE,
``ppo.epochs`` epochs of ``ppo.num_minibatches`` shuffled minibatches, each a hand-written
Adam step on the global-norm-clipped gradient with a linearly decaying or KL-adaptive
learning rate (``ppo.lr_schedule``). With ``env.policy_period`` k > 1 each of the unroll steps
is one decision held for k control steps (``ppo/action_hold.py``); env steps count control steps.

Env interface: ``reset(key) -> state`` with ``state.obs`` an Observation, ``step(state, action)
-> (state, Transition)`` with its own auto-reset, ``action_size``. Optional hook: an env with
``refresh_spares(states, key) -> states`` (batched over envs) gets it called once per update
before the rollout, so that costly episode draws for auto-resets stay off the per-step path.

Devices (``cfg.devices``, ``ppo/sharding.py``): with more than one, ``train_chunk`` is a
``jax.shard_map`` over a 1-D mesh. Each device steps ``num_envs / devices`` envs of every seed;
the rollout is all-gathered so that each device takes its share of every single-device
minibatch, and gradients and loss pieces are averaged with ``lax.pmean``. Parameters, Adam
state and key are replicated, and the random draws are made for all envs and sliced, so the
run equals the single-device run with the same ``num_envs`` to float rounding
(tests/test_multidevice.py). ``init_seeds`` returns states already sharded, and
``place_state`` puts a host state (a checkpoint) the same way. ``update`` is then the
per-device update, valid only inside that shard_map. With one device the program is the one
it always was.

Run length: ``num_updates = ceil(max(1, total_steps // (num_envs * unroll * policy_period)) / chunk_updates)
* chunk_updates``, i.e. rounded up to whole chunks so that the host loop never compiles a
second chunk shape and ``train(key)`` runs exactly the updates the host loop runs. The
learning-rate schedule spans ``num_updates``.

Metrics of one update (scalars per seed):
  loss/{policy,value,entropy,l_reg,l_smth,total}   means over epochs x minibatches
  ppo/{approx_kl,clip_frac,grad_norm}               means over epochs x minibatches (grad norm before clipping)
  ppo/{lr,explained_variance,action_std}            lr at the end of this update; 1 - Var(R - V)/Var(R) of the rollout
  ppo/nonfinite                                     what went non-finite first, over the update's minibatches:
                                                    0 nothing, 1 the loss, 2 the gradient, 3 the parameters
                                                    after an Adam step (names: NONFINITE)
  reward/mean                                       mean reward per learner transition (unscaled): per
                                                    control step at env.policy_period 1, else the sum
                                                    over the K control steps of a decision
  reward/<term>                                     mean of every ``transition.terms`` entry
  env/<key>                                         ``transition.metrics``: keys starting with
                                                    ``episode_`` averaged over steps where an episode
                                                    ended (terminated or truncated; 0 if none ended),
                                                    keys starting with ``n_`` summed (counts, e.g.
                                                    env/n_blowups), the others averaged over all steps
  env/episodes                                      number of episodes that ended in the update
"""
from __future__ import annotations

import functools
import math
from typing import Any, Callable, NamedTuple

import chex
import jax
import jax.numpy as jnp
from jax import lax
from jax.sharding import PartitionSpec as P

from seanav_jax.config import TrainConfig
from seanav_jax.envs import path_follower
from seanav_jax.envs.types import Observation
from seanav_jax.ppo import networks, sharding
from seanav_jax.ppo.action_hold import COUNT_PREFIX, EPISODE_PREFIX, held_step
from seanav_jax.ppo.adam import AdamState, adam_init, adam_update, clip_by_global_norm, kl_adaptive_lr, linear_schedule
from seanav_jax.ppo.gae import gae
from seanav_jax.ppo.losses import PPOBatch, ppo_loss

NONFINITE = ("nothing", "loss", "gradient", "parameters")  # ppo/nonfinite codes


class TrainState(NamedTuple):
    """Everything one seed's run carries from update to update.

    params: actor/critic params (networks.init_policy); opt_state: AdamState;
    env_state: batched env state, leading dim num_envs; key: PRNG key;
    update_step: () int32 updates done; env_steps: () int32 env steps done (this seed);
    lr: () float32, the adaptive schedule's learning rate (unused by the linear one).
    """

    params: dict
    opt_state: AdamState
    env_state: Any
    key: jax.Array
    update_step: jax.Array
    env_steps: jax.Array
    lr: jax.Array


class Rollout(NamedTuple):
    """What the env loop keeps, time-major (T, N, ...)."""

    obs: Observation
    next_obs: Observation
    action: jax.Array
    log_prob: jax.Array
    reward: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    terms: dict
    metrics: dict
    teacher: jax.Array | None = None  # (T, N, A) the teacher's command at obs (ppo.teacher_coef > 0)


class Trainer(NamedTuple):
    """The functions of one compiled training program and the sizes they imply."""

    init: Callable
    init_seeds: Callable  # jitted vmap of init over a leading axis of keys
    update: Callable
    train_chunk: Callable
    train: Callable
    num_updates: int  # updates of a whole run (whole chunks)
    steps_per_update: int  # env (control) steps per update and seed = num_envs * unroll * env.policy_period
    chunk_updates: int
    devices: int = 1  # devices the envs are split over (ppo/sharding.py)
    # devices > 1: a host or device TrainState -> the same, sharded as train_chunk wants it
    place_state: Callable | None = None


def policy_period_of(cfg) -> int:
    """Control steps per policy decision of ``cfg.env`` (``env.policy_period``); 1 for env configs
    without the field (the locomotion tier's ``LocoEnvConfig``)."""
    return getattr(cfg.env, "policy_period", 1)


def num_updates_of(cfg: TrainConfig) -> int:
    """Updates of a run: total_steps // (num_envs * unroll * env.policy_period) (control steps per
    update), at least 1, rounded up to whole chunks."""
    raw = max(1, cfg.total_steps // (cfg.ppo.num_envs * cfg.ppo.unroll * policy_period_of(cfg)))
    chunk = max(1, cfg.chunk_updates)
    return math.ceil(raw / chunk) * chunk


def explained_variance(values, returns):
    """1 - Var(returns - values) / Var(returns); 0 when returns are constant."""
    var_r = jnp.var(returns)
    return jnp.where(var_r > 1e-12, 1.0 - jnp.var(returns - values) / jnp.maximum(var_r, 1e-12), 0.0)


def rollout_metrics(ro: Rollout) -> dict:
    """Reward, reward-term and env metrics of one rollout (see the module docstring)."""
    done = jnp.logical_or(ro.terminated, ro.truncated).astype(jnp.float32)
    n_done = jnp.sum(done)
    out = {"reward/mean": jnp.mean(ro.reward)}
    for name, term in ro.terms.items():
        out[f"reward/{name}"] = jnp.mean(term)
    for name, m in ro.metrics.items():
        m = m.astype(jnp.float32)
        if name.startswith(EPISODE_PREFIX):
            out[f"env/{name}"] = jnp.sum(m * done) / jnp.maximum(n_done, 1.0)
        elif name.startswith(COUNT_PREFIX):
            out[f"env/{name}"] = jnp.sum(m)
        else:
            out[f"env/{name}"] = jnp.mean(m)
    out["env/episodes"] = n_done
    return out


def nonfinite_code(loss, grad_norm, params) -> jax.Array:
    """Index into NONFINITE of the first of (loss, gradient, parameters after the step) that is
    not finite, in the order one SGD step computes them; 0 if all are finite."""
    params_ok = jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(params)]))
    return jnp.select([~jnp.isfinite(loss), ~jnp.isfinite(grad_norm), ~params_ok], [1, 2, 3], 0).astype(jnp.int32)


def first_nonzero(codes: jax.Array) -> jax.Array:
    """The first nonzero entry of ``codes`` in row-major order (0 if none)."""
    flat = codes.reshape(-1)
    return flat[jnp.argmax(flat != 0)]


def teacher_problem(cfg: TrainConfig) -> str | None:
    """A one-line complaint when ``ppo.teacher_coef`` > 0 cannot run (the teacher follows the
    training rooms' distance-to-goal field, a base-tier option), else None."""
    if not cfg.ppo.teacher_coef:
        return None
    if cfg.env.tier != "base" or not cfg.env.reward.guide_path:
        return ("ppo.teacher_coef > 0 needs the base tier and env.reward.guide_path=true "
                "(the teacher follows the training rooms' distance-to-goal field)")
    return None


def make_train(cfg: TrainConfig, env, *, max_traces: int | None = None) -> Trainer:
    """Build the training program for ``cfg`` and ``env``.

    max_traces: if set, ``train_chunk``'s body is wrapped in ``chex.assert_max_traces`` (a guard
    for tests and debugging: tracing it more often raises).
    """
    ppo = cfg.ppo
    n_envs, unroll = ppo.num_envs, ppo.unroll
    batch_size = n_envs * unroll
    if batch_size % ppo.num_minibatches:
        raise ValueError(f"num_envs*unroll={batch_size} is not divisible by num_minibatches={ppo.num_minibatches}")
    mb_size = batch_size // ppo.num_minibatches
    problem = sharding.devices_problem(cfg) or teacher_problem(cfg)
    if problem:
        raise ValueError(problem)
    n_dev = sharding.resolved_devices(sharding.devices_of(cfg))
    axis = sharding.AXIS if n_dev > 1 else None  # None: the single-device program, unchanged
    if axis and hasattr(env, "refresh_spares") and not sharding.shardable_refresh(env):
        raise ValueError(f"{type(env).__name__}.refresh_spares has no sharded form (ppo/sharding.py); "
                         "train it with devices = 1")
    num_updates = num_updates_of(cfg)
    v_reset = jax.vmap(env.reset)
    period = policy_period_of(cfg)
    v_step = jax.vmap(held_step(env.step, period))
    v_teacher = None
    if ppo.teacher_coef:
        servo = cfg.env.servo
        v_teacher = jax.vmap(lambda s: path_follower.follow_command(s, ppo.teacher_speed, servo.cmd_low, servo.cmd_high))

    def init(key, params=None) -> TrainState:
        k_params, k_env, k_state = jax.random.split(key, 3)  # the same split with params given
        env_state = v_reset(jax.random.split(k_env, n_envs))
        if params is None:
            obs_example = jax.tree.map(lambda x: x[0], env_state.obs)
            params = networks.init_policy(k_params, obs_example, ppo.network, env.action_size)
        return TrainState(
            params=params,
            opt_state=adam_init(params),
            env_state=env_state,
            key=k_state,
            update_step=jnp.zeros((), jnp.int32),
            env_steps=jnp.zeros((), jnp.int32),
            lr=jnp.asarray(ppo.lr, jnp.float32),
        )

    def collect(params, env_state, key):
        """unroll steps of all envs: (final env_state, Rollout (T, N, ...)).

        The exploration noise of the whole unroll is drawn before the scan, in one call.
        """
        noise = jax.random.normal(key, (unroll, n_envs, env.action_size))
        if axis:  # drawn for all envs, so that every env gets its single-device noise
            noise = sharding.my_block(noise, 1)

        def env_step(state, eps):
            obs = state.obs
            teacher = None if v_teacher is None else v_teacher(state)
            action, logp = networks.action_from_noise(params, obs, eps)
            state, tr = v_step(state, action)
            return state, Rollout(
                obs=obs, next_obs=tr.next_obs, action=action, log_prob=logp, reward=tr.reward,
                terminated=tr.terminated, truncated=tr.truncated, terms=tr.terms, metrics=tr.metrics,
                teacher=teacher,
            )

        return lax.scan(env_step, env_state, noise)

    adaptive = ppo.lr_schedule == "adaptive"

    def sgd_step(carry, xs):
        """One minibatch: carry (params, opt_state, lr), xs (minibatch, key).

        The adaptive schedule sets lr from the KL between the rollout's policy and the
        current one (measured by the loss, before this step), as rsl_rl does.
        """
        params, opt_state, lr = carry
        mb, key = xs
        loss = ppo_loss if axis is None else functools.partial(ppo_loss, axis_name=axis)
        (_, pieces), grads = jax.value_and_grad(loss, has_aux=True)(params, mb, key, ppo)
        if axis:  # means over this device's share -> means over the whole minibatch
            grads, pieces = lax.pmean((grads, pieces), axis)
        if adaptive:
            lr = kl_adaptive_lr(lr, pieces["approx_kl"], ppo.desired_kl, ppo.lr_min, ppo.lr_max)
        grads, gnorm = clip_by_global_norm(grads, ppo.max_grad_norm)
        params, opt_state = adam_update(grads, opt_state, params, lr, ppo.adam_b1, ppo.adam_b2, ppo.adam_eps)
        return (params, opt_state, lr), dict(pieces, grad_norm=gnorm,
                                             nonfinite=nonfinite_code(pieces["total"], gnorm, params))

    def sgd_epochs(params, opt_state, lr, data: PPOBatch, key):
        """ppo.epochs passes of shuffled minibatches over data (batch_size, ...).

        The shuffles of all epochs come from one draw of random bits (argsort of uint32 keys)
        and the loss keys from one split: few random kernels to compile.
        """
        k_perm, k_loss = jax.random.split(key)
        perms = jnp.argsort(jax.random.bits(k_perm, (ppo.epochs, batch_size)), axis=-1)
        loss_keys = jax.random.split(k_loss, ppo.epochs * ppo.num_minibatches)
        loss_keys = loss_keys.reshape((ppo.epochs, ppo.num_minibatches) + loss_keys.shape[1:])

        def epoch(carry, xs):
            perm, keys = xs
            if axis:  # this device's share: positions [d b, (d + 1) b) of every minibatch, b = mb_size / devices
                idx = sharding.my_block(perm.reshape(ppo.num_minibatches, mb_size), 1)
                mbs = jax.tree.map(lambda x: x[idx], data)
            else:
                mbs = jax.tree.map(lambda x: x[perm].reshape((ppo.num_minibatches, mb_size) + x.shape[1:]), data)
            return lax.scan(sgd_step, carry, (mbs, keys))

        (params, opt_state, lr), stats = lax.scan(epoch, (params, opt_state, lr), (perms, loss_keys))
        codes = stats.pop("nonfinite")
        return params, opt_state, lr, dict(jax.tree.map(jnp.mean, stats), nonfinite=first_nonzero(codes))

    def update(ts: TrainState):
        key, k_roll, k_sgd, k_spare = jax.random.split(ts.key, 4)
        env_state = ts.env_state
        if hasattr(env, "refresh_spares"):  # batched draw of the episodes the next auto-resets start
            env_state = (env.refresh_spares(env_state, k_spare) if axis is None
                         else sharding.refresh_spares_sharded(env, env_state, k_spare, n_dev))
        env_state, ro = collect(ts.params, env_state, k_roll)

        values = networks.value(ts.params, ro.obs)
        next_values = networks.value(ts.params, ro.next_obs)
        advantages, returns = gae(
            ro.reward * ppo.reward_scale, values, next_values, ro.terminated, ro.truncated, ppo.gamma, ppo.gae_lambda
        )
        data = PPOBatch(
            obs=ro.obs, next_obs=ro.next_obs, action=ro.action, log_prob=ro.log_prob,
            value=values, advantage=advantages, ret=returns, teacher=ro.teacher,
        )
        if axis:  # every device gets the whole rollout, in the single-device layout (T, num_envs, ...)
            data = sharding.gather_envs(data)
            ro = sharding.gather_envs(ro._replace(obs=None, next_obs=None, action=None, log_prob=None, teacher=None))
            values, returns = data.value, data.ret
        data = jax.tree.map(lambda x: x.reshape((batch_size,) + x.shape[2:]), data)

        lr = ts.lr if adaptive else linear_schedule(ts.update_step, num_updates, ppo.lr, ppo.lr_final_frac)
        params, opt_state, lr, stats = sgd_epochs(ts.params, ts.opt_state, lr, data, k_sgd)

        metrics = {f"loss/{k}": stats[k] for k in ("policy", "value", "entropy", "l_reg", "l_smth", "total")}
        if ppo.teacher_coef:
            metrics["loss/teacher"] = stats["teacher"]
        metrics.update({
            "ppo/approx_kl": stats["approx_kl"],
            "ppo/clip_frac": stats["clip_frac"],
            "ppo/grad_norm": stats["grad_norm"],
            "ppo/lr": lr,
            "ppo/explained_variance": explained_variance(values, returns),
            "ppo/action_std": jnp.mean(jnp.exp(networks.policy_log_std(params))),
        })
        metrics.update(rollout_metrics(ro))
        # the host loop stops on a nonzero code and keeps the last good checkpoint
        metrics["ppo/nonfinite"] = stats["nonfinite"].astype(jnp.float32)
        new = TrainState(
            params=params, opt_state=opt_state, env_state=env_state, key=key,
            update_step=ts.update_step + 1, env_steps=ts.env_steps + batch_size * period,
            lr=jnp.asarray(lr, jnp.float32),
        )
        return new, metrics

    def scan_updates(ts: TrainState, n: int):
        return lax.scan(lambda s, _: update(s), ts, None, length=n)

    def chunk(states: TrainState, n_updates: int):
        return jax.vmap(lambda s: scan_updates(s, n_updates))(states)

    if max_traces is not None:
        chunk = chex.assert_max_traces(chunk, n=max_traces)
    sizes = dict(num_updates=num_updates, steps_per_update=batch_size * period, chunk_updates=max(1, cfg.chunk_updates))

    if axis is None:
        def train(key):
            return scan_updates(init(key), num_updates)

        return Trainer(init=init, init_seeds=jax.jit(jax.vmap(init)), update=update,
                       train_chunk=jax.jit(chunk, static_argnums=1), train=train, **sizes)

    mesh = sharding.mesh_of(n_dev)
    specs = state_specs()
    shardings = sharding.shardings_of(mesh, specs)

    def sharded_chunk(states: TrainState, n_updates: int):
        body = functools.partial(chunk, n_updates=n_updates)
        # check_vma=False: gradients are averaged by hand (pmean), as under pmap
        return jax.shard_map(body, mesh=mesh, in_specs=(specs,), out_specs=(specs, P()), check_vma=False)(states)

    # explicit out_shardings: JAX gives zero-size leaves (MJX keeps some in its Data) a
    # replicated sharding, which would make the next chunk compile again for new inputs
    replicated = jax.sharding.NamedSharding(mesh, P())
    train_chunk = jax.jit(sharded_chunk, static_argnums=1, out_shardings=(shardings, replicated))
    init_seeds = jax.jit(jax.vmap(init), out_shardings=shardings)

    def train(key):
        states, metrics = train_chunk(init_seeds(key[None]), num_updates)
        return jax.tree.map(lambda x: x[0], (states, metrics))

    return Trainer(init=init, init_seeds=init_seeds, update=update, train_chunk=train_chunk, train=train, **sizes,
                   devices=n_dev, place_state=lambda tree: sharding.place_state(tree, shardings))


def seed_params(params, seeds: int):
    """Seed-stacked params (leaves (S, ...)) -> leaves (seeds, ...): seed i takes seed i mod S."""
    return jax.tree.map(lambda x: jnp.asarray(x)[jnp.arange(seeds) % x.shape[0]], params)


def state_specs() -> TrainState:
    """PartitionSpecs of a seed-batched TrainState on the mesh: env states split along their
    env axis (axis 1, after the seeds), everything else replicated."""
    return TrainState(params=P(), opt_state=P(), env_state=P(None, sharding.AXIS), key=P(), update_step=P(),
                      env_steps=P(), lr=P())
