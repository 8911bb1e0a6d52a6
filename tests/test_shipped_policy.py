"""Regression guard: the shipped policy, evaluated on the CPU with a reduced trial count,
must stay near the level its committed GPU evaluation (results/eval/seanav_base.json) shows."""
import json
from pathlib import Path

import jax
import pytest

from seanav_jax.experiments.evaluate import difficulty_suites, evaluate_policy
from seanav_jax.io.policy import SHIPPED_POLICY, load_policy

RESULTS = Path(__file__).resolve().parents[1] / "results" / "eval" / "seanav_base.json"
TRIALS = 24
# A 24-trial estimate of a rate near 50 % has a standard error of about 10 points.
MARGIN = 25.0


def test_shipped_policy_file_and_provenance():
    params, cfg, prov = load_policy(SHIPPED_POLICY)
    assert jax.tree.leaves(params)[0].shape[0] == cfg.seeds == prov["seeds"] == 3
    assert prov["env_steps_per_seed"] >= 1e8 and "experiments/train.py" in prov["command"]
    assert "H100" in prov["device"]


@pytest.mark.parametrize("difficulty, floor", [("easy", 90.0), ("hard", None)])
def test_shipped_policy_success_rate_on_cpu(difficulty, floor):
    params, cfg, _ = load_policy(SHIPPED_POLICY)
    reference = json.loads(RESULTS.read_text())[difficulty]["SR"]
    floor = reference - MARGIN if floor is None else floor
    seed0 = jax.tree.map(lambda x: x[:1], params)
    suite = {difficulty: difficulty_suites(difficulty, TRIALS, 1, cfg.env.scene)}
    res = evaluate_policy(seed0, cfg, suite)[difficulty]
    assert res["SR"] >= floor, (res, reference)
