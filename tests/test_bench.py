"""The benchmark at tiny sizes, so that it runs in CI and cannot rot."""
import json
import subprocess
import sys

from seanav_jax.experiments.bench import env_throughput, train_throughput


def test_env_and_train_throughput_at_tiny_sizes():
    env = env_throughput(4, unrolls=1, unroll=4)
    assert env["envs"] == 4 and env["steps_per_s"] > 0 and env["compile_s"] >= 0
    train = train_throughput(8, updates=1, preset="tiny")
    assert train["steps_per_s"] > 0 and train["update_s"] > 0


def test_bench_cli_writes_json_with_provenance(tmp_path):
    out = tmp_path / "b.json"
    proc = subprocess.run([sys.executable, "-m", "seanav_jax.experiments.bench", "--envs", "2", "--unrolls", "1",
                           "--json", str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-1500:]
    res = json.loads(out.read_text())
    assert res["env"][0]["envs"] == 2 and {"commit", "device", "command"} <= set(res["provenance"])
