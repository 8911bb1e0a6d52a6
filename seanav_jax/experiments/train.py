"""Train SEA-Nav (what ``make train`` runs).

    python -m seanav_jax.experiments.train [--preset paper|cpu|tiny] [--name NAME]
        [--resume RUN_DIR | --init-policy PATH] [--minutes M [--finish-early]] [--set field.path=value ...]
        [--disable r_stuck ...]

Writes runs/<name>/: config.json, metrics.csv, tb/, checkpoints/, and when the run is
complete (or stopped by --minutes with --finish-early; the provenance then names the
updates done of those planned) policy.npz (+ provenance), learning_curves.png and eval.json.
Long runs fit 10-minute pieces: --minutes stops at a chunk boundary, --resume continues bitwise.
--init-policy starts the actor and critic from a policy file (fine-tuning: run seed i takes
the file's seed i mod S); its path and sha256 go in wall.json and the provenance. A file whose
ray fan is a subset of the run's (31 rays over +-90 deg into 61 over 360 deg) is widened: the
new rays start with zero weight (``ppo.ray_fan``); a run with ``sensor.progress_memory`` starts
from a file without it with the memory's inputs at zero weight (``ppo.memory_inputs``).
"""
from __future__ import annotations

import hashlib
import json
import sys
import time
from pathlib import Path

import jax
import numpy as np

from seanav_jax.config import PRESETS, TIERS, TrainConfig, replace
from seanav_jax.envs.legged_nav import WalkerError, make_env, walker_provenance, with_tier
from seanav_jax.experiments.cli import ArgumentParser, fail, load_policy_or_fail
from seanav_jax.io.provenance import device_name, git_commit, provenance

WALL_FILE = "wall.json"


def parse_overrides(cfg: TrainConfig, items) -> TrainConfig:
    """Apply 'dotted.field=value' overrides (values as JSON, else strings)."""
    changes = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        if not sep or not key:
            fail(f"--set {item!r} is not of the form field.path=value (e.g. ppo.lr=1e-4)")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        changes[key] = tuple(value) if isinstance(value, list) else value
    try:
        return replace(cfg, **changes)
    except (ValueError, TypeError) as e:
        fail(f"--set: {e}")


def default_preset() -> str:
    return "paper" if jax.default_backend() == "gpu" else "cpu"


def add_run_flags(p: ArgumentParser, finished_outputs: str) -> None:
    """The flags every training command shares: run directory, length, overrides and the
    session (``finished_outputs`` names what --finish-early writes)."""
    p.add_argument("--name", default=None, help="run name under runs/ (default: the preset)")
    p.add_argument("--run-dir", default=None, help="explicit run directory (overrides --name)")
    p.add_argument("--resume", default=None, metavar="RUN_DIR", help="continue the run in RUN_DIR")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run in the run directory")
    p.add_argument("--steps", type=int, default=None, help="environment steps per seed")
    p.add_argument("--seeds", type=int, default=None, help="seeds trained at once (vmapped)")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="config override; repeatable")
    p.add_argument("--minutes", type=float, default=None, help="stop after this many minutes at a chunk boundary")
    p.add_argument("--finish-early", action="store_true",
                   help=f"with --minutes: write {finished_outputs} even if the run stopped before its last update")
    p.add_argument("--seed", type=int, default=0, help="master PRNG seed")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m seanav_jax.experiments.train", description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", choices=sorted(PRESETS), default=None,
                   help="paper (GPU default), cpu (CPU default, ~15 min on 2 cores), tiny (seconds), "
                        "fan (the shipped seanav_fan policy's run: paper plus collision termination, a 360° ray fan and five more changes; GPU), "
                        "detour (seanav_detour's, with --seed 1: fan in the detour rooms with the visit memory and the revisit penalty; GPU), "
                        "detour_fast (detour at twice the learning rate and half the steps: about 210 s of a card)")
    add_run_flags(p, "the policy and its evaluation")
    p.add_argument("--disable", nargs="+", default=[], metavar="NAME", help="ablations (see experiments.ablate --help)")
    p.add_argument("--eval-trials", type=int, default=None, help="trials per difficulty and seed in the final evaluation")
    p.add_argument("--no-eval", action="store_true", help="skip the final evaluation")
    p.add_argument("--tier", choices=TIERS, default=None,
                   help="dynamics tier: base (planar servo trunk, default) or legged (the Go2 walked by a locomotion policy)")
    p.add_argument("--loco-policy", default=None, metavar="PATH",
                   help="legged tier: the locomotion policy file (default: seanav_jax/policies/go2_locomotion.npz)")
    p.add_argument("--init-policy", default=None, metavar="PATH",
                   help="start the actor and critic from this policy file (fine-tuning; its network must be the "
                        "run's); run seed i takes the file's seed i mod S. Adam state and envs start fresh")
    p.add_argument("--devices", type=int, default=None, metavar="N",
                   help="split the envs over N devices (0: all; default 1); ppo.num_envs is the total. "
                        "Allowed with --resume (the run continues on N devices)")
    p.add_argument("--distributed", action="store_true",
                   help="multi-host: call jax.distributed.initialize first (JAX_COORDINATOR_ADDRESS, "
                        "JAX_NUM_PROCESSES, JAX_PROCESS_ID, or Slurm/Open MPI); every host runs the same command")
    return p


def resolve_config(args) -> tuple[TrainConfig, str]:
    preset = args.preset or default_preset()
    cfg = PRESETS[preset]
    if args.steps is not None:
        cfg = replace(cfg, total_steps=args.steps)
    if args.seeds is not None:
        cfg = replace(cfg, seeds=args.seeds)
    if args.disable:
        from seanav_jax.experiments.ablations import apply_ablations

        try:
            cfg = apply_ablations(cfg, args.disable)
        except ValueError as e:
            fail(str(e))
    cfg = parse_overrides(cfg, args.set)
    try:
        cfg = with_tier(cfg, args.tier, args.loco_policy)
    except ValueError as e:
        fail(str(e))
    from seanav_jax.ppo.train import teacher_problem

    problem = size_problem(cfg) or teacher_problem(cfg)
    if problem:
        fail(problem)
    return cfg, preset


def size_problem(cfg: TrainConfig) -> str | None:
    """A one-line complaint about run sizes that cannot train (zero, negative), or None."""
    sizes = {"total_steps (--steps)": cfg.total_steps, "seeds (--seeds)": cfg.seeds, "chunk_updates": cfg.chunk_updates,
             "ppo.num_envs": cfg.ppo.num_envs, "ppo.unroll": cfg.ppo.unroll,
             "ppo.num_minibatches": cfg.ppo.num_minibatches, "ppo.epochs": cfg.ppo.epochs}
    bad = [f"{k} = {v}" for k, v in sizes.items() if v < 1]
    if bad:
        return f"{', '.join(bad)}: must be >= 1"
    if (cfg.ppo.num_envs * cfg.ppo.unroll) % cfg.ppo.num_minibatches:
        return (f"ppo.num_envs * ppo.unroll = {cfg.ppo.num_envs * cfg.ppo.unroll} is not divisible by "
                f"ppo.num_minibatches = {cfg.ppo.num_minibatches}")
    return None


def read_wall(run_dir: Path) -> dict:
    """The run's wall-clock record (wall.json): total training seconds, one entry a session, and
    "init_policy" ({"path", "sha256"}) for a run started from a policy file."""
    p = run_dir / WALL_FILE
    return json.loads(p.read_text()) if p.exists() else {"train_wall_s": 0.0, "sessions": []}


def train_session(cfg, env, run_dir: Path, trainer, *, resume: bool, overwrite: bool, quiet: bool, seed: int,
                  minutes: float | None, prog: str, keep_checkpoints: int | None = 3, init_params=None,
                  init_policy: dict | None = None):
    """One training session of a CLI (train, train_locomotion): ``run_training`` with the
    session's wall-clock appended to wall.json (a fresh run also records there ``init_policy``,
    the {"path", "sha256"} of the file ``init_params`` came from). Returns (state, None), or
    (None, exit code) for a divergence (1) or an interruption (128 + signal); a refused run
    directory is a one-line error (exit 2) and writes nothing."""
    from seanav_jax.ppo.loop import DivergenceError, TrainingInterrupted, run_training

    t0 = time.time()
    wall = read_wall(run_dir) if resume else {"train_wall_s": 0.0, "sessions": []}
    if init_policy is not None and not resume:
        wall["init_policy"] = init_policy
    record = True  # False when the run directory was refused: nothing is written there
    try:
        deadline = None if minutes is None else t0 + 60.0 * minutes
        state = run_training(cfg, env, run_dir, resume=resume, overwrite=overwrite, progress=not quiet, seed=seed,
                             deadline=deadline, trainer=trainer, keep_checkpoints=keep_checkpoints,
                             init_params=init_params)
        return state, None
    except (FileExistsError, ValueError) as e:
        record = False
        fail(str(e), prog)
    except DivergenceError as e:
        sys.stderr.write(f"{prog}: error: {e}\n")
        return None, 1
    except TrainingInterrupted as e:
        print(f"interrupted by {e}; continue with --resume {run_dir}", flush=True)
        return None, 128 + e.signum
    except KeyboardInterrupt:
        print(f"interrupted; the last checkpoint is kept; continue with --resume {run_dir}", flush=True)
        return None, 130
    finally:
        if record and run_dir.exists():
            wall["train_wall_s"] += time.time() - t0
            wall["sessions"].append({"command": " ".join(sys.argv), "wall_s": round(time.time() - t0, 1),
                                     "device": device_name(), "devices": trainer.devices, "commit": git_commit()})
            (run_dir / WALL_FILE).write_text(json.dumps(wall, indent=1) + "\n")


def finish_run(run_dir: Path, cfg: TrainConfig, state, eval_trials: int | None, do_eval: bool, seed: int) -> dict:
    """Export the policy with provenance, plot the curves, run the final evaluation."""
    from seanav_jax.io.plots import plot_learning_curves
    from seanav_jax.io.policy import save_policy
    from seanav_jax.ppo.train import num_updates_of

    wall = read_wall(run_dir)
    env_steps = int(np.asarray(state.env_steps)[0])
    prov = {
        "commit": git_commit(), "command": wall["sessions"][0]["command"] if wall["sessions"] else "",
        "commands": [s["command"] for s in wall["sessions"]], "seeds": cfg.seeds, "master_seed": seed,
        "device": device_name(), "train_wall_s": round(wall["train_wall_s"], 1),
        "env_steps_per_seed": env_steps, "updates": int(np.asarray(state.update_step)[0]),
        "planned_updates": num_updates_of(cfg), "tier": cfg.env.tier,
    }
    if cfg.env.tier == "legged":
        prov["walker"] = walker_provenance(cfg.env)
    if "init_policy" in wall:
        prov["init_policy"] = wall["init_policy"]
    save_policy(run_dir / "policy.npz", state.params, cfg, prov)
    (run_dir / "policy.json").write_text(json.dumps(prov, indent=1) + "\n")
    if (run_dir / "metrics.csv").exists():
        plot_learning_curves(run_dir / "metrics.csv", run_dir / "learning_curves.png")
    summary = {"policy": str(run_dir / "policy.npz"), "provenance": prov}
    if do_eval:
        from seanav_jax.experiments.evaluate import DIFFICULTY_NAMES, difficulty_suites, evaluate_policy, format_table

        trials = eval_trials or (100 if jax.default_backend() == "gpu" else 20)
        t0 = time.time()
        suites = {d: difficulty_suites(d, trials, cfg.seeds, cfg.env.scene) for d in DIFFICULTY_NAMES}
        results = evaluate_policy(state.params, cfg, suites, seed=seed)
        results["provenance"] = provenance(time.time() - t0, policy=str(run_dir / "policy.npz"), training=prov)
        (run_dir / "eval.json").write_text(json.dumps(results, indent=1) + "\n")
        print(format_table(results, falls=cfg.env.tier == "legged"))
        summary["eval"] = results
    return summary


def resumed_config(run_dir: Path) -> TrainConfig:
    """The config a run directory was started with (its config.json); one-line error otherwise."""
    from seanav_jax.config import from_dict

    cfg_path = run_dir / "config.json"
    if not cfg_path.is_file():
        fail(f"--resume {run_dir}: no config.json there; is it a run directory?")
    try:
        cfg = from_dict(TrainConfig, json.loads(cfg_path.read_text()))
        problem = size_problem(cfg)
    except (OSError, UnicodeDecodeError, ValueError, TypeError, AttributeError) as e:
        fail(f"--resume {run_dir}: config.json is not a readable TrainConfig ({type(e).__name__}: {e})")
    if problem:
        fail(f"--resume {run_dir}: config.json: {problem}")
    return cfg


def initial_params(path: str, trainer, seeds: int, cfg: TrainConfig) -> tuple[dict, dict]:
    """--init-policy: (the file's params for ``seeds`` seeds, leaves (seeds, ...), {"path", "sha256"}
    plus "widened_rays" when the file's ray fan was widened to the run's and "added_memory_inputs"
    when the run adds the progress or visit memory to a file without it, "added_critic_inputs"
    when it adds the critic's path distance); one-line error
    (exit 2) for a bad file or one whose network is not the run's."""
    from seanav_jax.envs.progress_memory import MEMORY_SIZE
    from seanav_jax.io.policy import params_mismatch
    from seanav_jax.ppo.memory_inputs import add_memory_inputs
    from seanav_jax.ppo.ray_fan import ray_index_map, widen_ray_fan
    from seanav_jax.ppo.train import seed_params

    params, file_cfg, _ = load_policy_or_fail(path)
    like = jax.eval_shape(trainer.init, jax.random.PRNGKey(0)).params
    problem = params_mismatch(params, like)
    record = {"path": str(path), "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest()}
    old, new = file_cfg.env.sensor, cfg.env.sensor
    if problem and old.n_rays < new.n_rays and old.ray_history == new.ray_history:
        # A narrower fan whose rays all lie on the run's: widen it (new rays start at zero weight).
        index = ray_index_map(old.n_rays, old.fov, new.n_rays, new.fov)
        if index is not None:
            params = widen_ray_fan(params, index, new.n_rays, new.ray_history, file_cfg.ppo.network.latent)
            problem = params_mismatch(params, like)
            record["widened_rays"] = {"from": [old.n_rays, list(old.fov)], "to": [new.n_rays, list(new.fov)],
                                      "index": index.tolist()}
            print(f"widening the file's {old.n_rays}-ray fan to the run's {new.n_rays} rays "
                  f"(the new rays start with zero weight)")
    # Memories the file was trained without: their features (the last inputs, the progress
    # memory's before the visit memory's) start with zero weight.
    added = {}
    if new.progress_memory and not old.progress_memory and not old.visit_memory:
        added["progress memory"] = MEMORY_SIZE
    if new.visit_memory and not old.visit_memory:
        added["visit memory"] = new.visit_sectors + 1
    if problem and added and old.critic_path:
        fail(f"--init-policy {path}: the file's critic reads the path distance last (sensor.critic_path), so the"
             f" {' and the '.join(added)} cannot be appended after it; start from a file without sensor.critic_path")
    if problem and added:
        n_new = sum(added.values())
        params = add_memory_inputs(params, n_new)
        problem = params_mismatch(params, like)
        record["added_memory_inputs"] = n_new
        print(f"adding the {' and the '.join(added)}'s {n_new} inputs to the file's network (they start with zero weight)")
    if problem and new.critic_path and not old.critic_path:
        params = add_memory_inputs(params, 3, nets=("critic",))
        problem = params_mismatch(params, like)
        record["added_critic_inputs"] = 3
        print("adding the path distance's 3 inputs to the file's critic (they start with zero weight)")
    if problem:
        fail(f"--init-policy {path}: {problem}; the file's network (ppo.network, observation sizes) must be the run's"
             " (or its ray fan a subset of the run's, at the same history)")
    n = jax.tree.leaves(params)[0].shape[0]
    print(f"starting from {path} ({n} seed{'s' if n > 1 else ''}; run seed i takes the file's seed i mod {n})")
    return seed_params(params, seeds), record


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.distributed:  # before anything touches JAX
        from seanav_jax.ppo.sharding import initialize_distributed

        try:
            initialize_distributed()
        except (ValueError, RuntimeError) as e:
            fail(f"--distributed: {e}")
    if args.minutes is not None and not args.minutes > 0:
        fail(f"--minutes {args.minutes}: must be > 0")
    if args.finish_early and args.minutes is None:
        fail("--finish-early only acts with --minutes M")
    if args.eval_trials is not None and args.eval_trials < 1:
        fail(f"--eval-trials {args.eval_trials}: must be >= 1")
    from seanav_jax.ppo.train import make_train, num_updates_of

    if args.resume:
        changed = [flag for flag, given in (
            ("--preset", args.preset is not None), ("--set", bool(args.set)), ("--disable", bool(args.disable)),
            ("--steps", args.steps is not None), ("--seeds", args.seeds is not None), ("--overwrite", args.overwrite),
            ("--init-policy", args.init_policy is not None),
        ) if given]
        if changed:
            fail(f"--resume continues a run with its own config.json; drop {', '.join(changed)} "
                 "(or start a new run with --run-dir)")
        run_dir = Path(args.resume)
        cfg = resumed_config(run_dir)
        preset = "resumed"
        for flag, given, own in (("--tier", args.tier, cfg.env.tier), ("--loco-policy", args.loco_policy,
                                                                       cfg.env.legged.loco_policy)):
            if given is not None and given != own:
                fail(f"--resume {run_dir}: the run was started with {flag} {own or '(default)'}; drop {flag} {given}")
    else:
        cfg, preset = resolve_config(args)
        run_dir = Path(args.run_dir) if args.run_dir else Path("runs") / (args.name or preset)
    if args.devices is not None:
        cfg = replace(cfg, devices=args.devices)
    from seanav_jax.ppo.sharding import devices_problem, host_state

    problem = devices_problem(cfg)
    if problem:
        fail(f"--devices: {problem}")
    if jax.default_backend() != "gpu" and not args.resume and args.preset is None:
        print(f"no GPU found (JAX backend: {jax.default_backend()}); training the CPU preset "
              f"({cfg.total_steps:,} steps, {cfg.ppo.num_envs} envs), about 15 minutes on 2 cores")
    try:
        env = make_env(cfg.env)  # the tier's env; a legged run without a walker stops here, before writing
    except WalkerError as e:
        fail(str(e))
    trainer = make_train(cfg, env)
    init_params, init_policy = None, None
    if args.init_policy is not None:  # checked before anything is written to the run directory
        init_params, init_policy = initial_params(args.init_policy, trainer, cfg.seeds, cfg)
    state, code = train_session(cfg, env, run_dir, trainer, resume=bool(args.resume), overwrite=args.overwrite,
                                quiet=args.quiet, seed=args.seed, minutes=args.minutes, prog="train",
                                init_params=init_params, init_policy=init_policy)
    if state is None:
        return code
    if trainer.devices > 1:  # the policy and the evaluation need no mesh
        state = host_state(state)
    done = int(np.asarray(state.update_step)[0])
    if done < num_updates_of(cfg):
        print(f"stopped at update {done}/{num_updates_of(cfg)}; continue with --resume {run_dir}")
        if not args.finish_early:
            return 0
    finish_run(run_dir, cfg, state, args.eval_trials, not args.no_eval, args.seed)
    print(f"run complete: {run_dir}" if done >= num_updates_of(cfg) else f"policy of update {done} written: {run_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
