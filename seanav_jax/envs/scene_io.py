"""Scene files of every kind, chosen by extension: JSON (``scene_file``) or a mesh
(``mesh_scene``) in, JSON or GLB (``scene_glb``) out."""
from __future__ import annotations

import os

from seanav_jax.config import SceneConfig
from seanav_jax.envs.mesh_scene import MESH_EXTENSIONS, MeshFit, is_mesh_path, mesh_scene_dict
from seanav_jax.envs.scene_file import SceneFormatError, load_scene, save_scene
from seanav_jax.envs.types import Scene, Trial

EXPORT_EXTENSIONS = (".json", ".glb")
SCENE_EXTENSIONS = (".json",) + MESH_EXTENSIONS


def load_any_scene(path, scene_cfg: SceneConfig = SceneConfig(), *, n_trials: int | None = None,
                   seed: int = 0) -> tuple[Scene, Trial | None, str, MeshFit | None]:
    """A JSON scene or a mesh file -> (Scene, Trial or None, name, MeshFit or None).

    Meshes carry no trials: they are sampled when ``n_trials`` is given (as for a JSON
    file without trials). Raises SceneFormatError (one line) on any problem.
    """
    path = os.fspath(path)
    if is_mesh_path(path):
        data, fit = mesh_scene_dict(path, scene_cfg)
        try:
            scene, trials, name = load_scene(data, scene_cfg, n_trials=n_trials, seed=seed)
        except SceneFormatError as e:
            raise SceneFormatError(f"{path}: {e}") from None
        return scene, trials, data["name"], fit
    if os.path.splitext(path)[1].lower() != ".json":
        raise SceneFormatError(f"{path}: unknown scene file type; valid: {', '.join(SCENE_EXTENSIONS)}")
    scene, trials, name = load_scene(path, scene_cfg, n_trials=n_trials, seed=seed)
    return scene, trials, name, None


def check_export_path(path) -> str:
    """``path`` if a scene can be exported there (.json or .glb, in an existing folder); else a
    one-line SceneFormatError."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in EXPORT_EXTENSIONS:
        raise SceneFormatError(f"--export-scene {path}: scenes are exported as {' or '.join(EXPORT_EXTENSIONS)}")
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path) or not os.path.isdir(folder):
        raise SceneFormatError(f"--export-scene {path}: give a file path in an existing folder")
    return path


def export_scene(path, scene: Scene, trials: Trial | None = None, name: str = "scene",
                 provenance: dict | None = None) -> str:
    """Write one scene (no leading axis) as JSON (with its trials and ``provenance``) or GLB
    (geometry only)."""
    from seanav_jax.envs.scene_glb import save_glb

    path = check_export_path(path)
    if path.lower().endswith(".glb"):
        save_glb(path, scene)
    else:
        save_scene(path, scene, trials, name, provenance)
    return path
