"""Scenes as GLB (binary glTF) files: the floor and every obstacle extruded, through trimesh.

Lengths in metres. Boxes and walls become boxes and pillars cylinders, from the floor to
``height``, standing on a floor quad that spans the arena and its walls. The scene is built
z-up and written y-up, as glTF 2.0 specifies (scene x/y -> glTF x/-z, height -> glTF y).
``mesh_scene`` reads such a file back into the same boxes and pillars.
"""
from __future__ import annotations

import os

import numpy as np

from seanav_jax.envs.scenes import N_WALLS
from seanav_jax.envs.types import Scene

COLORS = {"floor": (235, 235, 228, 255), "wall": (110, 110, 118, 255), "box": (200, 120, 60, 255),
          "pillar": (70, 120, 190, 255)}


def scene_to_trimesh(scene: Scene, height: float = 1.0, pillar_sections: int = 64):
    """One scene (no leading axis) -> trimesh.Scene with nodes floor, wall_i, box_i, pillar_i."""
    import trimesh

    if np.shape(scene.half_size) != (2,):
        raise ValueError(f"scene_to_trimesh takes one scene (half_size (2,)), got {np.shape(scene.half_size)}")
    if not height > 0:
        raise ValueError(f"height must be a positive extrusion height in m (got {height})")
    o = scene.obstacles
    center, half, yaw = np.asarray(o.center, np.float64), np.asarray(o.half, np.float64), np.asarray(o.yaw, np.float64)
    circle, active = np.asarray(o.is_circle, bool), np.asarray(o.active, bool)
    origin = np.asarray(scene.origin, np.float64)
    out = trimesh.Scene()
    reach = np.asarray(scene.half_size, np.float64) + 0.5
    corners = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float64) * np.r_[reach, 1.0]
    corners[:, :2] += origin
    floor = trimesh.Trimesh(corners, [[0, 1, 2], [0, 2, 3]], process=False)
    floor.visual.face_colors = COLORS["floor"]
    out.add_geometry(floor, node_name="floor", geom_name="floor")
    for i in np.flatnonzero(active):
        kind = "wall" if i < N_WALLS else ("pillar" if circle[i] else "box")
        if circle[i]:
            part = trimesh.creation.cylinder(radius=float(half[i, 0]), height=height, sections=pillar_sections)
        else:
            part = trimesh.creation.box(extents=(2 * half[i, 0], 2 * half[i, 1], height))
            part.apply_transform(trimesh.transformations.rotation_matrix(float(yaw[i]), (0, 0, 1)))
        part.apply_translation((center[i, 0], center[i, 1], height / 2))
        part.visual.face_colors = COLORS[kind]
        out.add_geometry(part, node_name=f"{kind}_{i}", geom_name=f"{kind}_{i}")
    return out


def save_glb(path, scene: Scene, height: float = 1.0) -> None:
    """Write ``scene_to_trimesh(scene, height)``, turned y-up, as a GLB file at ``path`` (atomically)."""
    from seanav_jax.envs.mesh_scene import y_up_to_z_up

    glb = scene_to_trimesh(scene, height)
    glb.apply_transform(np.linalg.inv(y_up_to_z_up()))
    data = glb.export(file_type="glb")
    tmp = f"{os.fspath(path)}.tmp"
    with open(tmp, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


