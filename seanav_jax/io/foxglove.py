"""JSON Schemas and message builders for recordings that Foxglove opens as is.

Foxglove recognises a JSON channel by its schema name (``foxglove.LaserScan``, ...); the
schemas here follow the field names of Foxglove's published message schemas. Our own
schemas (``seanav.*``) carry the command, per-step metrics and trial outcomes.

Times are ``{"sec", "nsec"}`` objects; lengths m, angles rad, speeds m/s.
"""
from __future__ import annotations

import json
import math

NS_PER_S = 1_000_000_000

# ----------------------------------------------------------------------------- schema pieces


def _number(description: str = "") -> dict:
    return {"type": "number", "description": description} if description else {"type": "number"}


def _object(title: str, properties: dict, description: str = "", required=None) -> dict:
    """An object schema; every property is required unless ``required`` says otherwise."""
    out = {"title": title, "type": "object", "properties": properties,
           "required": list(properties) if required is None else list(required)}
    if description:
        out["description"] = description
    return out


def _array(items: dict, description: str = "") -> dict:
    return {"type": "array", "items": items, "description": description}


def _time(description: str) -> dict:
    return {"type": "object", "title": "time", "description": description,
            "properties": {"sec": {"type": "integer", "minimum": 0},
                           "nsec": {"type": "integer", "minimum": 0, "maximum": NS_PER_S - 1}},
            "required": ["sec", "nsec"]}


def _duration(description: str) -> dict:
    return {"type": "object", "title": "duration", "description": description,
            "properties": {"sec": {"type": "integer"},
                           "nsec": {"type": "integer", "minimum": 0, "maximum": NS_PER_S - 1}},
            "required": ["sec", "nsec"]}


def _vector3(description: str = "") -> dict:
    return _object("foxglove.Vector3", {"x": _number(), "y": _number(), "z": _number()}, description)


def _quaternion(description: str = "") -> dict:
    return _object("foxglove.Quaternion", {k: _number() for k in "xyzw"}, description)


def _pose(description: str = "") -> dict:
    return _object("foxglove.Pose", {"position": _vector3("Point denoting position in 3D space"),
                                     "orientation": _quaternion("Quaternion denoting orientation in 3D space")},
                   description)


def _point3() -> dict:
    return _object("foxglove.Point3", {"x": _number(), "y": _number(), "z": _number()})


def _color(description: str = "") -> dict:
    return _object("foxglove.Color", {k: _number("0-1") for k in "rgba"}, description)


def _key_value() -> dict:
    return _object("foxglove.KeyValuePair", {"key": {"type": "string"}, "value": {"type": "string"}})


def _primitives() -> dict:
    """SceneEntity's primitive arrays, by field name."""
    pose = _pose("Position and orientation of the primitive")
    color = _color("Color of the primitive")
    return {
        "arrows": _array(_object("foxglove.ArrowPrimitive", {
            "pose": pose, "shaft_length": _number(), "shaft_diameter": _number(), "head_length": _number(),
            "head_diameter": _number(), "color": color}), "Arrow primitives"),
        "cubes": _array(_object("foxglove.CubePrimitive", {
            "pose": _pose("Position of the center of the cube and orientation of the cube"),
            "size": _vector3("Size of the cube along each axis"), "color": color}), "Cube primitives"),
        "spheres": _array(_object("foxglove.SpherePrimitive", {
            "pose": pose, "size": _vector3("Size (diameter) of the sphere along each axis"), "color": color}),
            "Sphere primitives"),
        "cylinders": _array(_object("foxglove.CylinderPrimitive", {
            "pose": _pose("Position of the center of the cylinder; its flat faces are perpendicular to z"),
            "size": _vector3("Size of the cylinder's bounding box"),
            "bottom_scale": _number("0-1, ratio of the bottom face diameter to the bounding box"),
            "top_scale": _number("0-1, ratio of the top face diameter to the bounding box"),
            "color": color}), "Cylinder primitives"),
        "lines": _array(_object("foxglove.LinePrimitive", {
            "type": {"type": "integer", "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"},
            "pose": pose, "thickness": _number(), "scale_invariant": {"type": "boolean"},
            "points": _array(_point3()), "color": color, "colors": _array(_color()),
            "indices": _array({"type": "integer", "minimum": 0})}), "Line primitives"),
        "triangles": _array(_object("foxglove.TriangleListPrimitive", {
            "pose": pose, "points": _array(_point3()), "color": color, "colors": _array(_color()),
            "indices": _array({"type": "integer", "minimum": 0})}), "Triangle list primitives"),
        "texts": _array(_object("foxglove.TextPrimitive", {
            "pose": pose, "billboard": {"type": "boolean"}, "font_size": _number(),
            "scale_invariant": {"type": "boolean"}, "color": color, "text": {"type": "string"}}), "Text primitives"),
        "models": _array(_object("foxglove.ModelPrimitive", {
            "pose": pose, "scale": _vector3(), "color": color, "override_color": {"type": "boolean"},
            "url": {"type": "string"}, "media_type": {"type": "string"},
            "data": {"type": "string", "contentEncoding": "base64"}}), "Model primitives"),
    }


# ----------------------------------------------------------------------------- schemas


def _schemas() -> dict[str, dict]:
    stamp = _time("Timestamp of the message")
    frame = {"type": "string", "description": "Frame of reference"}
    laser_scan = _object("foxglove.LaserScan", {
        "timestamp": stamp, "frame_id": frame,
        "pose": _pose("Origin of the scan relative to the frame of reference; points lie in its x-y plane"),
        "start_angle": _number("Bearing of the first point, rad"),
        "end_angle": _number("Bearing of the last point, rad"),
        "ranges": _array(_number(), "Distance of detections from the origin, m"),
        "intensities": _array(_number(), "Intensity of detections"),
    }, "A single scan from a planar laser range-finder")
    pose_in_frame = _object("foxglove.PoseInFrame", {"timestamp": stamp, "frame_id": frame, "pose": _pose()},
                            "A timestamped pose for an object or reference frame in 3D space")
    frame_transform = _object("foxglove.FrameTransform", {
        "timestamp": stamp, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
        "translation": _vector3("Translation component of the transform"),
        "rotation": _quaternion("Rotation component of the transform"),
    }, "A transform between two reference frames in 3D space")
    entity = _object("foxglove.SceneEntity", {
        "timestamp": stamp, "frame_id": frame, "id": {"type": "string"},
        "lifetime": _duration("Time after timestamp when the entity is removed; 0 keeps it"),
        "frame_locked": {"type": "boolean"}, "metadata": _array(_key_value()), **_primitives(),
    }, "A visual element in a 3D scene")
    deletion = _object("foxglove.SceneEntityDeletion", {
        "timestamp": _time("Only matching entities earlier than this timestamp are deleted"),
        "type": {"type": "integer", "description": "0 MATCHING_ID, 1 ALL"}, "id": {"type": "string"},
    })
    scene_update = _object("foxglove.SceneUpdate", {
        "deletions": _array(deletion, "Scene entities to delete"),
        "entities": _array(entity, "Scene entities to add or replace"),
    }, "An update to the entities displayed in a 3D scene")
    velocity_command = _object("seanav.VelocityCommand", {
        "timestamp": stamp, "frame_id": frame,
        "linear": _vector3("Commanded velocity (cx, cy, 0), m/s, robot frame, after saturation"),
        "angular": _vector3("Commanded yaw rate (0, 0, cyaw), rad/s"),
        "policy_mean": _array(_number(), "The policy's mean command (cx, cy, cyaw) before saturation"),
    }, "The velocity command sent to the locomotion servo for the next control step")
    step_metrics = _object("seanav.StepMetrics", {
        "timestamp": stamp, "trial": {"type": "integer", "minimum": 0}, "step": {"type": "integer", "minimum": 0},
        "reward": _number("Total reward of the step"),
        "terms": {"type": "object", "additionalProperties": {"type": "number"},
                  "description": "Weighted reward of each Table 4 term"},
        "collision": {"type": "boolean", "description": "Contact of the expanded collision shape"},
        "collision_physical": {"type": "boolean", "description": "Contact counted by the reward"},
        "goal_dist": _number("m"), "speed": _number("m/s"),
        "outcome": {"type": "string", "enum": ["running", "success", "timeout"]},
    }, "Per-step reward terms, contact and trial state")
    trial_outcome = _object("seanav.TrialOutcome", {
        "timestamp": stamp, "trial": {"type": "integer", "minimum": 0},
        "outcome": {"type": "string", "enum": ["success", "timeout"]},
        "collided": {"type": "boolean"}, "time_to_goal": _number("s; the horizon on timeout"),
        "path_length": _number("m"), "steps": {"type": "integer", "minimum": 0},
    }, "How one trial ended (the evaluator's bookkeeping)")
    return {s["title"]: s for s in (laser_scan, pose_in_frame, frame_transform, scene_update, velocity_command,
                                    step_metrics, trial_outcome)}


SCHEMAS: dict[str, dict] = _schemas()


def schema_bytes(name: str) -> bytes:
    """The JSON Schema text of schema ``name``, as stored in an MCAP Schema record."""
    return json.dumps(SCHEMAS[name]).encode()


# ----------------------------------------------------------------------------- messages


def stamp(t_ns: int) -> dict:
    """{"sec", "nsec"} of a non-negative time in integer nanoseconds."""
    return {"sec": int(t_ns) // NS_PER_S, "nsec": int(t_ns) % NS_PER_S}


def vector3(x: float, y: float, z: float) -> dict:
    return {"x": float(x), "y": float(y), "z": float(z)}


def yaw_quaternion(yaw: float) -> dict:
    """The rotation by ``yaw`` rad about +z."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(float(yaw) / 2), "w": math.cos(float(yaw) / 2)}


def planar_pose(x: float, y: float, yaw: float = 0.0, z: float = 0.0) -> dict:
    return {"position": vector3(x, y, z), "orientation": yaw_quaternion(yaw)}


def color(r: float, g: float, b: float, a: float = 1.0) -> dict:
    return {"r": r, "g": g, "b": b, "a": a}


def scene_entity(t_ns: int, frame_id: str, entity_id: str, *, cubes=(), cylinders=(), frame_locked=False,
                 metadata: dict | None = None) -> dict:
    """A SceneEntity with every field Foxglove's schema lists (unused primitive lists empty)."""
    return {"timestamp": stamp(t_ns), "frame_id": frame_id, "id": entity_id, "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": frame_locked,
            "metadata": [{"key": k, "value": str(v)} for k, v in (metadata or {}).items()],
            "arrows": [], "cubes": list(cubes), "spheres": [], "cylinders": list(cylinders), "lines": [],
            "triangles": [], "texts": [], "models": []}


def cube(pose: dict, size_xyz, rgba) -> dict:
    return {"pose": pose, "size": vector3(*size_xyz), "color": rgba}


def cylinder(pose: dict, diameter: float, height: float, rgba) -> dict:
    return {"pose": pose, "size": vector3(diameter, diameter, height), "bottom_scale": 1.0, "top_scale": 1.0,
            "color": rgba}


def scene_update(t_ns: int, entities: list[dict], clear: bool = True) -> dict:
    """A SceneUpdate that (optionally) deletes everything on its topic first, then adds ``entities``."""
    deletions = [{"timestamp": stamp(t_ns), "type": 1, "id": ""}] if clear else []
    return {"deletions": deletions, "entities": entities}
