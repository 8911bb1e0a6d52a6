"""The legged tier's locomotion task: a Go2 in MJX tracks (cx, cy, cyaw) velocity commands on
flat ground with 50 Hz joint-position targets. Its policy is trained with this project's PPO
(``python -m seanav_jax.experiments.train_locomotion``) and becomes the walker under the
navigation policy.

``LocomotionEnv(cfg)`` holds static things only (config, compiled model, indices); every
method is a pure function of its arguments, with the interface ``ppo.train.make_train`` needs:

- ``reset(key) -> LocoState``
- ``physics_step(state, action) -> (LocoState, Transition)``: one control step, no reset
- ``step(state, action) -> (LocoState, Transition)``: plus auto-reset where the episode ended
  (fall, time limit, or non-finite physics); ``Transition.next_obs`` is taken before the reset.

Action (12,): joint-position offsets; target = default pose + action_scale * action (rad),
clamped to the joint ranges by the actuators' ctrlrange, held for ``physics_substeps`` MJX steps.

Observation (``envs.types.Observation``, shapes for the network of ``ppo.networks``):
  rays (1, 1): zeros, no exteroception on flat ground (a placeholder of the smallest shape);
  proprio (H, 48), newest last, one frame = gravity in the trunk frame (3), trunk linear
    velocity (3, x lin_vel_scale, m/s) and angular velocity (3, x ang_vel_scale, rad/s) in
    the trunk frame, joint angles minus the default pose (12, rad), joint speeds (12,
    x joint_vel_scale), previous action (12), command (3, scaled like the velocities);
    noisy per Table 5 and ``LocoEnvConfig``;
  goal (2,): the command's (cx, cy) in m/s, unscaled.

Randomization per episode (Table 5): the sliding friction of floor and feet (one factor;
MuJoCo takes the larger of two geoms') and the trunk mass. They are carried in the state and
written into the model inside ``physics_step`` (``model.replace``), so under ``jax.vmap``
every env steps its own model without copies of the rest. Derived model quantities
(``body_subtreemass``, ``*_invweight0``) keep their nominal values, as in MuJoCo Playground's
randomization: they only scale the solver's regularisation.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from mujoco import mjx

from seanav_jax.envs import go2
from seanav_jax.envs.base import cut_blowup
from seanav_jax.envs.locomotion_config import N_JOINTS, LocoCommandConfig, LocoEnvConfig
from seanav_jax.envs.types import Observation, Transition

PROPRIO_SIZE = 48
MOVING = 0.1  # m/s or rad/s: |command| above this counts as a command to move


class LocoDynamics(NamedTuple):
    """Per-episode physics: friction () of floor and feet, trunk mass change () kg."""

    friction: jax.Array
    mass_delta: jax.Array


class LocoState(NamedTuple):
    """One env (no batch axis).

    data: mjx.Data. obs: Observation. command: (3,) (cx m/s, cy m/s, cyaw rad/s), robot frame.
    command_left: () int32 control steps until the command is redrawn. prev_action: (12,).
    air_time: (4,) s since each foot left the ground. last_contact: (4,) bool.
    step: () int32 control steps since reset. dynamics: LocoDynamics. key: PRNG key.
    """

    data: mjx.Data
    obs: Observation
    command: jax.Array
    command_left: jax.Array
    prev_action: jax.Array
    air_time: jax.Array
    last_contact: jax.Array
    step: jax.Array
    dynamics: LocoDynamics
    key: jax.Array


# ----------------------------------------------------------------------------- pure helpers


def rotate_inverse(quat: jax.Array, vec: jax.Array) -> jax.Array:
    """vec (3,) in the world frame -> the frame of unit quaternion quat (4,) = (w, x, y, z)."""
    w, u = quat[0], -quat[1:]  # the conjugate rotates world -> body
    t = 2.0 * jnp.cross(u, vec)
    return vec + w * t + jnp.cross(u, t)


def yaw_quaternion(yaw: jax.Array) -> jax.Array:
    """(4,) = (w, x, y, z) of a rotation by yaw (rad) about the world z axis."""
    return jnp.stack([jnp.cos(yaw / 2), 0.0 * yaw, 0.0 * yaw, jnp.sin(yaw / 2)])


def sample_command(key: jax.Array, cfg: LocoCommandConfig) -> jax.Array:
    """(3,) uniform in the ranges of ``cfg``, all zero with probability ``zero_prob``."""
    k_u, k_zero = jax.random.split(key)
    lo = jnp.array([cfg.lin_x[0], cfg.lin_y[0], cfg.yaw[0]])
    hi = jnp.array([cfg.lin_x[1], cfg.lin_y[1], cfg.yaw[1]])
    cmd = jax.random.uniform(k_u, (3,), minval=lo, maxval=hi)
    return jnp.where(jax.random.uniform(k_zero) < cfg.zero_prob, jnp.zeros(3), cmd)


def sample_command_steps(key: jax.Array, cfg: LocoCommandConfig, dt: float) -> jax.Array:
    """() int32 control steps until the next redraw, U(resample_s) seconds."""
    s = jax.random.uniform(key, minval=cfg.resample_s[0], maxval=cfg.resample_s[1])
    return jnp.maximum(jnp.round(s / dt), 1).astype(jnp.int32)


def sample_loco_dynamics(key: jax.Array, cfg: LocoEnvConfig) -> LocoDynamics:
    """Friction factor ~ U(friction_range), trunk mass change ~ U(+-mass_delta) kg (Table 5);
    (1, 0) when ``randomization.dynamics`` is off."""
    r = cfg.randomization
    if not r.dynamics:
        return LocoDynamics(jnp.float32(1.0), jnp.float32(0.0))
    kf, km = jax.random.split(key)
    return LocoDynamics(
        friction=jax.random.uniform(kf, minval=r.friction_range[0], maxval=r.friction_range[1]),
        mass_delta=jax.random.uniform(km, minval=-r.mass_delta, maxval=r.mass_delta),
    )


def feet_air_time_step(air_time, last_contact, contact, dt: float, target: float):
    """legged_gym's air-time bookkeeping for one step (4 feet).

    A touchdown (first contact after a flight; contact filtered over two steps) earns
    (air time - target) s. Returns (term (), new air_time (4,), contact (4,) to remember).
    """
    filtered = contact | last_contact
    touchdown = (air_time > 0.0) & filtered
    air_time = air_time + dt
    term = jnp.sum((air_time - target) * touchdown)
    return term, air_time * ~filtered, contact


# ----------------------------------------------------------------------------- env


class LocomotionEnv:
    """Go2 velocity tracking on flat ground (see the module docstring)."""

    action_size = N_JOINTS

    def __init__(self, cfg: LocoEnvConfig = LocoEnvConfig()):
        self.cfg = cfg
        mj = go2.go2_mj_model()
        mj.opt.timestep = cfg.dt / cfg.physics_substeps
        self.mj_model = mj
        self.model = go2.go2_mjx_model(mj)
        self.idx = go2.go2_indices(mj)
        home_qpos, default = go2.home_pose(mj)
        self.home_qpos = jnp.asarray(home_qpos)
        self.default_pose = jnp.asarray(default)  # (12,) rad
        lim = go2.joint_limits(mj)
        mid, half = lim.mean(-1), 0.5 * (lim[:, 1] - lim[:, 0]) * cfg.reward.soft_joint_limit
        self.soft_low, self.soft_high = jnp.asarray(mid - half), jnp.asarray(mid + half)
        self._data0 = mjx.make_data(self.model)
        self._foot = jnp.asarray(self.idx.foot_geoms)
        self._friction_geoms = jnp.asarray(self.idx.friction_geoms)
        self._hips = jnp.arange(0, N_JOINTS, 3)
        self.episode_steps = int(round(cfg.episode_s / cfg.dt))

    # ------------------------------------------------------------------ model and readings
    def randomized_model(self, dynamics: LocoDynamics) -> mjx.Model:
        """The MJX model with this episode's friction and trunk mass written in."""
        m = self.model
        friction = m.geom_friction.at[self._friction_geoms, 0].set(dynamics.friction)
        mass = m.body_mass.at[self.idx.trunk_body].add(dynamics.mass_delta)
        return m.replace(geom_friction=friction, body_mass=mass)

    def body_readings(self, qpos: jax.Array, qvel: jax.Array):
        """Noise-free (gravity (3,), lin vel (3,) m/s, ang vel (3,) rad/s), trunk frame."""
        quat = qpos[3:7] / jnp.maximum(jnp.linalg.norm(qpos[3:7]), 1e-9)
        gravity = rotate_inverse(quat, jnp.array([0.0, 0.0, -1.0]))
        lin_vel = rotate_inverse(quat, qvel[0:3])
        return gravity, lin_vel, qvel[3:6]

    def proprio_frame(self, key, qpos, qvel, prev_action, command) -> jax.Array:
        """The 48-d proprio frame (module docstring), with noise where configured."""
        cfg, r = self.cfg, self.cfg.randomization
        gravity, lin_vel, ang_vel = self.body_readings(qpos, qvel)
        joint_pos = qpos[7:] - self.default_pose
        joint_vel = qvel[6:]
        if r.obs_noise:
            ks = jax.random.split(key, 5)
            u = lambda k, n, s: s * jax.random.uniform(k, (n,), minval=-1.0, maxval=1.0)  # noqa: E731
            gravity = gravity + u(ks[0], 3, r.gravity_noise)
            lin_vel = lin_vel + u(ks[1], 3, r.lin_vel_noise)
            ang_vel = ang_vel + u(ks[2], 3, r.ang_vel_noise)
            joint_pos = joint_pos + u(ks[3], N_JOINTS, cfg.joint_pos_noise)
            joint_vel = joint_vel + u(ks[4], N_JOINTS, cfg.joint_vel_noise)
        cmd_scale = jnp.array([cfg.lin_vel_scale, cfg.lin_vel_scale, cfg.ang_vel_scale])
        return jnp.concatenate([
            gravity, lin_vel * cfg.lin_vel_scale, ang_vel * cfg.ang_vel_scale,
            joint_pos, joint_vel * cfg.joint_vel_scale, prev_action, command * cmd_scale,
        ])

    def observation(self, proprio_history: jax.Array, command: jax.Array) -> Observation:
        return Observation(rays=jnp.zeros((1, 1)), proprio=proprio_history, goal=command[:2])

    # ------------------------------------------------------------------ reset
    def reset(self, key: jax.Array) -> LocoState:
        """Home pose with small joint noise, a random heading, a small random trunk velocity,
        a fresh command and fresh dynamics."""
        cfg = self.cfg
        k_yaw, k_joint, k_vel, k_cmd, k_left, k_dyn, k_obs, k_next = jax.random.split(key, 8)
        yaw = jax.random.uniform(k_yaw, minval=-math.pi, maxval=math.pi)
        joints = self.default_pose + cfg.init_joint_noise * jax.random.uniform(k_joint, (N_JOINTS,), minval=-1.0, maxval=1.0)
        qpos = jnp.concatenate([self.home_qpos[:2], self.home_qpos[2:3] + cfg.init_lift, yaw_quaternion(yaw), joints])
        base_vel = cfg.init_vel_noise * jax.random.uniform(k_vel, (6,), minval=-1.0, maxval=1.0)
        qvel = jnp.concatenate([base_vel, jnp.zeros(N_JOINTS)])
        # No mjx.forward here: the next mjx.step computes every derived quantity from
        # qpos/qvel first, and the observation needs only qpos/qvel.
        data = self._data0.replace(qpos=qpos, qvel=qvel, ctrl=self.default_pose)
        command = sample_command(k_cmd, cfg.commands)
        prev_action = jnp.zeros(N_JOINTS)
        frame = self.proprio_frame(k_obs, qpos, qvel, prev_action, command)
        return LocoState(
            data=data, obs=self.observation(jnp.tile(frame, (cfg.proprio_history, 1)), command),
            command=command, command_left=sample_command_steps(k_left, cfg.commands, cfg.dt),
            prev_action=prev_action, air_time=jnp.zeros(4), last_contact=jnp.ones(4, bool),
            step=jnp.int32(0), dynamics=sample_loco_dynamics(k_dyn, cfg), key=k_next,
        )

    # ------------------------------------------------------------------ step
    def physics_step(self, state: LocoState, action: jax.Array) -> tuple[LocoState, Transition]:
        """One 50 Hz control step (``physics_substeps`` MJX steps), no reset."""
        cfg, rc = self.cfg, self.cfg.reward
        k_cmd, k_left, k_obs, k_next = jax.random.split(state.key, 4)
        action = jnp.asarray(action, jnp.float32)
        model = self.randomized_model(state.dynamics)
        data = state.data.replace(ctrl=self.default_pose + cfg.action_scale * action)
        data = lax.fori_loop(0, cfg.physics_substeps, lambda _, d: mjx.step(model, d), data)
        qpos, qvel = data.qpos, data.qvel

        gravity, lin_vel, ang_vel = self.body_readings(qpos, qvel)
        command = state.command
        foot_z = data.geom_xpos[self._foot, 2]  # of the last substep's forward pass
        contact = foot_z < cfg.foot_contact_height
        air_term, air_time, last_contact = feet_air_time_step(
            state.air_time, state.last_contact, contact, cfg.dt, rc.air_time_target)
        moving = jnp.linalg.norm(command) > MOVING
        joint_dev = qpos[7:] - self.default_pose
        up_z = -gravity[2]
        fell = (up_z < cfg.min_up_z) | (qpos[2] < cfg.min_height)

        raw = {
            "tracking_lin_vel": jnp.exp(-jnp.sum(jnp.square(command[:2] - lin_vel[:2])) / rc.tracking_sigma),
            "tracking_ang_vel": jnp.exp(-jnp.square(command[2] - ang_vel[2]) / rc.tracking_sigma),
            "lin_vel_z": jnp.square(lin_vel[2]),
            "ang_vel_xy": jnp.sum(jnp.square(ang_vel[:2])),
            "orientation": jnp.sum(jnp.square(gravity[:2])),
            "torques": jnp.sum(jnp.square(data.actuator_force)),
            "action_rate": jnp.sum(jnp.square(action - state.prev_action)),
            "joint_limits": jnp.sum(jax.nn.relu(self.soft_low - qpos[7:]) + jax.nn.relu(qpos[7:] - self.soft_high)),
            "feet_air_time": air_term * moving,
            "hip_pose": jnp.sum(jnp.square(joint_dev[self._hips])),
            "stand_still": jnp.sum(jnp.abs(joint_dev)) * ~moving,
        }
        terms = {k: getattr(rc, k) * v * cfg.dt for k, v in raw.items()}
        terms["termination"] = rc.termination * fell * cfg.dt
        living = sum(v for k, v in terms.items() if k != "termination")
        reward = (jnp.maximum(living, 0.0) if rc.only_positive else living) + terms["termination"]

        step = state.step + 1
        blowup = ~(jnp.all(jnp.isfinite(qpos)) & jnp.all(jnp.isfinite(qvel)) & jnp.isfinite(reward))
        terminated = fell & ~blowup
        truncated = (step >= self.episode_steps) & ~terminated

        # the command the next observation shows, redrawn when its time is up
        left = state.command_left - 1
        redraw = left <= 0
        next_command = jnp.where(redraw, sample_command(k_cmd, cfg.commands), command)
        left = jnp.where(redraw, sample_command_steps(k_left, cfg.commands, cfg.dt), left)
        frame = self.proprio_frame(k_obs, qpos, qvel, action, next_command)
        proprio = jnp.concatenate([state.obs.proprio[1:], frame[None]], 0)
        obs = self.observation(proprio, next_command)

        err = jnp.abs(jnp.concatenate([lin_vel[:2], ang_vel[2:3]]) - command)
        metrics = {
            "vel_err_x": err[0], "vel_err_y": err[1], "vel_err_yaw": err[2],
            "trunk_height": qpos[2],
            "feet_contact": jnp.mean(contact.astype(jnp.float32)),
            "fell": fell.astype(jnp.float32),
            # an episode that reached its time limit without falling
            "episode_success": (~fell).astype(jnp.float32),
            "episode_seconds": step.astype(jnp.float32) * cfg.dt,
            "n_blowups": blowup.astype(jnp.float32),
        }
        new_state = LocoState(
            data=data, obs=obs, command=next_command, command_left=left, prev_action=action,
            air_time=air_time, last_contact=last_contact, step=step, dynamics=state.dynamics, key=k_next,
        )
        transition = Transition(
            obs=state.obs, action=action, reward=reward, next_obs=obs,
            terminated=terminated, truncated=truncated, terms=terms, metrics=metrics,
        )
        return new_state, transition

    def step(self, state: LocoState, action: jax.Array) -> tuple[LocoState, Transition]:
        """``physics_step``, then a fresh episode wherever this one fell, timed out or blew up."""
        new_state, transition = self.physics_step(state, action)
        transition = cut_blowup(transition, state.obs, transition.metrics["n_blowups"] > 0)
        done = transition.terminated | transition.truncated
        k_reset, k_keep = jax.random.split(new_state.key)
        fresh = self.reset(k_reset)
        new_state = new_state._replace(key=k_keep)
        new_state = jax.tree.map(lambda a, b: jnp.where(done, a, b), fresh, new_state)
        return new_state, transition
