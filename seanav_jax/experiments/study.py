"""The whole simulation study in one resumable command: every Table 1 row, the speed presets
and Table 3, several at once on one GPU, then the report.

    python -m seanav_jax.experiments.study [--budget 2e7] [--parallel 4] [--rows all|NAME,...]
        [--minutes M] [--preset paper] [--seeds 3] [--trials 100] [--out results] [--dry-run]

Each row is one ``ablate`` (or ``budget_study``) process with the same step --budget, its
log in <out>/study_logs/<row>.log. A row whose results file exists is done; a row whose run
directory exists resumes it (an ``ablate`` run that finished and was evaluated only gets its
results file written again); the others start. Rows running at once split the GPU's memory.
With --minutes M no row starts after M minutes, and each started row ends its session at a
chunk boundary before M minutes from the start of this command (less a margin for its final
evaluation), so the command fits one piece of a time limit: run it again to continue. Once
every row is done, ``report`` writes the tables. --dry-run prints the plan only.

Rows: seanav (--full), the ablations (ablations.ABLATIONS), abs, abs_expansion, speed_high,
speed_low and budget_study (Table 3).
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Mapping, NamedTuple

from seanav_jax.experiments.ablations import ABLATIONS
from seanav_jax.experiments.cli import ArgumentParser, fail

PROG = "python -m seanav_jax.experiments.study"
EVAL_MARGIN_MIN = 1.5  # minutes kept free after a row's session for its final evaluation


class Row(NamedTuple):
    """One row of the study: its name (the results file stem), the module that runs it, its
    flags, and its run directory under runs/."""

    name: str
    module: str
    flags: tuple[str, ...]
    run_dir: str


def all_rows() -> list[Row]:
    """Every row, in the order they start: SEA-Nav, the ablations, the baselines, the speed
    presets, Table 3."""
    rows = [Row("seanav", "ablate", ("--full",), "runs/seanav_full")]
    rows += [Row(n, "ablate", ("--disable", n), f"runs/ablate_{n}") for n in ABLATIONS]
    rows += [Row("abs", "ablate", ("--baseline", "abs"), "runs/baseline_abs"),
             Row("abs_expansion", "ablate", ("--baseline", "abs", "--expansion"), "runs/baseline_abs_expansion"),
             Row("speed_high", "ablate", ("--speed", "high"), "runs/speed_high"),
             Row("speed_low", "ablate", ("--speed", "low"), "runs/speed_low"),
             Row("budget_study", "budget_study", (), "runs/budget_study")]
    return rows


def results_file(row: Row, out: Path) -> Path:
    """Where the row's command writes its results."""
    return out / ("table3/budget.json" if row.module == "budget_study" else f"ablations/{row.name}.json")


def row_state(row: Row, out: Path, root: Path = Path(".")) -> str:
    """'done' (results file exists), 'resume' (run directory with a config exists) or 'new'."""
    if (root / results_file(row, out)).exists():
        return "done"
    marker = "budget_study.json" if row.module == "budget_study" else "config.json"
    return "resume" if (root / row.run_dir / marker).exists() else "new"


def row_command(row: Row, state: str, *, budget: str, preset: str | None, seeds: int, trials: int,
                out: Path, minutes: float | None) -> list[str]:
    """The argv (after ``python -m``) that starts or resumes ``row``; ``minutes`` ends its session."""
    argv = [f"seanav_jax.experiments.{row.module}"]
    if row.module == "budget_study":
        argv += ["--resume", row.run_dir] if state == "resume" else ["--run-dir", row.run_dir, "--budget", budget,
                                                                      "--seeds", str(seeds)]
        argv += ["--trials", str(trials), "--out", str(results_file(row, out)), "--quiet"]
    else:
        argv += [*row.flags, "--budget", budget, "--seeds", str(seeds), "--trials", str(trials),
                 "--out", str(out / "ablations")]
        if state == "resume":
            argv += ["--resume", row.run_dir]
    if preset and state != "resume":
        argv += ["--preset", preset]
    if minutes is not None:
        argv += ["--minutes", f"{minutes:.2f}"]
    return argv


GPU_SHARE = 0.9  # of the GPU's memory, split between the rows running at once
MEMORY_VARS = ("XLA_PYTHON_CLIENT_MEM_FRACTION", "XLA_PYTHON_CLIENT_PREALLOCATE", "XLA_PYTHON_CLIENT_ALLOCATOR")


def row_environment(parallel: int, environ: Mapping[str, str]) -> dict[str, str]:
    """The environment of a row's process: ``environ`` with XLA_PYTHON_CLIENT_MEM_FRACTION =
    min(0.75, 0.9 / parallel), unless it already sets how JAX takes GPU memory.

    Each JAX process takes 75 % of the GPU's memory at its first GPU use by default; with four
    rows starting at once, the later ones found none left even to create CUDA streams (two of
    four exited with CUDA_ERROR_OUT_OF_MEMORY on an H200, 2026-12-19). A row needs ~3 GiB."""
    env = dict(environ)
    if parallel > 1 and not any(v in environ for v in MEMORY_VARS):
        env["XLA_PYTHON_CLIENT_MEM_FRACTION"] = f"{min(0.75, GPU_SHARE / parallel):.3f}"
    return env


def parse_rows(text: str) -> list[Row]:
    """'all' or comma-separated row names -> rows (one-line error naming the valid ones)."""
    rows = all_rows()
    if text.strip() == "all":
        return rows
    by_name = {r.name: r for r in rows}
    names = [t.strip() for t in text.split(",") if t.strip()]
    bad = [n for n in names if n not in by_name]
    if bad or not names:
        fail(f"--rows {bad[0] if bad else text!r} is not a row; valid: all, {', '.join(by_name)}", PROG)
    return [by_name[n] for n in names]


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("--budget", default="2e7", help="training steps per seed, the same for every row (default 2e7)")
    p.add_argument("--parallel", type=int, default=4, help="rows running at once (default 4)")
    p.add_argument("--rows", default="all", help="all, or comma-separated row names")
    p.add_argument("--minutes", type=float, default=None, help="start no row after M minutes, and end every session by then")
    p.add_argument("--preset", default=None, help="paper (GPU default) or cpu / tiny")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--trials", type=int, default=100, help="evaluation trials per difficulty and seed")
    p.add_argument("--out", default="results", help="results folder (ablations/, table3/, the report)")
    p.add_argument("--dry-run", action="store_true", help="print the plan and run nothing")
    return p


def main(argv=None) -> int:
    from seanav_jax.experiments.ablate import parse_budget

    args = build_parser().parse_args(argv)
    rows = parse_rows(args.rows)
    kind, _ = parse_budget(args.budget, PROG)
    if kind != "steps":
        fail(f"--budget {args.budget}: give steps per seed (e.g. 2e7), so that every row gets the same budget", PROG)
    for flag, value in (("--parallel", args.parallel), ("--seeds", args.seeds), ("--trials", args.trials)):
        if value < 1:
            fail(f"{flag} {value}: must be a positive integer", PROG)
    if args.minutes is not None and not (args.minutes > EVAL_MARGIN_MIN and math.isfinite(args.minutes)):
        fail(f"--minutes {args.minutes}: must be more than {EVAL_MARGIN_MIN} (kept for each row's evaluation)", PROG)
    out = Path(args.out)
    t0 = time.time()
    todo = [(r, row_state(r, out)) for r in rows]
    for r, state in todo:
        print(f"{r.name:<16} {state}")
    todo = [(r, s) for r, s in todo if s != "done"]
    if args.dry_run:
        return 0
    (out / "study_logs").mkdir(parents=True, exist_ok=True)
    running: list[tuple[Row, subprocess.Popen]] = []
    failed = []

    def reap(block: bool):
        while running and (block or any(p.poll() is not None for _, p in running)):
            for item in list(running):
                if item[1].poll() is not None:
                    running.remove(item)
                    print(f"{time.strftime('%H:%M:%S')} {item[0].name}: exit {item[1].returncode}", flush=True)
                    if item[1].returncode != 0:
                        failed.append(item[0].name)
            if block and running:
                time.sleep(1.0)

    for r, state in todo:
        while len(running) >= args.parallel:
            time.sleep(1.0)
            reap(False)
        left = None if args.minutes is None else args.minutes - (time.time() - t0) / 60 - EVAL_MARGIN_MIN
        if left is not None and left <= 0.5:
            print(f"{r.name}: not started, --minutes {args.minutes:g} is spent; run the command again")
            continue
        cmd = [sys.executable, "-m", *row_command(r, state, budget=args.budget, preset=args.preset, seeds=args.seeds,
                                                   trials=args.trials, out=out, minutes=left)]
        log = open(out / "study_logs" / f"{r.name}.log", "a")
        log.write(f"$ {' '.join(cmd)}\n")
        log.flush()
        running.append((r, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                            env=row_environment(args.parallel, os.environ))))
        print(f"{time.strftime('%H:%M:%S')} {r.name}: {state}", flush=True)
    reap(True)
    states = {r.name: row_state(r, out) for r in rows}
    done = [n for n, s in states.items() if s == "done"]
    print(f"{len(done)} of {len(rows)} rows done in {time.time() - t0:.0f} s"
          + (f"; failed: {', '.join(failed)} (see {out / 'study_logs'})" if failed else ""))
    if len(done) == len(rows) and args.rows == "all":
        from seanav_jax.experiments import report

        return report.main(["--results", str(out)])
    if len(done) < len(rows):
        print(f"continue with the same command: {' '.join([PROG] + (argv if argv is not None else sys.argv[1:]))}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
