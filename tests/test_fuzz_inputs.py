"""Property-based: malformed scene files and config overrides are either accepted and valid,
or rejected with a one-line ValueError that says what is wrong (never another exception)."""
import json
import math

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
