"""Scenes from meshes of a floor plan or a scanned room (OBJ, STL, PLY, GLB/GLTF, OFF).

z is up (glTF files, .glb/.gltf, are y-up by their specification and are turned to z-up on
reading) and the floor is the mesh's lowest point. The mesh is cut by the horizontal plane
at the rays' height above the floor (``ray_height``): every closed outline of the cut
belongs to something the rays would hit. Each connected body is cut on its own (so a
room whose walls are one solid gives a ring with a hole), and the outlines are united.

- The arena is the largest hole of the cut when one exists (a walled room: the scene's 4
  border walls replace the room's walls), else the mesh's x/y extent. Its bounding
  rectangle is moved to the origin (``offset``: subtract it from mesh coordinates).
- Each part of the cut inside the arena becomes an oriented box (its minimum-area rotated
  rectangle), an axis-aligned box, or a pillar (a circle about its centroid that holds
  it), whichever differs from the part by the least area. A concave part (a U or L) whose
  best single shape is off by more than ``tolerance`` of its area is cut through a
  vertex into pieces that fit better.
- The report lists, per part, the shapes it became and the area error: the area where
  part and shapes differ (symmetric difference), as a fraction of the part's area.

Every problem (unreadable, empty, nothing at the rays' height, too many shapes for the
scene's slots) raises ``MeshSceneError``, a one-line ``SceneFormatError``.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from seanav_jax.config import BodyConfig, SceneConfig
from seanav_jax.envs.scene_file import MAX_ARENA_SIZE, SceneFormatError
from seanav_jax.envs.scenes import N_WALLS

MESH_EXTENSIONS = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
Y_UP_EXTENSIONS = (".glb", ".gltf")  # glTF 2.0: +y is up
TRUNK_HALF_HEIGHT = 0.06  # m, half height of the trunk box of envs/assets.py, whose centre casts the rays
MIN_PART_AREA = 1e-3  # m^2; smaller pieces of the cut (slivers along the walls) are dropped


class MeshSceneError(SceneFormatError):
    """A mesh that cannot become a scene; the message is one line naming the file and the problem."""


@dataclass(frozen=True)
class MeshFit:
    """How a mesh became a scene (lengths m, areas m^2).

    height: where the cut was, above the floor at z = floor. offset: (2,) the mesh x/y
    that became the arena centre. walled: the arena came from a room's walls.
    parts: one dict per part of the cut: centroid (2,) in scene coordinates, area,
    shapes (their indices into the scene file's obstacle list), area_error (fraction).
    dropped_area: area of the cut left out: outside the arena (a walled room's own walls)
    or in slivers.
    """

    height: float
    floor: float
    offset: tuple[float, float]
    walled: bool
    parts: tuple[dict, ...]
    dropped_area: float

    def summary(self) -> str:
        """One line: parts, shapes, the worst and the area-weighted area error."""
        if not self.parts:
            return f"mesh cut at {self.height:.2f} m: no obstacles inside the arena"
        errors = np.array([p["area_error"] for p in self.parts])
        areas = np.array([p["area"] for p in self.parts])
        shapes = sum(len(p["shapes"]) for p in self.parts)
        return (f"mesh cut at {self.height:.2f} m above the floor: {len(self.parts)} parts -> {shapes} boxes/pillars, "
                f"area error {100 * float(np.sum(errors * areas) / np.sum(areas)):.1f} % overall, worst "
                f"{100 * float(errors.max()):.1f} % (part {int(errors.argmax())}); "
                f"{self.dropped_area:.3f} m^2 dropped{', walls from the room' if self.walled else ''}")

    def to_dict(self) -> dict:
        return {"height": self.height, "floor": self.floor, "offset": list(self.offset), "walled": self.walled,
                "parts": list(self.parts), "dropped_area": self.dropped_area}


def ray_height(body: BodyConfig = BodyConfig()) -> float:
    """Height (m) of the rays above the floor: the trunk centre, ``body.height`` (the trunk
    top) less the trunk box's half height."""
    return body.height - TRUNK_HALF_HEIGHT


def is_mesh_path(path) -> bool:
    """Whether ``path`` names a mesh file by its extension (``MESH_EXTENSIONS``)."""
    return os.path.splitext(os.fspath(path))[1].lower() in MESH_EXTENSIONS


def _fail(path: str, message: str):
    raise MeshSceneError(f"{path}: {message}")


def y_up_to_z_up() -> np.ndarray:
    """(4, 4) rotation by +90 deg about x: a y-up point (x, y, z) goes to (x, -z, y)."""
    return np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])


def read_mesh(path):
    """The mesh file's triangles as one z-up trimesh.Trimesh (scenes flattened with their transforms)."""
    import trimesh

    path = os.fspath(path)
    if not os.path.exists(path):
        _fail(path, "file not found")
    if os.path.isdir(path):
        _fail(path, "is a directory; give a mesh file")
    ext = os.path.splitext(path)[1].lower()
    if ext not in MESH_EXTENSIONS:
        _fail(path, f"not a mesh file by its extension; valid: {', '.join(MESH_EXTENSIONS)}")
    try:
        loaded = trimesh.load(path, force="mesh")
    except Exception as e:  # trimesh raises many kinds on bad bytes
        _fail(path, f"cannot read as a {ext[1:].upper()} mesh ({type(e).__name__}: {str(e)[:80]})")
    faces = getattr(loaded, "faces", None)
    if faces is None or len(faces) == 0:
        _fail(path, f"the {ext[1:].upper()} file holds no triangles")
    if not np.all(np.isfinite(loaded.vertices)):
        _fail(path, "the mesh has non-finite vertex coordinates")
    if ext in Y_UP_EXTENSIONS:
        loaded.apply_transform(y_up_to_z_up())
    return loaded


def cross_section(mesh, z: float):
    """The cut of every connected body of ``mesh`` by the plane at height z (m), united
    -> a shapely (Multi)Polygon in mesh x/y (possibly empty)."""
    from shapely.ops import unary_union

    polys = []
    to_plane = np.eye(4)
    to_plane[2, 3] = -z
    for body in mesh.split(only_watertight=False):
        lo, hi = body.bounds[:, 2]
        if not lo < z < hi:
            continue
        section = body.section(plane_origin=[0.0, 0.0, z], plane_normal=[0.0, 0.0, 1.0])
        if section is None:
            continue
        planar, _ = section.to_2D(to_2D=to_plane)
        polys.extend(p for p in planar.polygons_full if p.is_valid and p.area > 0)
    return unary_union(polys)


def _polygons(geom) -> list:
    """The polygons of a shapely geometry (drops points and lines)."""
    if geom.is_empty:
        return []
    if geom.geom_type == "Polygon":
        return [geom]
    out = []
    for g in getattr(geom, "geoms", []):
        out += _polygons(g)
    return out


def _box_shape(rect) -> dict:
    """A scene-file box from a shapely rectangle (5 corner coordinates)."""
    p = np.asarray(rect.exterior.coords)[:4]
    e0, e1 = p[1] - p[0], p[2] - p[1]
    a, b = float(np.hypot(*e0)), float(np.hypot(*e1))
    yaw = math.atan2(e0[1], e0[0])
    yaw = (yaw + math.pi / 2) % math.pi - math.pi / 2  # a box is the same turned by pi
    c = p.mean(axis=0)
    return {"shape": "box", "center": [float(c[0]), float(c[1])], "size": [a, b], "yaw": yaw}


def _shape_polygon(shape: dict):
    from shapely.geometry import Point, Polygon

    c = shape["center"]
    if shape["shape"] == "cylinder":
        return Point(c).buffer(shape["radius"], quad_segs=32)
    hx, hy = shape["size"][0] / 2, shape["size"][1] / 2
    co, si = math.cos(shape["yaw"]), math.sin(shape["yaw"])
    corners = [(c[0] + co * x - si * y, c[1] + si * x + co * y) for x, y in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))]
    return Polygon(corners)


def _best_shape(part, arena) -> tuple[dict, float]:
    """The single box or pillar inside ``arena`` that differs least from ``part`` -> (shape, area differing)."""
    candidates = []
    rect = part.minimum_rotated_rectangle
    if rect.geom_type == "Polygon":
        candidates.append(_box_shape(rect))
    minx, miny, maxx, maxy = part.bounds
    candidates.append({"shape": "box", "center": [(minx + maxx) / 2, (miny + maxy) / 2],
                       "size": [maxx - minx, maxy - miny], "yaw": 0.0})
    centroid = np.asarray(part.centroid.coords[0])
    radius = float(np.max(np.hypot(*(np.asarray(part.exterior.coords) - centroid).T)))
    candidates.append({"shape": "cylinder", "center": [float(centroid[0]), float(centroid[1])], "radius": radius})
    best, best_err = None, math.inf
    slack = arena.buffer(1e-7, join_style="mitre")
    for cand in candidates:
        if cand["shape"] == "box" and min(cand["size"]) <= 1e-6:
            continue
        poly = _shape_polygon(cand)
        if not slack.contains(poly):
            continue
        err = poly.symmetric_difference(part).area
        if err < best_err:
            best, best_err = cand, err
    if best is None:  # only the axis-aligned box of a part can fail here when it is degenerate
        best = candidates[-2]
        best_err = _shape_polygon(best).symmetric_difference(part).area
    return best, best_err


def _split_candidates(part, limit: int = 24):
    """Lines through the part's vertices, along its bounding box's axes and its minimum
    rectangle's axes, that cut it in two -> list of (piece polygons)."""
    from shapely.geometry import LineString
    from shapely.ops import split

    rect = part.minimum_rotated_rectangle
    p = np.asarray(rect.exterior.coords)[:2] if rect.geom_type == "Polygon" else np.zeros((2, 2))
    angles = {0.0, 90.0}
    if rect.geom_type == "Polygon":
        a = math.degrees(math.atan2(*(p[1] - p[0])[::-1]))
        angles |= {a, a + 90.0}
    verts = np.concatenate([np.asarray(part.exterior.coords)] + [np.asarray(r.coords) for r in part.interiors])
    span = 4.0 * max(part.bounds[2] - part.bounds[0], part.bounds[3] - part.bounds[1]) + 1.0
    out = []
    for ang in angles:
        d = np.array([math.cos(math.radians(ang)), math.sin(math.radians(ang))])
        along = verts @ np.array([-d[1], d[0]])
        cuts = np.unique(np.round(along, 6))
        if len(cuts) > limit:
            cuts = cuts[np.linspace(0, len(cuts) - 1, limit).astype(int)]
        for k in cuts:
            origin = k * np.array([-d[1], d[0]])
            line = LineString([origin - span * d, origin + span * d])
            pieces = [g for g in split(part, line).geoms if g.geom_type == "Polygon" and g.area > MIN_PART_AREA / 10]
            if len(pieces) >= 2:
                out.append(pieces)
    return out


def fit_part(part, arena, tolerance: float = 0.1, max_pieces: int = 6) -> tuple[list[dict], float]:
    """Boxes/pillars for one part of the cut (a shapely Polygon) -> (shapes, area differing m^2).

    One shape when it is within ``tolerance`` of the part's area; otherwise the part is cut
    greedily (the cut whose pieces fit best) into at most ``max_pieces`` pieces.
    """
    shape, err = _best_shape(part, arena)
    if err <= tolerance * part.area or max_pieces <= 1:
        return [shape], err
    best = None
    for pieces in _split_candidates(part):
        total = sum(_best_shape(q, arena)[1] for q in pieces)
        if best is None or total < best[0]:
            best = (total, pieces)
    if best is None or best[0] >= err:
        return [shape], err
    shapes, total = [], 0.0
    budget = max_pieces - len(best[1]) + 1
    for q in sorted(best[1], key=lambda g: -g.area):
        s, e = fit_part(q, arena, tolerance, max(1, budget))
        budget -= len(s) - 1
        shapes += s
        total += e
    return shapes, total


def mesh_scene_dict(path, scene_cfg: SceneConfig = SceneConfig(), *, height: float | None = None,
                    tolerance: float = 0.1, max_arena_size: float = MAX_ARENA_SIZE) -> tuple[dict, MeshFit]:
    """A mesh file -> (scene-file dict for ``scene_file.load_scene``, MeshFit report).

    height: the cut's height above the floor (m), default ``ray_height()``.
    """
    from shapely.affinity import translate
    from shapely.geometry import Polygon, box as shapely_box

    path = os.fspath(path)
    mesh = read_mesh(path)
    z_floor, z_top = float(mesh.bounds[0, 2]), float(mesh.bounds[1, 2])
    h = ray_height() if height is None else float(height)
    section = cross_section(mesh, z_floor + h)
    polys = _polygons(section)
    if not polys:
        _fail(path, f"nothing rises to the rays' height: no closed outline at z = {z_floor + h:.3f} "
                    f"({h:.2f} m above the floor at its lowest point, z = {z_floor:.3f}; the mesh spans z up to "
                    f"{z_top:.3f}); obstacles must be closed (watertight) solids taller than {h:.2f} m")
    holes = [ring for p in polys for ring in p.interiors]
    hole_polys = sorted((Polygon(r) for r in holes), key=lambda g: -g.area)
    walled = bool(hole_polys) and hole_polys[0].area > 0.25 * section.envelope.area
    if walled:
        bounds = hole_polys[0].bounds
    else:
        (x0, y0), (x1, y1) = mesh.bounds[0, :2], mesh.bounds[1, :2]
        bounds = (float(x0), float(y0), float(x1), float(y1))
    size = [bounds[2] - bounds[0], bounds[3] - bounds[1]]
    for i, v in enumerate(size):
        if not 0.0 < v <= max_arena_size:
            _fail(path, f"the arena's {'xy'[i]} extent is {v:g} m; valid: (0, {max_arena_size:g}] m "
                        f"(is the mesh in metres?)")
    offset = ((bounds[0] + bounds[2]) / 2, (bounds[1] + bounds[3]) / 2)
    arena = shapely_box(-size[0] / 2, -size[1] / 2, size[0] / 2, size[1] / 2)
    moved = translate(section, -offset[0], -offset[1])
    inside = moved.intersection(arena)
    parts = [p for p in _polygons(inside) if p.area >= MIN_PART_AREA]
    dropped = float(moved.area - sum(p.area for p in parts))
    obstacles, report = [], []
    for p in sorted(parts, key=lambda g: (round(g.centroid.x, 6), round(g.centroid.y, 6))):
        shapes, err = fit_part(p, arena, tolerance)
        idx = list(range(len(obstacles), len(obstacles) + len(shapes)))
        obstacles += shapes
        c = p.centroid
        report.append({"centroid": [round(c.x, 4), round(c.y, 4)], "area": round(p.area, 5),
                       "shapes": idx, "kinds": [s["shape"] for s in shapes], "area_error": round(err / p.area, 4)})
    slots = scene_cfg.max_obstacles - N_WALLS
    if len(obstacles) > slots:
        _fail(path, f"the cut at {h:.2f} m gives {len(obstacles)} boxes/pillars ({len(parts)} parts), but at most "
                    f"{slots} fit (SceneConfig.max_obstacles={scene_cfg.max_obstacles} minus 4 walls)")
    name = os.path.splitext(os.path.basename(path))[0] or "mesh"
    fit = MeshFit(height=h, floor=z_floor, offset=(float(offset[0]), float(offset[1])), walled=walled,
                  parts=tuple(report), dropped_area=max(dropped, 0.0))
    return {"name": name, "arena": {"size": size}, "obstacles": obstacles}, fit
