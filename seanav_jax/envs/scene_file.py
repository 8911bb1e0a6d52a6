"""JSON scene files: load into a walled ``Scene`` (+ trials) and write back.

Format (lengths m, angles rad; the arena is centred on the origin, ``size`` is its full
inner extent and walls stand on its border; box ``size`` is full side lengths)::

    {"name": "my_room",
     "arena": {"size": [10.0, 8.0]},
     "obstacles": [{"shape": "box", "center": [1.0, 2.0], "size": [0.6, 1.2], "yaw": 0.3},
                   {"shape": "cylinder", "center": [-2.0, 0.5], "radius": 0.25}],
     "trials": [{"start": [-4.0, -3.0, 0.0], "goal": [4.0, 3.0]}]}

``name``, ``obstacles``, box ``yaw`` and ``trials`` are optional; a start may omit its
yaw (0). An optional ``provenance`` object (what wrote the file: commit, command, ...) is
kept as written and not read. Every problem raises ``SceneFormatError`` with a one-line message naming the
field path (``obstacles[2].radius``) and what is valid.
"""
from __future__ import annotations

import json
import math
import os
import warnings
from typing import Any

import numpy as np
import jax.numpy as jnp

from seanav_jax.config import SceneConfig
from seanav_jax.envs.occupancy import sample_reachable_trials, single_obstacle_sdf
from seanav_jax.envs.scenes import N_WALLS, assemble_scene
from seanav_jax.envs.types import Scene, Trial

TOP_KEYS = ("name", "arena", "obstacles", "trials", "provenance")
ARENA_KEYS = ("size",)
SHAPE_KEYS = {"box": ("shape", "center", "size", "yaw"), "cylinder": ("shape", "center", "radius")}
TRIAL_KEYS = ("start", "goal")
_EDGE_TOL = 1e-6  # m, slack when checking that an obstacle lies inside the arena
MAX_ARENA_SIZE = 100.0  # m per side: far inside the parked slots (types.PARK_XY) and a 5 cm grid of it fits memory


class SceneFormatError(ValueError):
    """A scene file that breaks the format; the message is one line naming the field path."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _fail(where: str, message: str):
    raise SceneFormatError(f"{where}: {message}")


def _number(value: Any, where: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(where, f"must be a {'positive ' if positive else ''}number (got {_short(value)})")
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        _fail(where, f"must be a finite number (got {_short(value)})")
    if positive and x <= 0.0:
        _fail(where, f"must be a positive number (got {_short(value)})")
    return x


def _vector(value: Any, where: str, lengths: tuple[int, ...], what: str, positive: bool = False) -> list[float]:
    if not isinstance(value, list) or len(value) not in lengths:
        _fail(where, f"must be {what} (got {_short(value)})")
    return [_number(v, f"{where}[{i}]", positive) for i, v in enumerate(value)]


def _object(value: Any, where: str, keys: tuple[str, ...], required: tuple[str, ...]) -> dict:
    if not isinstance(value, dict):
        _fail(where, f"must be an object with keys {', '.join(keys)} (got {_short(value)})")
    for k in value:
        if k not in keys:
            _fail(f"{where}.{k}" if where != "top level" else str(k),
                  f"unknown key; valid keys{'' if where == 'top level' else ' of ' + where}: {', '.join(keys)}")
    for k in required:
        if k not in value:
            _fail(f"{where}.{k}" if where != "top level" else k, "is missing (required)")
    return value


def _read(source) -> tuple[Any, str]:
    """The parsed JSON of a path or dict, and a label for messages."""
    if isinstance(source, (dict, list)):
        return source, "<dict>"
    if not isinstance(source, (str, os.PathLike)):
        raise SceneFormatError(f"scene source must be a path or a parsed JSON dict (got {type(source).__name__})")
    path = os.fspath(source)
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except FileNotFoundError:
        raise SceneFormatError(f"{path}: file not found") from None
    except UnicodeDecodeError:
        raise SceneFormatError(f"{path}: not UTF-8 text, so not a JSON scene file") from None
    except OSError as e:
        raise SceneFormatError(f"{path}: cannot read ({e.strerror or e})") from None
    try:
        return json.loads(text), path
    except json.JSONDecodeError as e:
        raise SceneFormatError(f"{path}: not valid JSON (line {e.lineno} column {e.colno}: {e.msg})") from None


def _parse(data: Any, scene_cfg: SceneConfig, default_name: str, max_arena_size: float):
    """Validated fields: name, half_size (2,), obstacle lists, trial lists (or None)."""
    top = _object(data, "top level", TOP_KEYS, ("arena",))
    name = top.get("name", default_name)
    if not isinstance(name, str) or not name.strip():
        _fail("name", f"must be a non-empty string (got {_short(name)})")
    if not isinstance(top.get("provenance", {}), dict):
        _fail("provenance", f"must be an object (got {_short(top['provenance'])})")
    arena = _object(top["arena"], "arena", ARENA_KEYS, ARENA_KEYS)
    size = _vector(arena["size"], "arena.size", (2,), "[width, height], two positive numbers in m", positive=True)
    for i, v in enumerate(size):
        if v > max_arena_size:
            _fail(f"arena.size[{i}]", f"must be at most {max_arena_size:g} m (got {v:g})")
    hx, hy = size[0] / 2, size[1] / 2

    obstacles = top.get("obstacles", [])
    if not isinstance(obstacles, list):
        _fail("obstacles", f"must be a list of obstacle objects (got {_short(obstacles)})")
    slots = scene_cfg.max_obstacles - N_WALLS
    if len(obstacles) > slots:
        _fail("obstacles", f"{len(obstacles)} obstacles, but at most {slots} fit "
                           f"(SceneConfig.max_obstacles={scene_cfg.max_obstacles} minus 4 walls)")
    center, half, yaw, circle = [], [], [], []
    for i, ob in enumerate(obstacles):
        where = f"obstacles[{i}]"
        if not isinstance(ob, dict):
            _fail(where, f"must be an object with a shape (box or cylinder) (got {_short(ob)})")
        shape = ob.get("shape")
        if shape not in SHAPE_KEYS:
            _fail(f"{where}.shape", f"shape must be one of {', '.join(SHAPE_KEYS)} (got {_short(shape)})")
        keys = SHAPE_KEYS[shape]
        _object(ob, where, keys, tuple(k for k in keys if k != "yaw"))
        c = _vector(ob["center"], f"{where}.center", (2,), "[x, y], two numbers in m")
        if shape == "box":
            s = _vector(ob["size"], f"{where}.size", (2,), "[length, width], two positive numbers in m", positive=True)
            h = [s[0] / 2, s[1] / 2]
            y = _number(ob.get("yaw", 0.0), f"{where}.yaw")
            co, si = abs(math.cos(y)), abs(math.sin(y))
            ext = (co * h[0] + si * h[1], si * h[0] + co * h[1])
        else:
            r = _number(ob["radius"], f"{where}.radius", positive=True)
            h, y, ext = [r, r], 0.0, (r, r)
        if abs(c[0]) + ext[0] > hx + _EDGE_TOL or abs(c[1]) + ext[1] > hy + _EDGE_TOL:
            _fail(where, f"extends outside the arena (obstacles must lie within x in [{-hx:g}, {hx:g}], "
                         f"y in [{-hy:g}, {hy:g}] m)")
        center.append(c), half.append(h), yaw.append(y), circle.append(shape == "cylinder")

    trials = None
    if "trials" in top:
        raw = top["trials"]
        if not isinstance(raw, list) or not raw:
            _fail("trials", f"must be a non-empty list of {{start, goal}} objects, or be left out (got {_short(raw)})")
        starts, goals = [], []
        for i, tr in enumerate(raw):
            where = f"trials[{i}]"
            _object(tr, where, TRIAL_KEYS, TRIAL_KEYS)
            s = _vector(tr["start"], f"{where}.start", (2, 3), "[x, y] or [x, y, yaw], in m and rad")
            g = _vector(tr["goal"], f"{where}.goal", (2,), "[x, y], two numbers in m")
            s = s + [0.0] * (3 - len(s))
            for key, p in (("start", s), ("goal", g)):
                if abs(p[0]) >= hx or abs(p[1]) >= hy:
                    _fail(f"{where}.{key}", f"({p[0]:g}, {p[1]:g}) lies outside the arena "
                                            f"(x in ({-hx:g}, {hx:g}), y in ({-hy:g}, {hy:g}) m)")
                for j in range(len(yaw)):
                    if single_obstacle_sdf(np.float64(p[0]), np.float64(p[1]), center[j], half[j], yaw[j], circle[j]) < 0:
                        _fail(f"{where}.{key}", f"({p[0]:g}, {p[1]:g}) lies inside obstacles[{j}]; it must be in free space")
            starts.append(s), goals.append(g)
        trials = (starts, goals)
    return name, (hx, hy), (center, half, yaw, circle), trials


def load_scene(source, scene_cfg: SceneConfig = SceneConfig(), *, n_trials: int | None = None,
               seed: int = 0, max_arena_size: float = MAX_ARENA_SIZE) -> tuple[Scene, Trial | None, str]:
    """Load a JSON scene (a path, or the parsed JSON as a dict) -> (Scene, Trial or None, name).

    Trial leaves are stacked: start (n, 3), goal (n, 2). Without ``trials`` in the file
    the Trial is None, unless ``n_trials`` is given: then ``sample_trials(scene, n_trials,
    seed)`` draws them. Raises SceneFormatError (one line, naming the field).
    """
    data, label = _read(source)
    default = os.path.splitext(os.path.basename(label))[0] if label != "<dict>" else "scene"
    try:
        name, half_size, obstacles, trials = _parse(data, scene_cfg, default, max_arena_size)
    except SceneFormatError as e:
        raise SceneFormatError(f"{label}: {e}") from None
    scene = assemble_scene(half_size, *obstacles, scene_cfg)
    if trials is not None:
        trial = Trial(start=jnp.asarray(np.asarray(trials[0], np.float32)),
                      goal=jnp.asarray(np.asarray(trials[1], np.float32)))
    elif n_trials is not None:
        trial = sample_trials(scene, n_trials, seed)
    else:
        trial = None
    return scene, trial, name


def sample_trials(scene: Scene, n: int, seed: int = 0, min_distance: float = 6.0, clearance: float = 0.5,
                  radius: float = 0.3, resolution: float = 0.05) -> Trial:
    """n reachable start-goal pairs in a loaded scene -> Trial with leaves (n, 3), (n, 2).

    Pairs are >= ``min_distance`` m apart, have scene sdf >= ``clearance`` m and are
    connected for a disc of ``radius`` m. In an arena too small for ``min_distance`` it is
    lowered (to 70 % of the largest possible separation, then halved while no pair is
    found, with a warning); raises SceneFormatError when no pair exists at all.
    """
    half = np.asarray(scene.half_size, np.float64)
    rng = np.random.default_rng(seed)
    span = 2.0 * float(np.hypot(*np.maximum(half - clearance, 0.0)))
    distance = min(min_distance, 0.7 * span)
    while True:
        pairs = sample_reachable_trials(scene.obstacles, half, n, rng, distance, clearance, radius, resolution,
                                        origin=np.asarray(scene.origin))
        if pairs is not None:
            break
        if distance < 0.25:
            raise SceneFormatError(
                f"trials: none given, and no start/goal pair with {clearance:g} m clearance that a "
                f"{radius:g} m disc can travel between exists in this arena; add trials to the file")
        distance *= 0.5
    if distance < min_distance:
        warnings.warn(f"arena too small for start-goal pairs {min_distance:g} m apart; sampled them "
                      f"{distance:.2f} m apart", stacklevel=2)
    return Trial(start=jnp.asarray(pairs[0]), goal=jnp.asarray(pairs[1]))


def scene_to_dict(scene: Scene, trials: Trial | None = None, name: str = "scene") -> dict:
    """The JSON-ready dict of one scene (no leading axis): arena, active non-wall obstacles, trials.

    ``trials`` leaves may be (3,)/(2,) or stacked (n, 3)/(n, 2). Float32 values are written
    exactly, so ``load_scene(scene_to_dict(...))`` gives back equal arrays.
    """
    o = scene.obstacles
    half_size = np.asarray(scene.half_size)
    if half_size.shape != (2,):
        raise ValueError(f"scene_to_dict takes one scene (half_size (2,)), got half_size {half_size.shape}; index the batch")
    center, half, yaw = np.asarray(o.center), np.asarray(o.half), np.asarray(o.yaw)
    circle, active = np.asarray(o.is_circle), np.asarray(o.active)
    obstacles = []
    for i in range(N_WALLS, active.shape[0]):
        if not active[i]:
            continue
        c = [float(center[i, 0]), float(center[i, 1])]
        if circle[i]:
            obstacles.append({"shape": "cylinder", "center": c, "radius": float(half[i, 0])})
        else:
            obstacles.append({"shape": "box", "center": c, "size": [2.0 * float(half[i, 0]), 2.0 * float(half[i, 1])],
                              "yaw": float(yaw[i])})
    out = {"name": name, "arena": {"size": [2.0 * float(half_size[0]), 2.0 * float(half_size[1])]},
           "obstacles": obstacles}
    if trials is not None:
        starts = np.atleast_2d(np.asarray(trials.start))
        goals = np.atleast_2d(np.asarray(trials.goal))
        out["trials"] = [{"start": [float(v) for v in s], "goal": [float(v) for v in g]} for s, g in zip(starts, goals)]
    return out


def save_scene(path, scene: Scene, trials: Trial | None = None, name: str = "scene",
               provenance: dict | None = None) -> None:
    """Write ``scene_to_dict(scene, trials, name)`` as JSON to ``path``, with ``provenance``
    (what wrote it) under that key when given."""
    data = scene_to_dict(scene, trials, name)
    if provenance is not None:
        data["provenance"] = provenance
    with open(path, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=2)
        f.write("\n")
