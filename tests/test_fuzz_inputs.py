"""Property-based: malformed scene files, config overrides, damaged checkpoints and policy
files are either accepted and valid, or rejected with a one-line ValueError that says what is
wrong (never another exception). A damaged checkpoint is named, and the previous good one
takes its place."""
import json
import math

import jax
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from seanav_jax.config import TrainConfig, replace
from seanav_jax.envs.scene_file import SceneFormatError, load_scene

ANY = st.recursive(
    st.none() | st.booleans() | st.integers(-5, 5) | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=4),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=6,
)
NUM = st.floats(-8, 8) | st.sampled_from([0.0, -1.0, math.nan, math.inf]) | st.integers(-3, 3) | ANY
VEC = st.lists(NUM, min_size=0, max_size=4) | ANY
OBSTACLE = st.fixed_dictionaries(
    {"shape": st.sampled_from(["box", "cylinder", "sphere", ""]) | ANY},
    optional={"center": VEC, "size": VEC, "radius": NUM, "yaw": NUM, "colour": ANY},
)
SCENE = st.fixed_dictionaries(
    {},
    optional={"name": st.text(max_size=5) | ANY,
              "arena": st.fixed_dictionaries({}, optional={"size": VEC, "height": ANY}) | ANY,
              "obstacles": st.lists(OBSTACLE, max_size=4) | ANY,
              "trials": st.lists(st.fixed_dictionaries({}, optional={"start": VEC, "goal": VEC}), max_size=3) | ANY,
              "extra": ANY},
)


def _check_scene(scene, trials):
    ob = scene.obstacles
    assert np.all(np.isfinite(np.asarray(ob.center))) and np.all(np.asarray(ob.half) > 0)
    assert np.all(np.asarray(scene.half_size) > 0)
    if trials is not None:
        assert np.all(np.isfinite(np.asarray(trials.start))) and np.all(np.isfinite(np.asarray(trials.goal)))


@settings(max_examples=400, deadline=None, suppress_health_check=list(HealthCheck))
@given(SCENE)
def test_malformed_scene_dicts(data):
    try:
        scene, trials, _ = load_scene(json.loads(json.dumps(data, allow_nan=True)))
    except SceneFormatError as e:
        msg = str(e)
        assert msg and "\n" not in msg
        return
    _check_scene(scene, trials)


OVERRIDE_KEYS = st.sampled_from(["ppo.lr", "ppo.num_envs", "env.termination", "env.sensor.ray_history",
                                 "env.reward.stuck", "seeds", "ppo.nope", "env.nope.x", "nope", "env..dt", ""])


@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.dictionaries(OVERRIDE_KEYS, st.sampled_from([1, 0.5, -1, "goal_dwell", "bogus", None, True]), max_size=3))
def test_config_overrides(changes):
    try:
        cfg = replace(TrainConfig(), **changes)
    except (ValueError, TypeError) as e:
        msg = str(e)
        assert msg and "\n" not in msg
        return
    assert isinstance(cfg, TrainConfig)
    for key, value in changes.items():  # every accepted value landed, with the field's type
        node = cfg
        for part in key.split("."):
            node = getattr(node, part)
        assert node == value and (type(node) is type(value) or isinstance(node, float))


# ----------------------------------------------------------------------------- checkpoint and policy files

TREE = {"w": np.arange(12, dtype=np.float32).reshape(3, 4), "n": np.int32(7), "key": jax.random.key(0)}
MUTATION = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0, 1)),
    st.tuples(st.just("flip"), st.lists(st.tuples(st.floats(0, 1), st.integers(1, 255)), min_size=1, max_size=3)),
    st.tuples(st.just("sidecar"), st.sampled_from(["format", "step", "sha256", "bytes", "treedef", "leaves", "extra"]), ANY),
    st.tuples(st.just("sidecar_text"), st.binary(max_size=40)),
    st.tuples(st.just("leaf_meta"), st.integers(0, 2), st.sampled_from(["shape", "dtype", "key_impl"]), ANY),
)


def _mutate(path, mutation):
    """Apply one kind of damage to the checkpoint ``path`` (its .npz or its sidecar)."""
    kind, *args = mutation
    side = path.with_suffix(".json")
    if kind == "truncate":
        data = path.read_bytes()
        path.write_bytes(data[: int(args[0] * len(data))])
    elif kind == "flip":
        data = bytearray(path.read_bytes())
        for where, bits in args[0]:
            data[min(int(where * len(data)), len(data) - 1)] ^= bits
        path.write_bytes(bytes(data))
    elif kind == "sidecar_text":
        side.write_bytes(args[0])
    else:
        meta = json.loads(side.read_text())
        if kind == "sidecar":
            meta[args[0]] = args[1]
        else:
            meta["leaves"][args[0]][args[1]] = args[2]
        side.write_text(json.dumps(meta, allow_nan=True))


@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
@given(MUTATION)
def test_damaged_checkpoints_are_named_or_load_intact(tmp_path_factory, mutation):
    from seanav_jax.io.checkpoint import checkpoint_problem, latest_checkpoint, load_checkpoint, save_checkpoint

    run = tmp_path_factory.mktemp("ckpt")
    save_checkpoint(run, 1, TREE)
    path = save_checkpoint(run, 2, TREE)
    _mutate(path, mutation)
    problem = checkpoint_problem(path)
    if problem is not None:
        assert problem and "\n" not in problem
        assert latest_checkpoint(run).name == "ckpt_000000001.npz"  # the previous good one
    try:
        back = load_checkpoint(path, TREE)
    except ValueError as e:
        assert str(path) in str(e) and "\n" not in str(e)
        return
    assert problem is None
    np.testing.assert_array_equal(back["w"], TREE["w"])
    np.testing.assert_array_equal(jax.random.key_data(back["key"]), jax.random.key_data(TREE["key"]))


@settings(max_examples=100, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.one_of(
    st.tuples(st.just("truncate"), st.floats(0, 1)),
    st.tuples(st.just("flip"), st.lists(st.tuples(st.floats(0, 1), st.integers(1, 255)), min_size=1, max_size=3)),
    st.tuples(st.just("meta"), st.sampled_from(["config", "provenance", "config.ppo", "config.ppo.network"]), ANY),
    st.tuples(st.just("array"), st.sampled_from(["drop", "nan", "reshape", "text", "extra", "seeds0"])),
))
def test_damaged_policy_files_get_one_line_errors(tmp_path_factory, mutation):
    from seanav_jax.io.policy import PolicyFileError, load_policy

    path = tmp_path_factory.mktemp("policy") / "p.npz"
    kind, *args = mutation
    with np.load(_policy_file()) as z:
        arrays = {k: z[k] for k in z.files}
    if kind in ("truncate", "flip"):
        data = bytearray(_policy_file().read_bytes())
        if kind == "truncate":
            data = data[: int(args[0] * len(data))]
        else:
            for where, bits in args[0]:
                data[min(int(where * len(data)), len(data) - 1)] ^= bits
        path.write_bytes(bytes(data))
    else:
        if kind == "meta":
            meta = json.loads(arrays["__meta__"].tobytes().decode())
            *parents, leaf = args[0].split(".")
            target = meta
            for k in parents:
                target = target[k]
            target[leaf] = args[1]
            arrays["__meta__"] = np.frombuffer(json.dumps(meta, allow_nan=True).encode(), np.uint8)
        else:
            name = sorted(k for k in arrays if k != "__meta__")[0]
            how = args[0]
            if how == "drop":
                del arrays[name]
            elif how == "nan":
                arrays[name] = np.full_like(arrays[name], np.nan)
            elif how == "reshape":
                arrays[name] = arrays[name].reshape(-1)
            elif how == "text":
                arrays[name] = np.array(["x"] * arrays[name].size).reshape(arrays[name].shape)
            elif how == "extra":
                arrays["stray"] = np.zeros(3)
            else:
                arrays = {k: (v if k == "__meta__" else v[:0]) for k, v in arrays.items()}
        np.savez(path, **arrays)
    try:
        params, cfg, _ = load_policy(path)
    except PolicyFileError as e:
        assert str(path) in str(e) and "\n" not in str(e)
        return
    assert isinstance(cfg, TrainConfig) and all(np.all(np.isfinite(x)) for x in jax.tree.leaves(params))


_POLICY = {}


def _policy_file():
    """A valid policy file of the tiny preset's network (written once)."""
    if "path" not in _POLICY:
        import tempfile
        from pathlib import Path

        from seanav_jax.config import PRESETS
        from seanav_jax.io.policy import example_observation, save_policy
        from seanav_jax.ppo.networks import init_policy

        cfg = PRESETS["tiny"]
        params = init_policy(jax.random.PRNGKey(0), example_observation(cfg), cfg.ppo.network)
        path = Path(tempfile.mkdtemp()) / "valid.npz"
        save_policy(path, jax.tree.map(lambda x: x[None], params), cfg, {"note": "fuzz"})
        _POLICY["path"] = path
    return _POLICY["path"]
