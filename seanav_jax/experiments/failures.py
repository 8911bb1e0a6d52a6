"""Why trials fail: the evaluator's trials, with every failure sorted by how it ended.

    python -m seanav_jax.experiments.failures [--policy PATH] [--difficulty hard] [--trials 100]
        [--seeds 1] [--first-seed 0] [--horizon 20] [--seed 0] [--freeze-s 4] [--near 0.6]
        [--randomization on|off] [--json OUT]

The trials are ``evaluate``'s (same arenas, same policy seeds, same rollout noise for the same
--seed), so the SR printed here is evaluate's for those seeds. A failure is a trial that did
not reach the goal. Each failure is counted as:

  frozen     it moved less than 0.1 m over the last --freeze-s seconds of the horizon;
  looping    not frozen, it went at least LOOP_MIN_PATH m over the last LOOP_WINDOW_S seconds
             but ended within a LOOP_RATIO-th of that path from where the window began: back
             and forth, the limit cycle of a reactive policy that returns to the same dead end;
  end_near   what the trunk centre's nearest surface at the end is, within --near m: a trap
             wall (a thin wall segment of the arena's U/L traps), another obstacle (box or
             pillar), the arena's outer wall, or nothing ("open");
  collided   it also touched the expanded shape;
  fell       (legged tier) it fell, which ends a trial as a failure; a fallen robot lies
             still, so it also counts as frozen.

For the frozen failures, ``frozen_view`` says what the policy saw and did at the end (medians
over those trials): the three rays around the heading, the nearest ray within 45 degrees of it
and in the whole fan, as the policy observed them (noise included); how far off the heading
the goal is and how many goals lie within 45 degrees of it; and the mean and the largest
|command| on each axis over the freeze window, sampled with the positions (every SAMPLE_EVERY
steps). ``head_sweep_m`` is how far the expanded head reaches from the trunk centre, what a
turn in place sweeps.

Every trial (success or not) is also binned by its detour ratio, the shortest path of the
0.3 m disc that the arenas' reachability check uses (``occupancy.geodesic_length``) over the
straight start-goal distance: ``by_detour`` gives the trials and SR of each bin. A reactive
policy that must find a long way round shows it there.

``failed_trials`` lists each failure (evaluation seed, trial index, detour ratio, end_near,
frozen, looping), and ``suite_sha`` fingerprints the arenas and trials, so that
``experiments.failure_overlap`` can tell which trials several policies fail alike.
"""
from __future__ import annotations

import functools
import hashlib
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from seanav_jax.envs.scenes import ARENA_GAP
from seanav_jax.envs.types import Obstacles
from seanav_jax.experiments.cli import (ArgumentParser, add_first_seed_flag, add_policy_seed_flag, fail,
                                       first_seed_error, load_policy_seeds_or_fail, parse_list)
from seanav_jax.io.policy import POLICY_HELP, SHIPPED_POLICY
from seanav_jax.io.provenance import provenance

PROG = "python -m seanav_jax.experiments.failures"
END_KINDS = ("trap", "obstacle", "arena_wall", "open")
TRAP_HALF_THICKNESS = 0.06  # m: trap segments are 0.1 m walls; boxes are at least 0.5 m a side
SAMPLE_EVERY = 10  # control steps between logged positions
DETOUR_EDGES = (1.1, 1.3, 1.6)  # bins of geodesic / straight distance: [1, 1.1), [1.1, 1.3), ...
DETOUR_RADIUS = 0.3  # m, as scenes.eval_arena's reachability check
LOOP_WINDOW_S = 10.0  # s: the window over which a failure's path is set against its net displacement
LOOP_MIN_PATH = 2.0  # m: less than this over the window is slow or stuck, not looping
LOOP_RATIO = 3.0  # path / net displacement over the window at which a failure counts as looping


def obstacle_kinds(obstacles: Obstacles, n_walls: int) -> np.ndarray:
    """Per obstacle slot (..., K): 0 trap wall, 1 other obstacle, 2 arena wall, -1 inactive.

    The first ``n_walls`` slots are the arena's outer walls; a thin box elsewhere is a trap
    segment (half thickness <= TRAP_HALF_THICKNESS m)."""
    half = np.asarray(obstacles.half)
    thin = (np.min(half, -1) <= TRAP_HALF_THICKNESS) & ~np.asarray(obstacles.is_circle)
    kind = np.where(thin, 0, 1)
    kind[..., :n_walls] = 2
    return np.where(np.asarray(obstacles.active), kind, -1)


def end_kind(sdf: np.ndarray, kinds: np.ndarray, near: float) -> str:
    """What is nearest, within ``near`` m, to a point whose distance to each obstacle is
    ``sdf`` (K,) m: one of END_KINDS. Trap walls win over obstacles over the arena wall."""
    for code, name in enumerate(END_KINDS[:3]):
        hit = (kinds == code) & (sdf < near)
        if hit.any():
            return name
    return "open"


def frozen_mask(success, positions, freeze_steps: int) -> np.ndarray:
    """(T,) bool: failed trials that moved less than 0.1 m over the last ``freeze_steps``
    logged samples of positions (T, M, 2) m."""
    moved = np.linalg.norm(np.asarray(positions)[:, -1] - np.asarray(positions)[:, -1 - freeze_steps], axis=-1)
    return ~np.asarray(success, bool) & (moved < 0.1)


def looping_mask(success, positions, frozen, window_steps: int, min_path: float = LOOP_MIN_PATH,
                 ratio: float = LOOP_RATIO) -> np.ndarray:
    """(T,) bool: failed, not frozen trials whose path over the last ``window_steps`` logged
    samples of positions (T, M, 2) m is at least ``min_path`` m and at least ``ratio`` times
    the net displacement over the same samples."""
    pos = np.asarray(positions, np.float64)[:, -1 - min(window_steps, np.shape(positions)[1] - 1):]
    path = np.linalg.norm(np.diff(pos, axis=1), axis=-1).sum(axis=1)
    net = np.linalg.norm(pos[:, -1] - pos[:, 0], axis=-1)
    return ~np.asarray(success, bool) & ~np.asarray(frozen, bool) & (path >= min_path) & (ratio * net <= path)


def end_kinds(end_sdf, kinds, near: float) -> list[str]:
    """``end_kind`` of every trial: end_sdf, kinds (T, K) -> T names from END_KINDS."""
    return [end_kind(end_sdf[i], kinds[i], near) for i in range(len(end_sdf))]


def classify(success, collided, positions, end_sdf, kinds, *, freeze_steps: int, near: float, fell=None) -> dict:
    """Counts of one difficulty's failures.

    success, collided: (T,) bool per trial; positions: (T, M, 2) m, logged every
    SAMPLE_EVERY steps; end_sdf: (T, K) m from the final position to each obstacle;
    kinds: (T, K) from ``obstacle_kinds``; freeze_steps: logged samples spanning the freeze
    window; fell: (T,) bool or None (base tier). Returns trials, failures, frozen, collided,
    fell, end_near and frozen_end_near (dicts over END_KINDS).
    """
    success, collided = np.asarray(success, bool), np.asarray(collided, bool)
    fell = np.zeros_like(success) if fell is None else np.broadcast_to(np.asarray(fell, bool), success.shape)
    failed = ~success
    frozen = frozen_mask(success, positions, freeze_steps)
    ends = end_kinds(end_sdf, kinds, near)
    count = lambda mask: {k: int(sum(1 for i, e in enumerate(ends) if mask[i] and e == k)) for k in END_KINDS}
    return {"trials": int(len(success)), "failures": int(failed.sum()), "frozen": int(frozen.sum()),
            "collided": int((failed & collided).sum()), "fell": int((failed & fell).sum()), "end_near": count(failed), "frozen_end_near": count(frozen)}


def failed_trial_list(success, frozen, looping, ends, ratios, trials_per_seed: int) -> list[dict]:
    """One {"seed", "trial", "detour", "end_near", "frozen", "looping"} per failed trial, in order.

    success, frozen, looping, ratios: (S * N,) seed-major as ``flat_seeds`` gives them
    (seed = i // N, trial = i % N for N = trials_per_seed); ends: S * N names. "detour" is
    rounded to 3 places, None where no path exists."""
    out = []
    for i in np.flatnonzero(~np.asarray(success, bool)):
        r = float(ratios[i])
        out.append({"seed": int(i // trials_per_seed), "trial": int(i % trials_per_seed),
                    "detour": round(r, 3) if np.isfinite(r) else None, "end_near": ends[i],
                    "frozen": bool(frozen[i]), "looping": bool(looping[i])})
    return out


def suite_fingerprint(scenes, trials) -> str:
    """16 hex digits of SHA-256 over the arenas' obstacles and the trials' starts and goals
    (host arrays, any leading axes): equal for the same suites, whatever policy ran them."""
    h = hashlib.sha256()
    obs = scenes.obstacles
    for x in (obs.center, obs.half, obs.yaw, obs.is_circle, obs.active, scenes.half_size, trials.start, trials.goal):
        a = np.asarray(x)
        h.update(str(a.shape).encode())
        h.update(np.ascontiguousarray(a.astype(np.float32)).tobytes())
    return h.hexdigest()[:16]


def detour_labels(edges=DETOUR_EDGES) -> list[str]:
    """Names of the detour bins: '<1.1', '1.1-1.3', ..., '>=1.6'."""
    inner = [f"{a:g}-{b:g}" for a, b in zip(edges[:-1], edges[1:])]
    return [f"<{edges[0]:g}", *inner, f">={edges[-1]:g}"]


def detour_ratios(scenes, trials, radius: float = DETOUR_RADIUS) -> np.ndarray:
    """Per trial, shortest path of a ``radius`` m disc / straight distance (>= 1; inf where no
    path). scenes, trials: host pytrees with one leading trial axis (T, ...)."""
    from seanav_jax.envs.occupancy import geodesic_length

    out = []
    for i in range(np.shape(trials.goal)[0]):
        obstacles = jax.tree.map(lambda x: np.asarray(x[i]), scenes.obstacles)
        start, goal = np.asarray(trials.start[i][:2]), np.asarray(trials.goal[i])
        path = geodesic_length(obstacles, np.asarray(scenes.half_size[i]), start, goal, radius,
                               origin=np.asarray(scenes.origin[i]))
        out.append(path / max(float(np.linalg.norm(goal - start)), 1e-9))
    return np.asarray(out)


def sr_by_detour(success, ratios, edges=DETOUR_EDGES) -> dict:
    """{bin label: {"trials": n, "SR": % or None}} for success (T,) bool and ratios (T,)."""
    success = np.asarray(success, bool)
    bins = np.digitize(np.asarray(ratios), edges)
    out = {}
    for k, label in enumerate(detour_labels(edges)):
        mask = bins == k
        n = int(mask.sum())
        out[label] = {"trials": n, "SR": round(100.0 * float(success[mask].mean()), 2) if n else None}
    return out


def frozen_view(frozen, rays_m, goal_body, commands, *, fov=(-np.pi / 2, np.pi / 2), head_sweep_m=None) -> dict:
    """What the frozen failures saw and did at the end, medians over them.

    frozen: (T,) bool; rays_m: (T, R) m, the newest observed rays, fan over ``fov`` rad with
    the heading at its centre; goal_body: (T, 2) m, the observed goal in the robot frame;
    commands: (T, W, 3) the saturated commands over the freeze window. With no frozen trial
    every statistic is None.
    """
    frozen = np.asarray(frozen, bool)
    n = int(frozen.sum())
    out = {"frozen": n, "head_sweep_m": None if head_sweep_m is None else round(float(head_sweep_m), 3)}
    keys = ("centre_rays_m", "nearest_front_ray_m", "nearest_ray_m", "goal_dist_m", "goal_off_heading_deg",
            "goal_within_45deg_share", "mean_abs_command", "max_abs_command")
    if n == 0:
        return {**out, **{k: None for k in keys}}
    rays = np.asarray(rays_m, np.float64)[frozen]
    angles = np.linspace(fov[0], fov[1], rays.shape[-1])
    centre = np.argsort(np.abs(angles))[:3]
    front = np.abs(angles) <= np.pi / 4 + 1e-6
    goal = np.asarray(goal_body, np.float64)[frozen]
    off = np.degrees(np.abs(np.arctan2(goal[:, 1], goal[:, 0])))
    cmd = np.abs(np.asarray(commands, np.float64)[frozen])  # (n, W, 3)
    r = lambda x: round(float(x), 3)  # noqa: E731
    per_axis = lambda x: dict(zip(("cx", "cy", "cyaw"), (r(v) for v in np.median(x, axis=0))))  # noqa: E731
    return {**out, "centre_rays_m": r(np.median(rays[:, centre].mean(-1))),
            "nearest_front_ray_m": r(np.median(rays[:, front].min(-1))), "nearest_ray_m": r(np.median(rays.min(-1))),
            "goal_dist_m": r(np.median(np.linalg.norm(goal, axis=-1))), "goal_off_heading_deg": r(np.median(off)),
            "goal_within_45deg_share": r(np.mean(off <= 45.0)),
            "mean_abs_command": per_axis(cmd.mean(1)), "max_abs_command": per_axis(cmd.max(1))}


def head_sweep(cfg) -> float:
    """m: how far the expanded collision shape reaches ahead of the trunk centre."""
    from seanav_jax.envs.base import body_circles

    centers, radii = body_circles(cfg.env, expanded=True)
    return float(np.max(centers[:, 0] + radii))


def flat_seeds(tree):
    """Every leaf of (S, N, ...) as a NumPy array of (S * N, ...): seeds and trials in one axis."""
    return jax.tree.map(lambda x: np.asarray(x).reshape((-1,) + np.shape(x)[2:]), tree)


def failure_runner(cfg, horizon_s: float, action_noise: float = 0.0):
    """A jitted ``run(params_S, scenes_SN, trials_SN, keys_S)`` -> (TrialOutcome (S, N),
    positions (S, N, M, 2) and saturated commands (S, N, M, 3) every SAMPLE_EVERY steps, final
    positions (S, N, 2), final Observation (S, N, ...)): the rollout of
    ``evaluate.make_trial_runner`` (``action_noise`` as there), with the trunk's positions and
    commands kept. One function per (cfg, horizon, noise), however they are passed (8 and
    8.0, the noise given or left out), so that a second call reuses its traced and compiled
    program, as evaluate's callers keep theirs."""
    return _failure_runner(cfg, float(horizon_s), float(action_noise))


@functools.lru_cache(maxsize=4)
def _failure_runner(cfg, horizon_s: float, action_noise: float):
    from seanav_jax.experiments.evaluate import seed_rollout

    one_seed = seed_rollout(cfg, horizon_s, record=lambda s: (s.data.qpos[:, :2], s.prev_action),
                            action_noise=action_noise)

    def run(params, scenes, trials, key):
        outcome, states, (xy, cmd) = one_seed(params, scenes, trials, key)
        every = lambda x: jnp.swapaxes(x[SAMPLE_EVERY - 1::SAMPLE_EVERY], 0, 1)  # noqa: E731
        return outcome, every(xy), every(cmd), states.data.qpos[:, :2], states.obs

    return jax.jit(jax.vmap(run))


def failure_report(params, cfg, difficulties, trials: int, seeds: int, horizon_s: float, seed: int,
                   freeze_s: float, near: float, action_noise: float = 0.0, arena_gap: float = ARENA_GAP,
                   traps: int | None = None, first_seed: int = 0) -> dict:
    """Per difficulty: SR (%), ``classify``'s counts and the looping failures' count, summed
    over the evaluation seeds (first_seed .. first_seed + seeds - 1, as evaluate's), with
    ``by_detour``, ``suite_sha`` and ``failed_trials``."""
    from seanav_jax.envs import geometry
    from seanav_jax.envs.scenes import N_WALLS
    from seanav_jax.experiments.evaluate import difficulty_suites

    run = failure_runner(cfg, horizon_s, action_noise)
    freeze_steps = max(1, int(round(freeze_s / cfg.env.dt / SAMPLE_EVERY)))
    loop_steps = max(1, int(round(LOOP_WINDOW_S / cfg.env.dt / SAMPLE_EVERY)))
    n_policy = jax.tree.leaves(params)[0].shape[0]
    p = jax.tree.map(lambda x: x[jnp.arange(seeds) % n_policy], params)
    sdf = jax.jit(jax.vmap(jax.vmap(geometry.obstacle_sdf)))
    out = {}
    for d in difficulties:
        scenes, trials_, _ = difficulty_suites(d, trials, seeds, cfg.env.scene, arena_gap, traps, first_seed)
        outcome, xy, cmd, end, obs = jax.device_get(run(p, scenes, trials_, jax.random.split(jax.random.PRNGKey(seed), seeds)))
        end_sdf = np.asarray(sdf(jnp.asarray(end), scenes.obstacles))
        host_scenes, host_trials = flat_seeds(jax.device_get((scenes, trials_)))
        kinds = obstacle_kinds(host_scenes.obstacles, N_WALLS)
        fell = np.broadcast_to(np.asarray(outcome.fell), np.shape(outcome.success))
        success, collided, xy, cmd, end_sdf, fell, obs = flat_seeds(
            (outcome.success, outcome.collided, xy, cmd, end_sdf, fell, obs))
        counts = classify(success, collided, xy, end_sdf, kinds, freeze_steps=freeze_steps, near=near, fell=fell)
        frozen = frozen_mask(success, xy, freeze_steps)
        looping = looping_mask(success, xy, frozen, loop_steps)
        view = frozen_view(frozen, np.exp(obs.rays[:, -1]), obs.goal, cmd[:, -freeze_steps:],
                           fov=cfg.env.sensor.fov, head_sweep_m=head_sweep(cfg))
        ratios = detour_ratios(host_scenes, host_trials)
        out[d] = {"SR": round(100.0 * float(np.mean(success)), 2), "seeds": seeds, **counts,
                  "looping": int(looping.sum()), "frozen_view": view,
                  "by_detour": sr_by_detour(success, ratios),
                  "suite_sha": suite_fingerprint(host_scenes, host_trials),
                  "failed_trials": failed_trial_list(success, frozen, looping, end_kinds(end_sdf, kinds, near),
                                                     ratios, trials)}
    return out


def format_report(report: dict) -> str:
    lines = [f"{'':<8}{'SR':>7}{'fail':>6}{'frozen':>8}{'looping':>9}{'collided':>10}{'fell':>6}  failures ending near: "
             + ", ".join(END_KINDS) + "  (frozen ones)"]
    for d, r in report.items():
        if d == "provenance":
            continue
        near = " / ".join(f"{r['end_near'][k]} ({r['frozen_end_near'][k]})" for k in END_KINDS)
        lines.append(f"{d:<8}{r['SR']:7.2f}{r['failures']:6d}{r['frozen']:8d}{r['looping']:9d}{r['collided']:10d}"
                     f"{r['fell']:6d}  {near}")
    for d, r in report.items():
        v = r.get("frozen_view") if d != "provenance" else None
        if v and v["frozen"]:
            c, m = v["mean_abs_command"], v["max_abs_command"]
            lines.append(f"{d:<8}frozen, medians: centre rays {v['centre_rays_m']:.2f} m, nearest within 45 deg "
                         f"{v['nearest_front_ray_m']:.2f} m (head sweeps {v['head_sweep_m']:.3f} m), nearest "
                         f"{v['nearest_ray_m']:.2f} m; goal {v['goal_dist_m']:.1f} m, {v['goal_off_heading_deg']:.0f} deg "
                         f"off ({100 * v['goal_within_45deg_share']:.0f} % within 45); |command| mean (max) "
                         + ", ".join(f"{k} {c[k]:.2f} ({m[k]:.2f})" for k in ("cx", "cy", "cyaw")))
    for d, r in report.items():
        if d != "provenance" and "by_detour" in r:
            bins = ", ".join(f"{k}: {'-' if v['SR'] is None else format(v['SR'], '.0f')} ({v['trials']})"
                             for k, v in r["by_detour"].items())
            lines.append(f"{d:<8}SR by detour ratio (trials): {bins}")
    return "\n".join(lines)


def build_parser() -> ArgumentParser:
    from seanav_jax.experiments.evaluate import RANDOMIZATION

    p = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", default=str(SHIPPED_POLICY), help=POLICY_HELP)
    add_policy_seed_flag(p, "sort the failures of")
    p.add_argument("--difficulty", default="hard", help="comma-separated: easy, medium, hard (default hard)")
    p.add_argument("--trials", type=int, default=100, help="trials per seed (default 100)")
    p.add_argument("--seeds", type=int, default=1, help="evaluation seeds (default 1)")
    add_first_seed_flag(p)
    p.add_argument("--horizon", type=float, default=20.0, help="seconds per trial (default 20)")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of the rollouts' noise (as evaluate's --seed)")
    p.add_argument("--freeze-s", type=float, default=4.0, help="a failure is frozen if it moved < 0.1 m in its last S s")
    p.add_argument("--near", type=float, default=0.6, help="m: how close the end must be to count as near something")
    p.add_argument("--action-noise", type=float, default=0.0, metavar="S",
                   help="as evaluate's: S x the policy's std of Gaussian noise on its mean command (default 0)")
    p.add_argument("--arena-gap", type=float, default=ARENA_GAP, metavar="M",
                   help=f"m kept between the arenas' boxes and pillars (as evaluate's --arena-gap; default {ARENA_GAP:g})")
    p.add_argument("--traps", type=int, default=None, metavar="N",
                   help="U/L wall traps per arena (as evaluate's --traps; default: the difficulty's own)")
    p.add_argument("--randomization", choices=RANDOMIZATION, default="on",
                   help="as evaluate's: Table 5's noise and friction/mass draws on as in training (default) or off")
    p.add_argument("--json", default=None, metavar="OUT", help="write the report JSON here")
    return p


def main(argv=None) -> int:
    from seanav_jax.envs.scenes import DIFFICULTIES
    from seanav_jax.experiments.evaluate import action_noise_error, arena_gap_error, traps_error, with_randomization

    args = build_parser().parse_args(argv)
    difficulties = parse_list(args.difficulty, tuple(DIFFICULTIES), "--difficulty")
    for flag, value in (("--trials", args.trials), ("--seeds", args.seeds)):
        if value < 1:
            fail(f"{flag} {value}: must be a positive integer", PROG)
    for flag, value in (("--horizon", args.horizon), ("--freeze-s", args.freeze_s), ("--near", args.near)):
        if not (value > 0 and np.isfinite(value)):
            fail(f"{flag} {value}: must be a positive number of {'m' if flag == '--near' else 's'}", PROG)
    if error := action_noise_error(args.action_noise) or first_seed_error(args.first_seed):
        fail(error, PROG)
    if error := arena_gap_error(args.arena_gap) or traps_error(args.traps):
        fail(error, PROG)
    if args.freeze_s > args.horizon:
        fail(f"--freeze-s {args.freeze_s} is longer than --horizon {args.horizon}", PROG)
    params, cfg, trained = load_policy_seeds_or_fail(args.policy, args.policy_seed)
    cfg = with_randomization(cfg, args.randomization)
    t0 = time.time()
    try:
        report = failure_report(params, cfg, difficulties, args.trials, args.seeds, args.horizon, args.seed,
                                args.freeze_s, args.near, args.action_noise, args.arena_gap, args.traps,
                                args.first_seed)
    except ValueError as e:
        fail(str(e), PROG)
    report["provenance"] = {**provenance(time.time() - t0, policy=args.policy, policy_seed=args.policy_seed),
                            "seed": args.seed, "first_seed": args.first_seed, "freeze_s": args.freeze_s,
                            "near_m": args.near,
                            "action_noise": args.action_noise, "arena_gap_m": args.arena_gap, "traps": args.traps,
                            "randomization": args.randomization,
                            # the policy file's own: which run, commit and card made it (as evaluate's)
                            "training": trained or None}
    print(format_report(report))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
