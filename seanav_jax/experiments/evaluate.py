"""Evaluate a policy the way the paper does (§4.1, Table 1).

    python -m seanav_jax.experiments.evaluate --difficulty easy,medium,hard --trials 100 --seeds 3

A trial succeeds when the robot comes within d_sigma = 0.5 m of the goal before 20 s and
times out otherwise (SR + TR = 100); CR counts trials with any contact of the expanded
collision shape before the trial ended, whatever its outcome. Seed i uses the policy's
seed i % S and its own set of trials; figures are mean +- std over seeds. The trials of
all seeds run in one jitted, vmapped rollout of a fixed horizon with masks.
"""
from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from seanav_jax.config import TrainConfig
from seanav_jax.envs.base import BaseNavEnv
from seanav_jax.envs.types import Scene, Trial
from seanav_jax.experiments.cli import ArgumentParser, fail, parse_list
from seanav_jax.io.policy import SHIPPED_POLICY, PolicyFileError, load_policy
from seanav_jax.io.provenance import provenance
from seanav_jax.ppo.networks import policy_mean

DIFFICULTY_NAMES = ("easy", "medium", "hard")


class TrialOutcome(NamedTuple):
    """Per trial: success (bool), collided (bool), time_to_goal (s, horizon if none),
    path_length (m travelled until the trial ended)."""

    success: jax.Array
    collided: jax.Array
    time_to_goal: jax.Array
    path_length: jax.Array


def make_trial_runner(cfg: TrainConfig, horizon_s: float = 20.0):
    """A jitted ``run(params_S, scenes_SN, trials_SN, key) -> TrialOutcome (S, N)``.

    params_S: policy params with a leading seed axis; scenes/trials: leaves (S, N, ...).
    The policy acts with its mean command.
    """
    env = BaseNavEnv(cfg.env)
    n_steps = int(round(horizon_s / cfg.env.dt))
    d_sigma = cfg.env.d_sigma

    def one_seed(params, scenes, trials, key):
        n = trials.goal.shape[0]
        states = jax.vmap(env.reset_to)(jax.random.split(key, n), scenes, trials)
        zeros = jnp.zeros(n, bool)
        carry0 = (states, zeros, zeros, jnp.full(n, horizon_s), jnp.zeros(n))

        def body(carry, t):
            s, success, collided, t_goal, path = carry
            active = ~success
            action = policy_mean(params, s.obs)
            s2, tr = jax.vmap(env.physics_step)(s, action)
            step_len = jnp.linalg.norm(s2.data.qpos[:, :2] - s.data.qpos[:, :2], axis=-1)
            collided = collided | (active & (tr.metrics["collision_expanded"] > 0))
            path = path + jnp.where(active, step_len, 0.0)
            newly = active & (tr.metrics["goal_dist"] < d_sigma)
            t_goal = jnp.where(newly, (t + 1) * cfg.env.dt, t_goal)
            return (s2, success | newly, collided, t_goal, path), None

        (_, success, collided, t_goal, path), _ = jax.lax.scan(body, carry0, jnp.arange(n_steps))
        return TrialOutcome(success, collided, t_goal, path)

    return jax.jit(jax.vmap(one_seed))


def summarize(outcome: TrialOutcome) -> dict:
    """SR/CR/TR in percent (mean and std over seeds) and avg_speed (m/s) over successful trials."""
    success = np.asarray(outcome.success, np.float64)
    collided = np.asarray(outcome.collided, np.float64)
    sr, cr = 100 * success.mean(1), 100 * collided.mean(1)
    tr = 100 - sr
    ok = success > 0
    speed = np.asarray(outcome.path_length) / np.maximum(np.asarray(outcome.time_to_goal), 1e-6)
    avg_speed = float(speed[ok].mean()) if ok.any() else 0.0
    r = lambda x: round(float(x), 2)
    return {"SR": r(sr.mean()), "SR_std": r(sr.std()), "CR": r(cr.mean()), "CR_std": r(cr.std()),
            "TR": r(tr.mean()), "TR_std": r(tr.std()), "avg_speed": round(avg_speed, 3),
            "trials": int(success.shape[1]), "seeds": int(success.shape[0])}


def _stack_seeds(items: list[tuple[Scene, Trial]]):
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *items)


def difficulty_suites(difficulty: str, trials: int, seeds: int, scene_cfg) -> tuple[Scene, Trial, dict]:
    """Arenas and trials for every evaluation seed: leaves (S, N, ...), plus scene stats."""
    from seanav_jax.envs.scenes import eval_suite, scene_stats

    per_seed = [eval_suite(difficulty, trials, seed=1000 + s, scene_cfg=scene_cfg) for s in range(seeds)]
    stats = scene_stats(per_seed[0][0])
    scenes, trials_ = _stack_seeds(per_seed)
    return scenes, trials_, stats


def file_suites(path: str, trials: int, seeds: int, scene_cfg) -> tuple[str, Scene, Trial, dict]:
    """A scene file's arena repeated for each trial: its own trials (cycled to ``trials``) or
    reachable pairs sampled per seed."""
    from seanav_jax.envs.scene_file import load_scene, sample_trials
    from seanav_jax.envs.scenes import scene_stats

    scene, file_trials, name = load_scene(path, scene_cfg)
    per_seed = []
    for s in range(seeds):
        tr = file_trials if file_trials is not None else sample_trials(scene, trials, seed=1000 + s)
        idx = np.arange(trials) % tr.goal.shape[0]
        tr = Trial(jnp.asarray(tr.start)[idx], jnp.asarray(tr.goal)[idx])
        sc = jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x), (trials,) + jnp.shape(x)), scene)
        per_seed.append((sc, tr))
    scenes, trials_ = _stack_seeds(per_seed)
    return name, scenes, trials_, scene_stats(scene)


def evaluate_policy(params, cfg: TrainConfig, suites: dict, seed: int = 0, horizon_s: float = 20.0) -> dict:
    """Run every suite name -> (scenes, trials, stats) and summarise; params leaves (P, ...)."""
    runner = make_trial_runner(cfg, horizon_s)
    results = {}
    for name, (scenes, trials, stats) in suites.items():
        s = trials.goal.shape[0]
        n_policy = jax.tree.leaves(params)[0].shape[0]
        p = jax.tree.map(lambda x: x[jnp.arange(s) % n_policy], params)
        keys = jax.random.split(jax.random.PRNGKey(seed), s)
        outcome = jax.device_get(runner(p, scenes, trials, keys))
        results[name] = {**summarize(outcome), "scene_stats": stats}
    return results


def format_table(results: dict) -> str:
    """A Table-1-like text table: one row per difficulty or scene."""
    lines = [f"{'scene':<14}{'SR (%)':>16}{'CR (%)':>16}{'TR (%)':>16}{'speed':>8}{'trials':>8}"]
    for name, r in results.items():
        if name == "provenance":
            continue
        cell = lambda k: f"{r[k]:6.2f} (±{r[k + '_std']:.2f})"
        lines.append(f"{name:<14}{cell('SR'):>16}{cell('CR'):>16}{cell('TR'):>16}{r['avg_speed']:8.2f}"
                     f"{r['trials']:>5}x{r['seeds']}")
    return "\n".join(lines)


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m seanav_jax.experiments.evaluate", description=__doc__.split("\n\n")[0])
    p.add_argument("--difficulty", default=None,
                   help="comma-separated: easy, medium, hard (default: all three unless --scene is given)")
    p.add_argument("--scene", action="append", default=[], metavar="FILE.json", help="a scene file; repeatable")
    p.add_argument("--trials", type=int, default=100, help="trials per seed (default 100)")
    p.add_argument("--seeds", type=int, default=3, help="evaluation seeds (default 3)")
    p.add_argument("--policy", default=str(SHIPPED_POLICY), help="policy .npz (default: the shipped policy)")
    p.add_argument("--json", default=None, metavar="OUT", help="write the results JSON here")
    p.add_argument("--horizon", type=float, default=20.0, help="seconds per trial (default 20)")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of the rollouts' noise")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.trials < 1 or args.seeds < 1 or args.horizon <= 0:
        fail("--trials and --seeds must be >= 1 and --horizon > 0")
    names = parse_list(args.difficulty, DIFFICULTY_NAMES, "--difficulty") if args.difficulty else (
        [] if args.scene else list(DIFFICULTY_NAMES))
    out = Path(args.json) if args.json else None
    if out is not None and out.is_dir():
        fail(f"--json {out} is a directory; give a file path")
    try:
        params, cfg, _ = load_policy(args.policy)
    except PolicyFileError as e:
        fail(str(e))
    t0 = time.time()
    suites = {}
    for d in names:
        suites[d] = difficulty_suites(d, args.trials, args.seeds, cfg.env.scene)
    for path in args.scene:
        from seanav_jax.envs.scene_file import SceneFormatError
        try:
            name, scenes, trials, stats = file_suites(path, args.trials, args.seeds, cfg.env.scene)
        except SceneFormatError as e:
            fail(str(e))
        suites[name] = (scenes, trials, stats)
    results = evaluate_policy(params, cfg, suites, seed=args.seed, horizon_s=args.horizon)
    results["provenance"] = provenance(time.time() - t0, policy=str(args.policy), seed=args.seed)
    print(format_table(results))
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(results, indent=1) + "\n")
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
