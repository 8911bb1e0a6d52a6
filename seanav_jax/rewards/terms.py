"""Reward terms of SEA-Nav (paper Table 4, Eq. 1-2), unweighted, one value per environment.

Every function is pure, broadcasts over leading axes, and takes explicit arrays.
Velocities are in the robot frame (m/s, rad/s); distances in metres.
"""
from __future__ import annotations

import jax.numpy as jnp


def directional_exploration(vx, forward_xy, target_dir_xy, goal_dist, *, v_sigma=0.5, d_sigma=0.5, w):
    """Eq. 1: min(vx, v_sigma) <d_hat, f> 1(d >= d_sigma) + w 1(d < d_sigma).

    vx: (...) forward speed (m/s). forward_xy, target_dir_xy: (..., 2), world frame;
    target_dir_xy is normalised here. goal_dist: (...) m. Used as r_clear (target = the
    longest ray) and r_guide (target = the goal direction).
    """
    target = jnp.asarray(target_dir_xy)
    norm = jnp.linalg.norm(target, axis=-1)
    d_hat = target / jnp.maximum(norm, 1e-9)[..., None]
    align = jnp.sum(d_hat * forward_xy, axis=-1)
    far = jnp.asarray(goal_dist) >= d_sigma
    return jnp.where(far, jnp.minimum(vx, v_sigma) * align, w)


def stuck_penalty(stuck, mean_yaw_rate, speed, goal_dist, *, d_sigma=0.5):
    """Eq. 2: -1/(1 + mean_yaw_rate^2) 1(stuck) 1(d >= d_sigma) - |v| 1(d < d_sigma).

    stuck: (...) bool, max displacement over the history window below d_stuck.
    mean_yaw_rate: (...) rad/s over the window. speed: (...) |v| in m/s.
    """
    far = jnp.asarray(goal_dist) >= d_sigma
    escape = -1.0 / (1.0 + jnp.square(mean_yaw_rate)) * jnp.asarray(stuck, jnp.float32)
    return jnp.where(far, escape, -jnp.asarray(speed, jnp.float32))


def revisit_penalty(revisits, goal_dist, *, d_sigma=0.5):
    """Beyond the paper: -1(revisits > 0) 1(d >= d_sigma). revisits: (...) count of old
    breadcrumbs near the robot (``visit_memory.old_crumbs_near``); goal_dist: (...) m."""
    back = jnp.asarray(revisits) > 0
    return -(back & (jnp.asarray(goal_dist) >= d_sigma)).astype(jnp.float32)


def collision_penalty(collision, vx):
    """Table 4: -1(collision) (1 + vx). collision: (...) bool; vx: (...) m/s."""
    return -jnp.asarray(collision, jnp.float32) * (1.0 + vx)


def reach_reward(goal_dist, *, d_sigma=0.5):
    """Table 4: 1/(1 + d^2) 1(d < d_sigma). goal_dist: (...) m."""
    d = jnp.asarray(goal_dist)
    return jnp.where(d < d_sigma, 1.0 / (1.0 + d * d), 0.0)


def lin_vel_z_penalty(vz):
    """Table 4: -vz^2 (m/s). Zero on the planar base tier."""
    return -jnp.square(vz)


def ang_vel_xy_penalty(ang_vel_xy):
    """Table 4: -|omega_xy|^2; ang_vel_xy: (..., 2) rad/s roll/pitch rates."""
    return -jnp.sum(jnp.square(ang_vel_xy), axis=-1)


def joint_rate_penalty(q, q_prev):
    """Table 4: -|q_t - q_{t-1}|^2 over the joint angles (..., J), rad."""
    return -jnp.sum(jnp.square(q - q_prev), axis=-1)


def tracking_penalty(command, velocity):
    """Table 4: -|c - v|^2; command and velocity: (..., 3) = (vx, vy, yaw rate), robot frame."""
    return -jnp.sum(jnp.square(command - velocity), axis=-1)


# ABS-style terms (He et al., 2024, "Agile But Safe"); weight 0 in SEA-Nav, used by the
# `abs` baseline (experiments/ablations.py). Their constants follow ABS's Go1 config.


def late_reach_reward(goal_dist, time_left, *, sigma, window):
    """ABS's position-tracking reward, paid only in the last ``window`` s of the episode:
    1/(1 + (d/sigma)^2) 1(time_left <= window) / window. goal_dist, time_left: (...) m, s."""
    d = jnp.asarray(goal_dist)
    late = jnp.asarray(time_left) <= window
    return jnp.where(late, 1.0 / (1.0 + jnp.square(d / sigma)) / window, 0.0)


def agile_velocity_reward(vx, forward_xy, goal_dir_xy, goal_dist, *, v_max, d_tight, min_cos=-0.25):
    """ABS's 'velo_dir' term: relu(vx) / v_max while heading roughly goal-wards (cos > min_cos)
    and farther than d_tight, and 1 once within d_tight. vx: (...) m/s; forward_xy,
    goal_dir_xy: (..., 2) world frame (goal_dir_xy normalised here); goal_dist: (...) m."""
    g = jnp.asarray(goal_dir_xy)
    g = g / jnp.maximum(jnp.linalg.norm(g, axis=-1), 1e-9)[..., None]
    good_dir = jnp.sum(g * forward_xy, axis=-1) > min_cos
    d = jnp.asarray(goal_dist)
    moving = jnp.maximum(vx, 0.0) / v_max * good_dir
    return jnp.where(d < d_tight, 1.0, moving)


def no_move_penalty(velocity, forward_xy, goal_dir_xy, goal_dist, *, d_far, min_cos=-0.25, still=0.1):
    """ABS's 'nomove' term: -1 when standing still (|v_xy| < still m/s and |yaw rate| < still
    rad/s) while facing away from the goal (cos < min_cos) farther than d_far m.
    velocity: (..., 3) = (vx, vy, yaw rate), robot frame."""
    v = jnp.asarray(velocity)
    static = (jnp.linalg.norm(v[..., :2], axis=-1) < still) & (jnp.abs(v[..., 2]) < still)
    g = jnp.asarray(goal_dir_xy)
    g = g / jnp.maximum(jnp.linalg.norm(g, axis=-1), 1e-9)[..., None]
    bad_dir = jnp.sum(g * forward_xy, axis=-1) < min_cos
    return -(static & bad_dir & (jnp.asarray(goal_dist) > d_far)).astype(jnp.float32)
