"""The legged dynamics tier: SEA-Nav on the Go2 quadruped in MJX, walked by a frozen
locomotion policy that takes the navigation command.

``LeggedNavEnv(cfg, loco_params, loco_cfg)`` has the interface of ``base.BaseNavEnv`` (reset,
reset_to, physics_step, step with auto-reset, refresh_spares, action_size 3) and the same
Observation, action and Transition shapes, so the trainer, the evaluator and the benchmark
run it unchanged. Per 50 Hz control step:

1. The navigation action (cx, cy, cyaw) saturates at the walker's trained command ranges
   (``LocoCommandConfig``: cx [-0.5, 1.75] m/s, cy +-0.8 m/s, cyaw +-1.2 rad/s; Eq. 3's
   hard clip first under the l_reg ablation), gets Table 5's command noise, and is clipped
   to those ranges again, so the walker never sees a command it was not trained on.
2. The walker (its policy mean) reads its own proprio history (kept in the state, its
   newest frame's command slot set to this command) and outputs 12 joint-position offsets.
3. MJX integrates the Go2 for the walker's ``physics_substeps`` (5 x 4 ms: physics at
   250 Hz), with this episode's friction and trunk mass written into the model.
4. Obstacles: as on the base tier, the trunk's physical footprint (three circles, at the
   trunk's x, y, yaw) is pushed out of the analytic obstacle SDF and the trunk's horizontal
   velocity into obstacles is cancelled. The push moves the free joint, so the legs move
   with the trunk. Obstacle contact does not end the episode; it is penalised (r_collision)
   and counted by the evaluator, as on the base tier.
5. Rays from the trunk's (x, y, yaw), the navigation proprio frame from the legged body:
   gravity, linear and angular velocity in the trunk frame (the IMU's), previous command.
6. Rewards from the same table (``rewards/table.py``), with the Table 4c terms live: trunk
   v_z, roll/pitch rates, the joint rate |q_t - q_{t-1}|^2 over the 12 joints, command
   tracking |c - v|^2. Plus ``r_fall``: -``legged.fall_penalty`` once on a fall.
7. A fall (the locomotion env's definition: trunk tilt over acos(min_up_z) = 60 degrees, or
   trunk origin below min_height = 0.15 m) terminates the episode (not bootstrapped) with
   ``metrics['fell']`` = 1; the evaluator counts it as a failed trial (FR).

The walker's settings (dt, substeps, action scale, observation layout and scales, fall
thresholds, reset pose) come from its LocoTrainConfig; its Table 5 randomization switches
are replaced by the navigation config's, so one set of switches governs both.
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from mujoco import mjx

from seanav_jax.config import EnvConfig
from seanav_jax.envs import randomization, sensors
from seanav_jax.envs.base import BaseNavEnv
from seanav_jax.envs.locomotion import PROPRIO_SIZE, LocoDynamics, LocomotionEnv, sample_loco_dynamics, yaw_quaternion
from seanav_jax.envs.locomotion_config import N_JOINTS, LocoEnvConfig, LocoTrainConfig
from seanav_jax.envs.types import Observation, Scene, Transition, Trial
from seanav_jax.ppo.networks import policy_mean
from seanav_jax.rewards.table import RewardInputs, weighted_terms

SHIPPED_WALKER = Path(__file__).resolve().parent.parent / "policies" / "go2_locomotion.npz"
COMMAND_SLOT = slice(PROPRIO_SIZE - 3, PROPRIO_SIZE)  # the command's place in a walker proprio frame


class WalkerError(ValueError):
    """No usable locomotion policy for the legged tier; the message says how to get one."""


class LeggedState(NamedTuple):
    """Per-environment state of the legged tier (no batch axis; vmap adds one).

    data: mjx.Data of the Go2, qpos (19,) = trunk x, y, z (m, world), trunk quaternion
    (w, x, y, z), 12 joint angles (rad); qvel (18,) = trunk linear velocity (world), angular
    velocity (trunk frame), 12 joint speeds. The other navigation fields mean what they mean
    in ``base.EnvState``. dynamics: LocoDynamics (friction factor, trunk mass change kg).
    walker_proprio: (H_w, 48) the walker's proprio history, newest last; its newest frame's
    command slot is filled in at the next step. walker_action: (12,) its last action.
    """

    data: mjx.Data
    scene: Scene
    goal: jax.Array
    obs: Observation
    prev_action: jax.Array
    pos_hist: jax.Array
    yaw_rate_hist: jax.Array
    step: jax.Array
    dwell: jax.Array
    dynamics: LocoDynamics
    collided: jax.Array
    reached: jax.Array
    walker_proprio: jax.Array
    walker_action: jax.Array
    spare_scene: Scene
    spare_trial: Trial
    spare_fresh: jax.Array
    level: jax.Array
    key: jax.Array


def trunk_yaw(quat: jax.Array) -> jax.Array:
    """Heading (rad) of the trunk x axis in the floor plane, from its quaternion (w, x, y, z)."""
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    return jnp.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def has_fallen(up_z: jax.Array, height: jax.Array, loco: LocoEnvConfig) -> jax.Array:
    """The locomotion env's fall: the trunk's z axis tilted below ``min_up_z`` (its z component
    in the world), or the trunk origin below ``min_height`` m."""
    return (up_z < loco.min_up_z) | (height < loco.min_height)


# ----------------------------------------------------------------------------- walker files


def random_walker(key: jax.Array, loco_cfg: LocoTrainConfig = LocoTrainConfig()) -> dict:
    """Freshly initialised walker params (one seed; tests and benchmarks without a trained walker)."""
    from seanav_jax.experiments.train_locomotion import locomotion_observation
    from seanav_jax.ppo.networks import init_policy

    return init_policy(key, locomotion_observation(loco_cfg), loco_cfg.ppo.network, N_JOINTS)


def walker_path(cfg: EnvConfig) -> Path:
    """The walker file of ``cfg.legged.loco_policy`` ("" = the shipped one)."""
    return Path(cfg.legged.loco_policy) if cfg.legged.loco_policy else SHIPPED_WALKER


def load_walker(cfg: EnvConfig) -> tuple[dict, LocoTrainConfig, dict]:
    """(one seed's params, LocoTrainConfig, {"path", "sha256", "seed"}) of the walker that
    ``cfg`` names; WalkerError (one line) if it is missing, unreadable, or lacks the seed."""
    from seanav_jax.experiments.train_locomotion import load_locomotion_policy
    from seanav_jax.io.policy import PolicyFileError

    path = walker_path(cfg)
    if not path.exists():
        hint = ("no locomotion policy is shipped yet (seanav_jax/policies/go2_locomotion.npz); train one with "
                "`python -m seanav_jax.experiments.train_locomotion --ship` or pass --loco-policy PATH"
                if not cfg.legged.loco_policy else f"locomotion policy {path} does not exist")
        raise WalkerError(f"--tier legged: {hint}")
    try:
        params, loco_cfg, _ = load_locomotion_policy(path)
    except PolicyFileError as e:
        raise WalkerError(f"--tier legged: {e}") from None
    n = jax.tree.leaves(params)[0].shape[0]
    seed = cfg.legged.loco_seed
    if not 0 <= seed < n:
        raise WalkerError(f"--tier legged: env.legged.loco_seed={seed}, but {path} holds {n} seeds (valid: 0 to {n - 1})")
    info = {"path": str(path), "sha256": hashlib.sha256(path.read_bytes()).hexdigest(), "seed": seed}
    return jax.tree.map(lambda x: jnp.asarray(np.asarray(x)[seed]), params), loco_cfg, info  # host indexing: no compiles


# ----------------------------------------------------------------------------- env


class LeggedNavEnv(BaseNavEnv):
    """SEA-Nav on the legged Go2 (see the module docstring). Inherits from BaseNavEnv what
    does not depend on the body: ``reset`` (a training room), ``step`` (auto-reset into the
    spare room, blow-up handling), ``refresh_spares``, rays, obstacle SDF and push-out."""

    def __init__(self, cfg: EnvConfig = EnvConfig(), loco_params: dict | None = None,
                 loco_cfg: LocoTrainConfig = LocoTrainConfig()):
        # The base tier's body-independent pieces (collision circles, timers, Eq. 3 bounds);
        # its planar MJX model is replaced by the Go2's below.
        super().__init__(cfg)
        if cfg.reward.guide_path:
            raise ValueError("reward.guide_path=true is a base-tier option; the legged tier guides along the straight line")
        if cfg.sensor.progress_memory:
            raise ValueError("sensor.progress_memory=true is a base-tier option; the legged tier observes no progress memory")
        if cfg.sensor.visit_memory:
            raise ValueError("sensor.visit_memory=true is a base-tier option; the legged tier observes no visit memory")
        if cfg.scene.arena_bank:
            raise ValueError("scene.arena_bank > 0 is a base-tier option; the legged tier trains in its rooms")
        if cfg.sensor.critic_path:
            raise ValueError("sensor.critic_path=true is a base-tier option; the legged tier's rooms carry no distance field")
        if loco_params is None:
            raise ValueError("LeggedNavEnv needs the walker's params (load_walker, or random_walker in tests)")
        if abs(loco_cfg.env.dt - cfg.dt) > 1e-9:
            raise ValueError(f"the walker runs at dt={loco_cfg.env.dt} s, the navigation env at dt={cfg.dt} s; they must agree")
        self.loco_cfg = loco_cfg
        self.walker = LocomotionEnv(dataclasses.replace(loco_cfg.env, randomization=cfg.randomization))
        self.loco_params = loco_params
        self.mj_model, self.model = self.walker.mj_model, self.walker.model
        self._data0 = mjx.make_data(self.model)
        self.mass_matrix = None  # the base tier's servo only
        w = loco_cfg.env
        c = w.commands
        self._cmd_low = jnp.array([c.lin_x[0], c.lin_y[0], c.yaw[0]])
        self._cmd_high = jnp.array([c.lin_x[1], c.lin_y[1], c.yaw[1]])
        self._cmd_scale = jnp.array([w.lin_vel_scale, w.lin_vel_scale, w.ang_vel_scale])
        self.physics_hz = 1.0 / (w.dt / w.physics_substeps)

    def with_walker(self, loco_params: dict) -> "LeggedNavEnv":
        """The same env (model and config shared) walked by other params of the same network;
        the params may be traced, so one compiled program serves several walkers."""
        env = copy.copy(self)
        env.loco_params = loco_params
        return env

    # ------------------------------------------------------------------ readings
    def _planar(self, qpos, qvel):
        """(pose (3,) = x, y, yaw; world velocity (3,) = vx, vy, yaw rate) of the trunk."""
        return (jnp.stack([qpos[0], qpos[1], trunk_yaw(qpos[3:7])]),
                jnp.stack([qvel[0], qvel[1], qvel[5]]))

    def _nav_proprio(self, key, prev_action, gravity, lin_vel, ang_vel) -> jax.Array:
        """Noisy 12-d navigation proprio frame from the legged body; zeros when ablated."""
        if not self.cfg.sensor.use_proprio:
            return jnp.zeros(12)
        clean = sensors.proprio_frame(gravity, prev_action, lin_vel, ang_vel)
        return clean + randomization.proprio_noise(key, self.cfg.randomization)

    # ------------------------------------------------------------------ reset
    def reset_to(self, key: jax.Array, scene: Scene, trial: Trial) -> LeggedState:
        """A new episode in ``scene``: the Go2 in the walker's reset pose (home joints plus
        its joint noise, raised by its init_lift) at trial.start = (x, y, yaw), at rest."""
        cfg, w = self.cfg, self.walker
        k_dyn, k_joint, k_prop, k_walk, k_ray, k_next = jax.random.split(key, 6)
        start = jnp.asarray(trial.start, jnp.float32)
        joints = w.default_pose + w.cfg.init_joint_noise * jax.random.uniform(k_joint, (N_JOINTS,), minval=-1.0, maxval=1.0)
        qpos = jnp.concatenate([start[:2], w.home_qpos[2:3] + w.cfg.init_lift, yaw_quaternion(start[2]), joints])
        qvel = jnp.zeros(self.model.nv)
        data = self._data0.replace(qpos=qpos, qvel=qvel, ctrl=w.default_pose)
        prev_action = jnp.zeros(3)
        gravity, lin_vel, ang_vel = w.body_readings(qpos, qvel)
        walker_frame = w.proprio_frame(k_walk, qpos, qvel, jnp.zeros(N_JOINTS), jnp.zeros(3))
        goal = jnp.asarray(trial.goal, jnp.float32)
        obs = self._first_obs(k_ray, scene, start, goal, self._nav_proprio(k_prop, prev_action, gravity, lin_vel, ang_vel))
        s = cfg.reward.stuck_samples
        return LeggedState(
            data=data, scene=scene, goal=goal, obs=obs, prev_action=prev_action,
            pos_hist=jnp.tile(start[:2], (s, 1)), yaw_rate_hist=jnp.zeros(s),
            step=jnp.int32(0), dwell=jnp.int32(0), dynamics=sample_loco_dynamics(k_dyn, w.cfg),
            collided=jnp.bool_(False), reached=jnp.bool_(False),
            walker_proprio=jnp.tile(walker_frame, (w.cfg.proprio_history, 1)), walker_action=jnp.zeros(N_JOINTS),
            spare_scene=scene, spare_trial=Trial(start, goal), spare_fresh=jnp.bool_(False),
            level=jnp.int32(0), key=k_next,
        )

    # ------------------------------------------------------------------ step
    def walker_command(self, action: jax.Array, noise: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(saturated command (3,), the command the walker executes (3,)) for a navigation
        action: Eq. 3's hard clip under the l_reg ablation, then the walker's ranges; Table 5's
        noise on top, clipped to the walker's ranges again."""
        command = jnp.asarray(action, jnp.float32)
        if self.cfg.clip_to_safe_range:
            command = jnp.clip(command, self._safe_low, self._safe_high)
        command = jnp.clip(command, self._cmd_low, self._cmd_high)
        return command, jnp.clip(command + noise, self._cmd_low, self._cmd_high)

    def physics_step(self, state: LeggedState, action: jax.Array) -> tuple[LeggedState, Transition]:
        """One 50 Hz control step (the walker's physics substeps) without auto-reset."""
        cfg, w = self.cfg, self.walker
        k_cmd, k_prop, k_ray, k_walk, k_next = jax.random.split(state.key, 5)
        command, executed = self.walker_command(action, randomization.command_noise(k_cmd, cfg.randomization))

        walker_hist = state.walker_proprio.at[-1, COMMAND_SLOT].set(executed * self._cmd_scale)
        joint_action = policy_mean(self.loco_params, w.observation(walker_hist, executed))
        model = w.randomized_model(state.dynamics)
        data = state.data.replace(ctrl=w.default_pose + w.cfg.action_scale * joint_action)
        data = lax.fori_loop(0, w.cfg.physics_substeps, lambda _, d: mjx.step(model, d), data)

        scene = self._move_obstacles(state.scene, cfg.dt)
        pose, vel = self._planar(data.qpos, data.qvel)
        pose_fixed, vel_fixed = self._block(pose, vel, scene.obstacles)
        qpos = data.qpos.at[:2].set(pose_fixed[:2])
        qvel = data.qvel.at[:2].set(vel_fixed[:2])
        data = data.replace(qpos=qpos, qvel=qvel)

        pos, yaw = qpos[:2], pose_fixed[2]
        gravity, lin_vel, ang_vel = w.body_readings(qpos, qvel)
        yaw_rate = ang_vel[2]
        dist, dirs, depth, collision_expanded, collision = self._footprint(pose_fixed, scene.obstacles)
        fell = has_fallen(-gravity[2], qpos[2], w.cfg)
        pr = self._progress(state, pos, yaw_rate)

        forward = jnp.stack([jnp.cos(yaw), jnp.sin(yaw)])
        inputs = RewardInputs(
            vx=lin_vel[0], vz=lin_vel[2], forward_xy=forward,
            clear_dir_xy=self._clear_dir(dist, dirs, forward), goal_dir_xy=pr.to_goal, goal_dist=pr.goal_dist,
            collision=collision, stuck=pr.stuck, mean_yaw_rate=jnp.mean(pr.yaw_rate_hist),
            speed=jnp.linalg.norm(lin_vel[:2]), ang_vel_xy=ang_vel[:2],
            joint_pos=qpos[7:], joint_pos_prev=state.data.qpos[7:],
            command=command, velocity=jnp.stack([lin_vel[0], lin_vel[1], yaw_rate]),
            time_left=(self.episode_steps - pr.step).astype(jnp.float32) * cfg.dt,
        )
        terms = weighted_terms(inputs, cfg.reward, cfg.d_sigma, cfg.dt)
        terms["r_fall"] = -cfg.legged.fall_penalty * fell.astype(jnp.float32)
        reward = sum(terms.values())
        blowup = ~(jnp.all(jnp.isfinite(qpos)) & jnp.all(jnp.isfinite(qvel)) & jnp.isfinite(reward)) | (
            depth > cfg.blowup_depth)
        terminated, truncated = self._episode_end(pr, collision, fell)
        obs = self._next_obs(state, pr, k_ray, dist, self._nav_proprio(k_prop, command, gravity, lin_vel, ang_vel), yaw)
        walker_frame = w.proprio_frame(k_walk, qpos, qvel, joint_action, executed)
        collided = state.collided | collision_expanded
        reached = state.reached | pr.inside
        new_state = LeggedState(
            data=data, scene=scene, goal=state.goal, obs=obs, prev_action=command,
            pos_hist=pr.pos_hist, yaw_rate_hist=pr.yaw_rate_hist, step=pr.step, dwell=pr.dwell,
            dynamics=state.dynamics, collided=collided, reached=reached,
            walker_proprio=sensors.push_history(walker_hist, walker_frame), walker_action=joint_action,
            spare_scene=state.spare_scene, spare_trial=state.spare_trial, spare_fresh=state.spare_fresh,
            level=state.level, key=k_next,
        )
        metrics = {
            **self._task_metrics(pr, collision, collision_expanded, inputs.speed, collided, reached, blowup),
            "fell": fell.astype(jnp.float32),
            "trunk_height": qpos[2],
            "episode_fell": fell.astype(jnp.float32),
        }
        transition = Transition(
            obs=state.obs, action=jnp.asarray(action, jnp.float32), reward=reward, next_obs=obs,
            terminated=terminated, truncated=truncated, terms=terms, metrics=metrics,
        )
        return new_state, transition


# ----------------------------------------------------------------------------- tier dispatch


def make_env(cfg: EnvConfig, walker: tuple[dict, LocoTrainConfig] | None = None):
    """The env of ``cfg.tier``: BaseNavEnv, or LeggedNavEnv walked by ``walker`` = (one seed's
    params, LocoTrainConfig), by default the file ``cfg.legged.loco_policy`` names (WalkerError
    if there is none)."""
    if cfg.tier == "base":
        return BaseNavEnv(cfg)
    params, loco_cfg = walker if walker is not None else load_walker(cfg)[:2]
    return LeggedNavEnv(cfg, params, loco_cfg)


def with_tier(cfg, tier: str | None, loco_policy: str | None):
    """A TrainConfig (or anything with ``env``) with ``env.tier`` and ``env.legged.loco_policy``
    set where given (None keeps the config's); ValueError (one line) for a walker on the base tier."""
    from seanav_jax.config import replace

    if tier is not None:
        cfg = replace(cfg, **{"env.tier": tier})
    if loco_policy is not None:
        if cfg.env.tier != "legged":
            raise ValueError(f"--loco-policy {loco_policy}: only the legged tier has a walker (add --tier legged)")
        cfg = replace(cfg, **{"env.legged.loco_policy": loco_policy})
    return cfg


def walker_provenance(cfg: EnvConfig) -> dict | None:
    """{"path", "sha256", "seed"} of the walker a legged config uses (None on the base tier)."""
    if cfg.tier != "legged":
        return None
    return load_walker(cfg)[2]

