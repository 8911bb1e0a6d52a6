"""Assemble the simulation study's tables and figures from the results JSON files alone.

    python -m seanav_jax.experiments.report [--results results] [--out results]

Reads <results>/ablations/*.json (experiments.ablate), <results>/table3/budget.json
(experiments.budget_study) and, where they exist, <results>/corridor/*.json and
<results>/dynamic/*.json, and writes <out>/TABLE1.md (our rows next to the paper's, mean ±
std over seeds, each row's source file, commit, budget and device; rows not run yet say so
with the command that runs them; the speed presets; rows whose budgets differ are flagged;
where our order of the variants departs from the paper's, the pairs are listed), <out>/TABLE3.md
and <out>/figures/table1.png, table3.png. The paper's numbers come from
experiments/paper_tables.py. Hand-written explanations go into <results>/report_notes.json
({"table1": "...", "table3": "..."}) and are copied into the tables.
"""
from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

from seanav_jax.experiments.cli import ArgumentParser, fail
from seanav_jax.experiments.paper_tables import (DIFFICULTIES, PAPER_SOURCE, TABLE1, TABLE2_SPEED, TABLE3,
                                                 TABLE3_DEVICE)

PROG = "python -m seanav_jax.experiments.report"
ABLATE = "python -m seanav_jax.experiments.ablate"
NOTES_FILE = "report_notes.json"
METRICS = ("SR", "CR", "TR")
BETTER_HIGH = {"SR": True, "CR": False, "TR": False}


def run_command(name: str) -> str:
    """The command that writes results/ablations/<name>.json."""
    if name == "seanav":
        return f"{ABLATE} --full"
    if name in ("abs", "abs_expansion"):
        return f"{ABLATE} --baseline abs" + (" --expansion" if name == "abs_expansion" else "")
    if name.startswith("speed_"):
        return f"{ABLATE} --speed {name.removeprefix('speed_')}"
    return f"{ABLATE} --disable {name.replace('+', ' ')}"


# ------------------------------------------------------------------------------- reading


def read_json(path: Path) -> tuple[dict | None, str | None]:
    """(the file's dict, None) or (None, why it cannot be used)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as e:
        return None, f"unreadable ({type(e).__name__})"
    return (data, None) if isinstance(data, dict) else (None, "not a JSON object")


def cell_problem(entry) -> str | None:
    """What is missing from one difficulty's entry ({SR, SR_std, CR, ...}), or None."""
    if not isinstance(entry, dict):
        return "not an object"
    bad = [k for m in METRICS for k in (m, f"{m}_std") if not isinstance(entry.get(k), (int, float))]
    return f"missing {', '.join(bad)}" if bad else None


def row_budget(prov: dict) -> dict:
    """The training budget a results file records: env steps per seed, seeds, updates done and planned."""
    t = prov.get("training") if isinstance(prov.get("training"), dict) else {}
    return {"env_steps_per_seed": t.get("env_steps_per_seed"), "seeds": t.get("seeds"), "updates": t.get("updates"),
            "planned_updates": t.get("planned_updates"), "train_wall_s": t.get("train_wall_s"),
            "device": t.get("device"), "commit": t.get("commit")}


def load_rows(folder: Path) -> tuple[dict[str, dict], dict[str, str]]:
    """name -> row ({difficulty: cell, 'file', 'provenance', 'budget', 'label'}) for every usable
    <folder>/*.json, and name -> problem for the others."""
    rows, problems = {}, {}
    for path in sorted(folder.glob("*.json")) if folder.is_dir() else []:
        data, why = read_json(path)
        if data is None:
            problems[path.stem] = why
            continue
        bad = {d: cell_problem(data.get(d)) for d in DIFFICULTIES}
        bad = {d: p for d, p in bad.items() if p}
        if bad:
            problems[path.stem] = "; ".join(f"{d}: {p}" for d, p in bad.items())
            continue
        prov = data.get("provenance") if isinstance(data.get("provenance"), dict) else {}
        variant = prov.get("variant") if isinstance(prov.get("variant"), dict) else {}
        rows[path.stem] = {**{d: data[d] for d in DIFFICULTIES}, "file": str(path), "provenance": prov,
                           "budget": row_budget(prov), "label": variant.get("label")}
    return rows, problems


def read_notes(results: Path) -> dict:
    data, _ = read_json(results / NOTES_FILE)
    return data or {}


# ------------------------------------------------------------------------------ analysis


def budget_key(row: dict) -> tuple:
    b = row["budget"]
    return (b["env_steps_per_seed"], b["seeds"])


def budget_text(key: tuple) -> str:
    steps, seeds = key
    if steps is None:
        return "unknown (no training provenance)"
    return f"{steps:,} env steps per seed x {seeds} seed{'s' if seeds != 1 else ''}"


def budget_flags(rows: dict[str, dict]) -> tuple[tuple | None, list[str]]:
    """The most common budget among the rows and the names of the rows whose budget differs from it."""
    if not rows:
        return None, []
    common = Counter(budget_key(r) for r in rows.values()).most_common(1)[0][0]
    return common, [n for n, r in rows.items() if budget_key(r) != common]


def order_departures(ours: dict[str, dict], paper: dict[str, dict], difficulty: str, metric: str) -> list[dict]:
    """Pairs of rows that the paper and we order oppositely by ``metric`` on ``difficulty``
    (strictly: a tie on either side is no departure). Each: a, b (paper ranks a better),
    the paper's and our values, and whether our gap is within our two stds."""
    names = [n for n in paper if n in ours]
    sign = 1.0 if BETTER_HIGH[metric] else -1.0
    out = []
    for i, x in enumerate(names):
        for y in names[i + 1:]:
            if paper[x][difficulty][metric] == paper[y][difficulty][metric]:
                continue
            a, b = (x, y) if sign * (paper[x][difficulty][metric] - paper[y][difficulty][metric]) > 0 else (y, x)
            oa, ob = ours[a][difficulty][metric], ours[b][difficulty][metric]
            if sign * (oa - ob) < 0:
                noise = ours[a][difficulty][f"{metric}_std"] + ours[b][difficulty][f"{metric}_std"]
                out.append({"better_in_paper": a, "worse_in_paper": b,
                            "paper": (paper[a][difficulty][metric], paper[b][difficulty][metric]),
                            "ours": (oa, ob), "within_noise": abs(oa - ob) <= noise})
    return out


def kendall_tau(xs: list[float], ys: list[float]) -> float | None:
    """Kendall's tau-a between two equally long lists (None for fewer than two items)."""
    n = len(xs)
    if n < 2:
        return None
    s = 0
    for i in range(n):
        for j in range(i + 1, n):
            dx, dy = xs[i] - xs[j], ys[i] - ys[j]
            s += (dx * dy > 0) - (dx * dy < 0)
    return s / (n * (n - 1) / 2)


# ------------------------------------------------------------------------------ markdown


def pm(mean, std) -> str:
    return f"{mean:.2f} ± {std:.2f}"


def cells(entry: dict) -> list[str]:
    return [pm(entry[m], entry[f"{m}_std"]) for m in METRICS]


def table_header(first: list[str]) -> list[str]:
    cols = first + [f"{d.capitalize()} {m}" for d in DIFFICULTIES for m in METRICS]
    return ["| " + " | ".join(cols) + " |", "|" + " --- |" * len(cols)]


def short_commit(c) -> str:
    return str(c)[:12] if c else "unknown"


def table1_markdown(rows: dict, problems: dict, notes: dict, results: Path) -> str:
    common, differing = budget_flags({n: r for n, r in rows.items() if n in TABLE1})
    lines = ["# Table 1: ablations and baselines in simulation", "",
             f"Generated by `{PROG}` from `{results}/ablations/*.json`. The paper's numbers are from "
             f"{PAPER_SOURCE}, transcribed in `seanav_jax/experiments/paper_tables.py`. Mean ± std over "
             "seeds, in percent. SR + TR = 100; CR counts trials with any contact of the expanded "
             "collision shape, whatever the outcome.", ""]
    if common is None:
        lines += ["No row has been run yet.", ""]
    else:
        lines += [f"**Training budget:** {budget_text(common)} for "
                  f"{'every row run' if not differing else 'most rows'}."]
        if differing:
            lines += ["", "**Budgets differ** (these rows are not comparable with the others as they stand): "
                      + "; ".join(f"`{n}`: {budget_text(budget_key(rows[n]))}" for n in differing) + "."]
        short = [n for n, r in rows.items() if n in TABLE1 and r["budget"]["updates"] is not None
                 and r["budget"]["planned_updates"] is not None and r["budget"]["updates"] < r["budget"]["planned_updates"]]
        if short:
            lines += ["", "**Stopped early** (fewer updates than planned): " + ", ".join(
                f"`{n}` ({rows[n]['budget']['updates']} of {rows[n]['budget']['planned_updates']})" for n in short) + "."]
        lines += [""]
    lines += table_header(["Method", "source"])
    group = None
    for name, paper in TABLE1.items():
        if paper["group"] != group:
            group = paper["group"]
            lines.append(f"| **{group}** |" + " |" * 10)
        flag = " ⚠ budget" if name in differing else ""
        if name in rows:
            lines.append(f"| {paper['label']} | ours{flag} | " + " | ".join(
                c for d in DIFFICULTIES for c in cells(rows[name][d])) + " |")
        else:
            why = f" ({problems[name]})" if name in problems else ""
            lines.append(f"| {paper['label']} | ours | not run{why}: `{run_command(name)}` |" + " |" * 8)
        lines.append("| | paper | " + " | ".join(c for d in DIFFICULTIES for c in cells(paper[d])) + " |")
    lines += ["", "## Sources", "",
              "| row | file | commit | budget | updates | training wall (s) | training device | evaluation device | trials x seeds |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, r in rows.items():
        b, prov = r["budget"], r["provenance"]
        upd = f"{b['updates']}/{b['planned_updates']}" if b["updates"] is not None else "?"
        ts = f"{r['easy'].get('trials', '?')} x {r['easy'].get('seeds', '?')}"
        lines.append(f"| `{name}` | `{r['file']}` | {short_commit(b['commit'] or prov.get('commit'))} | "
                     f"{budget_text(budget_key(r))} | {upd} | {b['train_wall_s'] if b['train_wall_s'] is not None else '?'} | "
                     f"{b['device'] or '?'} | {prov.get('device', '?')} | {ts} |")
    if not rows:
        lines.append("| (none) | | | | | | | | |")
    lines += ["", *ordering_markdown({n: r for n, r in rows.items() if n in TABLE1}, notes)]
    lines += ["", *speed_markdown(rows)]
    others = [n for n in rows if n not in TABLE1 and not n.startswith("speed_")]
    if others:
        lines += ["", "## Other variants", ""] + table_header(["variant", "label"])
        for n in others:
            lines.append(f"| `{n}` | {rows[n]['label'] or ''} | " + " | ".join(
                c for d in DIFFICULTIES for c in cells(rows[n][d])) + " |")
    bad_other = {n: p for n, p in problems.items() if n not in TABLE1}
    if bad_other:
        lines += ["", "Files that could not be used: " + "; ".join(f"`{n}.json`: {p}" for n, p in bad_other.items())]
    return "\n".join(lines) + "\n"


def ordering_markdown(ours: dict, notes: dict) -> list[str]:
    lines = ["## Order of the variants: ours against the paper's", ""]
    if len(ours) < 2:
        return lines + ["Fewer than two rows have been run; nothing to compare yet."]
    lines += [f"Over the {len(ours)} rows run. A departure is a pair that the paper orders one way and we "
              "order the other way (ties are not departures); 'within noise' means our gap is at most the sum "
              "of the two rows' stds.", "",
              "| difficulty | metric | Kendall tau (ours vs paper) | departures |", "| --- | --- | --- | --- |"]
    details = []
    for d in DIFFICULTIES:
        for m in ("SR", "CR"):
            names = [n for n in TABLE1 if n in ours]
            tau = kendall_tau([ours[n][d][m] for n in names], [TABLE1[n][d][m] for n in names])
            deps = order_departures(ours, TABLE1, d, m)
            lines.append(f"| {d} | {m} | {'n/a' if tau is None else f'{tau:.2f}'} | {len(deps)} |")
            for x in deps:
                a, b = TABLE1[x["better_in_paper"]]["label"], TABLE1[x["worse_in_paper"]]["label"]
                details.append(f"- {d} {m}: the paper has {a} ({x['paper'][0]:.2f}) "
                               f"{'above' if BETTER_HIGH[m] else 'below'} {b} ({x['paper'][1]:.2f}); "
                               f"ours {x['ours'][0]:.2f} vs {x['ours'][1]:.2f}"
                               f"{' (within noise)' if x['within_noise'] else ''}")
    lines += [""] + (["**Our order departs from the paper's:**", ""] + details if details
                     else ["Our order agrees with the paper's for every pair."])
    note = notes.get("table1")
    lines += ["", "**Explanation:** " + (note if isinstance(note, str) and note.strip()
                                         else f"_not written yet; add it under \"table1\" in results/{NOTES_FILE}._")]
    return lines


def speed_markdown(rows: dict) -> list[str]:
    lines = ["## Speed presets", "",
             "The paper trains SEA-Nav with a 1.75 m/s and a 0.75 m/s limit (Table 2, real world only). "
             "Ours in simulation (avg speed: m/s over successful trials), with the full SEA-Nav (1.5 m/s) "
             "for reference:", "",
             "| variant | " + " | ".join(f"{d.capitalize()} {m}" for d in DIFFICULTIES for m in ("SR", "CR", "avg speed")) + " |",
             "|" + " --- |" * 10]
    for name, label in (("seanav", "SEA-Nav (1.5 m/s)"), ("speed_high", "SEA-Nav-h (1.75 m/s)"),
                        ("speed_low", "SEA-Nav-l (0.75 m/s)")):
        if name in rows:
            r = rows[name]
            lines.append(f"| {label} | " + " | ".join(
                f"{pm(r[d]['SR'], r[d]['SR_std'])} | {pm(r[d]['CR'], r[d]['CR_std'])} | {r[d].get('avg_speed', float('nan')):.2f}"
                for d in DIFFICULTIES) + " |")
        else:
            lines.append(f"| {label} | not run: `{run_command(name)}` |" + " |" * 8)
    lines += ["", "The paper's real-world speed rows (Table 2; SR %, CR %, average speed m/s per scene):", ""]
    for name, p in TABLE2_SPEED.items():
        lines.append(f"- {p['label']}: " + "; ".join(f"{s} {v[0]} / {v[1]} / {v[2]}" for s, v in p["scenes"].items()))
    return lines


def table3_markdown(budget: dict | None, problem: str | None, notes: dict, results: Path) -> str:
    lines = ["# Table 3: SEA-Nav at fractions of the training budget", "",
             f"Generated by `{PROG}` from `{results}/table3/budget.json`; the paper's rows (15-60 minutes on "
             f"one {TABLE3_DEVICE}) are from {PAPER_SOURCE}. Mean ± std over seeds, in percent. Each point of "
             "ours is a checkpoint of one run; its wall-clock is the training time since the run started "
             "(compilation included), on the device named.", ""]
    if budget is None:
        lines += [f"Not run{f' ({problem})' if problem else ''}: `python -m seanav_jax.experiments.budget_study`", ""]
        points = []
    else:
        b, prov = budget.get("budget", {}), budget.get("provenance", {})
        kind = b.get("kind")
        budget_str = (f"{b.get('value')} minutes of training" if kind == "minutes"
                      else f"{b.get('env_steps_per_seed', b.get('value')):,} env steps per seed ({b.get('updates')} updates)")
        lines += [f"**Budget:** {budget_str}, {budget.get('seeds')} seeds, {budget.get('trials')} trials per "
                  f"difficulty and seed. Run `{budget.get('run_dir')}`; commit {short_commit(prov.get('commit'))}; "
                  f"training wall-clock {budget.get('train_wall_s')} s; evaluated on {prov.get('device_eval', prov.get('device'))}.", ""]
        points = [p for p in budget.get("points", []) if isinstance(p, dict)]
        unreached = [p["percent"] for p in points if p.get("reached") is False]
        if unreached:
            lines += [f"**Not reached:** training ended before {', '.join(f'{x} %' for x in unreached)} of the "
                      "minutes budget; those points are the last checkpoint.", ""]
    lines += table_header(["point", "update", "env steps / seed", "wall-clock (s)", "device"])
    paper_minutes = sorted(TABLE3)
    for i, minutes in enumerate(paper_minutes):
        pct = round(100 * minutes / paper_minutes[-1])
        p = next((q for q in points if q.get("percent") == pct), None)
        if p is not None and not any(cell_problem(p.get(d)) for d in DIFFICULTIES):
            lines.append(f"| ours {pct} % | {p.get('update')} | {p.get('env_steps_per_seed', '?'):,} | "
                         f"{p.get('train_wall_s') if p.get('train_wall_s') is not None else '?'} | {p.get('device') or '?'} | "
                         + " | ".join(c for d in DIFFICULTIES for c in cells(p[d])) + " |")
        else:
            lines.append(f"| ours {pct} % | not run | | | |" + " |" * 9)
        lines.append(f"| paper {minutes} min | | | {60 * minutes} | {TABLE3_DEVICE} | "
                     + " | ".join(c for d in DIFFICULTIES for c in cells(TABLE3[minutes][d])) + " |")
    note = notes.get("table3")
    lines += ["", "**Explanation:** " + (note if isinstance(note, str) and note.strip()
                                         else f"_not written yet; add it under \"table3\" in results/{NOTES_FILE}._")]
    return "\n".join(lines) + "\n"


def metric_entries(obj, path=(), depth: int = 0) -> list[tuple[str, dict]]:
    """(dotted key, entry) for every dict holding an 'SR' number, up to 3 levels down (not provenance)."""
    if not isinstance(obj, dict) or depth > 3:
        return []
    if isinstance(obj.get("SR"), (int, float)):
        return [(".".join(path) or "(top)", obj)]
    out = []
    for k, v in obj.items():
        if k != "provenance":
            out += metric_entries(v, path + (str(k),), depth + 1)
    return out


def extra_section(title: str, folder: Path) -> list[str]:
    """A section for another study's JSON files (corridor, dynamic): one table row per entry with an SR."""
    files = sorted(folder.glob("*.json")) if folder.is_dir() else []
    if not files:
        return []
    lines = ["", f"## {title} (`{folder}`)", "", "| file | entry | SR | CR | TR | avg speed | commit | device |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for path in files:
        data, why = read_json(path)
        entries = metric_entries(data) if data is not None else []
        prov = data.get("provenance", {}) if data is not None and isinstance(data.get("provenance"), dict) else {}
        skipped = [(k, v) for k, v in (data or {}).items() if isinstance(v, dict) and v.get("status") == "not run"]
        for key, v in skipped:
            lines.append(f"| `{path.name}` | {key} | not run: {v.get('reason', '')} | | | | | |")
        if not entries and not skipped:
            lines.append(f"| `{path.name}` | {why or 'no entry with an SR'} | | | | | | |")
        for key, e in entries:
            def val(m):
                v = e.get(m)
                s = e.get(f"{m}_std")
                return "" if not isinstance(v, (int, float)) else (pm(v, s) if isinstance(s, (int, float)) else f"{v:.2f}")
            sp = e.get("avg_speed")
            lines.append(f"| `{path.name}` | {key} | {val('SR')} | {val('CR')} | {val('TR')} | "
                         f"{f'{sp:.2f}' if isinstance(sp, (int, float)) else ''} | {short_commit(prov.get('commit'))} | "
                         f"{prov.get('device', '?')} |")
    return lines


def corridor_motion_section(folder: Path) -> list[str]:
    """The §4.3 motion table from <folder>/corridor.json: per policy, mean / worst trial of peak |cy|
    (m/s), peak |da| (norm of the per-step command change), min clearance (m), and contact frames."""
    data, _ = read_json(folder / "corridor.json") if (folder / "corridor.json").exists() else (None, None)
    rows = [(k, v) for k, v in (data or {}).items() if isinstance(v, dict) and "peak_cy" in v]
    if not rows:
        return []
    mw = lambda d: f"{d['mean']:.3f} / {d['worst']:.3f}"  # noqa: E731
    lines = ["", "Motion on the track (mean / worst trial; the command the env executes):", "",
             "| policy | peak abs(cy) (m/s) | peak abs(da) per step | min clearance (m) | contact frames | CR |",
             "| --- | --- | --- | --- | --- | --- |"]
    for name, r in rows:
        lines.append(f"| {name} | {mw(r['peak_cy'])} | {mw(r['peak_da']['norm'])} | {mw(r['min_clearance'])} | "
                     f"{r['contact_frames']:.1f} | {r['CR']:.2f} |")
    figs = [f for f in ("trajectories.png", "velocity.png") if (folder / f).exists()]
    if figs:
        lines += ["", "Figures: " + ", ".join(f"`{folder / f}`" for f in figs)]
    return lines


# ------------------------------------------------------------------------------- figures


def table1_figure(rows: dict, out_png: Path) -> Path | None:
    """SR and CR per variant and difficulty: ours as bars with std, the paper's as markers."""
    names = [n for n in TABLE1 if n in rows]
    if not names:
        return None
    from seanav_jax.io.plots import _pyplot

    plt = _pyplot()
    import numpy as np

    fig, axes = plt.subplots(2, 3, figsize=(15, 0.45 * len(names) * 2 + 3), squeeze=False)
    y = np.arange(len(names))
    for col, d in enumerate(DIFFICULTIES):
        for row, m in enumerate(("SR", "CR")):
            ax = axes[row, col]
            ax.barh(y, [rows[n][d][m] for n in names], xerr=[rows[n][d][f"{m}_std"] for n in names],
                    color="tab:blue" if m == "SR" else "tab:red", alpha=0.7, label="ours")
            ax.scatter([TABLE1[n][d][m] for n in names], y, color="k", marker="D", s=18, zorder=3, label="paper")
            ax.set_yticks(y, [TABLE1[n]["label"] for n in names], fontsize=7)
            ax.invert_yaxis()
            ax.set_xlim(0, 105)
            ax.set_title(f"{d}: {m} (%)", fontsize=9)
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return out_png


def table3_figure(budget: dict, out_png: Path) -> Path | None:
    """SR and CR against the share of the budget: ours (a checkpoint per point) and the paper's."""
    points = [p for p in budget.get("points", []) if isinstance(p, dict)
              and not any(cell_problem(p.get(d)) for d in DIFFICULTIES)]
    if not points:
        return None
    from seanav_jax.io.plots import _pyplot

    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    paper_minutes = sorted(TABLE3)
    for ax, m in zip(axes, ("SR", "CR")):
        for d, color in zip(DIFFICULTIES, ("tab:green", "tab:orange", "tab:red")):
            ax.errorbar([p["percent"] for p in points], [p[d][m] for p in points], yerr=[p[d][f"{m}_std"] for p in points],
                        color=color, marker="o", capsize=3, label=f"ours {d}")
            ax.plot([100 * t / paper_minutes[-1] for t in paper_minutes], [TABLE3[t][d][m] for t in paper_minutes],
                    color=color, ls="--", marker="x", label=f"paper {d}")
        ax.set_xlabel("share of the training budget (%); paper: of 60 min")
        ax.set_ylabel(f"{m} (%)")
        ax.set_xticks([25, 50, 75, 100])
    axes[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return out_png


# ---------------------------------------------------------------------------------- main


def stamp_line() -> str:
    """The last line of each table: the command, commit, device and date that wrote it."""
    from seanav_jax.io.provenance import provenance

    p = provenance(0.0)
    return f"_Written by `{p['command']}` at commit {p['commit']} on {p['device']}, {p['date']}._\n"


def build_report(results: Path, out: Path, figures: bool = True) -> list[Path]:
    """Write TABLE1.md, TABLE3.md and (with ``figures``) the figures; returns the files written."""
    rows, problems = load_rows(results / "ablations")
    notes = read_notes(results)
    budget, problem = (None, None)
    bpath = results / "table3" / "budget.json"
    if bpath.exists():
        budget, problem = read_json(bpath)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    t1 = table1_markdown(rows, problems, notes, results)
    t1 += "\n".join(extra_section("Curved corridor case study", results / "corridor")
                    + corridor_motion_section(results / "corridor")
                    + extra_section("Dynamic obstacles", results / "dynamic"))
    stamp = stamp_line()
    (out / "TABLE1.md").write_text(t1.rstrip("\n") + "\n\n" + stamp)
    written.append(out / "TABLE1.md")
    (out / "TABLE3.md").write_text(table3_markdown(budget, problem, notes, results).rstrip("\n") + "\n\n" + stamp)
    written.append(out / "TABLE3.md")
    if figures:
        for fig in (table1_figure(rows, out / "figures" / "table1.png"),
                    table3_figure(budget, out / "figures" / "table3.png") if budget else None):
            if fig is not None:
                written.append(fig)
    return written


def main(argv=None) -> int:
    p = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("--results", default="results", help="folder the results JSON files are read from")
    p.add_argument("--out", default=None, help="folder the tables and figures go to (default: --results)")
    args = p.parse_args(argv)
    results = Path(args.results)
    if not results.is_dir():
        fail(f"--results {results} is not a folder; give the folder that holds ablations/ and table3/", PROG)
    out = Path(args.out) if args.out else results
    if out.exists() and not out.is_dir():
        fail(f"--out {out} is a file; give a folder", PROG)
    for path in build_report(results, out):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
