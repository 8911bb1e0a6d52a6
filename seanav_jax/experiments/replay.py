"""Replay one evaluation trial as a self-contained HTML page (open it offline in a browser).

    python -m seanav_jax.experiments.replay --difficulty hard --trial 3 --out replay.html
    python -m seanav_jax.experiments.replay --scene room.glb --out room.html --export-scene room.json

The policy acts with its mean, as in ``evaluate``. ``--difficulty D --trial K`` is the
arena of trial K of evaluation seed 0 (the same arena ``evaluate`` draws there); with
``--scene FILE`` (JSON or a mesh) it is the file's trial K, or the K-th sampled one.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import jax
import numpy as np

from seanav_jax.envs.scene_file import SceneFormatError
from seanav_jax.envs.types import Trial
from seanav_jax.experiments.cli import ArgumentParser, fail, load_policy_or_fail
from seanav_jax.experiments.evaluate import DIFFICULTY_NAMES
from seanav_jax.io.policy import POLICY_HELP, SHIPPED_POLICY

SUITE_SEED = 1000  # evaluate.difficulty_suites draws evaluation seed s from 1000 + s


def trial_scene(cfg, difficulty: str | None, scene_path: str | None, trial: int):
    """(Scene, Trial with leaves (1, ...), name, MeshFit or None) of the trial to replay."""
    from seanav_jax.envs.scene_file import sample_trials
    from seanav_jax.envs.scene_io import load_any_scene
    from seanav_jax.envs.scenes import eval_arena, trial_seed

    if difficulty is not None:
        scene, tr = eval_arena(trial_seed(SUITE_SEED, trial), difficulty, cfg.env.scene, 1)
        return scene, tr, f"{difficulty} trial {trial}", None
    scene, trials, name, fit = load_any_scene(scene_path, cfg.env.scene)
    if trials is not None:
        n = trials.goal.shape[0]
        if trial >= n:
            raise SceneFormatError(f"--trial {trial}: {scene_path} has {n} trials (valid: 0 to {n - 1})")
        tr = Trial(np.asarray(trials.start)[trial:trial + 1], np.asarray(trials.goal)[trial:trial + 1])
    else:
        sampled = sample_trials(scene, trial + 1, seed=SUITE_SEED)
        tr = Trial(np.asarray(sampled.start)[trial:trial + 1], np.asarray(sampled.goal)[trial:trial + 1])
    return scene, tr, f"{name} trial {trial}", fit


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m seanav_jax.experiments.replay", description=__doc__.split("\n\n")[0])
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--difficulty", help="easy, medium or hard: an evaluation arena")
    where.add_argument("--scene", metavar="FILE", help="a scene file: .json or a mesh (.obj .stl .ply .glb .gltf .off)")
    p.add_argument("--trial", type=int, default=0, help="which trial (default 0)")
    p.add_argument("--policy", default=str(SHIPPED_POLICY), help=POLICY_HELP)
    p.add_argument("--policy-seed", type=int, default=0, help="which of the policy file's seeds acts (default 0)")
    p.add_argument("--out", required=True, metavar="FILE.html", help="the page to write")
    p.add_argument("--horizon", type=float, default=20.0, help="seconds (default 20)")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of the rollout's noise")
    p.add_argument("--export-scene", default=None, metavar="PATH.json|PATH.glb", help="also write the scene here")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.difficulty is not None and args.difficulty not in DIFFICULTY_NAMES:
        fail(f"--difficulty {args.difficulty!r} is not valid; valid: {', '.join(DIFFICULTY_NAMES)}")
    if args.trial < 0 or args.horizon <= 0:
        fail("--trial must be >= 0 and --horizon > 0")
    out = Path(args.out)
    if out.suffix.lower() != ".html" or out.is_dir() or not out.parent.resolve().is_dir():
        fail(f"--out {out}: give a .html file path in an existing folder")
    from seanav_jax.envs.scene_io import check_export_path, export_scene

    try:
        if args.export_scene:
            check_export_path(args.export_scene)
        params, cfg, _ = load_policy_or_fail(args.policy, args.policy_seed)
        scene, trial, title, fit = trial_scene(cfg, args.difficulty, args.scene, args.trial)
    except SceneFormatError as e:
        fail(str(e))
    if fit is not None:
        print(fit.summary())
    from seanav_jax.envs.base import body_circles
    from seanav_jax.experiments.trajectory import trial_trajectories
    from seanav_jax.io.replay_page import replay_data, write_replay

    t0 = time.time()
    params = jax.tree.map(lambda x: np.asarray(x)[args.policy_seed], params)
    scenes = jax.tree.map(lambda x: np.asarray(x)[None], scene)
    traj = trial_trajectories(params, cfg, scenes, trial, seed=args.seed, horizon_s=args.horizon)[0]
    sensor = cfg.env.sensor
    meta = {"policy": str(args.policy), "policy_seed": args.policy_seed, "seed": args.seed,
            "horizon_s": args.horizon, "mesh_fit": fit.to_dict() if fit is not None else None}
    data = replay_data(scene, traj, body_circles=body_circles(cfg.env, False), expanded_circles=body_circles(cfg.env, True),
                       fov=sensor.fov, ray_max=sensor.ray_max, dt=cfg.env.dt, d_sigma=cfg.env.d_sigma, title=title,
                       meta=meta)
    write_replay(out, data)
    outcome = "reached the goal" if traj["success"] else "timed out"
    print(f"{title}: {outcome} after {traj['steps'] * cfg.env.dt:.2f} s, {int(np.sum(traj['collision']))} contact "
          f"frames; rollout {time.time() - t0:.1f} s; wrote {out}")
    if args.export_scene:
        export_scene(args.export_scene, scene, Trial(np.asarray(trial.start)[0], np.asarray(trial.goal)[0]),
                     title.replace(" ", "_"))
        print(f"wrote {args.export_scene}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
