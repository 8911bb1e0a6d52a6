"""How far the training rooms' goals are, and how much detour they ask, against the evaluation arenas'.

    python -m seanav_jax.experiments.room_detours [--preset fan] [--set env.scene.FIELD=VALUE ...]
        [--rooms 200] [--row R] [--difficulty hard] [--trials 200] [--seed 1] [--json OUT]

Per start-goal pair, the detour ratio is the shortest path of a 0.3 m disc (the reachability
check of the evaluation arenas: ``occupancy.geodesic_length`` on a 5 cm grid) over the straight
distance, binned as ``failures``' by_detour. For the training rooms (``scenes.training_room``
with the config's SceneConfig, as the training loop draws them: rows uniform, or ``--row`` as
the curriculum fixes one) and for the evaluation trials of ``--difficulty`` (evaluate's first
seed), it reports the share of pairs in each bin, without a path, and the mean straight
distance (m). A policy that trains on few detours meets many in the hard arenas.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import jax
import numpy as np

from seanav_jax.config import PRESETS
from seanav_jax.envs import scenes
from seanav_jax.experiments.cli import ArgumentParser, fail, parse_list
from seanav_jax.experiments.failures import DETOUR_EDGES, detour_labels, detour_ratios
from seanav_jax.experiments.train import parse_overrides
from seanav_jax.io.provenance import provenance


def detour_summary(ratios: np.ndarray, straight: np.ndarray) -> dict:
    """{"pairs", "by_detour": {bin: % of pairs}, "no_path": %, "straight_m": mean} for ratios
    (T,) (inf where no path) and straight distances (T,) m."""
    ratios = np.asarray(ratios, float)
    bins = np.digitize(ratios, DETOUR_EDGES)
    finite = np.isfinite(ratios)
    share = {label: round(100.0 * float(np.mean((bins == k) & finite)), 2)
             for k, label in enumerate(detour_labels())}
    return {"pairs": int(ratios.size), "by_detour": share, "no_path": round(100.0 * float(np.mean(~finite)), 2),
            "straight_m": round(float(np.mean(straight)), 3)}


def pairs_detours(scene, trial) -> dict:
    """``detour_summary`` of stacked scenes and trials (leading axis T)."""
    scene, trial = jax.device_get((scene, trial))
    straight = np.linalg.norm(np.asarray(trial.goal) - np.asarray(trial.start)[:, :2], axis=-1)
    return detour_summary(detour_ratios(scene, trial), straight)


def training_detours(scene_cfg, rooms: int, seed: int, row: int | None = None) -> dict:
    """``detour_summary`` of ``rooms`` training rooms drawn from PRNGKey(seed)."""
    draw = jax.jit(jax.vmap(lambda k: scenes.training_room(k, scene_cfg, row=row)))
    return pairs_detours(*draw(jax.random.split(jax.random.PRNGKey(seed), rooms)))


def eval_detours(difficulty: str, trials: int, scene_cfg) -> dict:
    """``detour_summary`` of evaluate's first-seed trials of ``difficulty``."""
    return pairs_detours(*scenes.eval_suite(difficulty, trials, seed=1000, scene_cfg=scene_cfg))


def table(results: dict) -> str:
    labels = detour_labels()
    lines = [f"{'pairs':<22}" + "".join(f"{lab:>9}" for lab in labels) + f"{'no path':>9}{'dist m':>8}"]
    for name, r in results.items():
        if name == "provenance":
            continue
        lines.append(f"{name:<22}" + "".join(f"{r['by_detour'][lab]:>9.1f}" for lab in labels)
                     + f"{r['no_path']:>9.1f}{r['straight_m']:>8.2f}")
    return "\n".join(lines)


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="room_detours", description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="fan", choices=sorted(PRESETS), help="the training config whose rooms are drawn")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="config override; repeatable")
    p.add_argument("--rooms", type=int, default=200, help="training rooms drawn")
    p.add_argument("--row", type=int, default=None, help="draw every room from this density row (default: uniform rows)")
    p.add_argument("--difficulty", default="hard", help="evaluation difficulties to compare, comma-separated")
    p.add_argument("--trials", type=int, default=200, help="evaluation trials per difficulty")
    p.add_argument("--seed", type=int, default=1, help="PRNG seed of the training rooms")
    p.add_argument("--json", default=None, help="write the results here")
    return p


def main(argv=None) -> int:
    t0 = time.time()
    args = build_parser().parse_args(argv)
    cfg = parse_overrides(PRESETS[args.preset], args.set)
    sc = cfg.env.scene
    if args.rooms < 1 or args.trials < 1:
        fail(f"--rooms {args.rooms} and --trials {args.trials}; valid: >= 1")
    if args.row is not None and not 0 <= args.row < sc.grid[0]:
        fail(f"--row {args.row}; valid: 0..{sc.grid[0] - 1} (the rows of env.scene.grid)")
    names = parse_list(args.difficulty, scenes.DIFFICULTIES, "--difficulty")
    label = "training" + ("" if args.row is None else f" row {args.row}")
    results = {label: training_detours(sc, args.rooms, args.seed, args.row)}
    for d in names:
        results[f"eval {d}"] = eval_detours(d, args.trials, sc)
    print(table(results))
    results["provenance"] = provenance(time.time() - t0, preset=args.preset, sets=list(args.set), seed=args.seed,
                                       row=args.row)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(results, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
