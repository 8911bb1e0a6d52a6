"""MCAP recordings: channels and schemas, counts, simulated-time stamps, schema fields,
rays equal to the env's, chunked streaming, and the command line's bad-input handling."""
import io
import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mcap.reader import make_reader

from seanav_jax.config import PRESETS, EnvConfig, RandomizationConfig, replace
from seanav_jax.envs.scene_file import load_scene, save_scene
from seanav_jax.envs.types import Trial
from seanav_jax.experiments import record
from seanav_jax.io.foxglove import SCHEMAS

from constant_policy import constant_policy, save_constant_policies
from env_rollout import env_rollout

QUIET = RandomizationConfig(obs_noise=False, cmd_noise=False, dynamics=False)
CFG = replace(PRESETS["tiny"], env=EnvConfig(randomization=QUIET))
DT_NS = 20_000_000
HORIZON = 1.5  # s: 75 steps
CHUNK = 16
# trial 0: goal 1.5 m ahead, reached mid-chunk; trial 1: goal behind, a timeout after 75 steps
STARTS = np.array([[-3.0, 0.0, 0.0], [-3.0, 0.0, 0.0]], np.float32)
GOALS = np.array([[-1.5, 0.0], [-5.0, 0.0]], np.float32)
COMMAND = [1.0, 0.0, 0.0]


def arena():
    scene, _, _ = load_scene({"arena": {"size": [12.0, 4.0]},
                              "obstacles": [{"shape": "cylinder", "center": [0.0, 1.2], "radius": 0.3},
                                            {"shape": "box", "center": [-1.0, -1.3], "size": [0.6, 0.5], "yaw": 0.4}]},
                             CFG.env.scene)
    return scene


def batched(scene, n):
    return jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), scene)


def read_back(data: bytes):
    """{topic: [(log_time, decoded message)]} and {topic: schema name}, plus the schema texts."""
    reader = make_reader(io.BytesIO(data))
    by_topic, schema_of, texts = {}, {}, {}
    for schema, channel, message in reader.iter_messages(log_time_order=False):
        assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
        schema_of[channel.topic] = schema.name
        texts[schema.name] = json.loads(schema.data)
        by_topic.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    return by_topic, schema_of, texts, reader


def conforms(msg, schema, where="$"):
    """A small JSON Schema check: types, required fields, items, enums (what our schemas use)."""
    kind = schema.get("type")
    checks = {"object": dict, "array": list, "string": str, "boolean": bool}
    if kind in checks:
        assert isinstance(msg, checks[kind]), f"{where}: {msg!r} is not {kind}"
    elif kind == "number":
        assert isinstance(msg, (int, float)) and not isinstance(msg, bool), f"{where}: not a number"
    elif kind == "integer":
        assert isinstance(msg, int) and not isinstance(msg, bool), f"{where}: not an integer"
        assert msg >= schema.get("minimum", msg) and msg <= schema.get("maximum", msg), f"{where}: out of range"
    if "enum" in schema:
        assert msg in schema["enum"], f"{where}: {msg!r} not in {schema['enum']}"
    if kind == "object":
        missing = set(schema.get("required", ())) - set(msg)
        assert not missing, f"{where}: missing {sorted(missing)}"
        for k, v in msg.items():
            sub = schema.get("properties", {}).get(k, schema.get("additionalProperties"))
            assert sub is not None, f"{where}: unexpected field {k}"
            conforms(v, sub, f"{where}.{k}")
    if kind == "array":
        for i, v in enumerate(msg):
            conforms(v, schema["items"], f"{where}[{i}]")


@pytest.fixture(scope="module")
def recorded():
    runner = record.make_chunk_runner(CFG, CHUNK)
    calls = []

    def counting_run(*args):
        out = runner.run(*args)
        calls.append(int(out[2].reward.shape[0]))
        return out

    scene = arena()
    buf = io.BytesIO()
    summaries = record.record_trials(buf, constant_policy(CFG, COMMAND), CFG, batched(scene, 2),
                                     Trial(jnp.asarray(STARTS), jnp.asarray(GOALS)), jax.random.PRNGKey(3),
                                     HORIZON, CHUNK, {"note": "test"}, runner=runner._replace(run=counting_run))
    return buf.getvalue(), summaries, calls, scene


def test_channels_schemas_and_counts(recorded):
    data, summaries, _, _ = recorded
    by_topic, schema_of, texts, reader = read_back(data)
    assert schema_of == record.TOPICS
    assert {"foxglove.LaserScan", "foxglove.PoseInFrame", "foxglove.SceneUpdate", "foxglove.FrameTransform"} <= set(texts)
    assert texts == {name: SCHEMAS[name] for name in record.TOPICS.values()}
    assert [s["outcome"] for s in summaries] == ["success", "timeout"]
    steps = [s["steps"] for s in summaries]
    assert steps[1] == 75 and 40 < steps[0] < 75  # ~1 m at 1 m/s after the lag
    total = sum(steps)
    counts = {t: len(m) for t, m in by_topic.items()}
    assert counts == {"/scan": total + 2, "/robot": total + 2, "/tf": total + 2, "/cmd_vel": total,
                      "/metrics": total, "/goal": 2, "/obstacles": 2, "/markers": 2, "/trial": 2}
    stats = reader.get_summary().statistics
    assert stats.message_count == sum(counts.values())
    assert dict(next(reader.iter_metadata()).metadata) == {"note": "test"}


def test_timestamps_follow_simulated_time(recorded):
    data, summaries, _, _ = recorded
    by_topic, _, _, _ = read_back(data)
    n0, n1 = (s["steps"] for s in summaries)
    t1 = (n0 + 1) * DT_NS  # trial 1 starts one control step after trial 0 ended
    robot = [t for t, _ in by_topic["/robot"]]
    assert robot == [i * DT_NS for i in range(n0 + 1)] + [t1 + i * DT_NS for i in range(n1 + 1)]
    cmd = [t for t, _ in by_topic["/cmd_vel"]]
    assert cmd == [i * DT_NS for i in range(n0)] + [t1 + i * DT_NS for i in range(n1)]
    for topic, msgs in by_topic.items():
        times = [t for t, _ in msgs]
        assert times == sorted(times), topic
        for t, m in msgs:
            if "timestamp" in m:
                assert m["timestamp"]["sec"] * 10**9 + m["timestamp"]["nsec"] == t, topic
    trial_times = [t for t, _ in by_topic["/trial"]]
    assert trial_times == [n0 * DT_NS, t1 + n1 * DT_NS]
    # the trial ends on the step that entered d_sigma, and its time is the evaluator's
    assert summaries[0]["time_to_goal"] == pytest.approx(n0 * 0.02, abs=1e-5)
    metrics0 = [m for _, m in by_topic["/metrics"] if m["trial"] == 0]
    assert [m["outcome"] for m in metrics0] == ["running"] * (n0 - 1) + ["success"]
    assert metrics0[-1]["goal_dist"] < 0.5 <= metrics0[-2]["goal_dist"]
    assert [m["outcome"] for _, m in by_topic["/metrics"] if m["trial"] == 1][-1] == "timeout"


def test_messages_conform_to_their_schemas(recorded):
    data, _, _, _ = recorded
    by_topic, schema_of, texts, _ = read_back(data)
    for topic, msgs in by_topic.items():
        for _, m in msgs[:3] + msgs[-2:]:
            conforms(m, texts[schema_of[topic]], topic)
    with pytest.raises(AssertionError):  # the checker itself can fail
        conforms({"timestamp": {"sec": 0}}, texts["foxglove.PoseInFrame"])
    scan = by_topic["/scan"][0][1]
    assert scan["start_angle"] == pytest.approx(-np.pi / 2) and scan["end_angle"] == pytest.approx(np.pi / 2)
    assert len(scan["ranges"]) == 31
    entities = by_topic["/obstacles"][0][1]["entities"]
    kinds = sorted(e["metadata"][0]["value"] for e in entities)
    assert kinds == ["box", "pillar", "wall", "wall", "wall", "wall"]
    pillar = next(e for e in entities if e["cylinders"])["cylinders"][0]
    assert pillar["size"]["x"] == pytest.approx(0.6) and pillar["pose"]["position"]["y"] == pytest.approx(1.2)
    cmd = by_topic["/cmd_vel"][0][1]
    assert cmd["linear"]["x"] == pytest.approx(1.0) and cmd["policy_mean"] == pytest.approx(COMMAND)
    terms = by_topic["/metrics"][5][1]["terms"]
    assert set(terms) >= {"r_clear", "r_collision", "r_guide", "r_stuck", "r_reach"}
    assert sum(terms.values()) == pytest.approx(by_topic["/metrics"][5][1]["reward"], abs=1e-4)


def test_scan_and_pose_equal_the_envs(recorded):
    data, summaries, _, scene = recorded
    by_topic, _, _, _ = read_back(data)
    key0 = jax.random.split(jax.random.PRNGKey(3), 2)[0]
    ref = env_rollout(CFG.env, constant_policy(CFG, COMMAND), key0, scene,
                      Trial(jnp.asarray(STARTS[0]), jnp.asarray(GOALS[0])))
    n0 = summaries[0]["steps"]
    scans = np.array([m["ranges"] for _, m in by_topic["/scan"][:n0 + 1]])
    robots = np.array([[m["pose"]["position"][c] for c in "xy"] for _, m in by_topic["/robot"][:n0 + 1]])
    np.testing.assert_allclose(robots, ref["qpos"][:n0 + 1, :2], atol=1e-6)
    # the env refreshes its (noise-free here) log-scaled rays every ray_period steps
    refresh = np.arange(0, n0 + 1, CFG.env.sensor.ray_period)
    seen = np.exp(ref["obs"].rays[refresh, -1])
    np.testing.assert_allclose(np.clip(scans[refresh], 0.1, 5.0), seen, rtol=1e-5)
    assert scans.min() < 2.0 and len(refresh) > 5  # the rays do see the obstacles and walls
    cmds = np.array([[m["linear"]["x"], m["linear"]["y"], m["angular"]["z"]] for _, m in by_topic["/cmd_vel"][:n0]])
    np.testing.assert_allclose(cmds, ref["command"][:n0], atol=1e-6)


def test_rollout_streams_chunk_by_chunk(recorded, monkeypatch):
    _, summaries, calls, _ = recorded
    n0, n1 = (s["steps"] for s in summaries)
    # one compiled chunk of CHUNK steps at a time; trial 0 stops at the chunk holding its goal step
    assert set(calls) == {CHUNK}
    assert len(calls) == -(-n0 // CHUNK) + -(-n1 // CHUNK)
    written = []
    real = record.write_steps
    monkeypatch.setattr(record, "write_steps", lambda rec, t0, dt, cfg, k, first, recs, ended, scene=None: (
        written.append((k, first, recs.reward.shape[0], ended)), real(rec, t0, dt, cfg, k, first, recs, ended, scene)))
    record.record_trials(io.BytesIO(), constant_policy(CFG, COMMAND), CFG, batched(arena(), 2),
                         Trial(jnp.asarray(STARTS), jnp.asarray(GOALS)), jax.random.PRNGKey(3), HORIZON, CHUNK,
                         runner=record.make_chunk_runner(CFG, CHUNK))
    assert all(n <= CHUNK for _, _, n, _ in written)
    for k, n in ((0, n0), (1, n1)):
        mine = [w for w in written if w[0] == k]
        assert [w[1] for w in mine] == list(range(0, n, CHUNK))
        assert sum(w[2] for w in mine) == n and [w[3] for w in mine] == [False] * (len(mine) - 1) + [True]


# ----------------------------------------------------------------------------- command line


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "seanav_jax.experiments.record", *args],
                          capture_output=True, text=True, timeout=300)


def test_cli_help_and_bad_input(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        record.main(["--help"])
    out = capsys.readouterr().out
    assert e.value.code == 0 and "--difficulty" in out and "--chunk-steps" in out
    proc = run_cli("--difficulty", "easy", "--out", str(tmp_path / "a.mcap"), "--policy", str(tmp_path / "none.npz"))
    assert proc.returncode == 2 and "does not exist" in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    existing = tmp_path / "old.mcap"
    existing.write_bytes(b"keep")
    bad = [
        (["--difficulty", "extreme", "--out", str(tmp_path / "a.mcap")], "invalid choice"),
        (["--difficulty", "easy", "--scene", "x.json", "--out", str(tmp_path / "a.mcap")], "not allowed with"),
        (["--difficulty", "easy", "--out", str(existing)], "--overwrite"),
        (["--difficulty", "easy", "--out", str(tmp_path)], "is a directory"),
        (["--difficulty", "easy", "--trials", "0", "--out", str(tmp_path / "a.mcap")], "--trials"),
        (["--scene", str(tmp_path / "missing.json"), "--out", str(tmp_path / "a.mcap")], "missing.json"),
        (["--difficulty", "easy", "--policy-seed", "5", "--out", str(tmp_path / "a.mcap")], "--policy-seed"),
    ]
    for argv, words in bad:
        with pytest.raises(SystemExit) as e:
            record.main(argv)
        err = capsys.readouterr().err
        assert e.value.code == 2 and words in err and len(err.strip().splitlines()) == 1, (argv, err)
    assert existing.read_bytes() == b"keep" and not (tmp_path / "a.mcap").exists()


def test_cli_records_a_scene_file(tmp_path, capsys):
    policy = save_constant_policies(tmp_path / "p.npz", CFG, COMMAND)
    scene_file = tmp_path / "room.json"
    save_scene(scene_file, arena(), Trial(jnp.asarray(STARTS[:1]), jnp.asarray(GOALS[:1])), name="room")
    out = tmp_path / "sub" / "room.mcap"
    argv = ["--scene", str(scene_file), "--policy", str(policy), "--horizon", str(HORIZON),
            "--chunk-steps", str(CHUNK), "--out", str(out)]
    assert record.main(argv) == 0
    assert "1 trials (1 reached the goal)" in capsys.readouterr().out
    by_topic, _, _, reader = read_back(out.read_bytes())
    assert by_topic["/trial"][0][1]["outcome"] == "success"
    assert json.loads(dict(next(reader.iter_metadata()).metadata)["config"])["env"]["dt"] == 0.02
    assert not list(out.parent.glob(".*partial"))
