"""Regression guard: each shipped policy, evaluated on the CPU with a reduced trial count, must
stay near the level its committed GPU evaluation (results/eval/<name>.json) shows."""
import json
import shlex
from pathlib import Path

import jax
import pytest

from seanav_jax.config import PRESETS
from seanav_jax.experiments.evaluate import difficulty_suites, evaluate_policy
from seanav_jax.experiments.train import build_parser, resolve_config
from seanav_jax.io.policy import DETOUR_POLICY, FAN_POLICY, SHIPPED_POLICIES, SHIPPED_POLICY, load_policy, policy_path

RESULTS = Path(__file__).resolve().parents[1] / "results" / "eval"
TRIALS = 24
# A 24-trial estimate of a rate near 50 % has a standard error of about 10 points.
MARGIN = 25.0
# The card each policy was trained on, as its provenance names it.
CARDS = {"seanav_base": "H100", "seanav_fan": "H200", "seanav_detour": "H100"}


@pytest.mark.parametrize("name", sorted(SHIPPED_POLICIES))
def test_shipped_policy_file_and_provenance(name):
    params, cfg, prov = load_policy(SHIPPED_POLICIES[name])
    assert jax.tree.leaves(params)[0].shape[0] == cfg.seeds == prov["seeds"] == 3
    assert prov["env_steps_per_seed"] >= 1e8 and "experiments/train.py" in prov["command"]
    assert CARDS[name] in prov["device"]
    assert json.loads(SHIPPED_POLICIES[name].with_suffix(".json").read_text()) == prov


@pytest.mark.parametrize("preset, path, master_seed", [("fan", FAN_POLICY, 0), ("detour", DETOUR_POLICY, 1)])
def test_preset_is_the_shipped_policy_run(preset, path, master_seed):
    """`train --preset NAME` resolves to the config the shipped policy was trained with, and so does
    the command its provenance records (--set flags on the paper or the fan preset)."""
    _, cfg, prov = load_policy(path)
    assert PRESETS[preset] == cfg
    args = build_parser().parse_args(shlex.split(prov["command"])[1:])
    assert resolve_config(args)[0] == cfg and args.seed == prov["master_seed"] == master_seed
    assert resolve_config(build_parser().parse_args(["--preset", preset]))[0] == cfg
    assert cfg.ppo == PRESETS["paper"].ppo and cfg.env != PRESETS["paper"].env  # the paper's learner, another env


@pytest.mark.parametrize("name", ["gpu_detour_lr6e-4_52Mx3", "gpu_detour_lr6e-4_seed2_52Mx3"])
def test_detour_fast_is_the_measured_run(name):
    """`--preset detour_fast` is the config of the two card runs its comment quotes: their recorded
    command resolves to it, and each ran all its updates."""
    trained = json.loads((RESULTS.parent / "tuning" / f"{name}.json").read_text())["provenance"]["training"]
    args = build_parser().parse_args(shlex.split(trained["command"])[1:])
    cfg = resolve_config(args)[0]
    assert cfg == PRESETS["detour_fast"] and trained["updates"] == trained["planned_updates"] == 850
    assert cfg.ppo.lr == 2 * PRESETS["detour"].ppo.lr and cfg.total_steps == PRESETS["detour"].total_steps // 2
    assert cfg.env == PRESETS["detour"].env


def test_shipped_names_resolve_and_paths_win(tmp_path, monkeypatch):
    assert policy_path("seanav_fan") == FAN_POLICY and policy_path("seanav_base") == SHIPPED_POLICY
    assert policy_path("seanav_detour") == DETOUR_POLICY
    assert policy_path("runs/x/policy.npz") == Path("runs/x/policy.npz")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "seanav_fan").write_text("a file of that name")
    assert policy_path("seanav_fan") == Path("seanav_fan")


@pytest.mark.parametrize("name, difficulty, floor", [("seanav_base", "easy", 90.0), ("seanav_base", "hard", None),
                                                     ("seanav_fan", "easy", 90.0), ("seanav_fan", "hard", None),
                                                     ("seanav_detour", "hard", None)])
def test_shipped_policy_success_rate_on_cpu(name, difficulty, floor):
    params, cfg, _ = load_policy(name)
    reference = json.loads((RESULTS / f"{name}.json").read_text())[difficulty]["SR"]
    floor = reference - MARGIN if floor is None else floor
    seed0 = jax.tree.map(lambda x: x[:1], params)
    suite = {difficulty: difficulty_suites(difficulty, TRIALS, 1, cfg.env.scene)}
    res = evaluate_policy(seed0, cfg, suite)[difficulty]
    assert res["SR"] >= floor, (res, reference)
