"""Record policy rollouts to an MCAP file that Foxglove opens as is.

    python -m seanav_jax.experiments.record --difficulty hard --trials 3 --out runs/hard.mcap

The trials run one after another on the simulated clock: trial k starts one control step
after trial k-1 ended (success or horizon), and every message is stamped with simulated
time. The rollout runs as jitted chunks of ``--chunk-steps`` control steps; each chunk is
written and dropped, so a long recording never sits in memory. Trial k with the same
``--seed`` is the evaluator's trial k (``evaluate --seeds 1``): the same arena, start,
goal and noise.

Topics (JSON; schemas in ``seanav_jax.io.foxglove``):
  /scan       foxglove.LaserScan       the 31 true ray distances (m), frame base_link, every step
  /robot      foxglove.PoseInFrame     trunk pose in world, every step
  /tf         foxglove.FrameTransform  world -> base_link, every step
  /goal       foxglove.PoseInFrame     the goal, once per trial
  /cmd_vel    seanav.VelocityCommand   saturated command (cx, cy, cyaw) and the policy mean, every step
  /obstacles  foxglove.SceneUpdate     boxes (cubes) and pillars (cylinders), per trial (every step if they move)
  /markers    foxglove.SceneUpdate     trunk box and goal disc (radius d_sigma), per trial
  /metrics    seanav.StepMetrics       reward per term, contact, goal distance, trial state, every step
  /trial      seanav.TrialOutcome      how the trial ended, once per trial
A trial of n steps holds n + 1 /robot, /scan and /tf messages (the start and every step's
result, at t0 + i dt), n /cmd_vel (at the time each command is issued) and n /metrics.
"""
from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Iterator, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from mcap.writer import CompressionType, Writer

from seanav_jax.config import TrainConfig
from seanav_jax.envs.base import BaseNavEnv
from seanav_jax.envs.scenes import N_WALLS
from seanav_jax.envs.types import Scene, Trial
from seanav_jax.experiments.cli import ArgumentParser, fail, load_policy_or_fail
from seanav_jax.experiments.evaluate import (DIFFICULTY_NAMES, TrialOutcome, difficulty_suites, file_suites,
                                             initial_outcome, trial_step)
from seanav_jax.io import foxglove as fx
from seanav_jax.io.policy import POLICY_HELP, SHIPPED_POLICY
from seanav_jax.io.provenance import provenance

TOPICS = {
    "/scan": "foxglove.LaserScan",
    "/robot": "foxglove.PoseInFrame",
    "/tf": "foxglove.FrameTransform",
    "/goal": "foxglove.PoseInFrame",
    "/cmd_vel": "seanav.VelocityCommand",
    "/obstacles": "foxglove.SceneUpdate",
    "/markers": "foxglove.SceneUpdate",
    "/metrics": "seanav.StepMetrics",
    "/trial": "seanav.TrialOutcome",
}
WORLD, BASE = "world", "base_link"
OBSTACLE_HEIGHT = 0.5  # m, drawn height of the (infinitely extruded) obstacles
TRUNK_THICKNESS = 0.12  # m, the trunk box of envs/assets.py (2 * hz)
DEFAULT_CHUNK_STEPS = 250  # control steps per compiled chunk (5 s at 50 Hz)


class StepRecords(NamedTuple):
    """Consecutive control steps of one trial, leading axis T (one entry per step).

    pose: (T, 3) x, y (m), yaw (rad) after the step. ranges: (T, R) true ray distances (m)
    after the step. command: (T, 3) saturated command the step executed (cx, cy m/s, cyaw
    rad/s); action: (T, 3) the policy mean it came from. reward: (T,); terms: name -> (T,).
    collision / collision_physical: (T,) bool, contact of the expanded shape / the one the
    reward counts. goal_dist (m), speed (m/s): (T,). outcome: TrialOutcome, leaves (T,),
    after the step. obstacle_center: (T, K, 2) m.
    """

    pose: Any
    ranges: Any
    command: Any
    action: Any
    reward: Any
    terms: dict
    collision: Any
    collision_physical: Any
    goal_dist: Any
    speed: Any
    outcome: TrialOutcome
    obstacle_center: Any


class ChunkRunner(NamedTuple):
    """Jitted pieces of a chunked rollout of one trial.

    reset(key, scene, trial) -> EnvState; view(state) -> (pose (3,), ranges (R,));
    run(params, state, outcome, t0) -> (state, outcome, StepRecords of chunk_steps steps
    t0, t0 + 1, ...).
    """

    env: BaseNavEnv
    reset: Any
    view: Any
    run: Any
    chunk_steps: int


def true_ranges(env: BaseNavEnv, state) -> jax.Array:
    """The noise-free ray distances (m), (R,), from the trunk at its current pose."""
    return env._rays(state.data.qpos, state.scene.obstacles)[0]


@functools.lru_cache(maxsize=4)
def make_chunk_runner(cfg: TrainConfig, chunk_steps: int = DEFAULT_CHUNK_STEPS) -> ChunkRunner:
    """Compile-once pieces that roll one trial forward ``chunk_steps`` steps at a time
    (cached per config, so recordings in one process share the compiled chunk)."""
    env = BaseNavEnv(cfg.env)

    def record(s2, outcome, tr) -> StepRecords:
        return StepRecords(
            pose=s2.data.qpos, ranges=true_ranges(env, s2), command=s2.prev_action, action=tr.action,
            reward=tr.reward, terms=tr.terms, collision=tr.metrics["collision_expanded"] > 0,
            collision_physical=tr.metrics["collision"] > 0, goal_dist=tr.metrics["goal_dist"],
            speed=tr.metrics["speed"], outcome=outcome, obstacle_center=s2.scene.obstacles.center)

    def run(params, state, outcome, t0):
        def body(carry, t):
            s, o = carry
            s2, o2, tr = trial_step(env, params, s, o, t)
            return (s2, o2), record(s2, o2, tr)

        (state, outcome), recs = jax.lax.scan(body, (state, outcome), t0 + jnp.arange(chunk_steps))
        return state, outcome, recs

    view = lambda s: (s.data.qpos, true_ranges(env, s))
    return ChunkRunner(env, jax.jit(env.reset_to), jax.jit(view), jax.jit(run), chunk_steps)


def iter_trial_chunks(runner: ChunkRunner, params, state, n_steps: int, horizon_s: float
                      ) -> Iterator[tuple[int, StepRecords, bool]]:
    """Roll one trial from ``state`` -> (first step index, StepRecords as numpy, ended).

    The trial ends at its first step within d_sigma of the goal or after ``n_steps``;
    steps after the end are dropped, so the chunks concatenate to exactly the trial.
    Only one chunk is alive at a time.
    """
    outcome = initial_outcome(horizon_s)
    t = 0
    while t < n_steps:
        state, outcome, recs = runner.run(params, state, outcome, jnp.int32(t))
        recs = jax.device_get(recs)
        n = min(runner.chunk_steps, n_steps - t)
        hit = np.flatnonzero(np.asarray(recs.outcome.success[:n]))
        n = int(hit[0]) + 1 if hit.size else n
        yield t, jax.tree.map(lambda x: x[:n], recs), bool(hit.size) or t + n == n_steps
        t += n
        if hit.size:
            return


# ----------------------------------------------------------------------------- MCAP writing


class Recording(NamedTuple):
    """An open MCAP writer, its channel id per topic, and the per-topic sequence counters."""

    writer: Writer
    channels: dict
    sequence: dict


def open_recording(stream, metadata: dict[str, str]) -> Recording:
    """Start an MCAP file on a binary ``stream``: one JSON-schema per schema name, one channel per topic."""
    writer = Writer(stream, compression=CompressionType.ZSTD)
    writer.start(profile="", library="seanav_jax")
    schema_ids = {name: writer.register_schema(name=name, encoding="jsonschema", data=fx.schema_bytes(name))
                  for name in sorted(set(TOPICS.values()))}
    channels = {topic: writer.register_channel(topic=topic, message_encoding="json", schema_id=schema_ids[name])
                for topic, name in TOPICS.items()}
    writer.add_metadata("seanav", metadata)
    return Recording(writer, channels, {topic: 0 for topic in TOPICS})


def write_message(rec: Recording, topic: str, t_ns: int, message: dict) -> None:
    """One JSON message on ``topic`` logged and published at simulated time ``t_ns``."""
    rec.writer.add_message(rec.channels[topic], log_time=int(t_ns), publish_time=int(t_ns),
                           data=json.dumps(message, separators=(",", ":")).encode(), sequence=rec.sequence[topic])
    rec.sequence[topic] += 1


def _trunk_z(cfg: TrainConfig) -> float:
    return cfg.env.body.height - TRUNK_THICKNESS / 2


def obstacle_entities(t_ns: int, scene: Scene, centers=None) -> list[dict]:
    """SceneEntities of the active obstacles of ``scene`` (numpy leaves, no batch axis):
    walls (the first slots) grey, boxes orange, pillars blue; ``centers`` (K, 2) overrides."""
    ob = scene.obstacles
    centers = np.asarray(ob.center if centers is None else centers)
    out = []
    for k in np.flatnonzero(np.asarray(ob.active)):
        x, y = centers[k]
        pose = fx.planar_pose(x, y, float(ob.yaw[k]), OBSTACLE_HEIGHT / 2)
        if ob.is_circle[k]:
            prim = {"cylinders": [fx.cylinder(pose, 2 * float(ob.half[k, 0]), OBSTACLE_HEIGHT, fx.color(0.2, 0.45, 0.9))]}
            kind = "pillar"
        else:
            wall = k < N_WALLS
            size = (2 * float(ob.half[k, 0]), 2 * float(ob.half[k, 1]), OBSTACLE_HEIGHT)
            rgba = fx.color(0.55, 0.55, 0.55) if wall else fx.color(0.95, 0.55, 0.15)
            prim = {"cubes": [fx.cube(pose, size, rgba)]}
            kind = "wall" if wall else "box"
        out.append(fx.scene_entity(t_ns, WORLD, f"obstacle_{k}", metadata={"kind": kind}, **prim))
    return out


def _robot_messages(t_ns: int, pose, ranges, cfg: TrainConfig) -> dict[str, dict]:
    x, y, yaw = (float(v) for v in pose)
    s = cfg.env.sensor
    return {
        "/robot": {"timestamp": fx.stamp(t_ns), "frame_id": WORLD, "pose": fx.planar_pose(x, y, yaw)},
        "/tf": {"timestamp": fx.stamp(t_ns), "parent_frame_id": WORLD, "child_frame_id": BASE,
                "translation": fx.vector3(x, y, 0.0), "rotation": fx.yaw_quaternion(yaw)},
        "/scan": {"timestamp": fx.stamp(t_ns), "frame_id": BASE, "pose": fx.planar_pose(0.0, 0.0, 0.0, _trunk_z(cfg)),
                  "start_angle": float(s.fov[0]), "end_angle": float(s.fov[1]),
                  "ranges": [float(r) for r in ranges], "intensities": []},
    }


def write_trial_start(rec: Recording, t_ns: int, cfg: TrainConfig, scene: Scene, goal, pose, ranges) -> None:
    """The arena, markers, goal and the start state of a trial (numpy inputs, no batch axis)."""
    body = cfg.env.body
    write_message(rec, "/obstacles", t_ns, fx.scene_update(t_ns, obstacle_entities(t_ns, scene)))
    trunk = fx.scene_entity(t_ns, BASE, "trunk", frame_locked=True, cubes=[fx.cube(
        fx.planar_pose(0.0, 0.0, 0.0, _trunk_z(cfg)), (body.length, body.width, TRUNK_THICKNESS),
        fx.color(0.85, 0.85, 0.9, 0.9))])
    disc = fx.scene_entity(t_ns, WORLD, "goal_region", cylinders=[fx.cylinder(
        fx.planar_pose(float(goal[0]), float(goal[1]), 0.0, 0.01), 2 * cfg.env.d_sigma, 0.02,
        fx.color(0.1, 0.8, 0.3, 0.5))])
    write_message(rec, "/markers", t_ns, fx.scene_update(t_ns, [trunk, disc]))
    write_message(rec, "/goal", t_ns, {"timestamp": fx.stamp(t_ns), "frame_id": WORLD,
                                       "pose": fx.planar_pose(float(goal[0]), float(goal[1]))})
    for topic, msg in _robot_messages(t_ns, pose, ranges, cfg).items():
        write_message(rec, topic, t_ns, msg)


def write_steps(rec: Recording, t0_ns: int, step_ns: int, cfg: TrainConfig, trial_index: int, first_step: int,
                recs: StepRecords, ended: bool, scene: Scene | None = None) -> None:
    """Messages of steps first_step, first_step + 1, ... of a trial that started at t0_ns.

    Step i issues its command at t0 + i dt and its result is stamped t0 + (i + 1) dt. With
    ``scene`` given (moving obstacles), /obstacles is rewritten every step.
    """
    n = recs.reward.shape[0]
    names = list(recs.terms)
    for j in range(n):
        i = first_step + j
        t_cmd, t_res = t0_ns + i * step_ns, t0_ns + (i + 1) * step_ns
        cx, cy, cyaw = (float(v) for v in recs.command[j])
        write_message(rec, "/cmd_vel", t_cmd, {
            "timestamp": fx.stamp(t_cmd), "frame_id": BASE, "linear": fx.vector3(cx, cy, 0.0),
            "angular": fx.vector3(0.0, 0.0, cyaw), "policy_mean": [float(v) for v in recs.action[j]]})
        for topic, msg in _robot_messages(t_res, recs.pose[j], recs.ranges[j], cfg).items():
            write_message(rec, topic, t_res, msg)
        last = ended and j == n - 1
        write_message(rec, "/metrics", t_res, {
            "timestamp": fx.stamp(t_res), "trial": trial_index, "step": i, "reward": float(recs.reward[j]),
            "terms": {k: float(recs.terms[k][j]) for k in names}, "collision": bool(recs.collision[j]),
            "collision_physical": bool(recs.collision_physical[j]), "goal_dist": float(recs.goal_dist[j]),
            "speed": float(recs.speed[j]),
            "outcome": ("success" if recs.outcome.success[j] else "timeout") if last else "running"})
        if scene is not None:
            write_message(rec, "/obstacles", t_res,
                          fx.scene_update(t_res, obstacle_entities(t_res, scene, recs.obstacle_center[j])))


def trial_summary(trial_index: int, outcome: TrialOutcome, steps: int) -> dict:
    """The JSON-ready outcome of one trial (numpy scalars in ``outcome``)."""
    return {"trial": trial_index, "outcome": "success" if outcome.success else "timeout",
            "collided": bool(outcome.collided), "time_to_goal": float(outcome.time_to_goal),
            "path_length": float(outcome.path_length), "steps": int(steps)}


def record_trials(stream, params, cfg: TrainConfig, scenes: Scene, trials: Trial, key: jax.Array,
                  horizon_s: float = 20.0, chunk_steps: int = DEFAULT_CHUNK_STEPS,
                  metadata: dict[str, str] | None = None, runner: ChunkRunner | None = None) -> list[dict]:
    """Record trials one after another to the binary ``stream``; returns each trial's summary.

    params: one seed's policy (no seed axis). scenes / trials: leaves (N, ...). Trial k
    resets with ``jax.random.split(key, N)[k]``, as the evaluator does for one seed.
    """
    runner = runner or make_chunk_runner(cfg, chunk_steps)
    dt = cfg.env.dt
    step_ns = int(round(dt * fx.NS_PER_S))
    n_steps = int(round(horizon_s / dt))
    n = int(trials.goal.shape[0])
    keys = jax.random.split(key, n)
    rec = open_recording(stream, metadata or {})
    summaries = []
    t0_ns = 0
    for k in range(n):
        scene_k = jax.tree.map(lambda x: x[k], scenes)
        trial_k = jax.tree.map(lambda x: x[k], trials)
        state = runner.reset(keys[k], scene_k, trial_k)
        scene_np = jax.device_get(scene_k)
        moving = bool(np.any(np.abs(scene_np.obstacles.velocity[scene_np.obstacles.active]) > 0))
        pose, ranges = jax.device_get(runner.view(state))
        write_trial_start(rec, t0_ns, cfg, scene_np, np.asarray(trial_k.goal), pose, ranges)
        steps, outcome = 0, None
        for first, recs, ended in iter_trial_chunks(runner, params, state, n_steps, horizon_s):
            write_steps(rec, t0_ns, step_ns, cfg, k, first, recs, ended, scene_np if moving else None)
            steps = first + recs.reward.shape[0]
            outcome = jax.tree.map(lambda x: x[-1], recs.outcome)
        t_end = t0_ns + steps * step_ns
        summary = trial_summary(k, outcome, steps)
        write_message(rec, "/trial", t_end, {"timestamp": fx.stamp(t_end), **summary})
        summaries.append(summary)
        t0_ns = t_end + step_ns  # the next trial starts one control step later
    rec.writer.finish()
    return summaries


# ----------------------------------------------------------------------------- command line


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m seanav_jax.experiments.record", description=__doc__.split("\n\n")[0])
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--difficulty", choices=DIFFICULTY_NAMES, help="evaluation arenas of this difficulty")
    where.add_argument("--scene", metavar="FILE", help="a scene file, as evaluate --scene reads them (.json or a mesh)")
    p.add_argument("--trials", type=int, default=1, help="trials, recorded one after another (default 1)")
    p.add_argument("--out", required=True, metavar="FILE.mcap", help="the recording to write")
    p.add_argument("--policy", default=str(SHIPPED_POLICY), help=POLICY_HELP)
    p.add_argument("--policy-seed", type=int, default=0, help="which of the policy's seeds acts (default 0)")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of the rollouts' noise (as evaluate --seed)")
    p.add_argument("--horizon", type=float, default=20.0, help="seconds per trial at most (default 20)")
    p.add_argument("--chunk-steps", type=int, default=DEFAULT_CHUNK_STEPS,
                   help=f"control steps per compiled chunk; bounds memory (default {DEFAULT_CHUNK_STEPS})")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.trials < 1 or args.chunk_steps < 1 or not (math.isfinite(args.horizon) and args.horizon > 0):
        fail("--trials and --chunk-steps must be >= 1 and --horizon a number of seconds > 0")
    out = Path(args.out)
    if out.is_dir():
        fail(f"--out {out} is a directory; give a file path such as {out / 'rollout.mcap'}")
    if out.exists() and not args.overwrite:
        fail(f"--out {out} exists; pass --overwrite to replace it")
    params, cfg, _ = load_policy_or_fail(args.policy, args.policy_seed)
    if args.difficulty:
        scenes, trials, _ = difficulty_suites(args.difficulty, args.trials, 1, cfg.env.scene)
        label = args.difficulty
    else:
        from seanav_jax.envs.scene_file import SceneFormatError
        try:
            label, scenes, trials, _ = file_suites(args.scene, args.trials, 1, cfg.env.scene)
        except SceneFormatError as e:
            fail(str(e))
    scenes, trials = jax.tree.map(lambda x: x[0], (scenes, trials))
    one = jax.tree.map(lambda x: x[args.policy_seed], params)
    key = jax.random.split(jax.random.PRNGKey(args.seed), 1)[0]  # evaluation seed 0's key (evaluate_policy)
    t0 = time.time()
    meta = {"policy": str(args.policy), "policy_seed": str(args.policy_seed), "scene": label,
            "trials": str(args.trials), "horizon_s": str(args.horizon), "seed": str(args.seed),
            "config": json.dumps(dataclasses.asdict(cfg))}
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f".{out.name}.partial")
    try:
        with open(partial, "wb") as f:
            summaries = record_trials(f, one, cfg, scenes, trials, key, args.horizon, args.chunk_steps, meta)
        os.replace(partial, out)
    finally:
        if partial.exists():
            partial.unlink()
    ok = sum(s["outcome"] == "success" for s in summaries)
    print(f"wrote {out}: {len(summaries)} trials ({ok} reached the goal), "
          f"{sum(s['steps'] for s in summaries)} steps, {out.stat().st_size / 1e6:.2f} MB, {time.time() - t0:.1f} s")
    print(json.dumps({"trials": summaries, "provenance": provenance(time.time() - t0)}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
