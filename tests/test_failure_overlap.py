"""experiments.failure_overlap: the overlap of failed trials by hand, and its refusals; and the
per-trial list and suite fingerprint that experiments.failures writes for it."""
import json

import jax
import numpy as np
import pytest

from seanav_jax.config import PRESETS
from seanav_jax.experiments import evaluate, failure_overlap, failures

from constant_policy import save_constant_policies

BINS = {"<1.1": {"trials": 3}, "1.1-1.3": {"trials": 2}, "1.3-1.6": {"trials": 0}, ">=1.6": {"trials": 1}}


def _entry(failed, sha="abc", trials=6):
    """A failures entry over 2 seeds x 3 trials; failed: (seed, trial, detour, end, frozen),
    looping wherever not frozen."""
    return {"trials": trials, "suite_sha": sha, "by_detour": BINS,
            "failed_trials": [{"seed": s, "trial": t, "detour": d, "end_near": e, "frozen": f, "looping": not f}
                              for s, t, d, e, f in failed]}


def test_overlap_by_hand():
    a = _entry([(0, 1, 1.05, "obstacle", False), (1, 0, None, "trap", True), (1, 2, 1.2, "open", False)])
    b = _entry([(0, 1, 1.05, "trap", True), (1, 0, None, "trap", True)])
    c = _entry([(1, 0, None, "trap", False), (0, 2, 1.0, "open", False), (0, 1, 1.05, "obstacle", False)])
    r = failure_overlap.overlap({"a": a, "b": b, "c": c})
    assert r["failures"] == {"a": 3, "b": 2, "c": 3}
    # (0,1) and (1,0) by all three; (1,2) by a alone, (0,2) by c alone; (0,0) and (1,1) by none
    assert r["failed_by"] == {0: 2, 1: 2, 2: 0, 3: 2} and r["union"] == 4
    assert [(t["seed"], t["trial"]) for t in r["every"]] == [(0, 1), (1, 0)]
    assert r["every"][0]["end_near"] == {"a": "obstacle", "b": "trap", "c": "obstacle"}
    assert [t["frozen_by"] for t in r["every"]] == [1, 2] and [t["looping_by"] for t in r["every"]] == [2, 1]
    assert r["every_by_detour"] == {"<1.1": {"trials": 3, "every": 1}, "1.1-1.3": {"trials": 2, "every": 0},
                                    "1.3-1.6": {"trials": 0, "every": 0}, ">=1.6": {"trials": 1, "every": 1}}


def test_failure_report_lists_each_failure_and_fingerprints_its_suites(tmp_path):
    """A file whose seed 0 drives ahead and seed 1 stands: in 2 s no 6 m goal is reached, so
    every trial is listed, seed 1's frozen and seed 0's not; the suites' fingerprint is the same
    for another policy and differs for other trials."""
    policy = save_constant_policies(tmp_path / "p.npz", PRESETS["tiny"], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    out = tmp_path / "r.json"
    failures.main(["--policy", str(policy), "--difficulty", "easy", "--trials", "2", "--seeds", "2",
                   "--horizon", "2", "--freeze-s", "1", "--randomization", "off", "--json", str(out)])
    e = json.loads(out.read_text())["easy"]
    listed = [(f["seed"], f["trial"], f["frozen"]) for f in e["failed_trials"]]
    assert listed == [(0, 0, False), (0, 1, False), (1, 0, True), (1, 1, True)]
    assert sum(f["frozen"] for f in e["failed_trials"]) == e["frozen"]
    assert sum(f["looping"] for f in e["failed_trials"]) == e["looping"] == 0  # 2 s: nobody loops
    assert {f["end_near"] for f in e["failed_trials"]} <= set(failures.END_KINDS)
    assert all(f["detour"] is None or f["detour"] >= 0.99 for f in e["failed_trials"])

    cfg = PRESETS["tiny"]
    scenes, trials, _ = evaluate.difficulty_suites("easy", 2, 2, cfg.env.scene)
    assert failures.suite_fingerprint(*failures.flat_seeds(jax.device_get((scenes, trials)))) == e["suite_sha"]
    other, other_trials, _ = evaluate.difficulty_suites("easy", 3, 2, cfg.env.scene)
    assert failures.suite_fingerprint(*failures.flat_seeds(jax.device_get((other, other_trials)))) != e["suite_sha"]


def test_failed_trial_list_by_hand():
    listed = failures.failed_trial_list(np.array([True, False, False, True]), np.array([False, False, True, False]),
                                        np.array([False, True, False, False]), ["open", "trap", "obstacle", "open"],
                                        np.array([1.0, 1.23456, np.inf, 2.0]), 2)
    assert listed == [{"seed": 0, "trial": 1, "detour": 1.235, "end_near": "trap", "frozen": False, "looping": True},
                      {"seed": 1, "trial": 0, "detour": None, "end_near": "obstacle", "frozen": True, "looping": False}]


def test_looping_mask_by_hand():
    """Over the last 4 samples: back and forth (3 m of path, 1 m on) loops; straight on, a
    success, a frozen trial and a short shuffle (0.6 m of path) do not."""
    back_forth = [[0, 0], [1, 0], [0, 0], [1, 0]]
    straight = [[0, 0], [1, 0], [2, 0], [3, 0]]
    shuffle = [[0, 0], [0.2, 0], [0, 0], [0.2, 0]]
    early = [[9, 9], [9, 9]]  # samples before the window do not count
    pos = np.array([early + back_forth, early + straight, early + back_forth, early + back_forth, early + shuffle], float)
    m = failures.looping_mask([False, False, True, False, False], pos, [False, False, False, True, False], window_steps=3)
    np.testing.assert_array_equal(m, [True, False, False, False, False])
    assert failures.looping_mask([False], pos[:1], [False], window_steps=3, ratio=3.5).tolist() == [False]


def test_with_oracle_by_hand():
    a = _entry([(0, 1, 1.05, "obstacle", False), (1, 0, None, "trap", True)])
    b = _entry([(0, 1, 1.05, "trap", True), (1, 0, None, "trap", True)])
    r = failure_overlap.with_oracle(failure_overlap.overlap({"a": a, "b": b}),
                                    {"failed_trials": [{"seed": 1, "trial": 0}, {"seed": 1, "trial": 2}]})
    assert [t["oracle"] for t in r["every"]] == [True, False]
    assert (r["oracle_completes_every"], r["oracle_failures"]) == (1, 2)


def test_main_writes_the_overlap_with_provenance(tmp_path, capsys):
    paths = []
    for name, failed in (("a", [(0, 1, 1.05, "obstacle", False)]), ("b", [(0, 1, 1.05, "trap", True), (1, 2, 1.2, "open", False)])):
        paths.append(tmp_path / f"{name}.json")
        paths[-1].write_text(json.dumps({"hard": _entry(failed), "provenance": {}}))
    out = tmp_path / "o.json"
    assert failure_overlap.main([str(p) for p in paths] + ["--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["hard"]["failed_by"] == {"0": 4, "1": 1, "2": 1} and r["hard"]["failures"] == {"a": 1, "b": 2}
    assert r["provenance"]["reports"] == {"a": str(paths[0]), "b": str(paths[1])} and "commit" in r["provenance"]
    assert "seed 0 trial   1: detour 1.05, ends near obstacle, trap; frozen in 1, looping in 1 of 2" in capsys.readouterr().out


@pytest.mark.parametrize("files, extra, says", [
    ({"a": _entry([])}, [], "needs two or more reports"),
    ({"a": _entry([]), "b": _entry([], sha="xyz")}, [], "b.json's hard trials are not"),
    ({"a": _entry([]), "b": _entry([], trials=9)}, [], "suite abc x 9 against abc x 6"),
    ({"a": _entry([]), "b": {k: v for k, v in _entry([]).items() if k != "failed_trials"}}, [],
     "was written before failures listed its failed trials"),
    ({"a": _entry([]), "b": {**_entry([]), "failed_trials": [{"seed": 0, "trial": 0, "detour": 1.0,
                                                             "end_near": "open", "frozen": False}]}}, [],
     "was written before failures listed its failed trials"),
    ({"a": _entry([]), "b": _entry([])}, ["--names", "x"], "--names gives 1 names for 2 reports"),
    ({"a": _entry([]), "b": _entry([])}, ["--names", "x,x"], "must be distinct"),
    ({"a": _entry([]), "b": _entry([])}, ["--difficulty", "medium"], "has no medium entry; it has: hard"),
    ({"a": _entry([]), "b": _entry([])}, ["--difficulty", "extreme"], "invalid choice"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, files, extra, says):
    paths = []
    for name, entry in files.items():
        paths.append(tmp_path / f"{name}.json")
        paths[-1].write_text(json.dumps({"hard": entry}))
    with pytest.raises(SystemExit) as e:
        failure_overlap.main([str(p) for p in paths] + extra)
    err = capsys.readouterr().err
    assert e.value.code == 2 and says in err and err.count("\n") == 1, err


@pytest.mark.parametrize("oracle, says", [
    ({"hard": {"suite_sha": "zzz", "failed_trials": []}}, "trials are not the reports': suite zzz against abc"),
    ({"hard": {"SR": 98.0}}, "has no hard entry with failed_trials"),
    ({"easy": {"suite_sha": "abc", "failed_trials": []}}, "has no hard entry with failed_trials"),
    (None, "cannot read an oracle report"),
])
def test_a_bad_oracle_report_is_one_line(tmp_path, capsys, oracle, says):
    paths = []
    for name in "ab":
        paths.append(tmp_path / f"{name}.json")
        paths[-1].write_text(json.dumps({"hard": _entry([])}))
    o = tmp_path / "oracle.json"
    if oracle is not None:
        o.write_text(json.dumps(oracle))
    with pytest.raises(SystemExit) as e:
        failure_overlap.main([str(p) for p in paths] + ["--oracle", str(o)])
    err = capsys.readouterr().err
    assert e.value.code == 2 and says in err and err.count("\n") == 1, err


def test_an_unreadable_report_is_one_line(tmp_path, capsys):
    good = tmp_path / "a.json"
    good.write_text(json.dumps({"hard": _entry([])}))
    with pytest.raises(SystemExit) as e:
        failure_overlap.main([str(good), str(tmp_path / "missing.json")])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "missing.json: cannot read a failures report" in err and err.count("\n") == 1
