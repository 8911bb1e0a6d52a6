"""A privileged path follower on the evaluation arenas: how far a map takes the same robot.

    python -m seanav_jax.experiments.oracle --difficulty easy,medium,hard --seeds 3 --json OUT

A policy sees its rays and the goal vector. This controller sees the whole arena and its
own pose: each trial plans once, a clearance-weighted shortest-path field to the goal on a
grid (``path_guide.distance_to_goal`` over the free cells for a disc of ``--radius`` m), and
at every control step it commands a body-frame velocity of up to ``--speed`` m/s towards the
cell of least distance around it (``path_guide.path_direction``, the r_guide reward's
direction), turning to face the same way (``envs/path_follower.py``). The trials are ``evaluate``'s: the same arenas, starts, goals,
command noise, friction and mass draws, 20 s horizon, success and collision rules. So its
SR says how many trials a robot that knows the map completes under these dynamics, and what
remains of the gap between a policy and the paper's row is the policy's, not the arenas'.
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from seanav_jax.config import TrainConfig, replace
from seanav_jax.envs import flood, path_follower, path_guide
from seanav_jax.envs.scenes import ARENA_GAP
from seanav_jax.envs.types import Scene, Trial
from seanav_jax.experiments.cli import (ArgumentParser, add_policy_seed_flag, fail, load_policy_seeds_or_fail,
                                         parse_list)
from seanav_jax.io.provenance import provenance


@dataclass(frozen=True)
class OracleConfig:
    """The path follower's settings.

    cells: grid cells per side over the arena (10 m arenas: 200 cells of 5 cm, the resolution of
      the arenas' own reachability check, ``occupancy.sample_reachable_trials``; coarser grids
      close some of the passages that check found open).
    radius: m, the disc whose centre may use a cell (0.3 m, the arenas' reachability disc).
    clearance: m, cells closer than this to an obstacle cost up to 3 times as much
      (``path_guide.clearance_weight``), so the path keeps off the corners that the
      robot's 0.455 m front would clip.
    speed: m/s, the commanded speed along the path (the command box clips it per axis).
    yaw_gain: 1/s, yaw-rate command per rad of heading error (clipped to the command box).
    """

    cells: int = 200
    radius: float = 0.3
    clearance: float = 0.6
    speed: float = 1.0
    yaw_gain: float = path_follower.YAW_GAIN

    def __post_init__(self):
        if self.cells < 8:
            raise ValueError(f"cells={self.cells}; valid: >= 8")
        if self.radius < 0.0 or self.clearance < 0.0:
            raise ValueError(f"radius={self.radius}, clearance={self.clearance} m; valid: >= 0")
        if self.speed <= 0.0 or self.yaw_gain <= 0.0:
            raise ValueError(f"speed={self.speed} m/s, yaw_gain={self.yaw_gain} 1/s; valid: > 0")


def goal_field(scene: Scene, goal: jax.Array, ocfg: OracleConfig) -> jax.Array:
    """(cells, cells) float16 clearance-weighted path cost (m) to ``goal`` (2,) m from each cell
    of a grid over [-half_size, half_size]^2 around the scene's origin (unbatched; vmappable).
    inf where the disc does not fit or no path leads to the goal."""
    n = ocfg.cells
    h = scene.half_size[0]
    obstacles = scene.obstacles._replace(center=scene.obstacles.center - scene.origin)
    sdf = flood.grid_sdf(flood.cell_centers(n, h).reshape(-1, 2), obstacles).reshape(n, n)
    weight = path_guide.clearance_weight(sdf, ocfg.clearance)
    goal_rc = path_guide.cell_index(goal - scene.origin, h, n)
    dist = path_guide.distance_to_goal(sdf >= ocfg.radius, goal_rc, 2.0 * h / n, max_iters=4 * n, weight=weight)
    return dist.astype(jnp.float16)


def follow_command(state, ocfg: OracleConfig, cmd_low, cmd_high) -> jax.Array:
    """(3,) body-frame command of one env state whose ``path`` holds the trial's ``goal_field``:
    ``path_follower.follow_command`` at the oracle's speed and yaw gain."""
    return path_follower.follow_command(state, ocfg.speed, cmd_low, cmd_high, ocfg.yaw_gain)


def oracle_env_config(cfg: TrainConfig, ocfg: OracleConfig) -> TrainConfig:
    """``cfg`` with the state field that carries each trial's ``goal_field`` (``EnvState.path``,
    switched on by ``reward.guide_path``; the reward is not scored by the evaluator)."""
    return replace(cfg, **{"env.reward.guide_path": True, "env.scene.reach_cells": ocfg.cells})


def make_oracle_runner(cfg: TrainConfig, ocfg: OracleConfig, horizon_s: float = 20.0):
    """``run(scenes, trials, seed=0) -> (TrialOutcome (S, N), planned (S, N) bool)``: the path
    follower on trials with leaves (S, N, ...), each trial's ``goal_field`` planned first; the
    plan and the rollout compile once for all calls of one shape; planned: the plan found a
    path from the start's cell."""
    from seanav_jax.experiments.evaluate import seed_rollout

    cfg = oracle_env_config(cfg, ocfg)
    servo = cfg.env.servo
    act = lambda _params, state, _t: follow_command(state, ocfg, servo.cmd_low, servo.cmd_high)
    one_seed = seed_rollout(cfg, horizon_s, act=act)
    rollout = jax.jit(jax.vmap(lambda sc, tr, k: one_seed(None, sc, tr, k)[0]))
    fields = jax.jit(jax.vmap(jax.vmap(lambda sc, g: goal_field(sc, g, ocfg))))  # (S, N, cells, cells)

    def run(scenes: Scene, trials: Trial, seed: int = 0):
        trials = Trial(trials.start, trials.goal, fields(scenes, trials.goal))
        keys = jax.random.split(jax.random.PRNGKey(seed), trials.goal.shape[0])
        return jax.device_get(rollout(scenes, trials, keys)), np.isfinite(_start_cost(trials, scenes, ocfg))

    return run


def joint_counts(policy_success: np.ndarray, oracle_success: np.ndarray) -> dict:
    """Trial counts of the policy's and the oracle's outcomes on the same trials (any shape):
    how many of the policy's failures the oracle completes, and the reverse."""
    p, o = np.asarray(policy_success, bool), np.asarray(oracle_success, bool)
    return {"policy_failed": int((~p).sum()), "policy_failed_oracle_succeeded": int((~p & o).sum()),
            "both_failed": int((~p & ~o).sum()), "oracle_failed_policy_succeeded": int((p & ~o).sum())}


def evaluate_oracle(cfg: TrainConfig, ocfg: OracleConfig, suites: dict, seed: int = 0, horizon_s: float = 20.0,
                    policy=None) -> dict:
    """Every suite name -> (scenes, trials, stats) under the path follower, summarised as
    ``evaluate.summarize`` does (SR/CR/TR over seeds, m/s), with ``planned`` (% of trials
    with a path). ``policy``: params (P, ...) evaluated on the same trials with ``evaluate``'s
    runner, adding its summary and ``joint_counts``. ``failed_trials`` lists the follower's
    failures as {"seed", "trial"} and ``suite_sha`` fingerprints the suite, as ``failures``
    writes them, for ``failure_overlap --oracle``."""
    from seanav_jax.experiments.evaluate import make_trial_runner, summarize
    from seanav_jax.experiments.failures import flat_seeds, suite_fingerprint

    oracle_run = make_oracle_runner(cfg, ocfg, horizon_s)
    policy_run = None if policy is None else make_trial_runner(cfg, horizon_s)
    results = {}
    for name, (scenes, trials, stats) in suites.items():
        outcome, planned = oracle_run(scenes, trials, seed)
        n = trials.goal.shape[1]
        failed = np.flatnonzero(~np.asarray(outcome.success, bool).reshape(-1))
        results[name] = {**summarize(outcome), "planned": round(100.0 * float(planned.mean()), 2),
                         "scene_stats": stats,
                         "suite_sha": suite_fingerprint(*flat_seeds(jax.device_get((scenes, trials)))),
                         "failed_trials": [{"seed": int(i // n), "trial": int(i % n)} for i in failed]}
        if policy is not None:
            s = trials.goal.shape[0]
            p = jax.tree.map(lambda x: x[jnp.arange(s) % jax.tree.leaves(policy)[0].shape[0]], policy)
            mine = jax.device_get(policy_run(p, scenes, trials, jax.random.split(jax.random.PRNGKey(seed), s)))
            results[name]["policy"] = summarize(mine)
            results[name]["joint"] = joint_counts(mine.success, outcome.success)
    return results


def _start_cost(trials: Trial, scenes: Scene, ocfg: OracleConfig) -> np.ndarray:
    """(S, N) path cost (m) from each trial's start cell; inf where the plan found no path."""
    n = ocfg.cells
    rc = jax.vmap(jax.vmap(lambda s, sc: path_guide.cell_index(s[:2] - sc.origin, sc.half_size[0], n)))(
        trials.start, scenes)
    rc = np.asarray(rc)
    path = np.asarray(trials.path, np.float32)
    s_idx, n_idx = np.meshgrid(np.arange(path.shape[0]), np.arange(path.shape[1]), indexing="ij")
    return path[s_idx, n_idx, rc[..., 0], rc[..., 1]]


def build_parser() -> ArgumentParser:
    from seanav_jax.experiments.evaluate import COLLISION_SHAPES, RANDOMIZATION

    p = ArgumentParser(prog="python -m seanav_jax.experiments.oracle", description=__doc__.split("\n\n")[0])
    p.add_argument("--difficulty", default="easy,medium,hard", help="comma-separated: easy, medium, hard (default: all)")
    p.add_argument("--trials", type=int, default=100, help="trials per seed (default 100)")
    p.add_argument("--seeds", type=int, default=3, help="evaluation seeds (default 3), evaluate's arenas")
    p.add_argument("--json", default=None, metavar="OUT", help="write the results JSON here")
    p.add_argument("--horizon", type=float, default=20.0, help="seconds per trial (default 20)")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of the rollouts' noise")
    d = OracleConfig()
    p.add_argument("--speed", type=float, default=d.speed, help=f"m/s along the path (default {d.speed:g})")
    p.add_argument("--clearance", type=float, default=d.clearance,
                   help=f"m within which cells cost more, up to 3x at a surface (default {d.clearance:g}; 0: shortest path)")
    p.add_argument("--radius", type=float, default=d.radius, help=f"m, the planning disc (default {d.radius:g})")
    p.add_argument("--cells", type=int, default=d.cells, help=f"planning grid cells per side (default {d.cells})")
    p.add_argument("--arena-gap", type=float, default=ARENA_GAP, metavar="M",
                   help=f"m kept between the arenas' boxes and pillars (default {ARENA_GAP:g}), as evaluate's")
    p.add_argument("--traps", type=int, default=None, metavar="N", help="U/L wall traps per arena, as evaluate's")
    p.add_argument("--policy", default=None, metavar="PATH|NAME",
                   help="also evaluate this policy on the same trials (its env settings, shape and noise) and "
                        "count the trials it fails that the oracle completes; default: none")
    add_policy_seed_flag(p, "compare")
    p.add_argument("--collision-shape", choices=COLLISION_SHAPES, default="policy",
                   help="the shape whose contacts CR counts: the policy's own (the package default without "
                        "--policy), the package's default expanded shape, or the footprint")
    p.add_argument("--randomization", choices=RANDOMIZATION, default="on",
                   help="Table 5's command noise and friction/mass draws: on (default) or off")
    return p


def main(argv=None) -> int:
    from seanav_jax.experiments.evaluate import (DIFFICULTY_NAMES, arena_gap_error, format_table, suites_or_fail,
                                                 traps_error, with_collision_shape, with_randomization)

    args = build_parser().parse_args(argv)
    if args.trials < 1 or args.seeds < 1 or args.horizon <= 0:
        fail("--trials and --seeds must be >= 1 and --horizon > 0")
    if error := arena_gap_error(args.arena_gap) or traps_error(args.traps):
        fail(error)
    try:
        ocfg = OracleConfig(cells=args.cells, radius=args.radius, clearance=args.clearance, speed=args.speed)
    except ValueError as e:
        fail(f"oracle settings: {e}")
    names = parse_list(args.difficulty, DIFFICULTY_NAMES, "--difficulty")
    out = Path(args.json) if args.json else None
    if out is not None and out.is_dir():
        fail(f"--json {out} is a directory; give a file path")
    if args.policy_seed is not None and args.policy is None:
        fail(f"--policy-seed {args.policy_seed} needs --policy PATH|NAME")
    params, cfg = None, TrainConfig()
    if args.policy is not None:
        params, cfg, _ = load_policy_seeds_or_fail(args.policy, args.policy_seed)
        if cfg.env.tier != "base":
            fail(f"--policy {args.policy} was trained on the {cfg.env.tier} tier; the oracle drives the base tier")
    cfg = with_randomization(with_collision_shape(cfg, args.collision_shape), args.randomization)
    t0 = time.time()
    suites = suites_or_fail(names, args.trials, args.seeds, cfg.env.scene, args.arena_gap, args.traps)
    results = evaluate_oracle(cfg, ocfg, suites, seed=args.seed, horizon_s=args.horizon, policy=params)
    results["provenance"] = provenance(time.time() - t0, controller="oracle path follower", seed=args.seed,
                                       policy=args.policy, policy_seed=args.policy_seed,
                                       oracle={k: getattr(ocfg, k) for k in OracleConfig.__dataclass_fields__},
                                       arena_gap=args.arena_gap, traps=args.traps,
                                       collision_shape=args.collision_shape, randomization=args.randomization)
    print(format_table(results))
    for name in names:
        r = results[name]
        line = f"{name}: the plan found a path from {r['planned']:.2f} % of the starts"
        if "joint" in r:
            j = r["joint"]
            line += (f"; the policy: SR {r['policy']['SR']:.2f} CR {r['policy']['CR']:.2f}, and the oracle completes "
                     f"{j['policy_failed_oracle_succeeded']} of its {j['policy_failed']} failed trials")
        print(line)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(results, indent=1) + "\n")
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
