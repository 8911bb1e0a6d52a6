"""Which trials several policies fail alike, from ``experiments.failures`` reports.

    python -m seanav_jax.experiments.failure_overlap A.json B.json [...] [--names a,b,...]
        [--difficulty hard] [--oracle ORACLE.json] [--json OUT]

Each file is a ``failures --json`` report of the same suites (same --trials, --seeds, arena
gap and traps: their ``suite_sha`` must agree; a file written before ``failed_trials`` existed
is refused). A trial is one (evaluation seed, trial index) pair; evaluation seed s runs each
file's policy seed s mod its seeds, as ``evaluate`` does. The report says how many trials
exactly k of the n policies fail (k = 0..n), how many each fails, and lists the trials that
every one fails, with their detour ratio and where each policy ended. Trials that every
policy fails, whatever its training, point at the arena or at what no policy so far can do;
trials that only some fail are the policies' own. ``--oracle`` takes an ``oracle --json``
report of the same suites and says which of those trials the map-aware path follower
completes: those are passable.
"""
from __future__ import annotations

import json
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from seanav_jax.experiments.cli import ArgumentParser, fail
from seanav_jax.io.provenance import provenance

PROG = "python -m seanav_jax.experiments.failure_overlap"


def trial_keys(entry: dict) -> set[tuple[int, int]]:
    """The (seed, trial) pairs of a report entry's failed trials."""
    return {(f["seed"], f["trial"]) for f in entry["failed_trials"]}


def overlap(entries: dict[str, dict]) -> dict:
    """Compare named report entries (one difficulty each, the same suites).

    Returns trials (every seed's together), failures per name, failed_by ({k: trials that
    exactly k of the n names fail}, k = 0..n), union (failed by any), and every (the trials
    all fail, sorted: seed, trial, detour, end_near per name, frozen_by and looping_by: how
    many names froze or looped there), with every_by_detour: {bin: {"trials", "every"}} from the first entry's bins."""
    from seanav_jax.experiments.failures import DETOUR_EDGES, detour_labels

    names = list(entries)
    trials = entries[names[0]]["trials"]
    keys = {n: trial_keys(e) for n, e in entries.items()}
    count = Counter(k for ks in keys.values() for k in ks)
    failed_by = {k: sum(1 for c in count.values() if c == k) for k in range(1, len(names) + 1)}
    failed_by = {0: trials - len(count), **failed_by}
    by_key = {n: {(f["seed"], f["trial"]): f for f in e["failed_trials"]} for n, e in entries.items()}
    every = []
    for k in sorted(k for k, c in count.items() if c == len(names)):
        first = by_key[names[0]][k]
        every.append({"seed": k[0], "trial": k[1], "detour": first["detour"],
                      "end_near": {n: by_key[n][k]["end_near"] for n in names},
                      "frozen_by": sum(by_key[n][k]["frozen"] for n in names),
                      "looping_by": sum(by_key[n][k]["looping"] for n in names)})
    labels = detour_labels(DETOUR_EDGES)
    ratios = np.array([np.inf if t["detour"] is None else t["detour"] for t in every])
    bins = np.digitize(ratios, DETOUR_EDGES) if len(every) else np.zeros(0, int)
    by_detour = entries[names[0]]["by_detour"]
    every_by_detour = {b: {"trials": by_detour[b]["trials"], "every": int(np.sum(bins == i))}
                       for i, b in enumerate(labels)}
    return {"trials": trials, "policies": len(names), "failures": {n: len(keys[n]) for n in names},
            "failed_by": failed_by, "union": len(count), "every": every, "every_by_detour": every_by_detour}


def with_oracle(result: dict, oracle_entry: dict) -> dict:
    """``overlap``'s result with "oracle" (True: the follower completed it) on each trial of
    "every" and "oracle_completes_every", their count."""
    missed = trial_keys(oracle_entry)
    every = [{**t, "oracle": (t["seed"], t["trial"]) not in missed} for t in result["every"]]
    return {**result, "every": every, "oracle_completes_every": sum(t["oracle"] for t in every),
            "oracle_failures": len(missed)}


def load_oracle_entry(path, difficulty: str, suite_sha: str) -> dict:
    """The difficulty's entry of an ``oracle --json`` report; a one-line error (exit 2) if it
    cannot be read, lacks the difficulty or failed_trials, or ran other suites."""
    try:
        report = json.loads(Path(path).read_text())
    except (OSError, ValueError) as e:
        fail(f"--oracle {path}: cannot read an oracle report ({e.__class__.__name__})", PROG)
    entry = report.get(difficulty)
    if not isinstance(entry, dict) or "failed_trials" not in entry or "suite_sha" not in entry:
        fail(f"--oracle {path} has no {difficulty} entry with failed_trials; run "
             f"python -m seanav_jax.experiments.oracle --difficulty {difficulty} --json FILE for it", PROG)
    if entry["suite_sha"] != suite_sha:
        fail(f"--oracle {path}'s {difficulty} trials are not the reports': suite {entry['suite_sha']} "
             f"against {suite_sha} (the same --trials, --seeds, --arena-gap and --traps make the same suites)", PROG)
    return entry


def load_entries(paths, names, difficulty: str) -> dict[str, dict]:
    """name -> the difficulty's entry of each report file; a one-line error (exit 2) for a
    missing or unreadable file, a difficulty it lacks, a file without failed_trials, or suites
    that differ from the first file's."""
    entries, first = {}, None
    for path, name in zip(paths, names):
        try:
            report = json.loads(Path(path).read_text())
        except (OSError, ValueError) as e:
            fail(f"{path}: cannot read a failures report ({e.__class__.__name__})", PROG)
        if difficulty not in report:
            have = ", ".join(k for k in report if k != "provenance") or "none"
            fail(f"{path} has no {difficulty} entry; it has: {have}", PROG)
        entry = report[difficulty]
        listed = entry.get("failed_trials")
        if listed is None or "suite_sha" not in entry or any("looping" not in f for f in listed):
            fail(f"{path} was written before failures listed its failed trials; run "
                 "python -m seanav_jax.experiments.failures again for it", PROG)
        if first is None:
            first = (path, entry)
        elif (entry["suite_sha"], entry["trials"]) != (first[1]["suite_sha"], first[1]["trials"]):
            fail(f"{path}'s {difficulty} trials are not {first[0]}'s: suite {entry['suite_sha']} x "
                 f"{entry['trials']} against {first[1]['suite_sha']} x {first[1]['trials']} (the same "
                 "--trials, --seeds, --arena-gap and --traps make the same suites)", PROG)
        entries[name] = entry
    return entries


def format_overlap(r: dict) -> str:
    n = r["policies"]
    lines = [f"{r['trials']} trials, {n} policies; failures: "
             + ", ".join(f"{k} {v}" for k, v in r["failures"].items()),
             "trials failed by exactly k policies: " + ", ".join(f"{k}: {v}" for k, v in r["failed_by"].items())
             + f"; by any: {r['union']}",
             "failed by every one, by detour ratio (of the bin's trials): "
             + ", ".join(f"{b}: {v['every']} ({v['trials']})" for b, v in r["every_by_detour"].items())]
    if "oracle_completes_every" in r:
        lines.append(f"the map-aware path follower completes {r['oracle_completes_every']} of those "
                     f"{len(r['every'])} (it fails {r['oracle_failures']} of all {r['trials']})")
    for t in r["every"]:
        ends = ", ".join(sorted(set(t["end_near"].values())))
        detour = "no path" if t["detour"] is None else f"{t['detour']:.2f}"
        follower = "" if "oracle" not in t else f"; follower {'completes' if t['oracle'] else 'fails'}"
        lines.append(f"  seed {t['seed']} trial {t['trial']:3d}: detour {detour}, ends near {ends}; "
                     f"frozen in {t['frozen_by']}, looping in {t['looping_by']} of {n}{follower}")
    return "\n".join(lines)


def build_parser() -> ArgumentParser:
    from seanav_jax.envs.scenes import DIFFICULTIES

    p = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("reports", nargs="+", metavar="REPORT.json", help="failures --json reports, two or more")
    p.add_argument("--names", default=None, help="comma-separated, one per report (default: the file names' stems)")
    p.add_argument("--difficulty", default="hard", choices=tuple(DIFFICULTIES), help="default hard")
    p.add_argument("--oracle", default=None, metavar="ORACLE.json",
                   help="an oracle --json report of the same suites: which common failures the path follower completes")
    p.add_argument("--json", default=None, metavar="OUT", help="write the overlap JSON here")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if len(args.reports) < 2:
        fail(f"needs two or more reports to compare; got {len(args.reports)}", PROG)
    names = [Path(p).stem for p in args.reports] if args.names is None else [
        s.strip() for s in args.names.split(",")]
    if len(names) != len(args.reports):
        fail(f"--names gives {len(names)} names for {len(args.reports)} reports", PROG)
    if len(set(names)) != len(names) or not all(names):
        fail(f"--names must be distinct and non-empty; got {','.join(names)}", PROG)
    t0 = time.time()
    entries = load_entries(args.reports, names, args.difficulty)
    result = overlap(entries)
    if args.oracle is not None:
        sha = next(iter(entries.values()))["suite_sha"]
        result = with_oracle(result, load_oracle_entry(args.oracle, args.difficulty, sha))
    out = {args.difficulty: result,
           "provenance": provenance(time.time() - t0, reports=dict(zip(names, args.reports)), oracle=args.oracle)}
    print(format_overlap(result))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
