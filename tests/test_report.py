"""experiments.report: Table 1 / Table 3 markdown and figures from synthetic results JSON,
budget flags, the ordering comparison against the paper, and the paper's transcribed numbers."""
import json

import pytest

from seanav_jax.experiments import report
from seanav_jax.experiments.paper_tables import DIFFICULTIES, TABLE1, TABLE3
from seanav_jax.io.provenance import git_commit

STEPS = 60_000_000


def _cell(sr, cr, sr_std=1.0, cr_std=0.5):
    return {"SR": sr, "SR_std": sr_std, "CR": cr, "CR_std": cr_std, "TR": round(100 - sr, 2), "TR_std": sr_std,
            "avg_speed": 1.1, "trials": 100, "seeds": 3}


def _results(sr: dict, cr: float = 1.0, steps: int = STEPS, name: str = "x") -> dict:
    """An ablate results file: per difficulty SR (given) and CR, with training provenance."""
    out = {d: _cell(sr[d], cr) for d in DIFFICULTIES}
    out["provenance"] = {"commit": "abc123def4567890", "device": "NVIDIA H100 80GB HBM3 (gpu)",
                         "training": {"env_steps_per_seed": steps, "seeds": 3, "updates": 1000, "planned_updates": 1000,
                                      "train_wall_s": 300.0, "device": "NVIDIA H100 80GB HBM3 (gpu)", "commit": "abc123def4567890"},
                         "variant": {"name": name, "label": name}}
    return out


def _write(path, data):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)


@pytest.fixture
def results(tmp_path):
    r = tmp_path / "results"
    # paper hard SR: SEA-Nav 95.67 > w/o r_stuck 86.33 > ABS 61.00; ours swap SEA-Nav and w/o r_stuck on hard
    _write(r / "ablations" / "seanav.json", _results({"easy": 99.0, "medium": 90.0, "hard": 80.0}, name="seanav"))
    _write(r / "ablations" / "r_stuck.json", _results({"easy": 98.0, "medium": 85.0, "hard": 90.0}, name="r_stuck"))
    _write(r / "ablations" / "abs.json", _results({"easy": 90.0, "medium": 60.0, "hard": 50.0}, cr=30.0, steps=30_000_000))
    _write(r / "ablations" / "speed_low.json", _results({"easy": 97.0, "medium": 88.0, "hard": 77.0}, name="speed_low"))
    _write(r / "ablations" / "history.json", "{truncated")
    points = [{"percent": p, "update": 250 * i, "env_steps_per_seed": 250 * i * 61440, "train_wall_s": 70.0 * i,
               "device": "NVIDIA H100 80GB HBM3 (gpu)", **{d: _cell(80.0 + 5 * i, 4.0 - i) for d in DIFFICULTIES}}
              for i, p in enumerate((25, 50, 75, 100), start=1)]
    _write(r / "table3" / "budget.json", {
        "run_dir": "runs/budget_study", "seeds": 3, "trials": 100, "train_wall_s": 290.0, "points": points,
        "budget": {"kind": "steps", "value": STEPS, "updates": 1000, "env_steps_per_seed": 61_440_000},
        "provenance": {"commit": "abc123def4567890", "device": "NVIDIA H100 80GB HBM3 (gpu)"}})
    return r


def test_table1_rows_budgets_and_sources(results, tmp_path):
    out = tmp_path / "out"
    written = report.build_report(results, out)
    t1 = (out / "TABLE1.md").read_text()
    assert "| SEA-Nav | ours | 99.00 ± 1.00 | 1.00 ± 0.50 | 1.00 ± 1.00 | 90.00 ± 1.00 |" in t1
    assert "| | paper | 100.00 ± 0.00 | 0.00 ± 0.00 | 0.00 ± 0.00 | 97.00 ± 1.63 | 1.33 ± 1.25 | 3.00 ± 1.63 |" in t1
    assert "| ABS | ours ⚠ budget | 90.00 ± 1.00 | 30.00 ± 0.50 |" in t1
    assert "**Training budget:** 60,000,000 env steps per seed x 3 seeds for most rows" in t1
    assert "**Budgets differ**" in t1 and "`abs`: 30,000,000 env steps per seed x 3 seeds" in t1
    assert "| SEA-Nav w/o r_guide | ours | not run: `python -m seanav_jax.experiments.ablate --disable r_guide` |" in t1
    assert "ours | not run (unreadable (JSONDecodeError)): `python -m seanav_jax.experiments.ablate --disable history`" in t1
    assert "ABS w/ Expansion | ours | not run: `python -m seanav_jax.experiments.ablate --baseline abs --expansion`" in t1
    assert f"| `seanav` | `{results}/ablations/seanav.json` | abc123def456 |" in t1
    assert "| SEA-Nav-l (0.75 m/s) | 97.00 ± 1.00 | 1.00 ± 0.50 | 1.10 |" in t1  # SR, CR, avg speed
    assert "| SEA-Nav-h (1.75 m/s) | not run: `python -m seanav_jax.experiments.ablate --speed high` |" in t1
    assert "Curved corridor" not in t1 and "Dynamic obstacles" not in t1  # no such folders: no sections
    assert {p.name for p in written} == {"TABLE1.md", "TABLE3.md", "table1.png", "table3.png"}
    for png in (out / "figures" / "table1.png", out / "figures" / "table3.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_ordering_departure_is_detected(results, tmp_path):
    report.build_report(results, tmp_path / "out", figures=False)
    t1 = (tmp_path / "out" / "TABLE1.md").read_text()
    assert "**Our order departs from the paper's:**" in t1
    assert ("- hard SR: the paper has SEA-Nav (95.67) above SEA-Nav w/o r_stuck (86.33); ours 80.00 vs 90.00" in t1)
    assert "within noise" not in t1.split("- hard SR: the paper has SEA-Nav (95.67)")[1].splitlines()[0]
    assert "| hard | SR | 0.33 | 1 |" in t1  # 3 rows: one pair of three discordant -> tau = (2 - 1) / 3
    assert 'add it under "table1" in results/report_notes.json' in t1
    _write(results / "report_notes.json", {"table1": "Our r_stuck run got lucky."})
    report.build_report(results, tmp_path / "out", figures=False)
    assert "**Explanation:** Our r_stuck run got lucky." in (tmp_path / "out" / "TABLE1.md").read_text()


def test_order_departures_and_tau_by_hand():
    paper = {n: TABLE1[n] for n in ("seanav", "r_stuck", "abs")}
    same = {n: {d: {"SR": TABLE1[n][d]["SR"], "SR_std": 0.0, "CR": TABLE1[n][d]["CR"], "CR_std": 0.0}
                for d in DIFFICULTIES} for n in paper}
    assert report.order_departures(same, paper, "hard", "SR") == []
    tied = {n: {d: {**same[n][d], "SR": 50.0} for d in DIFFICULTIES} for n in paper}
    assert report.order_departures(tied, paper, "hard", "SR") == []  # ties are no departure
    # CR: lower is better. Paper hard CR: SEA-Nav 2.33 < w/o r_stuck 5.67 < ABS 57.00; ours ABS lowest
    flipped = {n: {d: {**same[n][d]} for d in DIFFICULTIES} for n in paper}
    flipped["abs"]["hard"]["CR"] = 1.0
    deps = report.order_departures(flipped, paper, "hard", "CR")
    assert [(x["better_in_paper"], x["worse_in_paper"]) for x in deps] == [("seanav", "abs"), ("r_stuck", "abs")]
    assert report.kendall_tau([1, 2, 3], [10, 20, 30]) == 1.0
    assert report.kendall_tau([1, 2, 3], [30, 20, 10]) == -1.0
    assert report.kendall_tau([1, 2, 3], [1, 3, 2]) == pytest.approx(1 / 3)
    assert report.kendall_tau([1], [1]) is None


def test_table3_and_extra_sections(results, tmp_path):
    motion = {"peak_cy": {"mean": 0.3, "worst": 0.45}, "peak_da": {"norm": {"mean": 0.25, "worst": 0.5}},
              "min_clearance": {"mean": 0.2, "worst": 0.125}, "contact_frames": 0.0}
    _write(results / "corridor" / "corridor.json", {"SEA-Nav": {"SR": 100.0, "CR": 0.0, "avg_speed": 0.9, **motion},
                                                    "ABS": {"SR": 0.0, "CR": 100.0}, "provenance": {"commit": "fff"},
                                                    "l_reg": {"status": "not run", "reason": "no policy file"}})
    _write(results / "dynamic" / "dyn.json", {"note": "nothing to show"})
    report.build_report(results, tmp_path / "out", figures=False)
    t3 = (tmp_path / "out" / "TABLE3.md").read_text()
    assert "| ours 25 % | 250 | 15,360,000 | 70.0 | NVIDIA H100 80GB HBM3 (gpu) | 85.00 ± 1.00 | 3.00 ± 0.50 |" in t3
    assert "| paper 15 min | | | 900 | RTX 4090 | 98.67 ± 0.94 | 1.33 ± 1.25 | 1.33 ± 0.47 |" in t3
    assert "**Budget:** 61,440,000 env steps per seed (1000 updates), 3 seeds" in t3
    t1 = (tmp_path / "out" / "TABLE1.md").read_text()
    assert "| `corridor.json` | SEA-Nav | 100.00 | 0.00 |  | 0.90 | fff |" in t1
    assert "| `dyn.json` | no entry with an SR |" in t1
    assert "| `corridor.json` | l_reg | not run: no policy file |" in t1
    # the motion table has a row for the policy with motion metrics only
    assert "| SEA-Nav | 0.300 / 0.450 | 0.250 / 0.500 | 0.200 / 0.125 | 0.0 | 0.00 |" in t1
    motion_rows = t1.split("Motion on the track")[1].split("## Dynamic")[0]
    assert "| ABS |" not in motion_rows and motion_rows.count("| SEA-Nav |") == 1
    # both tables end with what wrote them
    commit = git_commit()
    for table in (t1, t3):
        assert table.splitlines()[-1].startswith("_Written by `") and f"at commit {commit} on " in table.splitlines()[-1]


def test_nothing_run_yet(tmp_path):
    (tmp_path / "results").mkdir()
    report.build_report(tmp_path / "results", tmp_path / "out")
    t1, t3 = (tmp_path / "out" / "TABLE1.md").read_text(), (tmp_path / "out" / "TABLE3.md").read_text()
    assert "No row has been run yet." in t1 and t1.count("not run") >= len(TABLE1)
    assert "Not run: `python -m seanav_jax.experiments.budget_study`" in t3 and t3.count("| ours 25 % | not run") == 1
    assert not (tmp_path / "out" / "figures").exists()


def test_bad_folders_are_one_line_errors(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        report.main(["--results", str(tmp_path / "nope")])
    assert e.value.code == 2 and "is not a folder" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    with pytest.raises(SystemExit):
        report.main(["--results", str(tmp_path), "--out", str(tmp_path / "file")])
    assert "is a file" in capsys.readouterr().err


def test_paper_numbers_as_transcribed():
    """SR + TR = 100 in every row of the paper's Tables 1 and 3 but one that the paper itself
    prints with 101 (ABS w/ Expansion, easy); the stds of SR and TR agree but in four cells.
    (The transcription was also compared with the paper text by a script, cell by cell.)"""
    odd_sum = {("abs_expansion", "easy")}
    odd_std = {("abs_expansion", "medium"), ("expansion", "medium"), ("t3_15", "easy"), ("t3_45", "hard")}
    rows = {**TABLE1, **{f"t3_{m}": TABLE3[m] for m in TABLE3}}
    assert len(TABLE1) == 13 and sorted(TABLE3) == [15, 30, 45, 60]
    for name, row in rows.items():
        for d in DIFFICULTIES:
            c = row[d]
            assert ((name, d) in odd_sum) == (abs(c["SR"] + c["TR"] - 100.0) > 0.011), (name, d)
            assert ((name, d) in odd_std) == (c["SR_std"] != c["TR_std"]), (name, d)
    assert TABLE1["seanav"] == {**TABLE1["seanav"], **{d: TABLE3[60][d] for d in DIFFICULTIES}}  # 60 min = Table 1's
