"""The command of a controller that follows a distance-to-goal field: the oracle's and the teacher's.

Given an env state whose ``path`` holds a distance-to-goal field of its room
(``path_guide.distance_to_goal``; training rooms carry one with ``reward.guide_path``, and
``experiments/oracle.py`` plans one per evaluation trial), it walks towards the cell of least
distance around the robot (``path_guide.path_direction``) and turns the trunk to face the same
way. It reads the room and the exact pose, which a policy never sees: it is privileged.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from seanav_jax.envs import path_guide, sensors

YAW_GAIN = 2.0  # 1/s of yaw-rate command per rad of heading error (then clipped to the command box)


def follow_command(state, speed: float, cmd_low, cmd_high, yaw_gain: float = YAW_GAIN) -> jax.Array:
    """(3,) body-frame command (vx, vy m/s, yaw rate rad/s) for one env state (unbatched).

    The velocity points along the field's direction at ``speed`` m/s times cos^2 of the heading
    error (0 beyond 90 degrees), so the long trunk turns to the path before it moves, with fewer
    corner contacts than sliding sideways while it turns; the yaw rate is ``yaw_gain`` times the
    heading error. Clipped to [cmd_low, cmd_high]. A field of all inf falls back to the straight
    line to the goal.
    """
    qpos = state.data.qpos
    pos, yaw = qpos[:2], qpos[2]
    direction = path_guide.path_direction(state.path, state.scene.half_size[0], pos - state.scene.origin,
                                          state.goal - pos)
    unit = direction / jnp.maximum(jnp.linalg.norm(direction), 1e-6)
    err = jnp.arctan2(unit[1], unit[0]) - yaw
    err = jnp.arctan2(jnp.sin(err), jnp.cos(err))
    v_body = sensors.world_to_body(speed * jnp.clip(jnp.cos(err), 0.0, 1.0) ** 2 * unit, yaw)
    command = jnp.concatenate([v_body, (yaw_gain * err)[None]])
    return jnp.clip(command, jnp.asarray(cmd_low), jnp.asarray(cmd_high))
