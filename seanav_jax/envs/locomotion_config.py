"""Constants of the legged tier's locomotion task (Go2 velocity tracking) in frozen dataclasses.

The command ranges are the issue's: Eq. 3's safe range (cx in [-0.5, 1.5] m/s, cy +-0.8 m/s,
cyaw +-1.2 rad/s) with cx widened to 1.75 m/s, so the navigation policy's commands stay
inside what the walker was trained on. Friction and mass randomization are Table 5's
(``config.RandomizationConfig``). Everything else is OPEN and follows MuJoCo Playground's
Go1 joystick task and legged_gym / unitree_rl_gym, which train such walkers on flat ground;
the reason is given where it is not just "their value".

Compose with ``seanav_jax.config.replace``: replace(cfg, **{"env.reward.orientation": -2.0}).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from seanav_jax.config import ActionLossConfig, NetworkConfig, PPOConfig, RandomizationConfig

N_JOINTS = 12


@dataclass(frozen=True)
class LocoCommandConfig:
    """Velocity commands (robot frame), drawn per env and redrawn during the episode."""

    lin_x: tuple[float, float] = (-0.5, 1.75)  # m/s
    lin_y: tuple[float, float] = (-0.8, 0.8)  # m/s
    yaw: tuple[float, float] = (-1.2, 1.2)  # rad/s
    resample_s: tuple[float, float] = (4.0, 10.0)  # s, U(lo, hi) between redraws
    # OPEN: a share of all-zero commands, so the walker also learns to stand still (the
    # navigation policy stops at goals).
    zero_prob: float = 0.1


@dataclass(frozen=True)
class LocoRewardConfig:
    """Weights per second (reward = sum(weight * term) * dt, legged_gym's convention). A zero
    weight turns a term off. Terms are defined in ``envs/locomotion.py``."""

    tracking_lin_vel: float = 1.0  # exp(-|c_xy - v_xy|^2 / tracking_sigma)
    tracking_ang_vel: float = 0.5  # exp(-(c_yaw - w_z)^2 / tracking_sigma)
    tracking_sigma: float = 0.25  # (m/s)^2, (rad/s)^2
    lin_vel_z: float = -2.0  # v_z^2
    ang_vel_xy: float = -0.05  # |w_xy|^2
    # |g_xy|^2, gravity in the trunk frame (tilt). OPEN: lowered from -5 together with the
    # initial std (LOCO_PPO) after a CPU run in which the penalties outweighed tracking.
    orientation: float = -1.0
    torques: float = -2e-4  # |tau|^2, N^2 m^2
    action_rate: float = -0.01  # |a_t - a_{t-1}|^2
    joint_limits: float = -1.0  # rad beyond soft_joint_limit of each range
    soft_joint_limit: float = 0.9  # fraction of each joint range (about its centre) that is free
    # legged_gym's air-time term: sum over touchdowns of (air time - target), while moving.
    feet_air_time: float = 0.5
    air_time_target: float = 0.2  # s; OPEN: 0.5 s in legged_gym favours long strides, 0.2 s a trot at 50 Hz
    # OPEN: hip abduction kept near its default (the stance splays the hips otherwise).
    hip_pose: float = -0.5  # sum over hips of (q - q0)^2
    stand_still: float = -0.5  # sum |q - q0| when |command| < 0.1
    termination: float = -50.0  # on a fall; with dt 0.02 one fall costs 1
    # legged_gym's only_positive_rewards: the summed terms (termination excluded) are clipped
    # at 0, so early policies do not learn that falling fast is cheaper than living.
    only_positive: bool = True


@dataclass(frozen=True)
class LocoEnvConfig:
    """The locomotion task: Go2 on flat ground, 50 Hz joint-position targets."""

    dt: float = 0.02  # s, 50 Hz control
    physics_substeps: int = 5  # MJX steps per control step (5 x 4 ms; the MJCF timestep is overridden to dt / substeps)
    episode_s: float = 20.0  # s, time limit (truncation); the tracking report uses the same length
    action_scale: float = 0.25  # rad per unit action, around the default pose (legged_gym / unitree_rl_gym)
    proprio_history: int = 3  # frames of the 48-d proprio (newest last)
    # Observation scales (legged_gym's obs_scales): lin vel x2, ang vel x0.25, joint vel x0.05.
    lin_vel_scale: float = 2.0
    ang_vel_scale: float = 0.25
    joint_vel_scale: float = 0.05
    # Noise on the joint readings (legged_gym's noise figures), uniform +-; Table 5's gravity,
    # linear and angular velocity noise come from ``randomization``.
    joint_pos_noise: float = 0.01  # rad
    joint_vel_noise: float = 1.5  # rad/s
    # Reset: home pose plus U(+-init_joint_noise) per joint, random heading, trunk velocity
    # U(+-init_vel_noise), raised by init_lift so that no foot starts inside the floor.
    init_joint_noise: float = 0.05  # rad
    init_vel_noise: float = 0.2  # m/s and rad/s
    init_lift: float = 0.02  # m
    # Fall: trunk tilt beyond acos(min_up_z) (60 degrees) or trunk origin below min_height.
    min_up_z: float = 0.5
    min_height: float = 0.15  # m (standing: about 0.28 m)
    foot_contact_height: float = 0.027  # m, foot centre height below which a foot counts as touching (radius 0.022)
    commands: LocoCommandConfig = field(default_factory=LocoCommandConfig)
    reward: LocoRewardConfig = field(default_factory=LocoRewardConfig)
    # Table 5: friction factor U(0.2, 1.25) of floor and feet, trunk mass +- 1.5 kg, per
    # episode; gravity / lin vel / ang vel noise per step. cmd_noise and ray_noise do not apply
    # here (they act on the navigation command and the rays).
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)


def _no_velocity_regularization() -> ActionLossConfig:
    """Eq. 3 bounds velocity commands; joint targets have none: bounds wide open, no pairs,
    weight 0. Eq. 4 is off too (OPEN: rsl_rl-style walkers train without it; it would cost
    a third network pass per minibatch)."""
    wide = (1e6,) * N_JOINTS
    return ActionLossConfig(a_min=tuple(-w for w in wide), a_max=wide, tau=wide, pairs=(),
                            reg_coef=0.0, smth_coef=0.0)


# rsl_rl / legged_gym's batch for flat-ground walkers: 4096 envs x 24 steps, 4 minibatches,
# 5 epochs. OPEN, measured on the CPU (128 envs): rsl_rl's KL-adaptive lr from 1e-3 drove the
# lr to its 1e-5 floor within 25 updates while the KL stayed above 0.01 (the first steps at
# 1e-3 left a policy that moves a lot per step), so we use the project's linear schedule from
# 3e-4 (MuJoCo Playground's lr; 3 updates at 3e-4 gave KL 0.007-0.009). Initial std
# exp(-0.5) = 0.6 (x 0.25 rad = 0.15 rad) and entropy 0.005: with std 1 the action-rate and
# torque penalties of random actions outweighed the tracking reward, and only_positive then
# clipped most steps to zero.
LOCO_PPO = PPOConfig(
    num_envs=4096, unroll=24, num_minibatches=4, epochs=5, gamma=0.99, gae_lambda=0.95,
    entropy_coef=0.005, lr=3e-4, lr_schedule="linear", lr_final_frac=0.1,
    action_loss=_no_velocity_regularization(),
    network=NetworkConfig(hidden=(512, 256, 128), encoder_hidden=(64,), latent=16, init_log_std=-0.5),
)


@dataclass(frozen=True)
class LocoTrainConfig:
    """A locomotion training run (the fields ``ppo.train.make_train`` and ``ppo.loop`` read)."""

    total_steps: int = 100_000_000  # env steps per seed
    seeds: int = 1
    chunk_updates: int = 25
    env: LocoEnvConfig = field(default_factory=LocoEnvConfig)
    ppo: PPOConfig = field(default_factory=lambda: LOCO_PPO)


LOCO_PRESETS = {
    # One H100: 4096 envs; 100M steps is ~1000 updates (MuJoCo Playground's Go1 joystick
    # trains 200M steps in 7 min on an RTX 4090). Use --minutes to fit a time box.
    "loco_paper": LocoTrainConfig(),
    # About a minute on a CPU (mostly compilation), for tests and smoke runs; it does not learn.
    "loco_tiny": LocoTrainConfig(
        total_steps=4 * 8 * 8, seeds=1, chunk_updates=2,
        env=LocoEnvConfig(episode_s=0.5),
        ppo=PPOConfig(num_envs=8, unroll=8, num_minibatches=2, epochs=1, entropy_coef=0.005, lr=3e-4,
                      action_loss=_no_velocity_regularization(),
                      network=NetworkConfig(hidden=(32, 32), encoder_hidden=(16,), latent=8, init_log_std=-0.5)),
    ),
}
