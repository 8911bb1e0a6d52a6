"""Train and evaluate a Table 1 ablation of SEA-Nav.

    python -m seanav_jax.experiments.ablate --disable r_stuck [NAME ...] [--seeds 3]
        [--budget STEPS|MINUTESm] [--resume RUN_DIR] [--trials 100]

Names (several combine): see --help. The variant trains with the seeds vmapped
(runs/ablate_<names>/), is evaluated on easy/medium/hard, and its evaluation JSON (the
evaluator's shape plus the training provenance) is written to
results/ablations/<names>.json. A minutes budget (e.g. 8m) stops training at a chunk
boundary; continue with --resume until the run completes.
"""
from __future__ import annotations

import shutil
import sys
from pathlib import Path

from seanav_jax.experiments.ablations import ABLATIONS
from seanav_jax.experiments.cli import ArgumentParser, fail


def parse_budget(text: str) -> tuple[str, float]:
    """'100000000' or '1e8' -> ('steps', n); '15m' -> ('minutes', 15)."""
    t = text.strip().lower()
    try:
        if t.endswith("m"):
            value = float(t[:-1])
            kind = "minutes"
        else:
            value = float(t)
            kind = "steps"
    except ValueError:
        fail(f"--budget {text!r} must be a step count (e.g. 1e8) or minutes (e.g. 15m)")
    if value <= 0:
        fail(f"--budget {text!r} must be positive")
    return kind, value


def main(argv=None) -> int:
    names_help = "; ".join(f"{k}: {v[0]}" for k, v in ABLATIONS.items())
    p = ArgumentParser(prog="python -m seanav_jax.experiments.ablate", description=__doc__.split("\n\n")[0])
    p.add_argument("--disable", nargs="+", required=True, metavar="NAME", help=f"ablations: {names_help}")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--budget", default=None, help="training budget per seed: steps (1e8) or minutes (15m)")
    p.add_argument("--preset", default=None, help="paper (GPU default) or cpu (CPU default)")
    p.add_argument("--resume", default=None, metavar="RUN_DIR")
    p.add_argument("--trials", type=int, default=None, help="evaluation trials per difficulty and seed")
    p.add_argument("--out", default="results/ablations", help="folder of the results JSON")
    args = p.parse_args(argv)
    bad = [n for n in args.disable if n not in ABLATIONS]
    if bad:
        fail(f"unknown ablation {bad[0]!r}; valid: {', '.join(ABLATIONS)}")
    tag = "+".join(args.disable)
    train_args = ["--seeds", str(args.seeds), "--disable", *args.disable, "--quiet"]
    if args.resume:
        train_args = ["--resume", args.resume, "--quiet"]
        run_dir = Path(args.resume)
    else:
        run_dir = Path("runs") / f"ablate_{tag}"
        train_args += ["--run-dir", str(run_dir)]
        if args.preset:
            train_args += ["--preset", args.preset]
    if args.budget:
        kind, value = parse_budget(args.budget)
        if kind == "minutes":
            train_args += ["--minutes", str(value)]
        elif not args.resume:  # a resumed run keeps the length in its config.json
            train_args += ["--steps", str(int(value))]
    if args.trials:
        train_args += ["--eval-trials", str(args.trials)]

    from seanav_jax.experiments import train

    rc = train.main(train_args)
    if rc != 0 or not (run_dir / "eval.json").exists():
        return rc
    out = Path(args.out) / f"{tag}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(run_dir / "eval.json", out)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
