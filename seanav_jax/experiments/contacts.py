"""Where and how trials first touch an obstacle: the evaluator's trials, seen at their first contact.

    python -m seanav_jax.experiments.contacts [--policy PATH] [--difficulty hard] [--trials 100]
        [--seeds 1] [--horizon 20] [--seed 0] [--shapes footprint,policy] [--randomization on|off]
        [--json OUT]

The trials are ``evaluate``'s (same arenas, policy seeds and noise for the same --seed). The
trunk's pose is kept at every control step, and the contacts of each scored shape
(``evaluate --collision-shape``: the policy's own expanded shape, the default one, or the
physical footprint) are found afterwards, so one rollout serves every shape. A contact is a
step before the goal is reached at which a circle of the shape touches an obstacle (comes
within the env's ``CONTACT_TOL`` of it), as the evaluator's CR counts them, so ``touched`` is
evaluate's CR for that shape.

For each shape and difficulty, over the trials that touched (at their first contact step):

  circle       which circle touched first (rear, middle, head: the circles by body x);
  bearing      where the touching circle's nearest obstacle point lies from the trunk centre,
               in degrees off the heading, binned by |bearing| in 30-degree steps, and how many
               lie outside the ray fan (``sensor.fov``), which the policy cannot see;
  at_contact   medians of the body-frame velocity (vx, |vy|, |yaw rate|) and of the command
               executed on the step before;
  nearest_ray  median of the nearest ray the policy observed half a second before the contact;
  contact_s    median seconds the trial spent in contact before it ended or reached the goal.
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

from seanav_jax.envs.base import CONTACT_TOL
from seanav_jax.envs.scenes import ARENA_GAP
from seanav_jax.experiments.cli import ArgumentParser, add_policy_seed_flag, fail, load_policy_seeds_or_fail, parse_list
from seanav_jax.io.policy import POLICY_HELP, SHIPPED_POLICY
from seanav_jax.io.provenance import provenance

PROG = "python -m seanav_jax.experiments.contacts"
BEARING_EDGES_DEG = (0, 30, 60, 90, 120, 150, 180)
LOOK_BACK_S = 0.5  # s before the contact at which nearest_ray is read


def circle_names(circle_x) -> list[str]:
    """'rear', 'middle' ..., 'head' for circles at body x positions ``circle_x`` (m)."""
    order = np.argsort(np.argsort(circle_x))
    last = len(circle_x) - 1
    return ["rear" if o == 0 else "head" if o == last else "middle" for o in order]


def circle_contacts(poses: jax.Array, obstacles, centers, radii) -> tuple[jax.Array, jax.Array]:
    """Clearance and bearing of each circle along one trajectory.

    poses (T, 3): x, y (m), yaw (rad); centers (C, 2) m in the body frame; radii (C,) m.
    Returns clearance (T, C) m (below ``CONTACT_TOL``: the circle touches) to the nearest
    obstacle, and the bearing (T, C) rad, off the heading, of that obstacle's nearest
    surface point seen from the trunk centre.
    """
    from seanav_jax.envs import geometry, sensors

    def one(pose):
        world = pose[:2] + sensors.body_to_world(jnp.asarray(centers), pose[2])  # (C, 2)
        sdf = geometry.obstacle_sdf(world, obstacles)  # (C, K)
        k = jnp.argmin(sdf, axis=-1)  # (C,)
        d = jnp.take_along_axis(sdf, k[:, None], -1)[:, 0]
        n = jnp.take_along_axis(geometry.obstacle_normals(world, obstacles), k[:, None, None], 1)[:, 0]
        point = world - d[:, None] * n  # nearest surface point (C, 2)
        rel = sensors.world_to_body(point - pose[:2], pose[2])
        return d - jnp.asarray(radii), jnp.arctan2(rel[:, 1], rel[:, 0])

    return jax.vmap(one)(poses)


def first_contact_summary(clearance, bearing, active, body_vel, commands, nearest_ray, success, *,
                          names, fov, dt: float, look_back: int) -> dict:
    """The report of one shape over N trials (host arrays).

    clearance, bearing (N, T, C) as ``circle_contacts``; active (N, T) steps before the goal;
    body_vel (N, T, 3) vx, vy (m/s), yaw rate (rad/s) in the body frame; commands (N, T, 3)
    executed at each step; nearest_ray (N, T) m as observed; success (N,).
    """
    touch = (clearance < CONTACT_TOL).any(-1) & active  # (N, T), as the env scores a contact
    touched = touch.any(1)
    out = {"trials": int(touched.size), "touched": round(100.0 * float(touched.mean()), 2),
           "touched_and_succeeded": round(100.0 * float((touched & success).mean()), 2)}
    idx = np.flatnonzero(touched)
    t = np.argmax(touch, 1)[idx]
    circle = np.argmin(clearance[idx, t], -1)
    deg = np.degrees(bearing[idx, t, circle])
    lo, hi = np.degrees(fov)
    counts = np.histogram(np.abs(deg), bins=BEARING_EDGES_DEG)[0]
    out["circle"] = {n: int(np.sum(names[circle] == n)) for n in dict.fromkeys(map(str, names))}
    out["bearing_deg"] = {f"{a}-{z}": int(c) for a, z, c in zip(BEARING_EDGES_DEG[:-1], BEARING_EDGES_DEG[1:], counts)}
    out["outside_fan"] = int(np.sum((deg < lo) | (deg > hi)))
    med = lambda x: round(float(np.median(x)), 3) if len(idx) else None  # noqa: E731
    v, c = body_vel[idx, t], commands[idx, np.maximum(t - 1, 0)]
    out["at_contact"] = {"vx": med(v[:, 0]), "abs_vy": med(np.abs(v[:, 1])), "abs_yaw_rate": med(np.abs(v[:, 2])),
                         "cx": med(c[:, 0]), "abs_cy": med(np.abs(c[:, 1])), "abs_cyaw": med(np.abs(c[:, 2]))}
    out["nearest_ray_m"] = med(nearest_ray[idx, np.maximum(t - look_back, 0)])
    out["contact_s"] = med(touch[idx].sum(1) * dt)
    return out


@functools.lru_cache(maxsize=4)
def pose_runner(cfg, horizon_s: float):
    """A jitted ``run(params_S, scenes_SN, trials_SN, keys_S)`` -> (TrialOutcome (S, N), and
    per step (S, T, N, ...): pose (x, y, yaw), world velocity (vx, vy, yaw rate), the command
    executed, the nearest observed ray (m))."""
    from seanav_jax.experiments.evaluate import seed_rollout

    def record(s):
        return s.data.qpos, s.data.qvel, s.prev_action, jnp.exp(jnp.min(s.obs.rays[:, -1], axis=-1))

    one_seed = seed_rollout(cfg, horizon_s, record=record)

    def run(params, scenes, trials, key):
        outcome, _, log = one_seed(params, scenes, trials, key)
        return outcome, log

    return jax.jit(jax.vmap(run))


def contact_report(params, cfg, difficulties, shapes, trials: int, seeds: int, horizon_s: float, seed: int,
                   arena_gap: float = ARENA_GAP) -> dict:
    """Per difficulty, per shape: ``first_contact_summary`` of evaluate's trials, plus SR (%)."""
    from seanav_jax.envs.base import body_circles
    from seanav_jax.envs.sensors import world_to_body
    from seanav_jax.experiments.evaluate import SHAPE_FIELDS, difficulty_suites, with_collision_shape
    from seanav_jax.experiments.failures import flat_seeds

    run = pose_runner(cfg, horizon_s)
    n_policy = jax.tree.leaves(params)[0].shape[0]
    p = jax.tree.map(lambda x: x[jnp.arange(seeds) % n_policy], params)
    per_trial = jax.jit(jax.vmap(circle_contacts, in_axes=(0, 0, None, None)))
    dt = cfg.env.dt
    out = {}
    for d in difficulties:
        scenes, trials_, _ = difficulty_suites(d, trials, seeds, cfg.env.scene, arena_gap)
        outcome, log = jax.device_get(run(p, scenes, trials_, jax.random.split(jax.random.PRNGKey(seed), seeds)))
        qpos, qvel, cmd, ray = (np.swapaxes(x, 1, 2) for x in log)  # (S, N, T, ...)
        qpos, qvel, cmd, ray, success, t_goal = flat_seeds((qpos, qvel, cmd, ray, outcome.success, outcome.time_to_goal))
        body_v = np.concatenate([np.asarray(world_to_body(jnp.asarray(qvel[..., :2]), jnp.asarray(qpos[..., 2]))),
                                 qvel[..., 2:]], -1)
        steps = np.arange(qpos.shape[1])[None]
        active = steps < np.round(t_goal / dt)[:, None]  # as evaluate: the step that reaches the goal still counts
        obstacles = flat_seeds(jax.device_get(scenes)).obstacles
        out[d] = {"SR": round(100.0 * float(np.mean(success)), 2), "seeds": seeds}
        for shape in shapes:
            body = with_collision_shape(cfg, shape).env
            centers, radii = body_circles(body, expanded=True)
            clearance, bearing = jax.device_get(per_trial(jnp.asarray(qpos), obstacles, centers, radii))
            out[d][shape] = first_contact_summary(
                np.asarray(clearance), np.asarray(bearing), active, body_v, cmd, ray, success,
                names=np.asarray(circle_names(body.body.circle_x)), fov=cfg.env.sensor.fov, dt=dt,
                look_back=int(round(LOOK_BACK_S / dt)))
            out[d][shape]["shape_m"] = {f: getattr(body.body, f) for f in SHAPE_FIELDS}
    return out


def format_report(report: dict) -> str:
    lines = []
    for d, r in report.items():
        if d == "provenance":
            continue
        for shape, s in r.items():
            if not isinstance(s, dict):
                continue
            a = s["at_contact"]
            circles = ", ".join(f"{k} {v}" for k, v in s["circle"].items())
            bins = ", ".join(f"{k}: {v}" for k, v in s["bearing_deg"].items())
            n = sum(s["circle"].values())
            lines.append(f"{d:<7}{shape:<10} SR {r['SR']:.2f}  touched {s['touched']:.2f} % "
                         f"({s['touched_and_succeeded']:.2f} % also succeeded); first contact by {circles}")
            lines.append(f"{'':<17} |bearing| deg {bins}; outside the ray fan {s['outside_fan']} of {n}")
            if n:
                lines.append(f"{'':<17} medians at contact: vx {a['vx']:.2f}, |vy| {a['abs_vy']:.2f} m/s, |yaw rate| "
                             f"{a['abs_yaw_rate']:.2f} rad/s; command cx {a['cx']:.2f}, |cy| {a['abs_cy']:.2f}, "
                             f"|cyaw| {a['abs_cyaw']:.2f}; nearest ray {LOOK_BACK_S:g} s before "
                             f"{s['nearest_ray_m']:.2f} m; in contact {s['contact_s']:.2f} s")
    return "\n".join(lines)


def build_parser() -> ArgumentParser:
    from seanav_jax.experiments.evaluate import COLLISION_SHAPES, RANDOMIZATION

    p = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", default=str(SHIPPED_POLICY), help=POLICY_HELP)
    add_policy_seed_flag(p, "replay")
    p.add_argument("--difficulty", default="hard", help="comma-separated: easy, medium, hard (default hard)")
    p.add_argument("--shapes", default="footprint,policy",
                   help=f"comma-separated shapes to score: {', '.join(COLLISION_SHAPES)} (default footprint,policy)")
    p.add_argument("--trials", type=int, default=100, help="trials per seed (default 100)")
    p.add_argument("--seeds", type=int, default=1, help="evaluation seeds (default 1)")
    p.add_argument("--horizon", type=float, default=20.0, help="seconds per trial (default 20)")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of the rollouts' noise (as evaluate's --seed)")
    p.add_argument("--arena-gap", type=float, default=ARENA_GAP, metavar="M",
                   help=f"m kept between the arenas' boxes and pillars (as evaluate's --arena-gap; default {ARENA_GAP:g})")
    p.add_argument("--randomization", choices=RANDOMIZATION, default="on",
                   help="as evaluate's: Table 5's noise and friction/mass draws on as in training (default) or off")
    p.add_argument("--json", default=None, metavar="OUT", help="write the report JSON here")
    return p


def main(argv=None) -> int:
    from seanav_jax.envs.scenes import DIFFICULTIES
    from seanav_jax.experiments.evaluate import COLLISION_SHAPES, arena_gap_error, with_randomization

    args = build_parser().parse_args(argv)
    difficulties = parse_list(args.difficulty, tuple(DIFFICULTIES), "--difficulty")
    shapes = parse_list(args.shapes, COLLISION_SHAPES, "--shapes")
    for flag, value in (("--trials", args.trials), ("--seeds", args.seeds)):
        if value < 1:
            fail(f"{flag} {value}: must be a positive integer", PROG)
    if not (args.horizon > 0 and np.isfinite(args.horizon)):
        fail(f"--horizon {args.horizon}: must be a positive number of s", PROG)
    if error := arena_gap_error(args.arena_gap):
        fail(error, PROG)
    out = Path(args.json) if args.json else None
    if out is not None and out.is_dir():
        fail(f"--json {out} is a directory; give a file path", PROG)
    params, cfg, _ = load_policy_seeds_or_fail(args.policy, args.policy_seed)
    if cfg.env.tier != "base":
        fail(f"{args.policy} is a {cfg.env.tier}-tier policy; contacts replays the base tier only", PROG)
    cfg = with_randomization(cfg, args.randomization)
    t0 = time.time()
    try:
        report = contact_report(params, cfg, difficulties, shapes, args.trials, args.seeds, args.horizon, args.seed,
                                args.arena_gap)
    except ValueError as e:
        fail(str(e), PROG)
    report["provenance"] = {**provenance(time.time() - t0, policy=args.policy, policy_seed=args.policy_seed),
                            "seed": args.seed, "arena_gap_m": args.arena_gap, "look_back_s": LOOK_BACK_S,
                            "randomization": args.randomization}
    print(format_report(report))
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(report, indent=1) + "\n")
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
