"""The benchmark at tiny sizes, so that it runs in CI and cannot rot."""
import json
import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.experiments import bench
from fast_compile import fast_compile_env


def _positive_finite(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


# The tests that read the one tiny CLI run stay on one xdist worker (the Makefile's
# --dist loadgroup), so that the run is made once.
BENCH_RUN = pytest.mark.xdist_group("bench_cli_run")


@pytest.fixture(scope="module")
def tiny_bench(tmp_path_factory):
    """(completed process, results JSON) of one CLI run of every CPU section at tiny sizes."""
    tmp = tmp_path_factory.mktemp("bench")
    out = tmp / "b.json"
    cmd = [sys.executable, "-m", "seanav_jax.experiments.bench", "--preset", "tiny", "--envs", "16",
           "--only", "env,rollout,train,plain,brax,eval,ttq,scaling,cost", "--devices-list", "1,2", "--unrolls", "1", "--train-updates", "1",
           "--eval-trials", "2", "--eval-horizon", "0.2", "--ttq-every", "2", "--ttq-run-dir", str(tmp / "ttq"), "--json", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=fast_compile_env())
    assert proc.returncode == 0, proc.stderr[-1500:]
    return proc, json.loads(out.read_text())


@BENCH_RUN
def test_bench_cli_runs_every_section_at_tiny_sizes(tiny_bench):
    proc, res = tiny_bench
    assert {"commit", "device", "command", "wall_s"} <= set(res["provenance"]) and res["device"]
    for section in ("env", "rollout", "train", "brax"):
        (row,) = res[section]
        assert row["envs"] == 16, section
        for key in ("steps_per_s", "compile_s"):
            assert _positive_finite(row[key]), (section, key, row[key])
    assert _positive_finite(res["rollout"][0]["unroll_s"]) and _positive_finite(res["train"][0]["update_s"])
    train, brax = res["train"][0], res["brax"][0]
    assert math.isfinite(train["update_share"]) and train["update_share"] < 1
    # one Brax training step has our update's geometry: 16 envs x 8 steps, 2 minibatches, 1 epoch
    assert (brax["batch_size"] * brax["num_minibatches"], brax["unroll_length"], brax["num_updates_per_batch"]) == (16, 8, 1)
    assert "flattened observation" in brax["network_note"]
    (ratio,) = res["ratio"]
    assert ratio["ours_steps_per_s"] == train["steps_per_s"] and ratio["brax_steps_per_s"] == brax["steps_per_s"]
    assert ratio["ours_over_brax"] == pytest.approx(train["steps_per_s"] / brax["steps_per_s"], abs=1e-3)
    (plain,) = res["plain"]
    assert plain["envs"] == 16 and _positive_finite(plain["steps_per_s"]) and "not computed" in plain["loss"]
    assert ratio["ours_plain_over_brax"] == pytest.approx(plain["steps_per_s"] / brax["steps_per_s"], abs=1e-3)
    sweep = res["eval_sweep"]
    assert _positive_finite(sweep["total_s"]) and set(sweep["results"]) == {"easy", "medium", "hard"}
    assert sweep["trials"] == 2 and sweep["load"]["cpu_count"] >= 1
    ttq = res["time_to_quality"]
    assert ttq["checkpoints"] == 2 and 1 <= len(ttq["evaluated"]) <= 2  # tiny: 2 updates, a checkpoint each
    assert all(p["wall_s"] > 0 and set(p) >= {"easy", "medium", "hard", "met"} for p in ttq["evaluated"])
    assert ttq["time_to_quality_s"] is None or ttq["time_to_quality_s"] > 0
    # scaling: this process sees one device, so 1 is measured (the train section's compiled chunk) and 2 skipped
    (one,) = res["scaling"]
    assert (one["devices"], one["envs_per_device"], one["envs"], one["speedup"], one["efficiency"]) == (1, 16, 16, 1.0, 1.0)
    assert _positive_finite(one["steps_per_s"]) and one["devices_named"] == ["cpu (cpu 0)"] and not one["simulated_devices"]
    assert res["scaling_skipped"]["devices"] == [2]
    (cost,) = res["cost"]
    f = cost["flops_per_step"]
    assert all(_positive_finite(f[k]) for k in ("env", "policy_sample", "values", "sgd"))
    assert f["learner"] == pytest.approx(f["policy_sample"] + f["values"] + f["sgd"], abs=2)
    assert all(_positive_finite(f[k]) for k in ("sgd_plain", "brax_sgd", "brax_learner"))
    assert cost["ours_over_brax_learner_flops"] == pytest.approx(f["learner"] / f["brax_learner"], abs=1e-3)
    assert cost["share_of_raw_max"] == bench.share_of_raw_bound(cost, res["env"][0])
    assert "ours / Brax learner FLOPs" in proc.stdout


@pytest.mark.parametrize("argv, valid", [
    (["--envs", "abc"], "positive integers"),
    (["--envs", "0"], "positive integers"),
    (["--only", "env,nope"], "valid: env, rollout, train, brax, eval, ttq"),
    (["--only", "brax", "--brax-envs", "6"], "divisible"),
    (["--only", "ttq", "--ttq-run", "/nonexistent"], "run directory"),
    (["--only", "scaling", "--devices-list", "1,0"], "positive integers"),
    (["--only", "legged", "--loco-policy", "/nonexistent.npz"], "does not exist"),
])
def test_bad_input_is_one_line_and_exit_2(argv, valid, capsys):
    with pytest.raises(SystemExit) as e:
        bench.main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and valid in err and err.count("\n") == 1


def test_paper_row_is_met_only_when_every_difficulty_meets_it():
    row = {"easy": {"SR": 100.0, "CR": 0.0}, "medium": {"SR": 97.0, "CR": 1.33}, "hard": {"SR": 95.67, "CR": 2.33}}
    assert bench.meets_paper_row(row)
    assert not bench.meets_paper_row({**row, "hard": {"SR": 95.0, "CR": 0.0}})
    assert not bench.meets_paper_row({**row, "easy": {"SR": 100.0, "CR": 1.0}})
    assert not bench.meets_paper_row({"easy": row["easy"]})


def test_run_start_time_is_the_last_row_less_the_session(tmp_path):
    (tmp_path / "metrics.csv").write_text("update,env_steps,seed,wall_time\n1,8,0,1000.0\n2,16,0,1010.0\n")
    (tmp_path / "wall.json").write_text(json.dumps({"train_wall_s": 25.0, "sessions": [{"wall_s": 25.0}]}))
    assert bench.run_start_time(tmp_path) == pytest.approx(985.0)
    (tmp_path / "wall.json").write_text(json.dumps({"train_wall_s": 9.0, "sessions": [{"wall_s": 4.0}, {"wall_s": 5.0}]}))
    with pytest.raises(ValueError, match="2 sessions"):
        bench.run_start_time(tmp_path)


def test_device_put_replicated_shim_is_contained():
    had = hasattr(jax, "device_put_replicated")
    tree = {"a": jnp.arange(3.0), "b": 2}
    with bench.brax_jax_compat():
        out = jax.device_put_replicated(tree, jax.local_devices()[:1])
    assert np.asarray(out["a"]).shape == (1, 3) and np.asarray(out["b"]).tolist() == [2]
    assert not out["a"].weak_type
    assert hasattr(jax, "device_put_replicated") == had


def test_brax_geometry_matches_one_of_our_updates():
    cfg = bench.bench_config("paper", 1280)
    geo = bench.brax_geometry(cfg)
    assert geo == {"num_envs": 1280, "unroll_length": 48, "batch_size": 320, "num_minibatches": 4,
                   "num_updates_per_batch": 5}
    assert geo["batch_size"] * geo["num_minibatches"] * geo["unroll_length"] == 1280 * 48


def test_coarse_pass_takes_every_nth_checkpoint_and_the_last():
    assert bench.coarse_then_fine(10, 4) == [3, 7, 9]
    assert bench.coarse_then_fine(8, 4) == [3, 7]
    assert bench.coarse_then_fine(3, 5) == [2]
    assert bench.coarse_then_fine(2, 1) == [0, 1]
    assert bench.coarse_then_fine(0, 3) == []


def test_xla_flops_counts_a_matmul_by_hand():
    a, b = jnp.ones((8, 16)), jnp.ones((16, 32))
    assert bench.xla_flops(jnp.dot, a, b) == 2 * 8 * 16 * 32


def test_share_of_raw_bound_by_hand():
    # env 1e-6 s per step, learner at least 3e-6 s per step: training gets at most a quarter
    assert bench.share_of_raw_bound({"learner_s_per_step_min": 3e-6}, {"steps_per_s": 1e6}) == 0.25


@pytest.fixture(scope="module")
def tiny_cost(tiny_bench):
    """The CLI run's cost section: ``update_cost(16, "tiny")``."""
    (cost,) = tiny_bench[1]["cost"]
    return cost


@BENCH_RUN
def test_update_cost_counts_at_least_the_networks_matmuls(tiny_cost):
    """Per sample, the actor's sample costs at least 2 x its weights' entries (one dot each), and the
    SGD epochs at least 3 x (actor + critic) per epoch: the forward dot and the two backward ones."""
    from seanav_jax.config import PRESETS
    from seanav_jax.envs.base import BaseNavEnv
    from seanav_jax.ppo import networks

    c = tiny_cost
    cfg = PRESETS["tiny"]
    env = BaseNavEnv(cfg.env)
    obs = jax.tree.map(lambda x: x[0], jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), 1)).obs)
    params = networks.init_policy(jax.random.PRNGKey(0), obs, cfg.ppo.network, env.action_size)
    weights = lambda tree: sum(x.size for x in jax.tree.leaves(tree) if x.ndim == 2)
    f = c["flops_per_step"]
    assert f["policy_sample"] >= 2 * weights(params["actor"])
    assert f["sgd"] >= 3 * cfg.ppo.epochs * 2 * (weights(params["actor"]) + weights(params["critic"]))
    assert _positive_finite(c["matmul_flops_per_s"]) and c["learner_s_per_step_min"] > 0


@BENCH_RUN
def test_plain_and_brax_learner_costs_by_hand(tiny_cost):
    """Eq. 3 / Eq. 4 cost work (sgd > sgd_plain); Brax's critic pass costs 2 x sum(in x out) of the
    layer sizes the brax section gives it (flattened observation, our hidden sizes) within 10 %;
    Brax's SGD at least the forward dot and the two backward ones of every layer but the first's
    input gradient; and the sums."""
    from seanav_jax.config import PRESETS

    cfg = PRESETS["tiny"]
    s = cfg.env.sensor
    obs_size = s.ray_history * s.n_rays + s.proprio_history * 12 + 2  # what BraxNavEnv tells Brax
    dots = lambda sizes: sum(a * b for a, b in zip(sizes[:-1], sizes[1:]))
    hidden = list(cfg.ppo.network.hidden)
    w_pi, w_v = dots([obs_size, *hidden, 3]), dots([obs_size, *hidden, 1])
    w_first = obs_size * hidden[0]
    f = tiny_cost["flops_per_step"]
    assert f["sgd"] > f["sgd_plain"] > 0
    assert f["learner_plain"] == pytest.approx(f["policy_sample"] + f["values"] + f["sgd_plain"], abs=2)
    assert f["brax_values"] == pytest.approx(2 * 2 * w_v, rel=0.1)
    assert f["brax_policy_sample"] == pytest.approx(2 * w_pi, rel=0.1)
    assert f["brax_sgd"] >= cfg.ppo.epochs * 2 * (3 * (w_pi + w_v) - 2 * w_first)
    assert f["brax_learner"] == pytest.approx(f["brax_policy_sample"] + f["brax_values"] + f["brax_sgd"], abs=2)
    assert tiny_cost["ours_over_brax_learner_flops"] == pytest.approx(f["learner"] / f["brax_learner"], abs=1e-3)
    assert "ours / Brax learner FLOPs" in bench.cost_summary(tiny_cost)


def test_update_cost_without_brax_leaves_its_keys_out(monkeypatch):
    monkeypatch.setitem(sys.modules, "seanav_jax.envs.brax_env", None)  # importing it raises ImportError
    with pytest.raises(ImportError):
        bench.brax_learner_cost(None, None, jnp.zeros((1, 3)), None)
    c = {"flops_per_step": {"learner": 3e6, "sgd": 2e6, "sgd_plain": 1e6, "learner_plain": 2e6},
         "brax_note": "brax keys left out: brax cannot be imported (x)"}
    assert bench.cost_summary(c).endswith(c["brax_note"]) and "Eq. 3+4 share 33 %" in bench.cost_summary(c)
