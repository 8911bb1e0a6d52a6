<!--
Unitree Go2, legged tier of seanav_jax. Hand-written MJCF, primitives only (no meshes).

Figures used, and where they come from:
  mujoco_menagerie/unitree_go2/go2.xml (Google DeepMind's MJCF of Unitree's Go2 description,
  read at commit 2ffe3e33):
    hip joint offsets from the trunk origin      x +-0.1934 m, y +-0.0465 m
    thigh joint offset from the hip joint         y +-0.0955 m (left +, right -)
    thigh length (thigh joint to knee)            0.213 m
    calf length (knee to foot centre)             0.213 m
    foot sphere radius                            0.022 m
    trunk collision box                           half sizes 0.1881 x 0.04675 x 0.057 m
    masses: trunk 6.921 kg, hip 0.678 kg, thigh 1.152 kg, calf with foot 0.241352 kg
            (total 6.921 + 4 x 2.071352 = 15.206 kg; Unitree's spec sheet: about 15 kg)
    trunk centre of mass (0.021112, 0, -0.005366) m; trunk principal moments 0.107027,
            0.0980771, 0.0244531 kg m^2, whose axes are (to 1 degree) the trunk's z, y, x
    thigh centre of mass 0.0327 m below the thigh joint (the knee motor sits at the hip)
    joint ranges (rad): hip (abduction) [-1.0472, 1.0472]; front thigh [-1.5708, 3.4907];
            rear thigh [-0.5236, 4.5379]; calf (knee) [-2.7227, -0.83776]
    torque limits: hip and thigh 23.7 N m, calf 45.43 N m
    joint armature 0.01 kg m^2
  unitree_rl_gym/legged_gym/envs/go2/go2_config.py (Unitree's own Go2 RL setup): the default
    joint angles (below) and action scale 0.25 rad; it uses kp 20, kd 0.5 at 200 Hz.
  Unitree spec sheet: standing size 0.70 x 0.31 x 0.40 m, mass about 15 kg.

Choices of this project (not from the description):
  - Inertias of the leg links are those of the primitive shapes below carrying the
    description's masses (MuJoCo computes them from the geoms); the leg links' centres of
    mass are therefore approximate.
  - Actuators: position servos kp = 35 N m/rad, kv = 0.5 N m s/rad, force-limited to the
    torque limits above. kp ~ 35 is what MJX needs to stand reliably with cheap solver
    settings (shared/gpu/NOTES.md; MuJoCo Playground's Go1 uses the same figures).
    ctrlrange = the joint range (inheritrange).
  - Joints: armature 0.01 kg m^2 (menagerie's figure), damping 0.1 N m s/rad (menagerie's
    torque-driven model has damping 2 and frictionloss 0.2, which stand in for motor losses;
    with position servos the kv term does that job).
  - Solver: timestep 4 ms (5 substeps per 50 Hz control step), Newton with iterations=1 and
    ls_iterations=5 (the MJX probe's settings; 4-8 iterations cost 2-3x), eulerdamp off.
  - Contacts: only the four foot spheres touch the floor (condim 3, friction 1.0 nominal;
    the env randomizes the sliding friction of floor and feet together, since MuJoCo takes
    the max of the two geoms). Foot: contype 1, conaffinity 0; floor: contype 0,
    conaffinity 1, so feet never test against each other.
  - The trunk box (contype 2) and the expanded collision shape of paper Fig. 3 (three
    spheres, the BodyConfig circles: radius 0.165 + 0.03 m at x = -0.19, 0, and 0.165 +
    0.03 + 0.07 m at x = +0.19, group 3) collide with nothing on flat ground: conaffinity 0
    and a floor without bit 2. The legged navigation env gives obstacle geoms conaffinity
    bit 2 (trunk) or reads the expanded spheres' distances; they carry no mass.
  - Home keyframe and the locomotion env's default pose: hip +-0.1 (outward), front thigh
    0.8, rear thigh 1.0, calf -1.5 rad, the default joint angles of Unitree's own Go2 RL
    setup (unitree_rl_gym, go2_config.py; menagerie's keyframe uses 0, 0.9, -1.8). The front feet then hang 0.300 m and the rear
    feet 0.291 m below the trunk origin, so the trunk starts at 0.300 + 0.022 + 0.003 =
    0.325 m. Under kp = 35 and zero action it settles level at about 0.28 m.
  - Leg link geoms: the thigh's mass sits mostly in a short capsule at the hip (0.952 of its
    1.152 kg), which puts its centre of mass 0.035 m below the joint, near the description's
    0.0327 m; the calf's 0.241352 kg is split 0.201352 kg capsule + 0.04 kg foot sphere.
  Angles are radians (compiler angle="radian"; MJCF's default is degrees).
-->
<mujoco model="go2_seanav">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.004" iterations="1" ls_iterations="5" solver="Newton" cone="pyramidal">
    <flag eulerdamp="disable"/>
  </option>

  <default>
    <default class="go2">
      <joint type="hinge" armature="0.01" damping="0.1"/>
      <geom contype="0" conaffinity="0" rgba="0.75 0.75 0.8 1"/>
      <position kp="35" kv="0.5" inheritrange="1" forcelimited="true"/>
      <default class="abduction">
        <joint axis="1 0 0" range="-1.0472 1.0472"/>
        <position forcerange="-23.7 23.7"/>
      </default>
      <default class="front_thigh">
        <joint axis="0 1 0" range="-1.5708 3.4907"/>
        <position forcerange="-23.7 23.7"/>
      </default>
      <default class="rear_thigh">
        <joint axis="0 1 0" range="-0.5236 4.5379"/>
        <position forcerange="-23.7 23.7"/>
      </default>
      <default class="knee">
        <joint axis="0 1 0" range="-2.7227 -0.83776"/>
        <position forcerange="-45.43 45.43"/>
      </default>
      <default class="foot">
        <geom type="sphere" size="0.022" mass="0.04" contype="1" conaffinity="0" condim="3"
              friction="1.0 0.005 0.0001" rgba="0.2 0.2 0.2 1"/>
      </default>
      <default class="expanded">
        <geom type="sphere" contype="0" conaffinity="0" group="3" mass="0" rgba="1 0.5 0 0.15"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="floor" rgba="0.5 0.55 0.6 1"/>
    <material name="body" rgba="0.75 0.75 0.8 1"/>
  </asset>

  <worldbody>
    <light pos="0 0 4" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="floor" contype="0" conaffinity="1"
          condim="3" friction="1.0 0.005 0.0001"/>

    <body name="trunk" pos="0 0 0.325" childclass="go2">
      <freejoint name="root"/>
      <inertial pos="0.021112 0 -0.005366" mass="6.921" diaginertia="0.0244531 0.0980771 0.107027"/>
      <geom name="trunk" type="box" size="0.1881 0.04675 0.057" contype="2" conaffinity="0" material="body"/>
      <geom name="expanded_rear" class="expanded" pos="-0.19 0 0" size="0.195"/>
      <geom name="expanded_mid" class="expanded" pos="0 0 0" size="0.195"/>
      <geom name="expanded_head" class="expanded" pos="0.19 0 0" size="0.265"/>
      <site name="imu" pos="0 0 0"/>

      <body name="FL_hip" pos="0.1934 0.0465 0">
        <joint name="FL_hip_joint" class="abduction"/>
        <geom type="capsule" fromto="0 -0.02 0 0 0.06 0" size="0.046" mass="0.678"/>
        <body name="FL_thigh" pos="0 0.0955 0">
          <joint name="FL_thigh_joint" class="front_thigh"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.04" size="0.045" mass="0.952"/>
          <geom type="capsule" fromto="0 0 -0.04 0 0 -0.213" size="0.02" mass="0.2"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <joint name="FL_calf_joint" class="knee"/>
            <geom type="capsule" fromto="0 0 -0.04 0 0 -0.2" size="0.012" mass="0.201352"/>
            <geom name="FL_foot" class="foot" pos="0 0 -0.213"/>
          </body>
        </body>
      </body>

      <body name="FR_hip" pos="0.1934 -0.0465 0">
        <joint name="FR_hip_joint" class="abduction"/>
        <geom type="capsule" fromto="0 0.02 0 0 -0.06 0" size="0.046" mass="0.678"/>
        <body name="FR_thigh" pos="0 -0.0955 0">
          <joint name="FR_thigh_joint" class="front_thigh"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.04" size="0.045" mass="0.952"/>
          <geom type="capsule" fromto="0 0 -0.04 0 0 -0.213" size="0.02" mass="0.2"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <joint name="FR_calf_joint" class="knee"/>
            <geom type="capsule" fromto="0 0 -0.04 0 0 -0.2" size="0.012" mass="0.201352"/>
            <geom name="FR_foot" class="foot" pos="0 0 -0.213"/>
          </body>
        </body>
      </body>

      <body name="RL_hip" pos="-0.1934 0.0465 0">
        <joint name="RL_hip_joint" class="abduction"/>
        <geom type="capsule" fromto="0 -0.02 0 0 0.06 0" size="0.046" mass="0.678"/>
        <body name="RL_thigh" pos="0 0.0955 0">
          <joint name="RL_thigh_joint" class="rear_thigh"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.04" size="0.045" mass="0.952"/>
          <geom type="capsule" fromto="0 0 -0.04 0 0 -0.213" size="0.02" mass="0.2"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <joint name="RL_calf_joint" class="knee"/>
            <geom type="capsule" fromto="0 0 -0.04 0 0 -0.2" size="0.012" mass="0.201352"/>
            <geom name="RL_foot" class="foot" pos="0 0 -0.213"/>
          </body>
        </body>
      </body>

      <body name="RR_hip" pos="-0.1934 -0.0465 0">
        <joint name="RR_hip_joint" class="abduction"/>
        <geom type="capsule" fromto="0 0.02 0 0 -0.06 0" size="0.046" mass="0.678"/>
        <body name="RR_thigh" pos="0 -0.0955 0">
          <joint name="RR_thigh_joint" class="rear_thigh"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.04" size="0.045" mass="0.952"/>
          <geom type="capsule" fromto="0 0 -0.04 0 0 -0.213" size="0.02" mass="0.2"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <joint name="RR_calf_joint" class="knee"/>
            <geom type="capsule" fromto="0 0 -0.04 0 0 -0.2" size="0.012" mass="0.201352"/>
            <geom name="RR_foot" class="foot" pos="0 0 -0.213"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="FL_hip" joint="FL_hip_joint" class="abduction"/>
    <position name="FL_thigh" joint="FL_thigh_joint" class="front_thigh"/>
    <position name="FL_calf" joint="FL_calf_joint" class="knee"/>
    <position name="FR_hip" joint="FR_hip_joint" class="abduction"/>
    <position name="FR_thigh" joint="FR_thigh_joint" class="front_thigh"/>
    <position name="FR_calf" joint="FR_calf_joint" class="knee"/>
    <position name="RL_hip" joint="RL_hip_joint" class="abduction"/>
    <position name="RL_thigh" joint="RL_thigh_joint" class="rear_thigh"/>
    <position name="RL_calf" joint="RL_calf_joint" class="knee"/>
    <position name="RR_hip" joint="RR_hip_joint" class="abduction"/>
    <position name="RR_thigh" joint="RR_thigh_joint" class="rear_thigh"/>
    <position name="RR_calf" joint="RR_calf_joint" class="knee"/>
  </actuator>

  <keyframe>
    <key name="home"
         qpos="0 0 0.325 1 0 0 0  0.1 0.8 -1.5  -0.1 0.8 -1.5  0.1 1.0 -1.5  -0.1 1.0 -1.5"
         ctrl="0.1 0.8 -1.5  -0.1 0.8 -1.5  0.1 1.0 -1.5  -0.1 1.0 -1.5"/>
  </keyframe>
</mujoco>
