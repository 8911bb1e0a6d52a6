"""Table 3: SEA-Nav evaluated at 25, 50, 75 and 100 % of one run's training budget.

    python -m seanav_jax.experiments.budget_study [--preset paper] [--seeds 3] [--budget STEPS|MINUTESm]
        [--minutes M] [--run-dir runs/budget_study] [--resume DIR] [--run RUN_DIR] [--trials 100]
        [--horizon 20] [--out results/table3/budget.json] [--overwrite]

Trains one run (seeds vmapped) that keeps the checkpoint at, or the first after, each
fraction of the budget, then evaluates each of them on easy/medium/hard (``trials`` per
difficulty and training seed, as experiments.evaluate does) and writes --out: per fraction
the update, env steps per seed, training wall-clock seconds since the start of training
(summed over sessions, compilation included, the gaps between sessions not), the device,
and the evaluator's SR/CR/TR (mean and std over seeds) and avg_speed per difficulty.

Budget: a step count per seed (default: the preset's) picks the updates in advance (the
run's updates are whole chunks, so 25 % of 1000 updates in chunks of 50 is update 250);
a minutes budget (e.g. 60m) trains until that much training time is spent and picks the
first checkpoint whose training time reaches each fraction (the last one if none does).
Long runs fit 10-minute pieces: --minutes M ends this session at a chunk boundary before
M minutes and --resume DIR continues it; evaluation runs once training is done. --run DIR
only evaluates an existing run's checkpoints. The run directory keeps budget_study.json
(the budget and every session's start and end), and after training only the chosen
checkpoints and the newest one.
"""
from __future__ import annotations

import functools
import json
import sys
import time
from pathlib import Path

import jax
import numpy as np

from seanav_jax.config import PRESETS, TrainConfig, replace
from seanav_jax.experiments.cli import ArgumentParser, fail
from seanav_jax.io.provenance import device_name, provenance

PROG = "python -m seanav_jax.experiments.budget_study"
PERCENTS = (25, 50, 75, 100)
STATE_FILE = "budget_study.json"


# ----------------------------------------------------------------------------- the points


def fraction_updates(num_updates: int, chunk: int, percents=PERCENTS) -> list[int]:
    """The checkpointed update at, or the first after, each percent of ``num_updates``:
    checkpoints exist every ``chunk`` updates, so p % is chunk * ceil(p N / (100 chunk))."""
    return [chunk * -(-(p * num_updates) // (100 * chunk)) for p in percents]


def time_fraction_updates(train_s: dict[int, float], budget_s: float, percents=PERCENTS) -> list[int]:
    """Per percent, the first update (of ``train_s``: update -> training seconds) whose training
    time reaches p % of ``budget_s``; the last update when none does."""
    ups = sorted(train_s)
    return [next((u for u in ups if train_s[u] >= p / 100 * budget_s), ups[-1]) for p in percents]


def train_seconds(wall_of: dict[int, float], sessions: list[dict]) -> dict[int, float]:
    """update -> training seconds since the run started: the metrics row's wall_time (time.time())
    less its session's start, plus the length of every earlier session. Rows outside every
    session are left out."""
    out = {}
    for u, w in wall_of.items():
        offset = 0.0
        for s in sessions:
            if s["start"] <= w <= s["end"]:
                out[u] = offset + (w - s["start"])
                break
            offset += s["end"] - s["start"]
    return out


def session_device(wall: float, sessions: list[dict]) -> str | None:
    """The device of the session during which time.time() ``wall`` fell."""
    return next((s["device"] for s in sessions if s["start"] <= wall <= s["end"]), None)


def prune_checkpoints(run_dir: Path, keep: set[int]) -> list[int]:
    """Delete the checkpoints of run_dir whose update is not in ``keep``, except the newest
    (a later --resume needs it); returns the deleted updates."""
    from seanav_jax.io.checkpoint import list_checkpoints

    ckpts = list_checkpoints(run_dir)
    gone = []
    for path in ckpts[:-1]:
        update = int(path.stem.split("_")[1])
        if update not in keep:
            path.with_suffix(".json").unlink(missing_ok=True)
            path.unlink(missing_ok=True)
            gone.append(update)
    return gone


# -------------------------------------------------------------------------- bookkeeping


def read_state(run_dir: Path) -> dict:
    """The run's budget_study.json; one-line error when missing or unreadable."""
    path = run_dir / STATE_FILE
    try:
        state = json.loads(path.read_text())
    except FileNotFoundError:
        fail(f"{run_dir} has no {STATE_FILE}: not a budget_study run (evaluate its checkpoints with --run {run_dir})", PROG)
    except (OSError, ValueError):
        state = None
    if not (isinstance(state, dict) and {"budget", "sessions"} <= set(state)):
        fail(f"{path} is not a readable budget_study record (needs 'budget' and 'sessions')", PROG)
    return state


def write_state(run_dir: Path, state: dict) -> None:
    (run_dir / STATE_FILE).write_text(json.dumps(state, indent=1) + "\n")


def run_config(run_dir: Path) -> TrainConfig:
    """The run's config.json as a TrainConfig (one-line error otherwise)."""
    from seanav_jax.experiments.train import resumed_config

    cfg = resumed_config(run_dir)
    if getattr(cfg.env, "tier", "base") != "base":
        fail(f"{run_dir} was trained on the {cfg.env.tier} tier; the budget study evaluates base-tier runs", PROG)
    return cfg


def selected_points(cfg: TrainConfig, budget: dict, train_s: dict[int, float]) -> list[int]:
    """The update chosen for each of PERCENTS under ``budget`` ({'kind', 'value'})."""
    from seanav_jax.ppo.train import num_updates_of

    if budget["kind"] == "minutes":
        if not train_s:
            fail("no metrics rows fall inside the recorded sessions; cannot place the minutes budget", PROG)
        return time_fraction_updates(train_s, 60.0 * budget["value"])
    return fraction_updates(num_updates_of(cfg), cfg.chunk_updates)


# ----------------------------------------------------------------------------- training


def train_piece(cfg: TrainConfig, run_dir: Path, state: dict, *, resume: bool, overwrite: bool,
                minutes: float | None, quiet: bool) -> tuple[bool, int | None]:
    """One training session of the study: (training done, exit code or None). Every
    checkpoint is kept while training; the session's start and end go to budget_study.json."""
    from seanav_jax.envs.base import BaseNavEnv
    from seanav_jax.experiments import train as train_cli
    from seanav_jax.ppo.train import make_train, num_updates_of

    budget = state["budget"]
    if any(sess.get("stopped") in ("complete", "budget") for sess in state["sessions"]):
        return True, None
    limit, by_budget = minutes, False
    if budget["kind"] == "minutes":
        left = budget["value"] - sum(s["end"] - s["start"] for s in state["sessions"]) / 60.0
        if left <= 0:
            return True, None
        if limit is None or left <= limit:
            limit, by_budget = left, True
    t0 = time.time()
    env = BaseNavEnv(cfg.env)
    trainer = make_train(cfg, env)
    result, code = train_cli.train_session(cfg, env, run_dir, trainer, resume=resume, overwrite=overwrite,
                                           quiet=quiet, seed=0, minutes=limit, prog="budget_study",
                                           keep_checkpoints=None)
    done_updates = int(np.asarray(result.update_step)[0]) if result is not None else None
    complete = done_updates is not None and done_updates >= num_updates_of(cfg)
    if code is not None:
        stopped = "interrupted" if code >= 128 else "error"
    else:
        stopped = "complete" if complete else "budget" if by_budget else "minutes"
    state["sessions"].append({"start": t0, "end": time.time(), "device": device_name(),
                              "command": " ".join(sys.argv), "stopped": stopped})
    write_state(run_dir, state)
    return stopped in ("complete", "budget"), code


# --------------------------------------------------------------------------- evaluation


@functools.lru_cache(maxsize=4)
def checkpoint_like(cfg: TrainConfig):
    """The shapes and dtypes of a run's seed-batched TrainState (what its checkpoints hold)."""
    from seanav_jax.experiments.bench import trainer_of

    return jax.eval_shape(trainer_of(cfg).init_seeds, jax.random.split(jax.random.PRNGKey(0), cfg.seeds))


@functools.lru_cache(maxsize=4)
def trial_runner(cfg: TrainConfig, horizon_s: float):
    """``evaluate.make_trial_runner``, one per (config, horizon) in a process."""
    from seanav_jax.experiments.evaluate import make_trial_runner

    return make_trial_runner(cfg, horizon_s)


def evaluate_points(run_dir: Path, cfg: TrainConfig, state: dict | None, trials: int, horizon_s: float,
                    out: Path, seed: int = 0) -> dict:
    """Evaluate the run's checkpoint of each fraction and write ``out`` (after every point)."""
    from seanav_jax.experiments.bench import run_start_time
    from seanav_jax.experiments.evaluate import DIFFICULTY_NAMES, difficulty_suites, summarize
    from seanav_jax.experiments.train import WALL_FILE
    from seanav_jax.io.checkpoint import checkpoint_path, load_checkpoint
    from seanav_jax.io.metrics import read_metrics
    from seanav_jax.ppo.train import num_updates_of, policy_period_of

    t0 = time.time()
    rows = [r for r in read_metrics(run_dir) if int(r["seed"]) == 0]
    wall_of = {int(r["update"]): r["wall_time"] for r in rows}
    if state is not None:
        sessions, budget = state["sessions"], state["budget"]
    else:  # a run trained elsewhere: its length is the budget; wall-clock only for a single session
        budget = {"kind": "steps", "value": cfg.total_steps}
        sessions = []
        try:
            start = run_start_time(run_dir)
            sessions = [{"start": start, "end": max(wall_of.values()), "device": json.loads(
                (run_dir / WALL_FILE).read_text())["sessions"][0]["device"]}]
        except (OSError, ValueError, KeyError, IndexError):
            print(f"{run_dir}: no single-session wall.json; the points get no wall-clock time")
    train_s = train_seconds(wall_of, sessions)
    updates = selected_points(cfg, budget, train_s)
    missing = sorted({u for u in updates if not checkpoint_path(run_dir, u).exists()})
    if missing:
        fail(f"{run_dir} lacks the checkpoints of updates {', '.join(map(str, missing))} "
             f"(needed for {', '.join(f'{p}%' for p, u in zip(PERCENTS, updates) if u in missing)}); "
             "train with budget_study so that they are kept", PROG)

    like = checkpoint_like(cfg)
    suites = {d: difficulty_suites(d, trials, cfg.seeds, cfg.env.scene) for d in DIFFICULTY_NAMES}
    runner = trial_runner(cfg, horizon_s)  # one compile for every checkpoint and difficulty
    keys = jax.random.split(jax.random.PRNGKey(seed), cfg.seeds)
    n_updates = num_updates_of(cfg)
    result = {
        "run_dir": str(run_dir), "preset": (state or {}).get("preset"), "seeds": cfg.seeds, "trials": trials,
        "horizon_s": horizon_s, "percents": list(PERCENTS),
        "budget": {**budget, "updates": n_updates, "env_steps_per_seed": n_updates * cfg.ppo.num_envs * cfg.ppo.unroll * policy_period_of(cfg),
                   "chunk_updates": cfg.chunk_updates},
        "train_wall_s": round(sum(s["end"] - s["start"] for s in sessions), 1) if sessions else None,
        "sessions": [{k: s[k] for k in ("start", "end", "device", "stopped") if k in s} for s in sessions],
        "points": [],
    }
    cache: dict[int, dict] = {}
    for p, u in zip(PERCENTS, updates):
        if u not in cache:
            ckpt = load_checkpoint(checkpoint_path(run_dir, u), like)
            cache[u] = {d: summarize(jax.device_get(runner(ckpt.params, scenes, trials_, keys)))
                        for d, (scenes, trials_, _) in suites.items()}
            cache[u]["env_steps_per_seed"] = int(np.asarray(ckpt.env_steps)[0])
        point = {"percent": p, "update": u, "env_steps_per_seed": cache[u]["env_steps_per_seed"],
                 "train_wall_s": round(train_s[u], 1) if u in train_s else None,
                 "device": session_device(wall_of[u], sessions) if u in wall_of else None,
                 **{d: cache[u][d] for d in DIFFICULTY_NAMES}}
        if budget["kind"] == "minutes":
            point["reached"] = u in train_s and train_s[u] >= p / 100 * 60.0 * budget["value"]
        result["points"].append(point)
        result["provenance"] = provenance(time.time() - t0, seed=seed, run_dir=str(run_dir), device_eval=device_name())
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=1) + "\n")
        print(f"{p:>3}% update {u:>6}  " + "  ".join(
            f"{d} SR {point[d]['SR']:.2f} CR {point[d]['CR']:.2f}" for d in DIFFICULTY_NAMES), flush=True)
    print(f"wrote {out}")
    return result


# --------------------------------------------------------------------------------- main


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", choices=sorted(PRESETS), default=None, help="paper (GPU default), cpu (CPU default), tiny")
    p.add_argument("--seeds", type=int, default=None, help="seeds trained at once (default: the preset's)")
    p.add_argument("--budget", default=None, help="steps per seed (1e8; default: the preset's) or minutes (60m)")
    p.add_argument("--minutes", type=float, default=None, help="end this session at a chunk boundary before M minutes")
    p.add_argument("--run-dir", default="runs/budget_study", help="directory of a new run (default runs/budget_study)")
    p.add_argument("--overwrite", action="store_true", help="replace a run in --run-dir")
    p.add_argument("--resume", default=None, metavar="DIR", help="continue the study's run in DIR")
    p.add_argument("--run", default=None, metavar="RUN_DIR", help="only evaluate the checkpoints of RUN_DIR")
    p.add_argument("--trials", type=int, default=100, help="trials per difficulty and seed (default 100)")
    p.add_argument("--horizon", type=float, default=20.0, help="seconds per trial (default 20)")
    p.add_argument("--out", default="results/table3/budget.json", help="the results JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.trials < 1 or not args.horizon > 0:
        fail(f"--trials {args.trials} must be >= 1 and --horizon {args.horizon} > 0", PROG)
    if args.minutes is not None and not args.minutes > 0:
        fail(f"--minutes {args.minutes}: must be > 0", PROG)
    if args.resume and args.run:
        fail("give --resume DIR (continue training) or --run DIR (evaluate only), not both", PROG)
    given = [f for f, on in (("--preset", args.preset), ("--seeds", args.seeds is not None),
                             ("--budget", args.budget), ("--overwrite", args.overwrite)) if on]
    if (args.resume or args.run) and given:
        fail(f"{'--resume' if args.resume else '--run'} uses the run's own config and budget; drop {', '.join(given)}", PROG)
    if args.run and args.minutes is not None:
        fail("--minutes limits training; --run only evaluates", PROG)
    out = Path(args.out)
    if out.is_dir():
        fail(f"--out {out} is a directory; give a file path", PROG)

    if args.run:
        run_dir = Path(args.run)
        cfg = run_config(run_dir)
        state = read_state(run_dir) if (run_dir / STATE_FILE).exists() else None
        evaluate_points(run_dir, cfg, state, args.trials, args.horizon, out)
        return 0

    if args.resume:
        run_dir = Path(args.resume)
        cfg = run_config(run_dir)
        state = read_state(run_dir)
    else:
        from seanav_jax.experiments.ablate import parse_budget
        from seanav_jax.experiments.train import default_preset, size_problem

        run_dir = Path(args.run_dir)
        preset = args.preset or default_preset()
        cfg = PRESETS[preset]
        if args.seeds is not None:
            cfg = replace(cfg, seeds=args.seeds)
        kind, value = parse_budget(args.budget, PROG) if args.budget else ("steps", float(cfg.total_steps))
        if kind == "steps":
            cfg = replace(cfg, total_steps=int(value))
        problem = size_problem(cfg)
        if problem:
            fail(problem, PROG)
        state = {"budget": {"kind": kind, "value": int(value) if kind == "steps" else value},
                 "preset": preset, "sessions": []}

    done, code = train_piece(cfg, run_dir, state, resume=bool(args.resume), overwrite=args.overwrite,
                             minutes=args.minutes, quiet=args.quiet)
    from seanav_jax.io.metrics import read_metrics

    if done or state["budget"]["kind"] == "steps":  # steps: the points are known before training ends
        wall_of = {int(r["update"]): r["wall_time"] for r in read_metrics(run_dir) if int(r["seed"]) == 0}
        keep = set(selected_points(cfg, state["budget"], train_seconds(wall_of, state["sessions"])))
        gone = prune_checkpoints(run_dir, keep)
        if gone:
            print(f"kept the checkpoints of updates {', '.join(map(str, sorted(keep)))} and the newest; "
                  f"removed {len(gone)} others")
    if code is not None:
        return code
    if not done:
        print(f"training continues; run: {PROG} --resume {run_dir} [--minutes M]")
        return 0
    evaluate_points(run_dir, cfg, state, args.trials, args.horizon, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
