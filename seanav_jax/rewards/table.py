"""The reward table: term name -> (function of RewardInputs, weight field of RewardConfig).

Ablating a term is setting its weight to zero (``disable_terms``), never a code branch.
"""
from __future__ import annotations

import dataclasses
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from seanav_jax.config import RewardConfig
from seanav_jax.rewards import terms


class RewardInputs(NamedTuple):
    """Everything the terms read, per environment (leading axes broadcast).

    vx: forward speed (m/s, robot frame); vz: vertical speed (m/s).
    forward_xy: (..., 2) robot heading unit vector (world). clear_dir_xy: (..., 2)
    world direction of the longest ray. goal_dir_xy: (..., 2) world vector robot->goal.
    goal_dist: m. collision: bool. stuck: bool. mean_yaw_rate: rad/s. speed: |v| m/s.
    ang_vel_xy: (..., 2) rad/s. joint_pos, joint_pos_prev: (..., J) rad (J may be 0).
    command, velocity: (..., 3) commanded and achieved (vx, vy, yaw rate).
    time_left: s until the episode's time limit (read only by the ABS-style terms; inf by default).
    guide_dir_xy: (..., 2) world direction r_guide rewards (``reward.guide_path``); None: goal_dir_xy.
    revisits: count of breadcrumbs older than ``reward.revisit_age`` within ``revisit_radius``
    (read only by r_revisit; 0 where the env keeps no crumbs).
    """

    vx: jax.Array
    vz: jax.Array
    forward_xy: jax.Array
    clear_dir_xy: jax.Array
    goal_dir_xy: jax.Array
    goal_dist: jax.Array
    collision: jax.Array
    stuck: jax.Array
    mean_yaw_rate: jax.Array
    speed: jax.Array
    ang_vel_xy: jax.Array
    joint_pos: jax.Array
    joint_pos_prev: jax.Array
    command: jax.Array
    velocity: jax.Array
    time_left: jax.Array | float = float("inf")
    guide_dir_xy: jax.Array | None = None
    revisits: jax.Array | float = 0.0


def _clear(x: RewardInputs, c: RewardConfig, d_sigma: float):
    return terms.directional_exploration(x.vx, x.forward_xy, x.clear_dir_xy, x.goal_dist,
                                         v_sigma=c.v_sigma, d_sigma=d_sigma, w=c.w)


def _guide(x: RewardInputs, c: RewardConfig, d_sigma: float):
    target = x.goal_dir_xy if x.guide_dir_xy is None else x.guide_dir_xy
    return terms.directional_exploration(x.vx, x.forward_xy, target, x.goal_dist,
                                         v_sigma=c.v_sigma, d_sigma=d_sigma, w=c.w)


REWARD_TABLE: dict[str, tuple[Callable, str]] = {
    "r_clear": (_clear, "clear"),
    "r_collision": (lambda x, c, ds: terms.collision_penalty(x.collision, x.vx), "collision"),
    "r_guide": (_guide, "guide"),
    "r_stuck": (lambda x, c, ds: terms.stuck_penalty(x.stuck, x.mean_yaw_rate, x.speed, x.goal_dist, d_sigma=ds), "stuck"),
    "r_revisit": (lambda x, c, ds: terms.revisit_penalty(x.revisits, x.goal_dist, d_sigma=ds), "revisit"),
    "r_reach": (lambda x, c, ds: terms.reach_reward(x.goal_dist, d_sigma=ds), "reach"),
    "r_lin_vel_z": (lambda x, c, ds: terms.lin_vel_z_penalty(x.vz), "lin_vel_z"),
    "r_ang_vel_xy": (lambda x, c, ds: terms.ang_vel_xy_penalty(x.ang_vel_xy), "ang_vel_xy"),
    "r_joint_rate": (lambda x, c, ds: terms.joint_rate_penalty(x.joint_pos, x.joint_pos_prev), "joint_rate"),
    "r_track": (lambda x, c, ds: terms.tracking_penalty(x.command, x.velocity), "track"),
    # ABS-style terms (weight 0 in SEA-Nav; the `abs` baseline)
    "r_late_reach_soft": (lambda x, c, ds: terms.late_reach_reward(
        x.goal_dist, x.time_left, sigma=c.abs_sigma_soft, window=c.abs_window), "late_reach_soft"),
    "r_late_reach_tight": (lambda x, c, ds: terms.late_reach_reward(
        x.goal_dist, x.time_left, sigma=c.abs_sigma_tight, window=c.abs_window / 2), "late_reach_tight"),
    "r_agile": (lambda x, c, ds: terms.agile_velocity_reward(
        x.vx, x.forward_xy, x.goal_dir_xy, x.goal_dist, v_max=c.abs_v_max, d_tight=c.abs_sigma_tight), "agile"),
    "r_no_move": (lambda x, c, ds: terms.no_move_penalty(
        x.velocity, x.forward_xy, x.goal_dir_xy, x.goal_dist, d_far=c.abs_sigma_soft), "no_move"),
    "r_collision_flat": (lambda x, c, ds: terms.collision_penalty(x.collision, 0.0), "collision_flat"),
}


def weighted_terms(x: RewardInputs, cfg: RewardConfig, d_sigma: float, dt: float) -> dict[str, jax.Array]:
    """Each term times its weight (and dt when ``cfg.scale_by_dt``); zero-weight terms are
    still reported (as zeros) so every run logs the same keys."""
    scale = dt if cfg.scale_by_dt else 1.0
    out = {}
    for name, (fn, field) in REWARD_TABLE.items():
        weight = getattr(cfg, field)
        if weight == 0.0:
            out[name] = jnp.zeros_like(x.goal_dist, dtype=jnp.float32)
        else:
            out[name] = weight * scale * fn(x, cfg, d_sigma)
    return out


def disable_terms(cfg: RewardConfig, names) -> RewardConfig:
    """A RewardConfig with the named terms' weights set to zero."""
    changes = {}
    for name in names:
        if name not in REWARD_TABLE:
            raise ValueError(f"unknown reward term {name!r}; valid: {', '.join(REWARD_TABLE)}")
        changes[REWARD_TABLE[name][1]] = 0.0
    return dataclasses.replace(cfg, **changes)
