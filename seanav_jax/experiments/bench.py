"""Throughput of the environment and of training.

    python -m seanav_jax.experiments.bench [--envs 64,1280,16384] [--unrolls 10] [--train-updates 5] [--json OUT]

Raw environment throughput is control steps per second of all envs stepping with random
commands (physics, rays, rewards, auto-reset; rooms refreshed once per 48-step unroll as
in training). Training throughput is environment steps per second of whole PPO updates
(rollout with the policy + GAE + SGD), at the PPO preset's geometry with ``--envs``.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp

from seanav_jax.config import PRESETS, replace
from seanav_jax.envs.base import BaseNavEnv
from seanav_jax.experiments.cli import ArgumentParser, fail
from seanav_jax.io.provenance import device_name, provenance


def env_throughput(n_envs: int, unrolls: int, unroll: int = 48, cfg=None) -> dict:
    """Control steps/s of ``n_envs`` envs over ``unrolls`` unrolls, and the compile time (s)."""
    env = BaseNavEnv(cfg or PRESETS["paper"].env)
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

    t0 = time.time()
    out = run(states, jax.random.PRNGKey(1))
    jax.block_until_ready(out)
    compile_s = time.time() - t0
    t0 = time.time()
    out = run(out[0], jax.random.PRNGKey(2))
    jax.block_until_ready(out)
    dt = time.time() - t0
    return {"envs": n_envs, "steps_per_s": round(n_envs * unroll * unrolls / dt), "compile_s": round(compile_s, 1)}


def train_throughput(n_envs: int, updates: int, preset: str = "paper") -> dict:
    """Env steps/s of whole PPO updates (one seed) and the first chunk's compile time (s)."""
    from seanav_jax.ppo.train import make_train

    cfg = PRESETS[preset]
    cfg = replace(cfg, seeds=1, **{"ppo.num_envs": n_envs})
    env = BaseNavEnv(cfg.env)
    trainer = make_train(cfg, env)
    states = trainer.init_seeds(jax.random.split(jax.random.PRNGKey(0), 1))
    t0 = time.time()
    states, _ = trainer.train_chunk(states, updates)
    jax.block_until_ready(states)
    compile_s = time.time() - t0
    t0 = time.time()
    states, _ = trainer.train_chunk(states, updates)
    jax.block_until_ready(states)
    dt = time.time() - t0
    steps = updates * trainer.steps_per_update
    return {"envs": n_envs, "steps_per_s": round(steps / dt), "compile_s": round(compile_s, 1),
            "update_s": round(dt / updates, 4)}


def main(argv=None) -> int:
    p = ArgumentParser(prog="python -m seanav_jax.experiments.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--envs", default="64", help="comma-separated env counts (default 64)")
    p.add_argument("--unrolls", type=int, default=5, help="48-step unrolls timed per env count")
    p.add_argument("--train-updates", type=int, default=0, help="PPO updates timed per env count (0: skip)")
    p.add_argument("--json", default=None, metavar="OUT")
    args = p.parse_args(argv)
    try:
        envs = [int(x) for x in args.envs.split(",") if x.strip()]
    except ValueError:
        fail(f"--envs {args.envs!r} must be comma-separated integers")
    if not envs or min(envs) < 1 or args.unrolls < 1 or args.train_updates < 0:
        fail("--envs must be positive integers, --unrolls >= 1, --train-updates >= 0")
    t0 = time.time()
    rows = {"device": device_name(), "env": [], "train": []}
    for n in envs:
        r = env_throughput(n, args.unrolls)
        rows["env"].append(r)
        print(f"env    {n:>6} envs: {r['steps_per_s']:>12,} steps/s  (compile {r['compile_s']} s)", flush=True)
        if args.train_updates:
            t = train_throughput(n, args.train_updates)
            t["share_of_raw"] = round(t["steps_per_s"] / r["steps_per_s"], 3)
            rows["train"].append(t)
            print(f"train  {n:>6} envs: {t['steps_per_s']:>12,} steps/s  (compile {t['compile_s']} s, "
                  f"{100 * t['share_of_raw']:.0f}% of raw)", flush=True)
    rows["provenance"] = provenance(time.time() - t0)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
