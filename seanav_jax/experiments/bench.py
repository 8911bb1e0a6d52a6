"""Throughput, compile times, evaluation time and time-to-quality, in one run.

    python -m seanav_jax.experiments.bench [--envs 1280,4096,16384] [--only env,rollout,train,brax,eval,ttq]
        [--unrolls 5] [--train-updates 3] [--preset paper] [--json OUT]

Sections (``--only``, comma-separated; default: env,rollout,train,brax,eval):
  env      control steps/s of all envs stepping with random commands (physics, rays, rewards,
           auto-reset; rooms refreshed once per 48-step unroll as in training), no policy
  rollout  the same with our policy in the loop: action sampling + env step over one unroll,
           keeping what training's rollout keeps (obs, next obs, actions, log-probs, rewards, terms)
  train    env steps/s of whole PPO updates (rollout + GAE + SGD epochs), one seed, and the share
           of an update's time not spent in the rollout (1 - rollout_s / update_s, both from this run)
  plain    the train section with a plain PPO loss: Eq. 3 and Eq. 4 off and not computed
           (``ppo.action_loss``: reg_coef = smth_coef = 0, compute_disabled = False), the same
           work per sample as Brax's loss; with brax, also ours-plain / Brax
  brax     Brax's PPO (brax.training.agents.ppo.train) on our environment with our batch geometry,
           and the ratio ours / Brax at the same env count (--brax-success: also both training
           success rates after the same env steps)
  eval     the evaluation sweep (easy/medium/hard x --eval-trials x --eval-seeds) with a policy
           file, arena generation and compilation included
  ttq      time-to-quality: train (``--ttq-minutes`` at most, every checkpoint kept), then evaluate
           the checkpoints in order until one meets the paper's SEA-Nav row; or, with
           ``--ttq-run RUN_DIR``, the checkpoints of a finished run
  legged   the env section on the legged tier (``envs/legged_nav.py``: the Go2 in MJX at 250 Hz
           under the walker, rays, rewards, auto-reset), random commands, no navigation policy;
           the walker is ``--loco-policy`` or the shipped one, else a freshly initialised one
  cost     XLA's count of floating-point operations per env step of each part of an update (env
           step, policy sample, the two value passes, the SGD epochs) and this device's float32
           matmul rate; with the env section at the same size, the highest share of raw env
           throughput that training could reach if the learner's FLOPs ran at that rate; and the
           learner's FLOPs with a plain PPO loss (no Eq. 3 / Eq. 4) on our networks and on
           Brax's networks of the brax section, and ours / Brax's
  scaling  data-parallel training (``TrainConfig.devices``): env steps/s of whole PPO updates with
           each of ``--envs`` envs per device, on every count of ``--devices-list`` up to the
           devices JAX sees (the rest are listed as skipped), with the devices named, and the
           speed-up and efficiency against one device at the same per-device batch
Timings exclude compilation unless named compile_s; every section reports its sizes.
"""
from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from seanav_jax.config import PRESETS, TrainConfig, replace
from seanav_jax.envs.base import BaseNavEnv
from seanav_jax.experiments.cli import ArgumentParser, fail, parse_list
from seanav_jax.io.provenance import device_name, provenance

SECTIONS = ("env", "rollout", "train", "brax", "eval", "ttq", "legged", "scaling", "cost", "plain")
# The `plain` section's loss: PPO without Eq. 3 / Eq. 4, and those not computed either.
PLAIN_LOSS = {"ppo.action_loss.reg_coef": 0.0, "ppo.action_loss.smth_coef": 0.0,
              "ppo.action_loss.compute_disabled": False}
DEFAULT_SECTIONS = ("env", "rollout", "train", "brax", "eval")
# Table 1 of the paper, SEA-Nav row: (SR at least, CR at most), in percent.
PAPER_SEA_NAV = {"easy": (100.0, 0.0), "medium": (97.0, 1.33), "hard": (95.67, 2.33)}
BRAX_NETWORK_NOTE = ("Brax's MLPs take the flattened observation (ray and proprio histories, goal); "
                     "ours put two history encoders in front of MLPs of the same sizes")


def _timed(fn, *args):
    """(fn(*args) with every output ready, seconds)."""
    t0 = time.perf_counter()
    out = fn(*args)
    jax.block_until_ready(out)
    return out, time.perf_counter() - t0


def cpu_load() -> dict:
    """The host's 1/5/15-minute load averages and its core count (others may share the CPU)."""
    one, five, fifteen = os.getloadavg()
    return {"loadavg_1m": round(one, 2), "loadavg_5m": round(five, 2), "loadavg_15m": round(fifteen, 2),
            "cpu_count": os.cpu_count()}


@functools.lru_cache(maxsize=None)
def trainer_of(cfg: TrainConfig):
    """``make_train(cfg, BaseNavEnv(cfg.env))``, one per config, so that sections that train the
    same config (train, ttq at tiny sizes) share its compiled chunk."""
    from seanav_jax.ppo.train import make_train

    return make_train(cfg, BaseNavEnv(cfg.env))


def bench_config(preset: str, n_envs: int, changes: dict | None = None) -> TrainConfig:
    """The preset's config, one seed, with ``n_envs`` envs (the PPO geometry otherwise unchanged)
    and ``changes`` (dotted field paths, as ``config.replace``)."""
    return replace(PRESETS[preset], seeds=1, **{"ppo.num_envs": n_envs, **(changes or {})})


# ---------------------------------------------------------------------------------------- env


def env_throughput(n_envs: int, unrolls: int, unroll: int = 48, cfg=None, env=None) -> dict:
    """Control steps/s of ``n_envs`` envs over ``unrolls`` unrolls, and the compile time (s).
    ``env``: an env with the BaseNavEnv interface (default ``BaseNavEnv(cfg)``)."""
    env = env or BaseNavEnv(cfg or PRESETS["paper"].env)
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), n_envs))

    @jax.jit
    def run(states, key):
        def one_unroll(s, k):
            k_spare, k_act = jax.random.split(k)
            s = env.refresh_spares(s, k_spare)

            def body(s, kk):
                a = jax.random.uniform(kk, (n_envs, 3), minval=-0.5, maxval=1.5)
                s, tr = jax.vmap(env.step)(s, a)
                return s, jnp.mean(tr.reward)
            return jax.lax.scan(body, s, jax.random.split(k_act, unroll))
        return jax.lax.scan(one_unroll, states, jax.random.split(key, unrolls))

    out, compile_s = _timed(run, states, jax.random.PRNGKey(1))
    _, dt = _timed(run, out[0], jax.random.PRNGKey(2))
    return {"envs": n_envs, "unroll": unroll, "unrolls": unrolls, "steps_per_s": round(n_envs * unroll * unrolls / dt),
            "compile_s": round(compile_s, 1)}


def legged_walker(path=None):
    """(one seed's walker params, LocoTrainConfig, a description) for the legged section: the
    file at ``path``, else the shipped walker, else a freshly initialised one (throughput does
    not depend on the weights, only on their sizes; a walker that falls resets more often)."""
    from seanav_jax.envs.legged_nav import SHIPPED_WALKER, load_walker, random_walker
    from seanav_jax.envs.locomotion_config import LocoTrainConfig

    if path is None and not SHIPPED_WALKER.exists():
        return random_walker(jax.random.PRNGKey(0)), LocoTrainConfig(), "random init (no shipped walker)"
    cfg = replace(PRESETS["paper"].env, tier="legged", **{"legged.loco_policy": str(path or "")})
    params, loco_cfg, info = load_walker(cfg)
    return params, loco_cfg, info


def legged_throughput(n_envs: int, unrolls: int, unroll: int = 48, cfg=None, walker=None) -> dict:
    """``env_throughput`` on the legged tier (control steps/s, compile time in s), plus the
    physics rate (Hz) and which walker ran. walker: ``legged_walker()``'s triple."""
    from seanav_jax.envs.legged_nav import LeggedNavEnv

    params, loco_cfg, about = walker or legged_walker()
    env = LeggedNavEnv(replace(cfg or PRESETS["paper"].env, tier="legged"), params, loco_cfg)
    out = env_throughput(n_envs, unrolls, unroll, env=env)
    return {**out, "physics_hz": round(env.physics_hz), "substeps": loco_cfg.env.physics_substeps, "walker": about}


# ------------------------------------------------------------------------------------ rollout


def rollout_throughput(n_envs: int, unrolls: int, preset: str = "paper") -> dict:
    """Env steps/s of the training rollout with the policy in the loop (no update), one seed.

    One call is one unroll of ``ppo.unroll`` steps: spare rooms refreshed, exploration noise
    drawn up front, then per step the actor's sample and the env step (as ``ppo.train``'s
    collect), returning the time-major rollout arrays so that nothing is optimised away.
    unroll_s: seconds per unroll (the rollout part of one PPO update).
    """
    from seanav_jax.ppo import networks

    cfg = bench_config(preset, n_envs)
    env, unroll = BaseNavEnv(cfg.env), cfg.ppo.unroll
    v_step = jax.vmap(env.step)
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), n_envs))
    obs0 = jax.tree.map(lambda x: x[0], states.obs)
    params = networks.init_policy(jax.random.PRNGKey(3), obs0, cfg.ppo.network, env.action_size)

    @jax.jit
    def one_unroll(params, states, key):
        k_spare, k_noise = jax.random.split(key)
        states = env.refresh_spares(states, k_spare)
        noise = jax.random.normal(k_noise, (unroll, n_envs, env.action_size))

        def body(s, eps):
            action, logp = networks.action_from_noise(params, s.obs, eps)
            s2, tr = v_step(s, action)
            return s2, (s.obs, tr.next_obs, action, logp, tr.reward, tr.terminated, tr.truncated, tr.terms)
        return jax.lax.scan(body, states, noise)

    (states, _), compile_s = _timed(one_unroll, params, states, jax.random.PRNGKey(1))

    def timed_unrolls(states):
        out = None
        for i in range(unrolls):
            states, out = one_unroll(params, states, jax.random.PRNGKey(10 + i))
        return states, out

    _, dt = _timed(timed_unrolls, states)
    return {"envs": n_envs, "unroll": unroll, "unrolls": unrolls, "steps_per_s": round(n_envs * unroll * unrolls / dt),
            "unroll_s": round(dt / unrolls, 5), "compile_s": round(compile_s, 1)}


# -------------------------------------------------------------------------------------- train


def train_throughput(n_envs: int, updates: int, preset: str = "paper", changes: dict | None = None) -> dict:
    """Env steps/s of whole PPO updates (one seed) and the first chunk's compile time (s).

    Two chunks of ``updates`` updates run; the second is timed. episode_success: the training
    success rate of the episodes that ended in the second chunk (None if none ended).
    ``changes``: config changes (``bench_config``), e.g. PLAIN_LOSS.
    """
    cfg = bench_config(preset, n_envs, changes)
    trainer = trainer_of(cfg)
    states = trainer.init_seeds(jax.random.split(jax.random.PRNGKey(0), 1))
    (states, _), compile_s = _timed(trainer.train_chunk, states, updates)
    (_, metrics), dt = _timed(trainer.train_chunk, states, updates)
    steps = updates * trainer.steps_per_update
    n_ep = np.asarray(metrics["env/episodes"])
    success = float(np.sum(np.asarray(metrics["env/episode_success"]) * n_ep) / n_ep.sum()) if n_ep.sum() else None
    return {"envs": n_envs, "unroll": cfg.ppo.unroll, "minibatches": cfg.ppo.num_minibatches, "epochs": cfg.ppo.epochs,
            "updates": updates, "steps_per_s": round(steps / dt), "compile_s": round(compile_s, 1),
            "update_s": round(dt / updates, 5), "episode_success": success}


def update_share(rollout: dict, train: dict) -> float:
    """Fraction of one PPO update's time spent outside the rollout (GAE, values, SGD epochs)."""
    return round(1.0 - rollout["unroll_s"] / train["update_s"], 3)


# --------------------------------------------------------------------------------------- cost


def xla_flops(fn, *args) -> float:
    """XLA's count of floating-point operations (a dot of (m, k) by (k, n) counts 2 m k n) of
    one call of ``jax.jit(fn)(*args)``. Loops are counted once, so give it loop-free code."""
    cost = jax.jit(fn).lower(*args).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, (list, tuple)) else cost  # a list of one dict in older JAX
    return float(cost.get("flops", 0.0))


def matmul_rate(n: int, reps: int = 10) -> float:
    """FLOP/s of an (n, n) by (n, n) float32 matmul at JAX's default precision on this device,
    timed over ``reps`` calls after a warm-up: about the best a dense learner can do here."""
    a, b = jax.random.normal(jax.random.PRNGKey(0), (2, n, n), jnp.float32)
    mm = jax.jit(jnp.matmul)
    out = mm(a, b).block_until_ready()
    t0 = time.perf_counter()
    for _ in range(reps):
        out = mm(a, out)  # chained, so no call can be skipped
    out.block_until_ready()
    return 2.0 * n**3 * reps / (time.perf_counter() - t0)


def plain_ppo_loss(mean, log_std, val, batch, ppo):
    """Plain PPO loss of one minibatch from the networks' outputs: the clipped surrogate on
    advantages normalised over the minibatch, the value MSE to the returns (clipped around
    V_old by clip_eps when ``ppo.clip_value``, as in ``ppo_loss``) and the entropy bonus:
    policy + value_coef * value - entropy_coef * entropy. No Eq. 3, no Eq. 4.

    mean: (B, A) policy mean; log_std: (A,) or (B, A); val: (B,) V(s); batch: a PPOBatch (its
    obs are not read here)."""
    from seanav_jax.ppo import networks
    from seanav_jax.ppo.losses import clipped_surrogate, clipped_value_loss

    ratio = jnp.exp(networks.log_prob(mean, log_std, batch.action) - batch.log_prob)
    policy = clipped_surrogate(ratio, batch.advantage, ppo.clip_eps)
    value = clipped_value_loss(val, batch.value, batch.ret, ppo.clip_eps, ppo.clip_value)
    return policy + ppo.value_coef * value - ppo.entropy_coef * jnp.mean(networks.entropy(log_std))


def _sgd_step(loss, ppo, has_aux: bool = False):
    """One minibatch step as our trainer takes it: the gradient of ``loss(params, batch, key)``,
    global-norm clipping to ``ppo.max_grad_norm`` and our Adam (``ppo/adam.py``). Returns
    ((params, opt_state), the loss's value, or its aux with ``has_aux``)."""
    from seanav_jax.ppo.adam import adam_update, clip_by_global_norm

    def step(params, opt_state, batch, key):
        out, grads = jax.value_and_grad(loss, has_aux=has_aux)(params, batch, key)
        grads, _ = clip_by_global_norm(grads, ppo.max_grad_norm)
        return (adam_update(grads, opt_state, params, ppo.lr, ppo.adam_b1, ppo.adam_b2, ppo.adam_eps),
                out[1] if has_aux else out)

    return step


def brax_learner_cost(ppo, obs, actions, batch) -> dict:
    """FLOPs per env step of the learner's parts on Brax's networks (``brax_network_factory``,
    the brax section's) over the flattened observation the brax section feeds Brax (rays and
    proprio histories, goal: ``envs.brax_env.flatten_observation``), counted as ``update_cost``
    counts ours: brax_policy_sample (Normal sample from given noise and Brax's log-prob),
    brax_values (V(s) and V(s')), brax_sgd (``epochs`` x the gradient of ``plain_ppo_loss``,
    clipping and Adam, per sample), brax_learner = their sum.

    Through the networks' own ``.apply(normalizer_params, params, obs)``; the brax section runs
    with ``normalize_observations=False``, so the preprocessor is the identity and Brax's
    once-per-training-step update of its running statistics (a few FLOPs per observation
    entry) is left out. Brax's optimizer is optax's clip_by_global_norm + adam; counted here
    is our clipping and our Adam on Brax's params (the same update rule). brax_learner has our
    update's structure; Brax's own train computes V(s) for GAE inside each epoch's loss (the
    loss's critic pass, plus V(s') of each unroll's last step) and takes no separate value
    passes. ``obs``, ``batch.obs``/``next_obs``: our Observations, flattened here. Raises
    ImportError without brax."""
    from seanav_jax.envs.brax_env import flatten_observation  # imports brax
    from seanav_jax.ppo.adam import adam_init

    n = actions.shape[0]
    flat = flatten_observation(obs)
    nets = brax_network_factory(ppo)(flat.shape[-1], actions.shape[-1])
    k_pi, k_v = jax.random.split(jax.random.PRNGKey(5))
    params = {"policy": nets.policy_network.init(k_pi), "value": nets.value_network.init(k_v)}
    dist = nets.parametric_action_distribution

    def sample(params, x, noise):
        loc, std = nets.policy_network.apply(None, params["policy"], x)
        action = loc + std * noise
        return action, dist.log_prob((loc, std), action)

    def loss(params, b, key):
        loc, std = nets.policy_network.apply(None, params["policy"], b.obs)
        return plain_ppo_loss(loc, jnp.log(std), nets.value_network.apply(None, params["value"], b.obs), b, ppo)

    brax_batch = batch._replace(obs=flatten_observation(batch.obs), next_obs=flatten_observation(batch.next_obs))
    per = {
        "brax_policy_sample": xla_flops(sample, params, flat, actions) / n,
        "brax_values": 2.0 * xla_flops(nets.value_network.apply, None, params["value"], flat) / n,
        "brax_sgd": ppo.epochs * xla_flops(_sgd_step(loss, ppo), params, adam_init(params), brax_batch,
                                           jax.random.PRNGKey(4)) / n,
    }
    per["brax_learner"] = per["brax_policy_sample"] + per["brax_values"] + per["brax_sgd"]
    return per


def update_cost(n_envs: int, preset: str = "paper", matmul_n: int | None = None) -> dict:
    """FLOPs per env step of one PPO update's parts, at the preset's geometry with ``n_envs``
    envs, each lowered loop-free on ``n_envs`` samples (the counts are linear in the batch):

    env: one env step (physics, rays, rewards; its resets included); policy_sample: the actor's
    sample for that step; values: V(s) and V(s') for GAE; sgd: ``epochs`` passes of the loss
    gradient (PPO + Eq. 3 + Eq. 4, whose interpolated states cost another actor and critic
    pass), gradient clipping and Adam, per sample. learner = policy_sample + values + sgd.
    sgd_plain: the same with ``plain_ppo_loss`` (no Eq. 3 / Eq. 4) on our networks, and
    learner_plain = policy_sample + values + sgd_plain. brax_*: the same parts on Brax's
    networks of the brax section (``brax_learner_cost``), brax_learner their sum; without
    brax they are left out and ``brax_note`` says why. ours_over_brax_learner_flops:
    learner / brax_learner. matmul_flops_per_s: ``matmul_rate(matmul_n)`` (4096 on a GPU,
    1024 on a CPU by default).
    """
    from seanav_jax.ppo import networks
    from seanav_jax.ppo.adam import adam_init
    from seanav_jax.ppo.losses import PPOBatch, ppo_loss

    cfg = bench_config(preset, n_envs)
    ppo, env = cfg.ppo, BaseNavEnv(cfg.env)
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), n_envs))
    obs = states.obs
    params = networks.init_policy(jax.random.PRNGKey(3), jax.tree.map(lambda x: x[0], obs), ppo.network,
                                  env.action_size)
    actions = jnp.zeros((n_envs, env.action_size), jnp.float32)
    batch = PPOBatch(obs=obs, next_obs=obs, action=actions, log_prob=jnp.zeros(n_envs),
                     value=jnp.zeros(n_envs), advantage=jnp.linspace(-1.0, 1.0, n_envs), ret=jnp.zeros(n_envs))

    sgd_step = _sgd_step(lambda p, b, k: ppo_loss(p, b, k, ppo), ppo, has_aux=True)

    def plain_loss(params, b, key):
        return plain_ppo_loss(networks.policy_mean(params, b.obs), networks.policy_log_std(params),
                              networks.value(params, b.obs), b, ppo)

    key = jax.random.PRNGKey(4)
    per = {
        "env": xla_flops(jax.vmap(env.step), states, actions) / n_envs,
        "policy_sample": xla_flops(networks.action_from_noise, params, obs, actions) / n_envs,
        "values": 2.0 * xla_flops(networks.value, params, obs) / n_envs,
        "sgd": ppo.epochs * xla_flops(sgd_step, params, adam_init(params), batch, key) / n_envs,
    }
    per["learner"] = per["policy_sample"] + per["values"] + per["sgd"]
    per["sgd_plain"] = ppo.epochs * xla_flops(_sgd_step(plain_loss, ppo), params, adam_init(params), batch, key) / n_envs
    per["learner_plain"] = per["policy_sample"] + per["values"] + per["sgd_plain"]
    extra = {}
    try:
        per.update(brax_learner_cost(ppo, obs, actions, batch))
        extra["ours_over_brax_learner_flops"] = round(per["learner"] / per["brax_learner"], 3)
    except ImportError as e:
        extra["brax_note"] = f"brax keys left out: brax cannot be imported ({e})"
    matmul_n = matmul_n or (4096 if jax.default_backend() == "gpu" else 1024)
    rate = matmul_rate(matmul_n)
    return {"envs": n_envs, "unroll": ppo.unroll, "minibatches": ppo.num_minibatches, "epochs": ppo.epochs,
            "flops_per_step": {k: round(v) for k, v in per.items()}, **extra, "matmul_n": matmul_n,
            "matmul_flops_per_s": round(rate), "learner_s_per_step_min": per["learner"] / rate}


def cost_summary(c: dict) -> str:
    """One line: the learner's FLOPs per env step, the share of them that Eq. 3 + Eq. 4 cost
    (sgd - sgd_plain), the learner with the plain PPO loss, Brax's, and ours / Brax's."""
    f = c["flops_per_step"]
    text = (f"learner {f['learner'] / 1e6:.1f} MFLOP/step (Eq. 3+4 share {100 * (f['sgd'] - f['sgd_plain']) / f['learner']:.0f} %), "
            f"plain PPO {f['learner_plain'] / 1e6:.1f}")
    if "brax_learner" not in f:
        return text + f"; {c.get('brax_note', 'no Brax counts')}"
    return text + (f", Brax's {f['brax_learner'] / 1e6:.1f}; ours / Brax learner FLOPs = "
                   f"{c['ours_over_brax_learner_flops']:.2f}")


def share_of_raw_bound(cost: dict, env: dict) -> float:
    """The highest train / raw env throughput if the learner's FLOPs ran at the matmul rate and
    the env stepped as fast as in the env section: t_env / (t_env + t_learner_min) per step."""
    t_env = 1.0 / env["steps_per_s"]
    return round(t_env / (t_env + cost["learner_s_per_step_min"]), 3)


# ------------------------------------------------------------------------------------ scaling


def simulated_devices() -> bool:
    """Whether the devices are CPU devices split off one host by XLA_FLAGS
    (--xla_force_host_platform_device_count), i.e. not separate hardware."""
    return jax.devices()[0].platform == "cpu" and "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", "")


def scaling_throughput(envs_per_device: int, devices: int, updates: int, preset: str = "paper") -> dict:
    """Env steps/s of whole PPO updates (one seed) on ``devices`` devices with
    ``envs_per_device`` envs each, and the first chunk's compile time (s).

    Two chunks of ``updates`` updates run; the second is timed up to its metrics on the host,
    as the training loop waits for them. devices_named: the mesh's devices, in order.
    """
    cfg = replace(bench_config(preset, envs_per_device * devices), devices=devices)
    trainer = trainer_of(cfg)
    states = trainer.init_seeds(jax.random.split(jax.random.PRNGKey(0), 1))
    if trainer.place_state is not None:
        states = trainer.place_state(states)
    (states, _), compile_s = _timed(trainer.train_chunk, states, updates)
    t0 = time.perf_counter()
    _, metrics = trainer.train_chunk(states, updates)
    jax.device_get(metrics)
    dt = time.perf_counter() - t0
    return {"devices": devices, "envs_per_device": envs_per_device, "envs": envs_per_device * devices,
            "unroll": cfg.ppo.unroll, "minibatches": cfg.ppo.num_minibatches, "epochs": cfg.ppo.epochs,
            "updates": updates, "steps_per_s": round(updates * trainer.steps_per_update / dt),
            "compile_s": round(compile_s, 1), "update_s": round(dt / updates, 5),
            "devices_named": [f"{d.device_kind} ({d.platform} {d.id})" for d in jax.devices()[:devices]],
            "simulated_devices": simulated_devices()}


def with_speedups(rows: list[dict]) -> list[dict]:
    """Each row with speedup (steps/s over the one-device row of the same envs_per_device) and
    efficiency (speedup / devices); None where no one-device row was measured."""
    base = {r["envs_per_device"]: r["steps_per_s"] for r in rows if r["devices"] == 1}
    out = []
    for r in rows:
        one = base.get(r["envs_per_device"])
        speedup = round(r["steps_per_s"] / one, 3) if one else None
        out.append({**r, "speedup": speedup, "efficiency": round(speedup / r["devices"], 3) if one else None})
    return out


# --------------------------------------------------------------------------------------- brax


def _device_put_replicated(tree, devices):
    """jax.device_put_replicated as JAX had it: every leaf stacked len(devices) times along a
    new leading axis, one slice per device. The leaves go through NumPy (no weak types) and an
    identity pmap on Brax's axis name, so they match the type and sharding of the outputs of
    Brax's training epoch; otherwise its second epoch compiles again."""
    from brax.training.agents.ppo.train import _PMAP_AXIS_NAME

    devices = list(devices)
    stacked = jax.tree.map(lambda x: np.stack([np.asarray(x)] * len(devices)), tree)
    return jax.pmap(lambda t: t, axis_name=_PMAP_AXIS_NAME, devices=devices)(stacked)


@contextlib.contextmanager
def brax_jax_compat():
    """Brax 0.14.2 calls jax.device_put_replicated, which this JAX removed: put it back while
    the block runs (only if missing), and take it away again after."""
    added = not hasattr(jax, "device_put_replicated")
    if added:
        jax.device_put_replicated = _device_put_replicated
    try:
        yield
    finally:
        if added:
            del jax.device_put_replicated


def brax_batched_env(nav: BaseNavEnv, refresh_every: int):
    """Our env as an already-batched Brax Env with our own auto-reset (``BaseNavEnv.step``).

    Brax's AutoResetWrapper restores only ``obs`` and ``pipeline_state`` of the first state,
    which would leave our episode state (``info['nav']``) running past its end; so this env
    resets itself, into the spare rooms, as our trainer does. Spare rooms are redrawn every
    ``refresh_every`` steps (once per unroll, as in our training), behind one batch-level
    ``lax.cond``. ``info`` carries what Brax's PPO reads (truncation, episode_done,
    episode_metrics with ``length`` and ``success`` at the step an episode ended).
    """
    from brax.envs.base import Env, State

    from seanav_jax.envs.brax_env import flatten_observation

    s = nav.cfg.sensor
    obs_size = s.ray_history * s.n_rays + s.proprio_history * 12 + 2

    class BatchedNav(Env):
        def reset(self, rng):
            keys = rng.reshape((-1,) + rng.shape[-1:])
            states = jax.vmap(nav.reset)(keys)
            zeros = jnp.zeros(keys.shape[0])
            info = {"nav": states, "t": jnp.zeros((), jnp.int32), "key": jax.random.fold_in(keys[0], 7),
                    "truncation": zeros, "episode_done": zeros,
                    "episode_metrics": {"length": zeros, "success": zeros}}
            return State(pipeline_state=None, obs=flatten_observation(states.obs), reward=zeros, done=zeros,
                         metrics={}, info=info)

        def step(self, state, action):
            info = state.info
            key, k_spare = jax.random.split(info["key"])
            states = jax.lax.cond(info["t"] % refresh_every == 0,
                                  lambda st: nav.refresh_spares(st, k_spare), lambda st: st, info["nav"])
            states, tr = jax.vmap(nav.step)(states, action)
            done = (tr.terminated | tr.truncated).astype(jnp.float32)
            length = tr.metrics["episode_seconds"] / nav.cfg.dt
            info = {**info, "nav": states, "t": info["t"] + 1, "key": key,
                    "truncation": tr.truncated.astype(jnp.float32), "episode_done": done,
                    "episode_metrics": {"length": length, "success": tr.metrics["episode_success"]}}
            return state.replace(obs=flatten_observation(states.obs), reward=tr.reward, done=done, info=info)

        @property
        def observation_size(self):
            return obs_size

        @property
        def action_size(self):
            return nav.action_size

        @property
        def backend(self):
            return "mjx"

    return BatchedNav()


def brax_stand_in_env(obs_size: int, action_size: int):
    """A batched Brax Env that only resets (zero observations): what Brax's evaluator gets, since
    the bench runs no Brax evaluations and the real env's reset would compile for nothing."""
    from brax.envs.base import Env, State

    class StandIn(Env):
        def reset(self, rng):
            zeros = jnp.zeros(rng.shape[:-1])
            return State(pipeline_state=None, obs=jnp.zeros(rng.shape[:-1] + (obs_size,)), reward=zeros,
                         done=zeros, metrics={}, info={})

        def step(self, state, action):
            return state

        observation_size = property(lambda self: obs_size)
        action_size = property(lambda self: action_size)
        backend = property(lambda self: "none")

    return StandIn()


def brax_network_factory(ppo):
    """Brax's ``make_ppo_networks`` as the brax section gives it to Brax's PPO: plain MLPs with
    our hidden sizes (``ppo.network.hidden``) and ELU for the actor and the critic, a Normal
    policy with a state-independent log-std at our initial std. Brax calls it with the
    observation size and action size (and its observation preprocessor)."""
    from brax.training.agents.ppo import networks as brax_networks

    return functools.partial(
        brax_networks.make_ppo_networks, policy_hidden_layer_sizes=ppo.network.hidden,
        value_hidden_layer_sizes=ppo.network.hidden, activation=jax.nn.elu, distribution_type="normal",
        noise_std_type="log", init_noise_std=math.exp(ppo.network.init_log_std))


def brax_geometry(cfg: TrainConfig) -> dict:
    """Brax PPO arguments with our update's geometry: one Brax training step = one unroll of
    all envs (batch_size * num_minibatches = num_envs), the same minibatches and epochs."""
    ppo = cfg.ppo
    if ppo.num_envs % ppo.num_minibatches:
        raise ValueError(f"num_envs={ppo.num_envs} is not divisible by num_minibatches={ppo.num_minibatches}")
    return {"num_envs": ppo.num_envs, "unroll_length": ppo.unroll, "batch_size": ppo.num_envs // ppo.num_minibatches,
            "num_minibatches": ppo.num_minibatches, "num_updates_per_batch": ppo.epochs}


def brax_train_throughput(n_envs: int, updates: int, preset: str = "paper", episode_success: bool = False) -> dict:
    """Env steps/s of Brax's PPO on our env with our geometry, network sizes and PPO constants.

    Two Brax epochs of ``updates`` training steps each run; the first carries the compile, the
    second is timed (Brax's own ``training/sps``). episode_success: also log training episodes
    (a host callback every step, so off when timing) and report Brax's success over its last
    100 finished episodes.
    """
    from brax.training.agents.ppo import train as brax_ppo

    from seanav_jax.envs.brax_env import BraxNavEnv

    cfg = bench_config(preset, n_envs)
    ppo, geo = cfg.ppo, brax_geometry(cfg)
    env = BraxNavEnv(cfg.env)
    steps_per_update = n_envs * ppo.unroll
    factory = brax_network_factory(ppo)
    stand_in = brax_stand_in_env(env.observation_size, env.action_size)
    wrap = lambda e, **_: stand_in if e is stand_in else brax_batched_env(e.nav, ppo.unroll)
    epochs, episodes = [], []

    def progress(step, metrics):
        if "training/sps" in metrics:
            epochs.append({k: float(v) for k, v in metrics.items() if np.ndim(v) == 0})
        elif "success" in metrics:
            episodes.append(float(metrics["success"]))

    t0 = time.perf_counter()
    with brax_jax_compat():
        brax_ppo.train(
            env, num_timesteps=2 * updates * steps_per_update, episode_length=int(round(cfg.env.episode_s / cfg.env.dt)),
            wrap_env_fn=wrap, **geo, learning_rate=ppo.lr, entropy_cost=ppo.entropy_coef, discounting=ppo.gamma,
            gae_lambda=ppo.gae_lambda, clipping_epsilon=ppo.clip_eps, max_grad_norm=ppo.max_grad_norm,
            reward_scaling=ppo.reward_scale, vf_loss_coefficient=ppo.value_coef, normalize_observations=False,
            network_factory=factory, num_evals=3, run_evals=False, eval_env=stand_in, num_eval_envs=1, progress_fn=progress, seed=0,
            log_training_metrics=episode_success, training_metrics_steps=updates * steps_per_update)
    wall_s = time.perf_counter() - t0
    if len(epochs) != 2:
        raise RuntimeError(f"Brax reported {len(epochs)} training epochs; expected 2")
    timed_s = epochs[1]["training/walltime"] - epochs[0]["training/walltime"]
    out = {"envs": n_envs, **geo, "updates": updates, "network": list(ppo.network.hidden),
           "steps_per_s": round(epochs[1]["training/sps"]), "update_s": round(timed_s / updates, 5),
           "compile_s": round(epochs[0]["training/walltime"] - timed_s, 1), "wall_s": round(wall_s, 1),
           "network_note": BRAX_NETWORK_NOTE}
    if episode_success:
        out["episode_success"] = episodes[-1] if episodes else None
    return out


def ours_over_brax(train: dict, brax: dict) -> float:
    """Training throughput ratio, ours / Brax's, at the same env count."""
    return round(train["steps_per_s"] / brax["steps_per_s"], 3)


# --------------------------------------------------------------------------------------- eval


def eval_sweep(policy_path=None, trials: int = 100, seeds: int = 1, horizon_s: float = 20.0,
               difficulties=("easy", "medium", "hard")) -> dict:
    """Wall time (s) of the evaluation sweep as ``experiments.evaluate`` runs it: arena
    generation, the runner's compile and every difficulty's rollouts; and its SR/CR."""
    from seanav_jax.experiments.evaluate import difficulty_suites, evaluate_policy
    from seanav_jax.io.policy import SHIPPED_POLICY, load_policy

    policy_path = policy_path or SHIPPED_POLICY
    t0 = time.perf_counter()
    params, cfg, _ = load_policy(policy_path)
    suites = {d: difficulty_suites(d, trials, seeds, cfg.env.scene) for d in difficulties}
    t_arenas = time.perf_counter()
    results = evaluate_policy(params, cfg, suites, horizon_s=horizon_s)
    t_end = time.perf_counter()
    return {"trials": trials, "seeds": seeds, "horizon_s": horizon_s, "difficulties": list(difficulties),
            "policy": str(policy_path), "total_s": round(t_end - t0, 1), "arenas_s": round(t_arenas - t0, 1),
            "rollouts_s": round(t_end - t_arenas, 1),
            "results": {d: {k: r[k] for k in ("SR", "CR", "TR")} for d, r in results.items()},
            "load": cpu_load(), "backend": jax.default_backend()}


# ---------------------------------------------------------------------------------------- ttq


def meets_paper_row(results: dict, row: dict = PAPER_SEA_NAV) -> bool:
    """True if every difficulty's SR is at least and its CR at most the row's (percent)."""
    return all(d in results and results[d]["SR"] >= sr and results[d]["CR"] <= cr for d, (sr, cr) in row.items())


def run_start_time(run_dir) -> float:
    """time.time() at which a single-session run's training command started: the last
    metrics row's wall_time less the session's wall_s (wall.json)."""
    from seanav_jax.experiments.train import WALL_FILE
    from seanav_jax.io.metrics import read_metrics

    run_dir = Path(run_dir)
    wall = json.loads((run_dir / WALL_FILE).read_text())
    if len(wall["sessions"]) != 1:
        raise ValueError(f"{run_dir} was trained in {len(wall['sessions'])} sessions; time-to-quality needs one")
    return max(r["wall_time"] for r in read_metrics(run_dir)) - wall["sessions"][0]["wall_s"]


def coarse_then_fine(n: int, every: int) -> list[int]:
    """Indices of the coarse pass over n checkpoints: every ``every``-th, and the last."""
    idx = list(range(every - 1, n, every))
    return idx + [n - 1] if n and (not idx or idx[-1] != n - 1) else idx


def time_to_quality(run_dir, start_time: float | None = None, trials: int = 100, horizon_s: float = 20.0,
                    every: int = 1, row: dict = PAPER_SEA_NAV, on_point=None) -> dict:
    """The first checkpoint of a run, oldest first, whose evaluation meets ``row``.

    Every ``every``-th checkpoint (and the last) is evaluated until one meets the row; then
    the ones skipped just before it, in order, so the first one found is the first of all.
    A checkpoint's wall_s is its chunk's metrics.csv ``wall_time`` less ``start_time``
    (default: ``run_start_time``). Evaluation: easy/medium/hard x ``trials`` trials for each
    trained seed (seed i's policy), SR/CR in percent, means over seeds.
    time_to_quality_s is None when no checkpoint meets the row. on_point(result so far) is
    called after every evaluated checkpoint.
    """
    from seanav_jax.config import from_dict
    from seanav_jax.experiments.evaluate import difficulty_suites, make_trial_runner, summarize
    from seanav_jax.io.checkpoint import list_checkpoints, load_checkpoint
    from seanav_jax.io.metrics import read_metrics

    t0 = time.perf_counter()
    run_dir = Path(run_dir)
    cfg = from_dict(TrainConfig, json.loads((run_dir / "config.json").read_text()))
    start_time = run_start_time(run_dir) if start_time is None else start_time
    wall_of = {int(r["update"]): r["wall_time"] - start_time for r in read_metrics(run_dir)}
    like = jax.eval_shape(trainer_of(cfg).init_seeds, jax.random.split(jax.random.PRNGKey(0), cfg.seeds))
    suites = {d: difficulty_suites(d, trials, cfg.seeds, cfg.env.scene) for d in row}
    runner = make_trial_runner(cfg, horizon_s)  # one compile for every checkpoint and difficulty
    keys = jax.random.split(jax.random.PRNGKey(0), cfg.seeds)
    ckpts = list_checkpoints(run_dir)
    out = {"run_dir": str(run_dir), "seeds": cfg.seeds, "trials": trials, "horizon_s": horizon_s, "every": every,
           "paper_row": {d: {"SR_min": sr, "CR_max": cr} for d, (sr, cr) in row.items()},
           "checkpoints": len(ckpts), "evaluated": [], "time_to_quality_s": None, "env_steps_per_seed": None}

    def evaluate(i: int) -> dict:
        state = load_checkpoint(ckpts[i], like)
        update = int(np.asarray(state.update_step)[0])
        results = {d: summarize(jax.device_get(runner(state.params, scenes, trials_, keys)))
                   for d, (scenes, trials_, _) in suites.items()}
        point = {"update": update, "env_steps_per_seed": int(np.asarray(state.env_steps)[0]),
                 "wall_s": round(wall_of[update], 1), "met": meets_paper_row(results, row),
                 **{d: {"SR": r["SR"], "CR": r["CR"]} for d, r in results.items()}}
        out["evaluated"] = sorted(out["evaluated"] + [point], key=lambda p: p["update"])
        out["eval_s"] = round(time.perf_counter() - t0, 1)
        if on_point:
            on_point(out)
        return point

    coarse = coarse_then_fine(len(ckpts), every)
    for j, i in enumerate(coarse):
        point = evaluate(i)
        if point["met"]:
            skipped = range(coarse[j - 1] + 1 if j else 0, i)
            point = next((p for p in map(evaluate, skipped) if p["met"]), point)
            out.update(time_to_quality_s=point["wall_s"], env_steps_per_seed=point["env_steps_per_seed"])
            break
    out["eval_s"] = round(time.perf_counter() - t0, 1)
    return out


def train_for_quality(run_dir, preset: str, minutes: float, devices: int = 1) -> float:
    """Train ``preset`` into ``run_dir`` (replacing a run there) for at most ``minutes``,
    keeping every checkpoint, on ``devices`` devices (the preset's total batch split over
    them); returns the time.time() at which training started."""
    from seanav_jax.ppo.loop import run_training

    cfg = replace(PRESETS[preset], devices=devices)
    trainer = trainer_of(cfg)
    t0 = time.time()
    run_training(cfg, BaseNavEnv(cfg.env), run_dir, overwrite=True,
                 progress=False, log_every_chunk=False, keep_checkpoints=None, deadline=t0 + 60.0 * minutes,
                 trainer=trainer)
    return t0


# --------------------------------------------------------------------------------------- main


def positive_ints(text: str, flag: str) -> list[int]:
    """Comma-separated positive integers, or a one-line error (exit 2)."""
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        fail(f"{flag} {text!r} must be comma-separated positive integers")
    if not values or min(values) < 1:
        fail(f"{flag} {text!r} must be comma-separated positive integers")
    return values


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m seanav_jax.experiments.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--envs", default="64", help="comma-separated env counts (default 64)")
    p.add_argument("--only", default=",".join(DEFAULT_SECTIONS),
                   help=f"comma-separated sections: {', '.join(SECTIONS)} (default {','.join(DEFAULT_SECTIONS)})")
    p.add_argument("--preset", choices=sorted(PRESETS), default="paper",
                   help="config whose PPO geometry and networks the rollout/train/brax/ttq sections use")
    p.add_argument("--unrolls", type=int, default=5, help="unrolls timed per env count (env, rollout)")
    p.add_argument("--train-updates", type=int, default=3, help="PPO updates timed per env count (train, brax)")
    p.add_argument("--brax-envs", default=None, help="env counts of the brax section (default: the first of --envs)")
    p.add_argument("--brax-success", action="store_true",
                   help="also run Brax with episode logging and report its training success rate")
    p.add_argument("--eval-trials", type=int, default=100, help="trials per difficulty and seed (eval, ttq)")
    p.add_argument("--eval-seeds", type=int, default=1, help="evaluation seeds (eval)")
    p.add_argument("--eval-horizon", type=float, default=20.0, help="seconds per trial (eval, ttq)")
    p.add_argument("--policy", default=None, help="policy .npz of the eval section (default: the shipped policy)")
    p.add_argument("--ttq-minutes", type=float, default=5.0, help="training budget of the ttq section")
    p.add_argument("--ttq-run-dir", default="runs/bench_ttq", help="where the ttq section trains (replaced)")
    p.add_argument("--ttq-run", default=None, metavar="RUN_DIR",
                   help="evaluate this finished single-session run's checkpoints instead of training")
    p.add_argument("--ttq-every", type=int, default=1, help="evaluate every n-th checkpoint (ttq)")
    p.add_argument("--loco-policy", default=None, metavar="PATH",
                   help="walker of the legged section (default: the shipped one, else a freshly initialised one)")
    p.add_argument("--devices-list", default="1,2,4,8",
                   help="device counts of the scaling section (default 1,2,4,8; counts above the devices JAX sees are skipped)")
    p.add_argument("--ttq-devices", type=int, default=1,
                   help="devices the ttq section trains on (the preset's total envs split over them; 0: all)")
    p.add_argument("--json", default=None, metavar="OUT")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    envs = positive_ints(args.envs, "--envs")
    only = parse_list(args.only, SECTIONS, "--only")
    brax_envs = positive_ints(args.brax_envs, "--brax-envs") if args.brax_envs else envs[:1]
    if min(args.unrolls, args.train_updates, args.eval_trials, args.eval_seeds, args.ttq_every) < 1:
        fail("--unrolls, --train-updates, --eval-trials, --eval-seeds and --ttq-every must be >= 1")
    if not (args.eval_horizon > 0 and args.ttq_minutes > 0):
        fail("--eval-horizon and --ttq-minutes must be > 0")
    mb = PRESETS[args.preset].ppo.num_minibatches
    if "brax" in only and any(n % mb for n in brax_envs):
        fail(f"brax section: env counts {brax_envs} (--brax-envs, default the first of --envs) must be divisible "
             f"by the {args.preset} preset's {mb} minibatches; or leave brax out of --only")
    device_counts = positive_ints(args.devices_list, "--devices-list")
    if "scaling" in only:
        from seanav_jax.ppo.sharding import devices_problem

        for n, d in ((n, d) for n in envs for d in device_counts if d <= jax.device_count()):
            problem = devices_problem(replace(bench_config(args.preset, n * d), devices=d))
            if problem:
                fail(f"scaling section, {n} envs per device on {d} devices: {problem}")
    if "ttq" in only and not args.ttq_run:
        from seanav_jax.ppo.sharding import devices_problem

        problem = devices_problem(replace(PRESETS[args.preset], devices=args.ttq_devices))
        if problem:
            fail(f"--ttq-devices: {problem}")
    ttq_start = None
    if "ttq" in only and args.ttq_run:
        if not (Path(args.ttq_run) / "config.json").is_file():
            fail(f"--ttq-run {args.ttq_run}: no config.json there; is it a run directory?")
        try:
            ttq_start = run_start_time(args.ttq_run)
        except (OSError, ValueError, KeyError) as e:
            fail(f"--ttq-run {args.ttq_run}: cannot tell when training started from wall.json and metrics.csv ({e})")
    walker = None
    if "legged" in only:
        from seanav_jax.envs.legged_nav import WalkerError

        try:
            walker = legged_walker(args.loco_policy)
        except WalkerError as e:
            fail(str(e))
    t0 = time.time()
    rows = {"device": device_name(), "preset": args.preset, "sections": only, "load_at_start": cpu_load(),
            "env": [], "rollout": [], "train": [], "brax": [], "ratio": [], "legged": [], "scaling": [], "cost": [],
            "plain": []}
    say = lambda text: print(text, flush=True)

    def save():  # after every section, so that a run cut short keeps what it measured
        if args.json:
            rows["provenance"] = provenance(time.time() - t0)
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    rollout_of, train_of = {}, {}
    for n in envs:
        if "env" in only:
            r = env_throughput(n, args.unrolls, unroll=PRESETS[args.preset].ppo.unroll, cfg=PRESETS[args.preset].env)
            rows["env"].append(r)
            say(f"env      {n:>6} envs: {r['steps_per_s']:>12,} steps/s  (compile {r['compile_s']} s)")
            save()
        if "legged" in only:
            r = legged_throughput(n, args.unrolls, unroll=PRESETS[args.preset].ppo.unroll, cfg=PRESETS[args.preset].env,
                                  walker=walker)
            rows["legged"].append(r)
            say(f"legged   {n:>6} envs: {r['steps_per_s']:>12,} steps/s  (compile {r['compile_s']} s, "
                f"physics {r['physics_hz']} Hz, walker: {r['walker'] if isinstance(r['walker'], str) else r['walker']['path']})")
            save()
        if "rollout" in only:
            r = rollout_throughput(n, args.unrolls, args.preset)
            rollout_of[n] = r
            rows["rollout"].append(r)
            say(f"rollout  {n:>6} envs: {r['steps_per_s']:>12,} steps/s  (compile {r['compile_s']} s)")
            save()
        if "train" in only:
            t = train_throughput(n, args.train_updates, args.preset)
            raw = next((e for e in rows["env"] if e["envs"] == n), None)
            if raw:
                t["share_of_raw"] = round(t["steps_per_s"] / raw["steps_per_s"], 3)
            if n in rollout_of:
                t["update_share"] = update_share(rollout_of[n], t)
            train_of[n] = t
            rows["train"].append(t)
            say(f"train    {n:>6} envs: {t['steps_per_s']:>12,} steps/s  (compile {t['compile_s']} s"
                + (f", {100 * t['share_of_raw']:.0f}% of raw" if raw else "")
                + (f", {100 * t['update_share']:.0f}% of the update outside the rollout" if n in rollout_of else "") + ")")
            save()
        if "plain" in only:
            t = dict(train_throughput(n, args.train_updates, args.preset, PLAIN_LOSS), loss="plain PPO, Eq. 3/4 not computed")
            rows["plain"].append(t)
            ours = train_of.get(n)
            say(f"plain    {n:>6} envs: {t['steps_per_s']:>12,} steps/s  (compile {t['compile_s']} s"
                + (f"; the full loss is {ours['steps_per_s'] / t['steps_per_s']:.2f} x as fast" if ours else "") + ")")
            save()
        if "cost" in only:
            c = update_cost(n, args.preset)
            raw = next((e for e in rows["env"] if e["envs"] == n), None)
            if raw:
                c["share_of_raw_max"] = share_of_raw_bound(c, raw)
            rows["cost"].append(c)
            f = c["flops_per_step"]
            say(f"cost     {n:>6} envs: {f['learner'] / 1e6:.2f} MFLOP of learner per env step "
                f"(sgd {f['sgd'] / 1e6:.2f}, env {f['env'] / 1e6:.3f}); matmul {c['matmul_flops_per_s'] / 1e12:.2f} TFLOP/s"
                + (f"; train could reach at most {100 * c['share_of_raw_max']:.0f}% of raw" if raw else ""))
            say(f"cost     {n:>6} envs: {cost_summary(c)}")
            save()
    if "scaling" in only:
        skipped = [d for d in device_counts if d > jax.device_count()]
        if skipped:
            rows["scaling_skipped"] = {"devices": skipped, "why": f"JAX sees {jax.device_count()} devices"}
        for n in envs:
            for d in (d for d in device_counts if d <= jax.device_count()):
                rows["scaling"].append(scaling_throughput(n, d, args.train_updates, args.preset))
                rows["scaling"] = with_speedups(rows["scaling"])
                r = rows["scaling"][-1]
                say(f"scaling  {n:>6} envs x {d} devices: {r['steps_per_s']:>12,} steps/s  (compile {r['compile_s']} s"
                    + (f", speed-up {r['speedup']:.2f}, efficiency {r['efficiency']:.2f}" if r["speedup"] else "")
                    + (", simulated CPU devices" if r["simulated_devices"] else "") + ")")
                save()
        if skipped:
            say(f"scaling  skipped {skipped} devices: JAX sees {jax.device_count()}")
    if "brax" in only:
        for n in brax_envs:
            b = brax_train_throughput(n, args.train_updates, args.preset)
            if args.brax_success:
                b["episode_success"] = brax_train_throughput(n, args.train_updates, args.preset, True)["episode_success"]
            rows["brax"].append(b)
            say(f"brax     {n:>6} envs: {b['steps_per_s']:>12,} steps/s  (compile {b['compile_s']} s)")
            if n not in train_of:
                train_of[n] = train_throughput(n, args.train_updates, args.preset)
                rows["train"].append(train_of[n])
            ratio = {"envs": n, "ours_steps_per_s": train_of[n]["steps_per_s"], "brax_steps_per_s": b["steps_per_s"],
                     "ours_over_brax": ours_over_brax(train_of[n], b)}
            plain = next((p for p in rows["plain"] if p["envs"] == n), None)
            if plain:  # the same loss work per sample as Brax's
                ratio["ours_plain_steps_per_s"] = plain["steps_per_s"]
                ratio["ours_plain_over_brax"] = ours_over_brax(plain, b)
            if "episode_success" in b:  # training success after the same env steps (2 x --train-updates updates)
                ratio.update(ours_episode_success=train_of[n]["episode_success"], brax_episode_success=b["episode_success"])
            rows["ratio"].append(ratio)
            say(f"ratio    {n:>6} envs: ours / brax = {ratio['ours_over_brax']:.2f}"
                + (f", ours with the plain loss / brax = {ratio['ours_plain_over_brax']:.2f}" if plain else "")
                + f"  ({BRAX_NETWORK_NOTE})")
            save()
    if "eval" in only:
        e = eval_sweep(args.policy, args.eval_trials, args.eval_seeds, args.eval_horizon)
        rows["eval_sweep"] = e
        say(f"eval     {e['trials']} trials x {e['seeds']} seed x {len(e['difficulties'])} difficulties: "
            f"{e['total_s']} s (arenas {e['arenas_s']} s, compile + rollouts {e['rollouts_s']} s; "
            f"load {e['load']['loadavg_1m']} on {e['load']['cpu_count']} cores)")
        save()
    if "ttq" in only:
        if args.ttq_run:
            run_dir, start, budget = args.ttq_run, ttq_start, None
        else:
            run_dir, budget = args.ttq_run_dir, args.ttq_minutes
            start = train_for_quality(run_dir, args.preset, budget, args.ttq_devices)

        def partial(q):
            rows["time_to_quality"] = {**q, "train_minutes_max": budget}
            save()
        q = time_to_quality(run_dir, start, args.eval_trials, args.eval_horizon, args.ttq_every, on_point=partial)
        q["train_minutes_max"] = budget
        rows["time_to_quality"] = q
        last = q["evaluated"][-1] if q["evaluated"] else None
        say(f"ttq      {'not reached' if q['time_to_quality_s'] is None else str(q['time_to_quality_s']) + ' s'}"
            f" ({len(q['evaluated'])} of {q['checkpoints']} checkpoints evaluated"
            + (f"; last: update {last['update']}, hard SR {last['hard']['SR']} CR {last['hard']['CR']}" if last else "")
            + ")")
    save()
    return 0


if __name__ == "__main__":
    sys.exit(main())
