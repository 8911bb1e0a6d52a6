"""Train and evaluate one row of Table 1: an ablation, the ABS-style baseline, a speed
preset, or the full SEA-Nav, all under the same budget.

    python -m seanav_jax.experiments.ablate (--disable NAME [NAME ...] | --baseline abs [--expansion]
        | --speed high|low | --full) [--seeds 3] [--budget STEPS|MINUTESm] [--resume RUN_DIR]
        [--trials 100] [--preset paper|cpu|tiny] [--tier base|legged] [--out results/ablations]

The variant trains with the seeds vmapped, is evaluated on easy/medium/hard, and its
evaluation JSON (the evaluator's shape plus the training provenance, and the variant's
name and config changes under provenance.variant) is written to <out>/<name>.json:

    --disable r_stuck l_smth   runs/ablate_r_stuck+l_smth/      r_stuck+l_smth.json
    --baseline abs             runs/baseline_abs/               abs.json
    --baseline abs --expansion runs/baseline_abs_expansion/     abs_expansion.json
    --speed high|low           runs/speed_high/, speed_low/     speed_high.json, speed_low.json
    --full                     runs/seanav_full/                seanav.json

A minutes budget (e.g. 8m) stops training at a chunk boundary; continue with the same
variant flags and --resume RUN_DIR until the run completes. With a step budget, --minutes M
ends a session at a chunk boundary before M minutes, and --resume continues it. --resume of a
run that trained to the end and was evaluated trains nothing: it writes the results file from
the run's eval.json (provenance.results_written_by names that command).
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from seanav_jax.config import TIERS
from seanav_jax.experiments.ablations import ABLATIONS, BASELINES, SPEEDS, Variant, config_mismatches, variant_of
from seanav_jax.experiments.cli import ArgumentParser, fail

PROG = "python -m seanav_jax.experiments.ablate"


def parse_budget(text: str, prog: str = PROG) -> tuple[str, float]:
    """'100000000' or '1e8' -> ('steps', n); '15m' -> ('minutes', 15); else a one-line error."""
    t = text.strip().lower()
    try:
        if t.endswith("m"):
            value = float(t[:-1])
            kind = "minutes"
        else:
            value = float(t)
            kind = "steps"
    except ValueError:
        fail(f"--budget {text!r} must be a step count (e.g. 1e8) or minutes (e.g. 15m)", prog)
    if not (value > 0 and math.isfinite(value)):
        fail(f"--budget {text!r} must be positive and finite", prog)
    return kind, value


def variant_flags(variant: Variant) -> str:
    """The ablate flags that name ``variant`` (for the 'continue with' hint)."""
    if variant.kind == "ablation":
        return "--disable " + variant.name.replace("+", " ")
    if variant.kind == "baseline":
        return "--baseline abs" + (" --expansion" if variant.name == "abs_expansion" else "")
    if variant.kind == "speed":
        return "--speed " + variant.name.removeprefix("speed_")
    return "--full"


def train_arguments(variant: Variant, args) -> tuple[list[str], Path]:
    """The ``experiments.train`` argv for this variant and its run directory."""
    if args.resume:
        return ["--resume", args.resume, "--quiet"], Path(args.resume)
    run_dir = Path("runs") / variant.run_name
    argv = ["--run-dir", str(run_dir), "--seeds", str(args.seeds), "--quiet"]
    if variant.kind == "ablation":
        argv += ["--disable", *variant.name.split("+")]
    else:
        for key, value in variant.changes.items():
            argv += ["--set", f"{key}={json.dumps(value)}"]
    if args.preset:
        argv += ["--preset", args.preset]
    if args.tier != "base":  # forwarded only when asked for, so train's default stays the default
        argv += ["--tier", args.tier]
    return argv, run_dir


def budget_arguments(args) -> list[str]:
    """The ``experiments.train`` flags of --budget, --minutes and --trials (one-line errors for bad ones)."""
    out = []
    if args.minutes is not None and not (args.minutes > 0 and math.isfinite(args.minutes)):
        fail(f"--minutes {args.minutes}: must be a positive number of minutes", PROG)
    if args.budget:
        kind, value = parse_budget(args.budget)
        if kind == "minutes" and args.minutes is not None:
            fail(f"--minutes with a minutes --budget ({args.budget}): give the budget in steps, or drop --minutes", PROG)
        if kind == "minutes":
            out += ["--minutes", str(value)]
        elif not args.resume:  # a resumed run keeps the length in its config.json
            out += ["--steps", str(int(value))]
    if args.minutes is not None:
        out += ["--minutes", str(args.minutes)]
    if args.trials:
        out += ["--eval-trials", str(args.trials)]
    return out


def evaluated_run(run_dir: Path) -> bool:
    """True when ``run_dir`` trained every planned update and its final evaluation is in
    eval.json: resuming it has nothing to train. (A run stopped early by --finish-early has an
    eval.json too, but fewer updates than planned.)"""
    try:
        training = json.loads((run_dir / "eval.json").read_text())["provenance"]["training"]
        return int(training["updates"]) >= int(training["planned_updates"]) > 0
    except (OSError, ValueError, KeyError, TypeError):
        return False


def check_resumed_run(run_dir: Path, variant: Variant) -> None:
    """One-line error when the run in ``run_dir`` was not trained as ``variant``."""
    path = run_dir / "config.json"
    try:
        cfg = json.loads(path.read_text())
    except (OSError, ValueError):
        return  # train names what is wrong with the directory
    bad = config_mismatches(cfg, variant.changes) if isinstance(cfg, dict) else []
    if bad:
        fail(f"--resume {run_dir}: that run was not trained as {variant_flags(variant)} "
             f"({', '.join(bad[:3])}{' ...' if len(bad) > 3 else ''} differ{'s' if len(bad) == 1 else ''})", PROG)


def build_parser() -> ArgumentParser:
    names = "; ".join(f"{k}: {v[0]}" for k, v in ABLATIONS.items())
    p = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("--disable", nargs="+", default=[], metavar="NAME", help=f"ablations (several combine): {names}")
    p.add_argument("--baseline", default=None, metavar="abs", help=f"baseline: {BASELINES['abs'][0]}")
    p.add_argument("--expansion", action="store_true", help="with --baseline abs: the expanded collision shape (Table 1e)")
    p.add_argument("--speed", default=None, metavar="high|low",
                   help="; ".join(f"{k}: {v[0]}" for k, v in SPEEDS.items()))
    p.add_argument("--full", action="store_true", help="the full SEA-Nav under the same budget (Table 1g)")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--budget", default=None, help="training budget per seed: steps (1e8) or minutes (15m)")
    p.add_argument("--preset", default=None, help="paper (GPU default) or cpu (CPU default)")
    p.add_argument("--tier", default="base", choices=TIERS, help="dynamics tier, forwarded to train (default base)")
    p.add_argument("--resume", default=None, metavar="RUN_DIR")
    p.add_argument("--minutes", type=float, default=None, metavar="M",
                   help="end this session at a chunk boundary before M minutes (a step --budget stays the "
                        "run's length); continue with --resume")
    p.add_argument("--trials", type=int, default=None, help="evaluation trials per difficulty and seed")
    p.add_argument("--out", default="results/ablations", help="folder of the results JSON")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        variant = variant_of(args.disable, args.baseline, args.expansion, args.speed, args.full)
    except ValueError as e:
        fail(str(e), PROG)
    if args.tier != "base" and variant.kind == "baseline":
        fail("--baseline abs needs --tier base: its time-left reward terms and collision termination "
             "exist on the base tier only", PROG)
    if args.seeds < 1:
        fail(f"--seeds {args.seeds}: must be >= 1", PROG)
    if args.trials is not None and args.trials < 1:
        fail(f"--trials {args.trials}: must be >= 1", PROG)
    out = Path(args.out) / f"{variant.name}.json"
    if out.parent.exists() and not out.parent.is_dir():
        fail(f"--out {args.out} is a file; give a folder (created if missing)", PROG)
    train_args, run_dir = train_arguments(variant, args)
    if args.resume:
        check_resumed_run(run_dir, variant)
    train_args += budget_arguments(args)

    evaluated = args.resume and evaluated_run(run_dir)
    if evaluated:
        print(f"{run_dir}: trained to the end and evaluated ({run_dir / 'eval.json'}); writing its results only")
    else:
        from seanav_jax.experiments import train

        rc = train.main(train_args)
        if rc != 0:
            return rc
    if not (run_dir / "eval.json").exists():
        more = f" --minutes {args.minutes:g}" if args.minutes is not None else ""
        print(f"training not complete; continue with: {PROG} {variant_flags(variant)} --resume {run_dir}{more}")
        return 0
    results = json.loads((run_dir / "eval.json").read_text())
    tier = json.loads((run_dir / "config.json").read_text()).get("env", {}).get("tier", "base")
    prov = results.setdefault("provenance", {})
    prov.setdefault("seed", prov.get("training", {}).get("master_seed"))
    prov["variant"] = {
        "kind": variant.kind, "name": variant.name, "label": variant.label, "run_dir": str(run_dir),
        "tier": tier, "changes": variant.changes}
    if evaluated:  # this command wrote the file, not the one that trained and evaluated
        from seanav_jax.io.provenance import provenance

        prov["results_written_by"] = provenance(0.0)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
