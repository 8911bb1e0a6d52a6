"""experiments.study: its rows are ablate's variants, their states, the argv they run, and bad input."""
import json

import pytest

from seanav_jax.experiments import ablate, budget_study, study
from seanav_jax.experiments.ablations import ABLATIONS, variant_of


def test_rows_are_ablates_variants():
    rows = study.all_rows()
    names = [r.name for r in rows]
    assert len(set(names)) == len(names) == 1 + len(ABLATIONS) + 4 + 1
    for r in rows:
        if r.module != "ablate":
            continue
        a = ablate.build_parser().parse_args(list(r.flags))
        v = variant_of(a.disable, a.baseline, a.expansion, a.speed, a.full)
        assert (v.name, f"runs/{v.run_name}") == (r.name, r.run_dir)


def test_row_state(tmp_path):
    row = next(r for r in study.all_rows() if r.name == "r_stuck")
    t3 = next(r for r in study.all_rows() if r.module == "budget_study")
    out = tmp_path / "results"
    assert study.row_state(row, out, tmp_path) == "new"
    (tmp_path / row.run_dir).mkdir(parents=True)
    (tmp_path / row.run_dir / "config.json").write_text("{}")
    assert study.row_state(row, out, tmp_path) == "resume"
    (out / "ablations").mkdir(parents=True)
    (out / "ablations" / "r_stuck.json").write_text(json.dumps({}))
    assert study.row_state(row, out, tmp_path) == "done"
    (tmp_path / t3.run_dir).mkdir(parents=True)
    (tmp_path / t3.run_dir / "config.json").write_text("{}")  # a train run, not yet a budget_study one
    assert study.row_state(t3, out, tmp_path) == "new"
    (tmp_path / t3.run_dir / "budget_study.json").write_text("{}")
    assert study.row_state(t3, out, tmp_path) == "resume"


@pytest.mark.parametrize("state", ["new", "resume"])
def test_row_commands_parse_with_their_modules(state, tmp_path):
    kw = dict(budget="2e7", preset="tiny", seeds=2, trials=5, out=tmp_path, minutes=7.25)
    for r in study.all_rows():
        argv = study.row_command(r, state, **kw)
        assert argv[0] == f"seanav_jax.experiments.{r.module}"
        parser = (ablate if r.module == "ablate" else budget_study).build_parser()
        a = parser.parse_args(argv[1:])
        assert a.minutes == 7.25 and a.trials == 5
        assert a.resume == (r.run_dir if state == "resume" else None)
        assert a.preset == (None if state == "resume" else "tiny")  # a resumed run keeps its config
        if r.module == "ablate":
            assert (a.budget, a.seeds, a.out) == ("2e7", 2, str(tmp_path / "ablations"))
        else:
            assert a.out == str(tmp_path / "table3" / "budget.json")
            assert (a.budget, a.seeds) == (("2e7", 2) if state == "new" else (None, None))


def test_dry_run_lists_every_row(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert study.main(["--dry-run", "--out", str(tmp_path / "res")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == [r.name for r in study.all_rows()]
    assert all(line.split()[1] == "new" for line in lines)
    assert not (tmp_path / "res").exists()


@pytest.mark.parametrize("argv, says", [
    (["--rows", "seanav,bogus"], "'bogus' is not a row; valid: all, seanav"),
    (["--budget", "15m"], "give steps per seed"),
    (["--budget", "lots"], "must be a step count"),
    (["--parallel", "0"], "--parallel 0: must be a positive integer"),
    (["--minutes", "1"], "must be more than 1.5"),
])
def test_bad_input_is_one_line_and_exit_2(argv, says, capsys):
    with pytest.raises(SystemExit) as e:
        study.main(argv + ["--dry-run"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and says in err and err.count("\n") == 1, err


def test_one_tiny_row_runs_and_a_second_call_finds_it_done(tmp_path):
    """The one end-to-end run (~1 min on 2 cores): the row's ablate process writes its results and log."""
    import subprocess
    import sys

    from fast_compile import fast_compile_env

    cmd = [sys.executable, "-m", "seanav_jax.experiments.study", "--rows", "seanav", "--preset", "tiny", "--seeds", "1",
           "--trials", "1", "--budget", "256", "--minutes", "10", "--out", "res"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=tmp_path, env=fast_compile_env())
    assert proc.returncode == 0, proc.stdout[-1500:] + proc.stderr[-1500:]
    res = json.loads((tmp_path / "res" / "ablations" / "seanav.json").read_text())
    assert res["provenance"]["variant"]["name"] == "seanav" and res["provenance"]["training"]["env_steps_per_seed"] == 256
    log = (tmp_path / "res" / "study_logs" / "seanav.log").read_text()
    first = log.splitlines()[0].split()
    assert first[0] == "$" and 8.3 <= float(first[first.index("--minutes") + 1]) <= 8.5  # 10 less the evaluation margin
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path, env=fast_compile_env())
    assert again.returncode == 0 and "seanav           done" in again.stdout and "1 of 1 rows done" in again.stdout


def test_rows_split_the_gpu_memory_unless_told_how():
    assert study.row_environment(4, {"A": "1"}) == {"A": "1", "XLA_PYTHON_CLIENT_MEM_FRACTION": "0.225"}
    assert study.row_environment(8, {})["XLA_PYTHON_CLIENT_MEM_FRACTION"] == "0.113"  # 0.9 / 8 = 0.1125
    assert study.row_environment(1, {}) == {}  # one row keeps JAX's default
    assert study.row_environment(2, {})["XLA_PYTHON_CLIENT_MEM_FRACTION"] == "0.450"
    for var, value in (("XLA_PYTHON_CLIENT_MEM_FRACTION", "0.5"), ("XLA_PYTHON_CLIENT_PREALLOCATE", "false")):
        assert study.row_environment(4, {var: value}) == {var: value}
    env = {"B": "2"}
    study.row_environment(4, env)
    assert env == {"B": "2"}  # a copy
