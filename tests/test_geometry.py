"""Rays and signed distances against independent references (trimesh ray casting, hand values)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh

from seanav_jax.envs import geometry
from seanav_jax.envs.types import Obstacles, empty_obstacles


def _obstacles(boxes=(), circles=(), k=8):
    ob = empty_obstacles(k)
    i = 0
    for (cx, cy, hx, hy, yaw) in boxes:
        ob = ob._replace(center=ob.center.at[i].set([cx, cy]), half=ob.half.at[i].set([hx, hy]),
                         yaw=ob.yaw.at[i].set(yaw), active=ob.active.at[i].set(True))
        i += 1
    for (cx, cy, r) in circles:
        ob = ob._replace(center=ob.center.at[i].set([cx, cy]), half=ob.half.at[i].set([r, r]),
                         is_circle=ob.is_circle.at[i].set(True), active=ob.active.at[i].set(True))
        i += 1
    return ob


def _trimesh_scene(boxes, circles):
    parts = []
    for (cx, cy, hx, hy, yaw) in boxes:
        t = trimesh.transformations.rotation_matrix(yaw, [0, 0, 1])
        t[:3, 3] = [cx, cy, 0.0]
        parts.append(trimesh.creation.box(extents=[2 * hx, 2 * hy, 2.0], transform=t))
    for (cx, cy, r) in circles:
        t = np.eye(4)
        t[:3, 3] = [cx, cy, 0.0]
        parts.append(trimesh.creation.cylinder(radius=r, height=2.0, sections=512, transform=t))
    return trimesh.util.concatenate(parts)


def _reference_rays(mesh, origin, dirs, max_range):
    o = np.tile([origin[0], origin[1], 0.0], (len(dirs), 1))
    d = np.concatenate([dirs, np.zeros((len(dirs), 1))], 1)
    locs, idx, _ = mesh.ray.intersects_location(o, d, multiple_hits=True)
    out = np.full(len(dirs), max_range)
    for loc, i in zip(locs, idx):
        out[i] = min(out[i], np.linalg.norm(loc[:2] - origin))
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rays_match_trimesh_within_1cm(seed):
    rng = np.random.default_rng(seed)
    boxes = [(rng.uniform(-4, 4), rng.uniform(-4, 4), rng.uniform(0.1, 0.6), rng.uniform(0.1, 0.6),
              rng.uniform(-np.pi, np.pi)) for _ in range(5)]
    circles = [(rng.uniform(-4, 4), rng.uniform(-4, 4), rng.uniform(0.1, 0.4)) for _ in range(3)]
    ob = _obstacles(boxes, circles, k=10)
    mesh = _trimesh_scene(boxes, circles)
    for _ in range(4):
        origin = rng.uniform(-3, 3, 2)
        if float(geometry.scene_sdf(jnp.asarray(origin), ob)) < 0.05:
            continue
        yaw = rng.uniform(-np.pi, np.pi)
        dirs = np.asarray(geometry.ray_directions(yaw, 31, (-np.pi / 2, np.pi / 2)))
        ours = np.asarray(geometry.ray_distances(jnp.asarray(origin, jnp.float32), jnp.asarray(dirs), ob, 5.0))
        ref = _reference_rays(mesh, origin, dirs, 5.0)
        np.testing.assert_allclose(ours, ref, atol=0.01)


def test_ray_hand_values_and_inactive_slots():
    # A unit box 2 m ahead, a pillar of r 0.5 at 3 m to the left; an inactive slot in the way.
    ob = _obstacles([(2.5, 0.0, 0.5, 0.5, 0.0)], [(0.0, 3.0, 0.5)], k=4)
    ob = ob._replace(center=ob.center.at[3].set([-1.0, 0.0]), half=ob.half.at[3].set([0.2, 0.2]))
    dirs = jnp.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    d = geometry.ray_distances(jnp.zeros(2), dirs, ob, 5.0)
    np.testing.assert_allclose(d, [2.0, 2.5, 5.0, 5.0], atol=1e-5)


def test_ray_from_inside_reads_zero():
    ob = _obstacles([(0.0, 0.0, 1.0, 1.0, 0.3)], [], k=2)
    d = geometry.ray_distances(jnp.zeros(2), jnp.array([[1.0, 0.0]]), ob, 5.0)
    assert float(d[0]) == 0.0


def test_ray_directions_span_and_resolution():
    dirs = geometry.ray_directions(jnp.float32(0.0), 31, (-np.pi / 2, np.pi / 2))
    ang = np.arctan2(dirs[:, 1], dirs[:, 0])
    np.testing.assert_allclose(ang[[0, 15, 30]], [-np.pi / 2, 0.0, np.pi / 2], atol=1e-6)
    np.testing.assert_allclose(np.diff(ang), np.pi / 30, atol=1e-5)


def test_sdf_hand_values_and_normals():
    ob = _obstacles([(0.0, 0.0, 1.0, 0.5, np.pi / 2)], [(5.0, 0.0, 1.0)], k=3)
    pts = jnp.array([[0.0, 2.0], [2.0, 2.0], [0.0, 0.0], [7.0, 0.0]])
    sdf = geometry.obstacle_sdf(pts, ob)
    # rotated 90 deg: the box spans x in [-0.5, 0.5], y in [-1, 1]
    np.testing.assert_allclose(sdf[:, 0], [1.0, np.hypot(1.5, 1.0), -0.5, 6.5], atol=1e-5)
    np.testing.assert_allclose(sdf[3, 1], 1.0, atol=1e-6)
    n = geometry.obstacle_normals(pts, ob)
    np.testing.assert_allclose(n[0, 0], [0.0, 1.0], atol=1e-5)
    np.testing.assert_allclose(n[3, 1], [1.0, 0.0], atol=1e-6)
    assert float(sdf[0, 2]) > 1e5  # inactive slot


def test_normals_are_sdf_gradients():
    ob = _obstacles([(0.3, -0.2, 0.7, 0.4, 0.6)], [(2.0, 1.0, 0.5)], k=2)
    pts = jnp.array([[1.5, 0.9], [0.9, -1.2], [0.3, -0.1], [2.9, 1.2]])
    for k in range(2):
        grad = jax.vmap(jax.grad(lambda p: geometry.obstacle_sdf(p, ob)[k]))(pts)
        np.testing.assert_allclose(geometry.obstacle_normals(pts, ob)[:, k], grad, atol=1e-4)
