"""Evaluate a policy the way the paper does (§4.1, Table 1).

    python -m seanav_jax.experiments.evaluate --difficulty easy,medium,hard --trials 100 --seeds 3

A trial succeeds when the robot comes within d_sigma = 0.5 m of the goal before 20 s and
times out otherwise (SR + TR = 100); CR counts trials with any contact of the expanded
collision shape (the policy's own unless --collision-shape names another) before the trial
ended, whatever its outcome. Seed i uses the policy's seed i % S and its own set of trials;
figures are mean +- std over seeds. The trials of all seeds run in one jitted, vmapped
rollout of a fixed horizon with masks.
"""
from __future__ import annotations

import functools
import json
import sys
import time
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from seanav_jax.config import TIERS, TrainConfig, replace
from seanav_jax.envs.base import BaseNavEnv
from seanav_jax.envs.legged_nav import WalkerError, make_env, walker_provenance, with_tier
from seanav_jax.envs.scenes import ARENA_GAP
from seanav_jax.envs.types import Scene, Trial
from seanav_jax.experiments.cli import (ArgumentParser, add_first_seed_flag, add_policy_seed_flag, fail,
                                       first_seed_error, load_policy_seeds_or_fail, parse_list)
from seanav_jax.io.policy import POLICY_HELP, SHIPPED_POLICY
from seanav_jax.io.provenance import provenance
from seanav_jax.ppo.networks import policy_log_std, policy_mean

DIFFICULTY_NAMES = ("easy", "medium", "hard")
ACTION_NOISE_STREAM = 0x5EA  # folded into the env's key for --action-noise draws, apart from the env's own splits
ACTION_NOISE_MAX = 10.0  # policy stds; more only saturates the command
COLLISION_SHAPES = ("policy", "default", "footprint")
SHAPE_FIELDS = ("expand_margin", "head_extra", "head_shift", "tail_extra")  # BodyConfig fields that size the expanded shape
ARENA_GAP_MAX = 1.0  # m; hard arenas stop packing to their coverage well before this
RANDOMIZATION = ("on", "off")


def action_noise_error(value: float) -> str | None:
    """None for a valid --action-noise, else the one-line error (outside [0, ACTION_NOISE_MAX], or NaN)."""
    if 0.0 <= value <= ACTION_NOISE_MAX:
        return None
    return f"--action-noise {value} is not a multiple of the policy's std in [0, {ACTION_NOISE_MAX:g}]"


class TrialOutcome(NamedTuple):
    """Per trial: success (bool), collided (bool), time_to_goal (s, horizon if none),
    path_length (m travelled until the trial ended), fell (bool: the legged robot fell before
    reaching the goal, which ends the trial as a failure; always False on the base tier)."""

    success: jax.Array
    collided: jax.Array
    time_to_goal: jax.Array
    path_length: jax.Array
    fell: jax.Array | bool = False


def initial_outcome(horizon_s: float) -> TrialOutcome:
    """The outcome of one trial before its first step (unbatched)."""
    return TrialOutcome(jnp.bool_(False), jnp.bool_(False), jnp.float32(horizon_s), jnp.float32(0.0), jnp.bool_(False))


def evaluation_action(params, state, t, action_noise: float = 0.0) -> jax.Array:
    """The command a trial executes at control step ``t``: the policy mean, plus, when
    ``action_noise`` > 0, that many of the policy's own standard deviations of Gaussian noise
    (a draw from the training-time policy at 1.0). (3,) in the action's units (m/s, rad/s).
    The draw's key is the env state's key folded with a fixed stream and ``t``."""
    mean = policy_mean(params, state.obs)
    if action_noise == 0.0:  # a Python float: the mean-only program is the one every result used
        return mean
    k = jax.random.fold_in(jax.random.fold_in(state.key, ACTION_NOISE_STREAM), t)
    return mean + action_noise * jnp.exp(policy_log_std(params)) * jax.random.normal(k, mean.shape, mean.dtype)


def trial_step(env: BaseNavEnv, params, state, outcome: TrialOutcome, t, action_noise: float = 0.0, act=None):
    """Control step ``t`` (0-based) of one trial (unbatched) under ``evaluation_action``
    (the policy mean unless ``action_noise`` > 0; with ``env.policy_period`` k > 1 taken at the
    steps t = 0, k, 2k, ... and held, as the last executed command, in between), or under
    ``act(params, state, t) -> (3,)`` command when given (a controller that is not a policy,
    ``experiments/oracle.py``).

    Returns (next state, outcome, Transition). The outcome stops changing once the trial
    succeeded or (legged tier) fell; a fall on the step that reaches the goal is a fall. The
    state keeps moving, and callers mask or drop the steps after that.
    """
    cfg = env.cfg
    active = ~outcome.success & ~outcome.fell
    if act is None:
        command = evaluation_action(params, state, t, action_noise)
        if cfg.policy_period > 1:  # the policy decides every policy_period steps and the command is held
            command = jnp.where(t % cfg.policy_period == 0, command, state.prev_action)
    else:
        command = act(params, state, t)
    s2, tr = env.physics_step(state, command)
    step_len = jnp.linalg.norm(s2.data.qpos[:2] - state.data.qpos[:2])
    fell = active & (tr.metrics["fell"] > 0) if "fell" in tr.metrics else jnp.zeros_like(active)
    newly = active & ~fell & (tr.metrics["goal_dist"] < cfg.d_sigma)
    outcome = TrialOutcome(
        success=outcome.success | newly,
        collided=outcome.collided | (active & (tr.metrics["collision_expanded"] > 0)),
        time_to_goal=jnp.where(newly, (t + 1) * cfg.dt, outcome.time_to_goal),
        path_length=outcome.path_length + jnp.where(active, step_len, 0.0),
        fell=outcome.fell | fell,
    )
    return s2, outcome, tr


def seed_rollout(cfg: TrainConfig, horizon_s: float, record=None, action_noise: float = 0.0, act=None):
    """``one_seed(params, scenes_N, trials_N, key) -> (TrialOutcome (N,), final states, log)``:
    the N trials of one evaluation seed, unjitted. ``record(state) -> pytree`` is kept after
    every control step (log leaves (T, ...)); None keeps nothing (log None). ``action_noise``
    and ``act``: see ``trial_step``."""
    env = make_env(cfg.env)
    n_steps = int(round(horizon_s / cfg.env.dt))
    step_all = jax.vmap(functools.partial(trial_step, env, action_noise=action_noise, act=act), in_axes=(None, 0, 0, None))

    def one_seed(params, scenes, trials, key):
        n = trials.goal.shape[0]
        states = jax.vmap(env.reset_to)(jax.random.split(key, n), scenes, trials)
        outcome0 = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,)), initial_outcome(horizon_s))

        def body(carry, t):
            s, outcome = carry
            s2, outcome, _ = step_all(params, s, outcome, t)
            return (s2, outcome), (None if record is None else record(s2))

        (states, outcome), log = jax.lax.scan(body, (states, outcome0), jnp.arange(n_steps))
        return outcome, states, log

    return one_seed


def make_trial_runner(cfg: TrainConfig, horizon_s: float = 20.0, action_noise: float = 0.0):
    """A jitted ``run(params_S, scenes_SN, trials_SN, key) -> TrialOutcome (S, N)``.

    params_S: policy params with a leading seed axis; scenes/trials: leaves (S, N, ...).
    The policy acts with its mean command (``action_noise``: see ``evaluation_action``). The
    env is ``cfg.env.tier``'s (``legged_nav.make_env``).
    """
    one_seed = seed_rollout(cfg, horizon_s, action_noise=action_noise)
    return jax.jit(jax.vmap(lambda *a: one_seed(*a)[0]))


def summarize(outcome: TrialOutcome) -> dict:
    """SR/CR/TR/FR in percent (mean and std over seeds) and avg_speed (m/s) over successful trials.

    FR counts the trials that ended in a fall (legged tier; 0 on the base tier). A fall is a
    failure but not a timeout, so SR + TR + FR = 100 (on the base tier SR + TR = 100).
    """
    success = np.asarray(outcome.success, np.float64)
    collided = np.asarray(outcome.collided, np.float64)
    fell = np.broadcast_to(np.asarray(outcome.fell, np.float64), success.shape)
    sr, cr, fr = 100 * success.mean(1), 100 * collided.mean(1), 100 * fell.mean(1)
    tr = 100 - sr - fr
    ok = success > 0
    speed = np.asarray(outcome.path_length) / np.maximum(np.asarray(outcome.time_to_goal), 1e-6)
    avg_speed = float(speed[ok].mean()) if ok.any() else 0.0
    r = lambda x: round(float(x), 2)
    return {"SR": r(sr.mean()), "SR_std": r(sr.std()), "CR": r(cr.mean()), "CR_std": r(cr.std()),
            "TR": r(tr.mean()), "TR_std": r(tr.std()), "FR": r(fr.mean()), "FR_std": r(fr.std()),
            "avg_speed": round(avg_speed, 3),
            "trials": int(success.shape[1]), "seeds": int(success.shape[0])}


def _stack_seeds(items: list[tuple[Scene, Trial]]):
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *items)


def arena_gap_error(value: float) -> str | None:
    """None for a valid --arena-gap (m, in [0, ARENA_GAP_MAX]), else the one-line error."""
    if 0.0 <= value <= ARENA_GAP_MAX:
        return None
    return f"--arena-gap {value} is not a distance in [0, {ARENA_GAP_MAX:g}] m"


def with_collision_shape(cfg: TrainConfig, shape: str) -> TrainConfig:
    """The config whose shape CR counts: the policy's own ("policy"), BodyConfig's default
    expanded shape ("default"), or the physical footprint with no expansion ("footprint"), so
    that policies trained with other expansions compare on one yardstick. The scored shape
    changes no observation, physics or command at evaluation."""
    if shape not in COLLISION_SHAPES:
        raise ValueError(f"collision shape {shape!r}; valid: {', '.join(COLLISION_SHAPES)}")
    if shape == "policy":
        return cfg
    if shape == "footprint":  # an expanded shape of zero margin is the footprint
        return replace(cfg, **{f"env.body.{f}": 0.0 for f in SHAPE_FIELDS})
    from seanav_jax.config import BodyConfig

    return replace(cfg, **{f"env.body.{f}": getattr(BodyConfig(), f) for f in SHAPE_FIELDS})


def with_randomization(cfg: TrainConfig, mode: str) -> TrainConfig:
    """Table 5's draws at evaluation: "on" keeps them as in training (the default);
    "off" turns off the observation and command noise and the per-episode friction and mass
    (nominal values). ``ray_dropout`` is --ray-dropout's and stays as it is."""
    if mode not in RANDOMIZATION:
        raise ValueError(f"randomization {mode!r}; valid: {', '.join(RANDOMIZATION)}")
    if mode == "on":
        return cfg
    return replace(cfg, **{"env.randomization.obs_noise": False, "env.randomization.cmd_noise": False,
                           "env.randomization.dynamics": False})


def traps_error(value: int | None) -> str | None:
    """None for a valid --traps (None: each difficulty's own, or an int in [0, TRAPS_MAX]), else the one-line error."""
    from seanav_jax.envs.scenes import TRAPS_MAX

    if value is None or 0 <= value <= TRAPS_MAX:
        return None
    return f"--traps {value} is not a trap count in [0, {TRAPS_MAX}]"


def difficulty_suites(difficulty: str, trials: int, seeds: int, scene_cfg,
                      arena_gap: float = ARENA_GAP, traps: int | None = None,
                      first_seed: int = 0) -> tuple[Scene, Trial, dict]:
    """Arenas and trials for evaluation seeds first_seed .. first_seed + seeds - 1 (seed s draws
    from 1000 + s): leaves (S, N, ...), plus scene stats.

    arena_gap: m kept between boxes and pillars; traps: U/L wall traps per arena (None: the
    difficulty's own, scenes.TRAPS). Boxes and pillars make up the coverage the traps leave.
    Raises ValueError when the first seed's arenas miss the difficulty's coverage by more than
    the tolerance (a gap too wide to pack them, or too many traps to fit)."""
    from seanav_jax.envs.scenes import COVERAGE_TOLERANCE, DIFFICULTIES, TRAPS, eval_suite, scene_stats

    per_seed = [eval_suite(difficulty, trials, seed=1000 + s, scene_cfg=scene_cfg, min_gap=arena_gap, n_traps=traps)
                for s in range(first_seed, first_seed + seeds)]
    stats = scene_stats(per_seed[0][0])
    target = DIFFICULTIES[difficulty]
    least, most = (1.0 - COVERAGE_TOLERANCE) * target, (1.0 + COVERAGE_TOLERANCE) * target
    n_traps = TRAPS[difficulty] if traps is None else traps
    if not least <= stats["coverage"] <= most:
        raise ValueError(f"the {difficulty} arenas with a {arena_gap:g} m gap and {n_traps} traps reach "
                         f"{100 * stats['coverage']:.1f} % coverage, outside {100 * least:.1f}-{100 * most:.1f} %; "
                         "use a smaller --arena-gap or fewer --traps")
    scenes, trials_ = _stack_seeds(per_seed)
    return scenes, trials_, stats


def suites_or_fail(names, trials: int, seeds: int, scene_cfg, arena_gap: float = ARENA_GAP,
                   traps: int | None = None, first_seed: int = 0) -> dict:
    """Difficulty name -> ``difficulty_suites``, for a CLI: arenas that miss their coverage are a
    one-line error (exit 2)."""
    suites = {}
    for d in names:
        try:
            suites[d] = difficulty_suites(d, trials, seeds, scene_cfg, arena_gap, traps, first_seed)
        except ValueError as e:
            fail(str(e))
    return suites


TRAINING_ROOM_SEED = 2000  # training-room suites draw seed s's rooms from PRNGKey(TRAINING_ROOM_SEED + s)


@functools.lru_cache(maxsize=4)
def _training_room_draw(scene_cfg):
    """Jitted: keys (N, 2), row () int32 -> N training rooms and trials of ``scene_cfg`` at that row."""
    from seanav_jax.envs.scenes import training_room

    return jax.jit(jax.vmap(lambda k, r: training_room(k, scene_cfg, row=r), in_axes=(0, None)))


def training_row_suites(rows, trials: int, seeds: int, scene_cfg, first_seed: int = 0) -> dict:
    """``train_row_R`` -> (scenes, trials, stats) for each density row R of ``scene_cfg.grid``:
    ``trials`` training rooms per seed s (first_seed .. first_seed + seeds - 1, keys from
    PRNGKey(TRAINING_ROOM_SEED + s)) drawn as training draws them at that row
    (``scenes.training_room(..., row=R)``, with the policy's own room settings: sizes, gap,
    detour goals, reachability), one trial each; leaves (S, N, ...)."""
    from seanav_jax.envs.scenes import scene_stats

    draw = _training_room_draw(scene_cfg)
    suites = {}
    for row in rows:
        per_seed = []
        for s in range(first_seed, first_seed + seeds):
            scenes, tr = draw(jax.random.split(jax.random.PRNGKey(TRAINING_ROOM_SEED + s), trials), jnp.int32(row))
            per_seed.append((scenes, Trial(tr.start, tr.goal)))
        stacked = _stack_seeds(per_seed)
        suites[f"train_row_{row}"] = (*stacked, {**scene_stats(per_seed[0][0]), "row": int(row)})
    return suites


def training_rows_or_fail(text: str, n_rows: int) -> list[int]:
    """--training-rows: comma-separated whole numbers in [0, n_rows); else a one-line error (exit 2)."""
    items = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in items if not t.isdigit() or int(t) >= n_rows]
    if bad or not items:
        fail(f"--training-rows {bad[0] if bad else text!r} is not valid; valid: comma-separated rows 0-{n_rows - 1} "
             "of the policy's env.scene.grid")
    return sorted(set(int(t) for t in items))


def file_suites(path: str, trials: int, seeds: int, scene_cfg, first_seed: int = 0) -> tuple[str, Scene, Trial, dict]:
    """A scene file's arena (JSON or a mesh) repeated for each trial: its own trials (cycled to
    ``trials``) or reachable pairs sampled per seed (seed s from 1000 + s, s from first_seed).
    A mesh's stats include ``mesh_fit``."""
    from seanav_jax.envs.scene_file import sample_trials
    from seanav_jax.envs.scene_io import load_any_scene
    from seanav_jax.envs.scenes import scene_stats

    scene, file_trials, name, fit = load_any_scene(path, scene_cfg)
    per_seed = []
    for s in range(first_seed, first_seed + seeds):
        tr = file_trials if file_trials is not None else sample_trials(scene, trials, seed=1000 + s)
        idx = np.arange(trials) % tr.goal.shape[0]
        tr = Trial(jnp.asarray(tr.start)[idx], jnp.asarray(tr.goal)[idx])
        sc = jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x), (trials,) + jnp.shape(x)), scene)
        per_seed.append((sc, tr))
    scenes, trials_ = _stack_seeds(per_seed)
    stats = scene_stats(scene)
    if fit is not None:
        print(f"{path}: {fit.summary()}")
        stats["mesh_fit"] = fit.to_dict()
    return name, scenes, trials_, stats


PLOT_TRIALS = 4  # trials drawn in one arena per suite (Fig. 4 shows two per arena)


def suite_plots(params, cfg: TrainConfig, name: str, scene: Scene, trials: Trial, out_dir: Path, seed: int = 0,
                horizon_s: float = 20.0) -> list[Path]:
    """Fig. 4 (paths over the arena) and Fig. 6 (commands against the step) of one suite.

    params: one policy (no seed axis); scene: one arena; trials: leaves (n, ...) in it.
    Writes ``trajectories_<name>.png`` and ``velocity_<name>.png`` in ``out_dir``.
    """
    from seanav_jax.experiments.trajectory import trial_trajectories
    from seanav_jax.io.plots import plot_trajectories, plot_velocity_profiles

    n = trials.goal.shape[0]
    scenes = jax.tree.map(lambda x: np.broadcast_to(np.asarray(x), (n,) + np.shape(x)), scene)
    trajs = trial_trajectories(params, cfg, scenes, trials, seed=seed, horizon_s=horizon_s)
    stem = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)
    return [plot_trajectories(scene, trajs, out_dir / f"trajectories_{stem}.png", title=f"{name}: {n} trials"),
            plot_velocity_profiles(trajs, out_dir / f"velocity_{stem}.png", dt=cfg.env.dt, title=f"{name}: commands")]


def export_path(base: str, name: str, several: bool) -> str:
    """Where suite ``name``'s scene goes: ``base`` itself, or ``<stem>_<name><ext>`` when several suites export."""
    if not several:
        return base
    b = Path(base)
    return str(b.with_name(f"{b.stem}_{name}{b.suffix}"))


def evaluate_policy(params, cfg: TrainConfig, suites: dict, seed: int = 0, horizon_s: float = 20.0,
                    action_noise: float = 0.0) -> dict:
    """Run every suite name -> (scenes, trials, stats) and summarise; params leaves (P, ...)."""
    runner = make_trial_runner(cfg, horizon_s, action_noise)
    results = {}
    for name, (scenes, trials, stats) in suites.items():
        s = trials.goal.shape[0]
        n_policy = jax.tree.leaves(params)[0].shape[0]
        p = jax.tree.map(lambda x: x[jnp.arange(s) % n_policy], params)
        keys = jax.random.split(jax.random.PRNGKey(seed), s)
        outcome = jax.device_get(runner(p, scenes, trials, keys))
        results[name] = {**summarize(outcome), "scene_stats": stats}
    return results


def format_table(results: dict, falls: bool = False) -> str:
    """A Table-1-like text table: one row per difficulty or scene; ``falls`` adds FR (legged tier)."""
    extra = f"{'FR (%)':>16}" if falls else ""
    lines = [f"{'scene':<14}{'SR (%)':>16}{'CR (%)':>16}{'TR (%)':>16}{extra}{'speed':>8}{'trials':>8}"]
    for name, r in results.items():
        if name == "provenance":
            continue
        cell = lambda k: f"{r[k]:6.2f} (±{r[k + '_std']:.2f})"
        fr = f"{cell('FR'):>16}" if falls else ""
        lines.append(f"{name:<14}{cell('SR'):>16}{cell('CR'):>16}{cell('TR'):>16}{fr}{r['avg_speed']:8.2f}"
                     f"{r['trials']:>5}x{r['seeds']}")
    return "\n".join(lines)


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m seanav_jax.experiments.evaluate", description=__doc__.split("\n\n")[0])
    p.add_argument("--difficulty", default=None,
                   help="comma-separated: easy, medium, hard (default: all three unless --scene is given)")
    p.add_argument("--scene", action="append", default=[], metavar="FILE",
                   help="a scene file: .json or a mesh (.obj .stl .ply .glb .gltf .off); repeatable")
    p.add_argument("--training-rows", default=None, metavar="ROWS",
                   help="also comma-separated density rows of the policy's training grid: per row, --trials "
                        "training rooms drawn as its training drew them (suites train_row_R)")
    p.add_argument("--trials", type=int, default=100, help="trials per seed (default 100)")
    p.add_argument("--seeds", type=int, default=3, help="evaluation seeds (default 3)")
    add_first_seed_flag(p)
    p.add_argument("--policy", default=str(SHIPPED_POLICY), help=POLICY_HELP)
    add_policy_seed_flag(p, "evaluate")
    p.add_argument("--json", default=None, metavar="OUT", help="write the results JSON here")
    p.add_argument("--horizon", type=float, default=20.0, help="seconds per trial (default 20)")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of the rollouts' noise")
    p.add_argument("--plots", default=None, metavar="DIR",
                   help=f"also write a trajectory plot (Fig. 4) and a velocity plot (Fig. 6) of {PLOT_TRIALS} trials per suite here")
    p.add_argument("--export-scene", default=None, metavar="PATH.json|PATH.glb",
                   help="also write each suite's first arena and trial (seed 0) here; several suites get _<name> appended")
    p.add_argument("--ray-dropout", type=float, default=0.0, metavar="P",
                   help="sparse lidar: each ray misses (reads the 5 m range) with probability P per refresh (default 0)")
    p.add_argument("--action-noise", type=float, default=0.0, metavar="S",
                   help="add S x the policy's own std of Gaussian noise to its mean command (1 = sample as in "
                        "training; default 0, the mean, as every committed result)")
    p.add_argument("--arena-gap", type=float, default=ARENA_GAP, metavar="M",
                   help=f"m kept between the arenas' boxes and pillars (default {ARENA_GAP:g}; the paper gives none)")
    p.add_argument("--traps", type=int, default=None, metavar="N",
                   help="U/L wall traps per arena, for every difficulty (default: easy 0, medium 2, hard 3; "
                        "boxes and pillars fill the coverage the traps leave)")
    p.add_argument("--collision-shape", choices=COLLISION_SHAPES, default="policy",
                   help="the shape whose contacts CR counts: the policy's own (default), the package's default "
                        "expanded shape (BodyConfig), or the physical footprint without expansion; to compare "
                        "policies trained with other expansions")
    p.add_argument("--randomization", choices=RANDOMIZATION, default="on",
                   help="Table 5's observation and command noise and friction/mass draws: on as in training "
                        "(default) or off (nominal friction and mass)")
    p.add_argument("--tier", choices=TIERS, default=None,
                   help="dynamics tier (default: the one the policy was trained on; base for the shipped policy)")
    p.add_argument("--loco-policy", default=None, metavar="PATH",
                   help="legged tier: the locomotion policy that walks the Go2 (default: the policy's own, else the shipped one)")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.trials < 1 or args.seeds < 1 or args.horizon <= 0:
        fail("--trials and --seeds must be >= 1 and --horizon > 0")
    if error := first_seed_error(args.first_seed):
        fail(error)
    if not 0.0 <= args.ray_dropout < 1.0:
        fail(f"--ray-dropout {args.ray_dropout} is not a probability in [0, 1)")
    if error := action_noise_error(args.action_noise):
        fail(error)
    if error := arena_gap_error(args.arena_gap) or traps_error(args.traps):
        fail(error)
    names = parse_list(args.difficulty, DIFFICULTY_NAMES, "--difficulty") if args.difficulty else (
        [] if args.scene or args.training_rows else list(DIFFICULTY_NAMES))
    out = Path(args.json) if args.json else None
    if out is not None and out.is_dir():
        fail(f"--json {out} is a directory; give a file path")
    plots_dir = Path(args.plots) if args.plots else None
    if plots_dir is not None and plots_dir.exists() and not plots_dir.is_dir():
        fail(f"--plots {plots_dir} is a file; give a directory (created if missing)")
    from seanav_jax.envs.scene_file import SceneFormatError

    if args.export_scene:
        from seanav_jax.envs.scene_io import check_export_path
        try:
            check_export_path(args.export_scene)
        except SceneFormatError as e:
            fail(str(e))
    params, cfg, trained = load_policy_seeds_or_fail(args.policy, args.policy_seed)
    trained_tier = cfg.env.tier
    trained_shape = {f: getattr(cfg.env.body, f) for f in SHAPE_FIELDS}
    cfg = with_randomization(with_collision_shape(cfg, args.collision_shape), args.randomization)
    if args.ray_dropout > 0.0:
        cfg = replace(cfg, **{"env.randomization.ray_dropout": args.ray_dropout})
    try:
        cfg = with_tier(cfg, args.tier, args.loco_policy)
        walker = walker_provenance(cfg.env)
    except (ValueError, WalkerError) as e:
        fail(str(e))
    if cfg.env.tier == "legged" and plots_dir is not None:
        fail("--plots draws base-tier rollouts only (experiments/trajectory.py); drop --plots or use --tier base")
    if cfg.env.tier != trained_tier:
        print(f"note: {args.policy} was trained on the {trained_tier} tier; evaluating it on the {cfg.env.tier} tier "
              "(same observation and action shapes)")
    t0 = time.time()
    suites = suites_or_fail(names, args.trials, args.seeds, cfg.env.scene, args.arena_gap, args.traps,
                            args.first_seed)
    for path in args.scene:
        try:
            name, scenes, trials, stats = file_suites(path, args.trials, args.seeds, cfg.env.scene, args.first_seed)
        except SceneFormatError as e:
            fail(str(e))
        suites[name] = (scenes, trials, stats)
    if args.training_rows:
        rows = training_rows_or_fail(args.training_rows, cfg.env.scene.grid[0])
        suites.update(training_row_suites(rows, args.trials, args.seeds, cfg.env.scene, args.first_seed))
    results = evaluate_policy(params, cfg, suites, seed=args.seed, horizon_s=args.horizon,
                              action_noise=args.action_noise)
    results["provenance"] = provenance(time.time() - t0, policy=str(args.policy), policy_seed=args.policy_seed,
                                       first_seed=args.first_seed,
                                       training_room_seed=TRAINING_ROOM_SEED if args.training_rows else None,
                                       seed=args.seed, tier=cfg.env.tier, trained_tier=trained_tier,
                                       ray_dropout=args.ray_dropout, action_noise=args.action_noise,
                                       arena_gap=args.arena_gap, traps=args.traps, randomization=args.randomization,
                                       collision_shape=args.collision_shape,
                                       collision_shape_m={f: getattr(cfg.env.body, f) for f in SHAPE_FIELDS},
                                       trained_shape_m=trained_shape,
                                       # the policy file's own: which run, commit and card made it
                                       training=trained or None,
                                       **({"walker": walker} if walker else {}))
    print(format_table(results, falls=cfg.env.tier == "legged"))
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(results, indent=1) + "\n")
        print(f"wrote {out}")
    first = lambda tree: jax.tree.map(lambda x: np.asarray(x)[0, 0], tree)  # host indexing: no small compiles
    if args.export_scene:
        from seanav_jax.envs.scene_io import export_scene

        for name, (scenes, trials, _) in suites.items():
            path = export_scene(export_path(args.export_scene, name, len(suites) > 1), first(scenes), first(trials), name,
                                results["provenance"])
            print(f"wrote {path}")
    if plots_dir is not None:
        from seanav_jax.envs.scenes import eval_arena, trial_seed

        plots_dir.mkdir(parents=True, exist_ok=True)
        policy0 = jax.tree.map(lambda x: np.asarray(x)[0], params)
        for name, (scenes, trials, _) in suites.items():
            if name.startswith("train_row_"):
                scene, tr = first(scenes), jax.tree.map(lambda x: np.asarray(x)[0][:1], trials)
            elif name in names:  # a difficulty: the arena of seed 0's trial 0, with PLOT_TRIALS trials in it
                scene, tr = eval_arena(trial_seed(1000, 0), name, cfg.env.scene, PLOT_TRIALS, min_gap=args.arena_gap,
                                       n_traps=args.traps)
            else:
                rows = np.concatenate([np.asarray(trials.start[0]), np.asarray(trials.goal[0])], axis=1)
                keep = np.sort(np.unique(rows, axis=0, return_index=True)[1])[:PLOT_TRIALS]  # files' trials cycle
                scene, tr = first(scenes), jax.tree.map(lambda x: np.asarray(x)[0][keep], trials)
            for path in suite_plots(policy0, cfg, name, scene, tr, plots_dir, seed=args.seed, horizon_s=args.horizon):
                print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
