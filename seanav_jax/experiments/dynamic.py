"""Dynamic obstacles (the simulated counterpart of Table 2's 'Dynamic Obstacle' column):
SR, CR, TR and average speed of SEA-Nav and ABS in evaluation arenas whose obstacles move.

    python -m seanav_jax.experiments.dynamic [--policy NAME=PATH ...] [--difficulty medium]
        [--speeds 0.5] [--moving-fraction 0.5] [--trials 100] [--seeds 3] [--out results/dynamic]

The arenas and trials are the evaluator's (``evaluate.difficulty_suites``: seed s draws
from 1000 + s); then ``envs.dynamic.moving_obstacles`` sets a share of each arena's pillars
and boxes moving (traps and walls stay still). The same obstacles move the same way at
every speed, and every policy sees the same arenas. Each suite's trials of all seeds run
in one jitted, vmapped rollout (``compare.seed_trajectories``: the evaluator's
``trial_step``, policy seeds and keys, so the numbers are ``evaluate.evaluate_policy``'s;
its compile is the corridor's, so both commands share it in one process) and are summarized by
``evaluate.summarize``. ``dynamic.json`` holds one evaluator-shaped entry per (policy,
difficulty, speed), keyed 'POLICY/DIFFICULTY/SPEED', and the provenance. Each entry adds
``overrun`` (% of trials, mean and std over seeds, in which a moving obstacle pushed more
than ``env.blowup_depth`` into the trunk's footprint: the trunk cannot push obstacles, so
one that pins it against a wall overlaps it) and ``deepest_overlap`` (m, the worst trial).
"""
from __future__ import annotations

import functools
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from seanav_jax.config import EnvConfig
from seanav_jax.envs.base import BaseNavEnv, body_circles
from seanav_jax.envs.types import Scene
from seanav_jax.experiments.cli import ArgumentParser, fail, parse_list
from seanav_jax.experiments.compare import cut_all, footprint_sdf, seed_trajectories, trajectory_outcome
from seanav_jax.experiments.evaluate import DIFFICULTY_NAMES, summarize
from seanav_jax.experiments.compare import load_policy_set, policy_sources

DEFAULT_POLICIES = ("SEA-Nav", "ABS")


def parse_speeds(text: str) -> list[float]:
    """'0.25,0.5' -> [0.25, 0.5] (m/s, each >= 0, no repeats); else a one-line error."""
    out = []
    for item in (t.strip() for t in text.split(",")):
        try:
            v = float(item)
        except ValueError:
            v = float("nan")
        if not v >= 0 or v == float("inf"):
            fail(f"--speeds {text!r}: {item!r} is not a speed; give comma-separated m/s values >= 0, e.g. 0.25,0.5")
        if v in out:
            fail(f"--speeds {text!r}: {v:g} is given twice")
        out.append(v)
    return out


def dynamic_suites(difficulty: str, trials: int, seeds: int, scene_cfg, speeds, fraction: float,
                   motion_seed: int = 0) -> dict:
    """'DIFFICULTY/SPEED' -> (scenes, trials, stats) for ``evaluate.evaluate_policy``, one per
    speed, over the same static arenas; stats add speed, moving_fraction and moving (mean
    count of moving obstacles per arena)."""
    from seanav_jax.envs.dynamic import moving_count, moving_obstacles
    from seanav_jax.experiments.evaluate import difficulty_suites

    scenes, trials_, stats = difficulty_suites(difficulty, trials, seeds, scene_cfg)
    out = {}
    for v in speeds:
        moved = moving_obstacles(scenes, v, fraction, motion_seed)
        out[f"{difficulty}/{v:g}"] = (moved, trials_, {**stats, "speed": v, "moving_fraction": fraction,
                                                         "moving": moving_count(moved) if v > 0 else 0.0})
    return out


@functools.partial(jax.jit, static_argnums=5)
def _deepest_overlap(scenes, poses, steps, centers, radii, dt):
    def one(scene, pose, k):
        def body(carry, xs):
            s, deepest = carry
            p, t = xs
            depth = -footprint_sdf(p, s.obstacles, centers, radii)
            return (BaseNavEnv._move_obstacles(s, dt), jnp.where(t <= k, jnp.maximum(deepest, depth), deepest)), None

        (_, deepest), _ = jax.lax.scan(body, (scene, jnp.float32(0.0)), (pose, jnp.arange(pose.shape[0])))
        return deepest

    return jax.vmap(jax.vmap(one))(scenes, poses, steps)


def deepest_overlap(scenes: Scene, poses, steps, env_cfg: EnvConfig) -> np.ndarray:
    """Per trial (S, N): the deepest overlap (m, >= 0) of the physical footprint with an
    obstacle in frames 0..steps, the obstacles where the env had them (moved t times at frame t).

    scenes: leaves (S, N, ...); poses: (S, N, T + 1, 3) (``Trajectory.pose``); steps: (S, N).
    The trunk cannot push the obstacles, so one that runs it into a wall or another obstacle
    overlaps it; deeper than ``env_cfg.blowup_depth`` the env counts a blow-up.
    """
    centers, radii = body_circles(env_cfg, expanded=False)
    return np.asarray(_deepest_overlap(scenes, jnp.asarray(poses, jnp.float32), jnp.asarray(steps),
                                       jnp.asarray(centers), jnp.asarray(radii), float(env_cfg.dt)))


def format_dynamic_table(results: dict) -> str:
    """One row per (policy, difficulty, speed)."""
    w = max([10] + [len(r["policy"]) + 2 for k, r in results.items() if k != "provenance"])
    lines = [f"{'policy':<{w}}{'arena':<9}{'v (m/s)':>8}{'moving':>8}{'SR (%)':>16}{'CR (%)':>16}{'TR (%)':>16}"
             f"{'overrun (%)':>16}{'speed':>8}{'trials':>8}"]
    for key, r in results.items():
        if key == "provenance":
            continue
        if r.get("status") == "not run":
            lines.append(f"{r['policy']:<{w}}  {r['status']}: {r['reason']}")
            continue
        cell = lambda k: f"{r[k]:6.2f} (±{r[k + '_std']:.2f})"  # noqa: E731
        st = r["scene_stats"]
        lines.append(f"{r['policy']:<{w}}{r['difficulty']:<9}{st['speed']:8.2f}{st['moving']:8.1f}{cell('SR'):>16}"
                     f"{cell('CR'):>16}{cell('TR'):>16}{cell('overrun'):>16}{r['avg_speed']:8.2f}"
                     f"{r['trials']:>5}x{r['seeds']}")
    return "\n".join(lines)


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m seanav_jax.experiments.dynamic", description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", action="append", default=None, metavar="NAME=PATH",
                   help="a policy to compare (repeatable; PATH 'shipped' is the default shipped policy, and seanav_base, "
                        "seanav_fan or seanav_detour name a shipped policy); default: "
                        "SEA-Nav=shipped, ABS=runs/baseline_abs/policy.npz")
    p.add_argument("--skip-missing", action="store_true",
                   help="a missing policy file gives a 'not run' row, not an error")
    p.add_argument("--difficulty", default="medium", help="comma-separated: easy, medium, hard (default medium)")
    p.add_argument("--speeds", default="0.5", help="comma-separated obstacle speeds in m/s (default 0.5; 0 = static)")
    p.add_argument("--moving-fraction", type=float, default=0.5,
                   help="share of each arena's pillars and boxes that move (default 0.5)")
    p.add_argument("--trials", type=int, default=100, help="trials per seed (default 100)")
    p.add_argument("--seeds", type=int, default=3, help="evaluation seeds (default 3)")
    p.add_argument("--horizon", type=float, default=20.0, help="seconds per trial (default 20)")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of the rollouts' noise and of the obstacles' motion")
    p.add_argument("--out", default="results/dynamic", metavar="DIR", help="writes dynamic.json here")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.trials < 1 or args.seeds < 1 or not args.horizon > 0:
        fail("--trials and --seeds must be >= 1 and --horizon > 0")
    if not 0.0 <= args.moving_fraction <= 1.0:
        fail(f"--moving-fraction {args.moving_fraction:g} must be in [0, 1]")
    difficulties = parse_list(args.difficulty, DIFFICULTY_NAMES, "--difficulty")
    speeds = parse_speeds(args.speeds)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        fail(f"--out {out} is a file; give a directory (created if missing)")
    policies = load_policy_set(policy_sources(args.policy, DEFAULT_POLICIES), args.skip_missing)
    from seanav_jax.io.provenance import provenance

    t0 = time.time()
    suites_by_cfg: dict = {}  # arenas are drawn once per scene config, shared by the policies
    results = {}
    for source, loaded, reason in policies:
        if loaded is None:
            results[source.name] = {"status": "not run", "reason": reason,
                                    "policy": source.name, "path": source.path}
            continue
        params, cfg, _ = loaded
        scene_cfg = cfg.env.scene
        if scene_cfg not in suites_by_cfg:
            suites_by_cfg[scene_cfg] = {k: v for d in difficulties for k, v in dynamic_suites(
                d, args.trials, args.seeds, scene_cfg, speeds, args.moving_fraction, args.seed).items()}
        for key, (scenes, trials, stats) in suites_by_cfg[scene_cfg].items():
            traj = seed_trajectories(params, cfg, scenes, trials, args.seed, args.horizon)
            r = summarize(trajectory_outcome(cut_all(traj), cfg.env.dt, args.horizon))
            deep = deepest_overlap(scenes, traj.pose, traj.steps, cfg.env)
            overrun = 100 * (deep > cfg.env.blowup_depth).mean(1)
            r.update(overrun=round(float(overrun.mean()), 2), overrun_std=round(float(overrun.std()), 2),
                     deepest_overlap=round(float(deep.max()), 4))
            results[f"{source.name}/{key}"] = {**r, "scene_stats": stats, "policy": source.name, "path": source.path,
                                               "difficulty": key.split("/")[0], "speed": stats["speed"]}
    results["provenance"] = provenance(time.time() - t0, seed=args.seed, moving_fraction=args.moving_fraction,
                                       policies={s.name: s.path for s, _, _ in policies})
    print(format_dynamic_table(results))
    out.mkdir(parents=True, exist_ok=True)
    path = out / "dynamic.json"
    path.write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
