"""The Go2 quadruped of the legged tier: its MJCF (``seanav_jax/assets/go2.xml``), loaded into
MuJoCo and MJX, and the indices the locomotion env reads.

qpos (19,) = trunk position (3, m, world), trunk quaternion (4, w x y z), 12 joint angles (rad);
qvel (18,) = trunk linear velocity (3, m/s, world), trunk angular velocity (3, rad/s, trunk
frame), 12 joint speeds (rad/s). Legs in the order FL, FR, RL, RR; joints hip, thigh, calf.
"""
from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np
from mujoco import mjx

GO2_XML = Path(__file__).resolve().parent.parent / "assets" / "go2.xml"
LEGS = ("FL", "FR", "RL", "RR")
JOINTS = tuple(f"{leg}_{part}_joint" for leg in LEGS for part in ("hip", "thigh", "calf"))
FEET = tuple(f"{leg}_foot" for leg in LEGS)
TRUNK = "trunk"
HOME = "home"


class Go2Indices(NamedTuple):
    """Static indices into the compiled model (Python ints / tuples, not traced)."""

    trunk_body: int
    foot_geoms: tuple[int, ...]  # (4,)
    friction_geoms: tuple[int, ...]  # floor and the four feet: the geoms whose friction is randomized
    joint_qpos: tuple[int, ...]  # (12,) qpos addresses of the leg joints
    joint_qvel: tuple[int, ...]  # (12,)


def go2_mj_model(xml_path: Path | str = GO2_XML) -> mujoco.MjModel:
    """The compiled MuJoCo model of the Go2."""
    return mujoco.MjModel.from_xml_path(str(xml_path))


def go2_mjx_model(mj_model: mujoco.MjModel | None = None) -> mjx.Model:
    """The Go2 as an ``mjx.Model`` (on the default JAX device)."""
    return mjx.put_model(go2_mj_model() if mj_model is None else mj_model)


def go2_indices(m: mujoco.MjModel) -> Go2Indices:
    """Body, geom and joint indices of the Go2 model ``m``."""
    feet = tuple(m.geom(n).id for n in FEET)
    joints = [m.joint(n) for n in JOINTS]
    return Go2Indices(
        trunk_body=m.body(TRUNK).id,
        foot_geoms=feet,
        friction_geoms=(m.geom("floor").id,) + feet,
        joint_qpos=tuple(int(j.qposadr[0]) for j in joints),
        joint_qvel=tuple(int(j.dofadr[0]) for j in joints),
    )


def home_pose(m: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """The 'home' keyframe: qpos (19,) and the 12 joint angles (rad) that are the default pose."""
    key = m.keyframe(HOME)
    qpos = np.array(key.qpos, np.float32)
    return qpos, qpos[7:].copy()


def joint_limits(m: mujoco.MjModel) -> np.ndarray:
    """(12, 2) rad, the leg joints' ranges in JOINTS order."""
    return np.array([m.joint(n).range for n in JOINTS], np.float32)


def torque_limits(m: mujoco.MjModel) -> np.ndarray:
    """(12,) N m, the actuators' force limits (the actuators follow JOINTS order)."""
    return np.array(m.actuator_forcerange[:, 1], np.float32)
