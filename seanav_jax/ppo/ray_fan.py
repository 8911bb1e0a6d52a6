"""Widening a policy's ray fan: start a wider-fan network from a narrower-fan policy.

A policy trained with the paper's 31 rays over +-90 deg cannot be loaded by a network whose fan
has more rays (a 360 deg fan, say): the first layers of its ray encoder and of its MLP take one
input per ray. When every old ray lies at the angle of a new one, ``widen_ray_fan`` copies each
old ray's weights to that ray and gives the new rays zero weights, so the widened network
computes exactly what the old one did from the rays they share, and learns to use the others
when it is trained on (``train --init-policy``).
"""
from __future__ import annotations

import numpy as np

ANGLE_TOL = 1e-6  # rad: an old ray and a new ray closer than this are the same ray


def ray_angles(n_rays: int, fov: tuple[float, float]) -> np.ndarray:
    """Body-frame ray angles (n_rays,) in rad, as ``geometry.ray_directions`` spaces them."""
    return np.linspace(fov[0], fov[1], n_rays)


def ray_index_map(old_n: int, old_fov, new_n: int, new_fov) -> np.ndarray | None:
    """Index (old_n,) of each old ray among the new fan's rays, or None when an old ray has no
    new ray within ANGLE_TOL of its angle (the fans' spacings differ, say)."""
    old, new = ray_angles(old_n, old_fov), ray_angles(new_n, new_fov)
    gap = np.abs(old[:, None] - new[None, :])
    index = np.argmin(gap, axis=1)
    if np.any(gap[np.arange(old_n), index] > ANGLE_TOL) or len(set(index.tolist())) != old_n:
        return None
    return index


def _spread_rows(w: np.ndarray, rows_old: list[int], rows_new: list[int], n_rows: int) -> np.ndarray:
    """A zero (S, n_rows, h) array with w[:, rows_old] at rows_new."""
    out = np.zeros((w.shape[0], n_rows, w.shape[2]), w.dtype)
    out[:, rows_new] = w[:, rows_old]
    return out


def widen_ray_fan(params: dict, index: np.ndarray, new_n: int, ray_history: int, latent: int) -> dict:
    """Seed-stacked policy params (leaves (S, ...), a policy file's) for a fan of ``new_n`` rays.

    index: (R_old,) position of each old ray in the new fan (``ray_index_map``).
    ray_history: frames H of the ray encoder's input (H * R, newest frame last).
    latent: encoder latent size L; the MLP's input is (z_rho L, z_i L, newest rays R, proprio, goal).
    Only the first layer of each ray encoder and of each MLP changes shape."""
    old_n = len(index)
    out = dict(params)
    for net_name in ("actor", "critic"):
        net = dict(params[net_name])
        enc = [dict(layer) for layer in net["ray_encoder"]]
        w = np.asarray(enc[0]["w"])
        if w.shape[1] != ray_history * old_n:
            raise ValueError(f"{net_name} ray encoder takes {w.shape[1]} inputs, not {ray_history} x {old_n} rays")
        rows_old = [k * old_n + j for k in range(ray_history) for j in range(old_n)]
        rows_new = [k * new_n + int(index[j]) for k in range(ray_history) for j in range(old_n)]
        enc[0]["w"] = _spread_rows(w, rows_old, rows_new, ray_history * new_n)
        net["ray_encoder"] = enc

        mlp = [dict(layer) for layer in net["mlp"]]
        w = np.asarray(mlp[0]["w"])
        rest = w.shape[1] - 2 * latent - old_n  # proprio and goal features, after the rays
        keep = list(range(2 * latent))
        tail_old = list(range(2 * latent + old_n, w.shape[1]))
        rows_old = keep + [2 * latent + j for j in range(old_n)] + tail_old
        rows_new = keep + [2 * latent + int(i) for i in index] + list(range(2 * latent + new_n, 2 * latent + new_n + rest))
        mlp[0]["w"] = _spread_rows(w, rows_old, rows_new, 2 * latent + new_n + rest)
        net["mlp"] = mlp
        out[net_name] = net
    return out
