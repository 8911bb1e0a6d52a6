"""experiments/room_detours: the detour histogram by hand and the CLI."""
import json
import subprocess
import sys

import numpy as np
import pytest

from seanav_jax.experiments.room_detours import detour_summary, main


def test_detour_summary_by_hand():
    r = detour_summary(np.array([1.0, 1.2, 1.5, 2.0, np.inf]), np.array([1.0, 2.0, 3.0, 4.0, 5.0]))
    assert r == {"pairs": 5, "by_detour": {"<1.1": 20.0, "1.1-1.3": 20.0, "1.3-1.6": 20.0, ">=1.6": 20.0},
                 "no_path": 20.0, "straight_m": 3.0}
    # the bin edges belong to the upper bin, as failures.sr_by_detour's
    assert detour_summary(np.array([1.1, 1.3]), np.zeros(2))["by_detour"]["1.1-1.3"] == 50.0


def test_cli_writes_shares_and_provenance(tmp_path):
    out = tmp_path / "d.json"
    assert main(["--preset", "tiny", "--rooms", "6", "--trials", "3", "--difficulty", "easy", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert set(d) == {"training", "eval easy", "provenance"}
    for name in ("training", "eval easy"):
        total = sum(d[name]["by_detour"].values()) + d[name]["no_path"]
        assert abs(total - 100.0) < 0.1
    assert d["eval easy"]["straight_m"] >= 6.0  # evaluation pairs are >= 6 m apart
    assert d["eval easy"]["no_path"] == 0.0  # and connected
    assert {"commit", "command", "device", "wall_s", "seed"} <= set(d["provenance"])


@pytest.mark.parametrize("args, word", [(["--row", "10"], "--row"), (["--rooms", "0"], "--rooms"),
                                        (["--set", "env.scene.detour_goal_share=2"], "detour_goal_share")])
def test_cli_bad_input_is_one_line(tmp_path, args, word):
    out = tmp_path / "d.json"
    p = subprocess.run([sys.executable, "-m", "seanav_jax.experiments.room_detours", *args, "--json", str(out)],
                       capture_output=True, text=True)
    err = [line for line in p.stderr.splitlines() if "error" in line]
    assert p.returncode == 2 and len(err) == 1 and word in err[0]
    assert not out.exists()
