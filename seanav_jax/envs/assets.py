"""MJCF of the base tier: the Go2 trunk on planar joints (slide x, slide y, hinge yaw).

Obstacle contact is resolved by the analytic planar geometry of ``envs.geometry`` (exact
for extruded boxes and pillars and 10-20x cheaper than MJX contacts, see
shared/gpu/NOTES.md), so the trunk geoms take no part in MJX collision.
"""
from __future__ import annotations

from seanav_jax.config import BodyConfig


def base_trunk_mjcf(body: BodyConfig, timestep: float) -> str:
    """MJCF text of the planar trunk: a box of the Go2's size and mass, driven through
    ``qfrc_applied`` by the velocity servo."""
    hx, hy, hz = body.length / 2, body.width / 2, 0.06
    return f"""
<mujoco model="go2_trunk_planar">
  <compiler angle="radian"/>
  <option timestep="{timestep}" integrator="Euler">
    <flag contact="disable" constraint="disable" gravity="disable" actuation="disable"
          eulerdamp="disable" clampctrl="disable" warmstart="disable"/>
  </option>
  <asset><material name="trunk" rgba="0.8 0.8 0.85 1"/></asset>
  <worldbody>
    <light pos="0 0 5"/>
    <body name="trunk" pos="0 0 {body.height - hz}">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <geom name="trunk" type="box" size="{hx} {hy} {hz}" mass="{body.mass}" material="trunk"
            contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
"""
