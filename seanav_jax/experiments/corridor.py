"""The curved-corridor case study (paper §4.3, Fig. 5 and 6): SEA-Nav, ABS and the l_reg and
l_smth ablations on one S-shaped track of tight turns (``envs/corridor.py``).

    python -m seanav_jax.experiments.corridor [--policy NAME=PATH ...] [--trials 10] [--seeds 3]
        [--out results/corridor] [--skip-missing]

Each policy runs ``--trials`` trials per evaluation seed from the same start to the same
goal (the trials differ in their observation and command noise); seed i uses the policy's
seed i mod S. All trials of one policy run in one jitted rollout, vmapped over seeds and
trials (``compare.seed_trajectories``, which scans the evaluator's own ``trial_step``). Success,
collisions and speed are the evaluator's (``evaluate.summarize``). The case-study
metrics are over the frames of each trial until it ended, on the command the robot was
sent (the policy mean after the env's clipping: the Eq. 3 box for the l_reg ablation, then
the command range).
"""
from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from seanav_jax.config import ActionLossConfig, EnvConfig, TrainConfig
from seanav_jax.envs.corridor import CorridorConfig, corridor_length, corridor_scene
from seanav_jax.envs.types import Obstacles, Scene, Trial
from seanav_jax.experiments.cli import ArgumentParser, fail
from seanav_jax.experiments.compare import (cut_all, footprint_sdf, load_policy_set, policy_sources,
                                            seed_trajectories, trajectory_outcome)
from seanav_jax.experiments.evaluate import summarize
from seanav_jax.io.provenance import provenance

DEFAULT_POLICIES = ("SEA-Nav", "ABS", "l_reg", "l_smth")
AXES = ("cx", "cy", "cyaw")


# --------------------------------------------------------------------------- metrics

def sent_commands(actions, env_cfg: EnvConfig) -> np.ndarray:
    """The commands (T, 3) the env executes for policy means ``actions`` (T, 3), before its
    noise: clipped to Eq. 3's box when ``clip_to_safe_range`` (the l_reg ablation), then to
    the servo's command range, as ``BaseNavEnv.physics_step`` does."""
    a = np.asarray(actions, np.float64)
    if env_cfg.clip_to_safe_range:
        safe = ActionLossConfig()
        a = np.clip(a, safe.a_min, safe.a_max)
    return np.clip(a, env_cfg.servo.cmd_low, env_cfg.servo.cmd_high)


def footprint_clearance(poses, obstacles: Obstacles, env_cfg: EnvConfig) -> np.ndarray:
    """Distance (m) from the physical (unexpanded) footprint to the nearest obstacle at poses
    (..., 3) = x, y, yaw -> (...); negative where it overlaps. Static obstacles, unbatched."""
    from seanav_jax.envs.base import body_circles

    centers, radii = body_circles(env_cfg, expanded=False)
    return np.asarray(_footprint_clearance(jnp.asarray(poses, jnp.float32), obstacles, jnp.asarray(centers),
                                           jnp.asarray(radii)))


_footprint_clearance = jax.jit(footprint_sdf)


def case_study_metrics(traj: dict, env_cfg: EnvConfig) -> dict:
    """One trial's case-study numbers from a cut trajectory (``corridor_rollouts``' dicts:
    ``trial_trajectories``' fields plus clearance (k + 1,) = ``footprint_clearance`` per frame).

    peak_cy: max |cy| (m/s) of the sent commands; peak_da: max |a_t - a_(t-1)| per step per
    axis (cx, cy m/s, cyaw rad/s) and of the vector (norm), from the second command on (the
    first step's jump from rest is left out); min_clearance: min clearance over the trial's
    frames (m); contact_frames: frames where the expanded shape touched an obstacle.
    """
    cmd = sent_commands(traj["command"], env_cfg)
    step = np.diff(cmd, axis=0) if len(cmd) > 1 else np.zeros((1, 3))
    return {"peak_cy": float(np.max(np.abs(cmd[:, 1]))) if len(cmd) else 0.0,
            "peak_da": {**{k: float(v) for k, v in zip(AXES, np.abs(step).max(0))},
                        "norm": float(np.linalg.norm(step, axis=1).max())},
            "min_clearance": float(np.min(traj["clearance"])),
            "contact_frames": int(np.count_nonzero(traj["collision"]))}


# --------------------------------------------------------------------------- rollouts

def corridor_rollouts(params, cfg: TrainConfig, scene: Scene, trial: Trial, trials: int, seeds: int,
                      seed: int = 0, horizon_s: float = 30.0) -> list[list[dict]]:
    """``trials`` rollouts per evaluation seed on one track -> [seed][trial] cut trajectories
    (``cut_trajectory``) with ``clearance`` (k + 1,), the footprint's clearance per frame (m).

    params: leaves (P, ...), seed s acts with policy seed s % P; trial: leaves (1, ...) or
    unbatched. One jitted call for all seeds and trials.
    """
    tile = lambda x: np.broadcast_to(np.asarray(x), (seeds, trials) + np.shape(x))  # noqa: E731
    scenes = jax.tree.map(tile, scene)
    trials_ = jax.tree.map(lambda x: tile(np.reshape(np.asarray(x), np.shape(x)[-1:])), trial)  # (1, d) or (d,)
    traj = seed_trajectories(params, cfg, scenes, trials_, seed, horizon_s)
    clearance = footprint_clearance(traj.pose, scene.obstacles, cfg.env)  # (S, N, T + 1), one call
    return [[dict(t, clearance=clearance[s, i, :t["steps"] + 1]) for i, t in enumerate(row)]
            for s, row in enumerate(cut_all(traj))]


def summarize_case_study(trajs: list[list[dict]], env_cfg: EnvConfig, horizon_s: float) -> dict:
    """The evaluator's SR/CR/TR/avg_speed (``summarize``) plus the case-study metrics, each as
    {mean over trials, worst trial} (worst: max for peaks, min for clearance)."""
    outcome = trajectory_outcome(trajs, env_cfg.dt, horizon_s)
    per = [case_study_metrics(t, env_cfg) for row in trajs for t in row]
    stat = lambda xs, worst: {"mean": round(float(np.mean(xs)), 4), "worst": round(float(worst(xs)), 4)}  # noqa: E731
    return {**summarize(outcome),
            "min_clearance": stat([m["min_clearance"] for m in per], np.min),
            "peak_cy": stat([m["peak_cy"] for m in per], np.max),
            "peak_da": {k: stat([m["peak_da"][k] for m in per], np.max) for k in AXES + ("norm",)},
            "contact_frames": round(float(np.mean([m["contact_frames"] for m in per])), 2)}


def format_case_table(results: dict) -> str:
    """One row per policy: SR, CR, min clearance, peak |cy|, peak |da| (norm), speed (means)."""
    w = max([10] + [len(n) + 2 for n in results if n not in ("provenance", "corridor")])
    lines = [f"{'policy':<{w}}{'SR (%)':>8}{'CR (%)':>8}{'min clr (m)':>13}{'peak |cy|':>11}"
             f"{'peak |da|':>11}{'speed':>8}{'trials':>8}"]
    for name, r in results.items():
        if name in ("provenance", "corridor"):
            continue
        if r.get("status") == "not run":
            lines.append(f"{name:<{w}}  {r['status']}: {r['reason']}")
            continue
        lines.append(f"{name:<{w}}{r['SR']:8.1f}{r['CR']:8.1f}{r['min_clearance']['mean']:13.3f}"
                     f"{r['peak_cy']['mean']:11.3f}{r['peak_da']['norm']['mean']:11.3f}{r['avg_speed']:8.2f}"
                     f"{r['trials']:>5}x{r['seeds']}")
    return "\n".join(lines)


# --------------------------------------------------------------------------- command line

def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m seanav_jax.experiments.corridor", description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", action="append", default=None, metavar="NAME=PATH",
                   help="a policy to compare (repeatable; PATH 'shipped' is the default shipped policy, and seanav_base, "
                        "seanav_fan or seanav_detour name a shipped policy); default: "
                        "SEA-Nav=shipped, ABS=runs/baseline_abs/policy.npz, l_reg=runs/ablate_l_reg/policy.npz, "
                        "l_smth=runs/ablate_l_smth/policy.npz")
    p.add_argument("--skip-missing", action="store_true",
                   help="a missing policy file gives a 'not run' row, not an error")
    p.add_argument("--trials", type=int, default=10, help="trials per evaluation seed (default 10)")
    p.add_argument("--seeds", type=int, default=3, help="evaluation seeds (default 3)")
    p.add_argument("--horizon", type=float, default=30.0, help="seconds per trial (default 30)")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of the rollouts' noise")
    p.add_argument("--out", default="results/corridor", metavar="DIR",
                   help="writes corridor.json, trajectories.png, velocity.png and corridor_scene.json here")
    p.add_argument("--export-scene", default=None, metavar="PATH.json|PATH.glb", help="also write the track here")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.trials < 1 or args.seeds < 1 or not args.horizon > 0:
        fail("--trials and --seeds must be >= 1 and --horizon > 0")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        fail(f"--out {out} is a file; give a directory (created if missing)")
    from seanav_jax.envs.scene_file import SceneFormatError
    from seanav_jax.envs.scene_io import check_export_path, export_scene

    if args.export_scene:
        try:
            check_export_path(args.export_scene)
        except SceneFormatError as e:
            fail(str(e))
    policies = load_policy_set(policy_sources(args.policy, DEFAULT_POLICIES), args.skip_missing)
    from seanav_jax.io.plots import plot_trajectories, plot_velocity_profiles

    t0 = time.time()
    track = CorridorConfig()
    results, shown, labels = {}, [], []
    for source, loaded, reason in policies:
        if loaded is None:
            results[source.name] = {"status": "not run", "reason": reason, "policy": source.path}
            continue
        params, cfg, _ = loaded
        scene, trial = corridor_scene(track, cfg.env.scene)
        trajs = corridor_rollouts(params, cfg, scene, trial, args.trials, args.seeds, args.seed, args.horizon)
        results[source.name] = {**summarize_case_study(trajs, cfg.env, args.horizon), "policy": source.path}
        first = dict(trajs[0][0], command=sent_commands(trajs[0][0]["command"], cfg.env))
        shown.append(first), labels.append(source.name)
        dt = cfg.env.dt
    results["corridor"] = {**dataclasses.asdict(track), "length": round(corridor_length(track), 4),
                           "horizon_s": args.horizon}
    results["provenance"] = provenance(time.time() - t0, seed=args.seed,
                                       policies={s.name: s.path for s, _, _ in policies})
    print(format_case_table(results))
    out.mkdir(parents=True, exist_ok=True)
    (out / "corridor.json").write_text(json.dumps(results, indent=1) + "\n")
    written = [out / "corridor.json", export_scene(out / "corridor_scene.json", scene, trial, "s_corridor", results["provenance"]),
               plot_trajectories(scene, shown, out / "trajectories.png", labels=labels,
                                 title="S corridor: seed 0, trial 0 of each policy (x: contact of the expanded shape)"),
               plot_velocity_profiles(shown, out / "velocity.png", dt=dt, labels=labels,
                                      title="S corridor: commands sent (seed 0, trial 0)")]
    if args.export_scene:
        written.append(export_scene(args.export_scene, scene, trial, "s_corridor", results["provenance"]))
    for path in written:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
