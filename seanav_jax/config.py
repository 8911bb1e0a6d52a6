"""Every constant of seanav_jax in frozen dataclasses, composed with ``dataclasses.replace``.

Values from the SEA-Nav paper cite their place (§, Eq., Table). Values the paper leaves
open are marked OPEN with the reason for the choice. Nothing derived is stored here:
derived quantities (steps per episode, batch sizes) are computed where they are used.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

TERMINATIONS = ("goal_dwell", "immediate", "fixed_timeout")
TIERS = ("base", "legged")  # dynamics tiers (DESIGN.md); EnvConfig.tier
LR_SCHEDULES = ("linear", "adaptive")
CLEAR_TIES = ("heading", "first")  # RewardConfig.clear_tie


@dataclass(frozen=True)
class BodyConfig:
    """The Go2 trunk and its collision shape (paper Fig. 3).

    The footprint is a row of circles along the body axis: exact circle-vs-box and
    circle-vs-circle geometry, and a head circle that can grow on its own.
    """

    length: float = 0.70  # m, Go2 trunk incl. head (public Unitree figures)
    width: float = 0.31  # m
    height: float = 0.40  # m, standing height of the trunk box top
    mass: float = 15.0  # kg, Go2 nominal
    circle_x: tuple[float, ...] = (-0.19, 0.0, 0.19)  # m, circle centres along the body x axis
    circle_r: float = 0.165  # m; covers 0.33 x 0.71 m, the trunk's footprint
    expansion: bool = True  # §3.5: detect collisions with the enlarged shape
    # OPEN: the paper shows the expanded shape (Fig. 3) without numbers. We grow every
    # circle by 3 cm and the head circle by 7 cm more: a band that is widest where the
    # robot moves, and small enough that the expanded shape (front 0.455 m, sides 0.195 m
    # from the centre) fits the 0.5 m clearance that starts are drawn with. The shipped policy
    # freezes with obstacles at the 7 cm extra's reach. A 2M-step CPU fine-tune without it
    # froze far less and collided more; at 4M steps it froze again, at its own smaller reach
    # (README, 'The head's extra 7 cm'). A 2e7-step GPU run without it: hard SR 54 against 35,
    # CR 15 on its own shape and 44 on this one (README, '... trained from scratch on the GPU').
    # It stays until a run meets the paper's SR and CR.
    expand_margin: float = 0.03  # m
    head_extra: float = 0.07  # m
    head_shift: float = 0.0  # m
    # The rear circle's own growth, as head_extra is the head's. The terminated 1e8-step GPU runs
    # touch first with the rear circle on the footprint, outside the ray fan, while turning
    # (results/tuning/gpu_*_contacts.json); a larger rear in training is the lever this offers.
    # In 2M-step CPU fine-tunes at two training seeds, 0.10 halved the footprint's hard CR for
    # about 2 points of hard SR (README, 'The rear circle grown'); not yet trained from scratch.
    tail_extra: float = 0.0  # m


@dataclass(frozen=True)
class ServoConfig:
    """Velocity servo standing in for the locomotion controller's closed-loop response.

    OPEN (the paper uses a learned controller): a first-order lag towards the command with
    acceleration limits. Traction caps the linear acceleration at friction * g, and the
    servo computes force for the nominal mass, so mass and friction perturbations
    (Table 5) change the response as they would on a robot.
    """

    tau_lin: float = 0.10  # s, lag time constant of vx, vy (Go2 MPC/RL controllers settle in ~0.2-0.3 s)
    tau_yaw: float = 0.08  # s
    accel_lin: float = 3.0  # m/s^2, nominal linear acceleration limit
    accel_yaw: float = 6.0  # rad/s^2
    # Physical saturation of the command (what the robot can do at all). The soft Eq. 3
    # bounds are tighter; the l_reg ablation clips to those instead.
    cmd_low: tuple[float, float, float] = (-1.0, -1.0, -2.0)
    cmd_high: tuple[float, float, float] = (2.0, 1.0, 2.0)
    friction: float = 1.0  # nominal ground friction coefficient
    gravity: float = 9.81  # m/s^2


@dataclass(frozen=True)
class SensorConfig:
    """Rays and observation timing (§3.2)."""

    n_rays: int = 31
    fov: tuple[float, float] = (-math.pi / 2, math.pi / 2)  # rad, resolution pi/30
    # A 360 deg fan (n_rays=61, fov=(-pi, pi)) departs from the paper; in 2M-step CPU fine-tunes
    # with termination it added hard SR at every training seed tried (1-9 points; means 3.9 and
    # 6.8 over three seeds with and without the value clip; README, 'The 360° fan, in a CPU
    # fine-tune'); not yet trained from scratch.
    ray_min: float = 0.1  # m
    ray_max: float = 5.0  # m
    ray_period: int = 5  # control steps between ray/goal refreshes (10 Hz at 50 Hz)
    ray_history: int = 5  # frames of rays (§3.2); 1 for the `history` ablation
    proprio_history: int = 10  # frames of proprio (§3.2); 1 for the `history` ablation
    use_proprio: bool = True  # False zeroes the proprio input (the `proprio` ablation)
    # Beyond the paper (envs/progress_memory.py): the policy also observes how far it is behind
    # the least goal distance of the episode (m) and the time since that distance last fell by
    # more than progress_eps (s), a Bug planner's memory for leaving local minima. Base tier only.
    progress_memory: bool = False
    progress_eps: float = 0.05  # m
    # Beyond the paper (envs/visit_memory.py): the policy also observes how many of the
    # episode's breadcrumbs (its position every visit_period steps, the last visit_slots of
    # them) lie within visit_radius in each of visit_sectors sectors around its heading, and
    # within visit_here of it, a memory against driving in loops. Base tier only.
    visit_memory: bool = False
    visit_sectors: int = 8
    visit_radius: float = 2.5  # m: about a detour room's obstacle, 2.5 s at 1 m/s
    visit_here: float = 0.5  # m: the crumb spacing at 1 m/s; closer crumbs have no useful bearing
    visit_period: int = 25  # control steps between crumbs (0.5 s at 50 Hz)
    visit_slots: int = 64  # crumbs kept: 32 s, longer than an evaluation trial (20 s)
    # Beyond the paper: the critic alone (an asymmetric actor-critic) also observes the
    # shortest-path distance to the goal round the training room's obstacles, from the same
    # distance field as reward.guide_path (Observation.critic; networks.critic_features), so
    # that its values know a detour the rays cannot show. The actor, and so every exported
    # policy, is unchanged. Rooms without a field (evaluation arenas) give the straight line.
    # Base tier only.
    critic_path: bool = False

    def __post_init__(self):
        if self.progress_eps <= 0.0:
            raise ValueError(f"progress_eps={self.progress_eps!r} m; valid: > 0")
        for name in ("visit_sectors", "visit_period", "visit_slots"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}={value!r}; valid: a whole number >= 1")
        if not 0.0 < self.visit_here < self.visit_radius:
            raise ValueError(f"visit_here={self.visit_here!r} m, visit_radius={self.visit_radius!r} m; "
                             "valid: 0 < visit_here < visit_radius")


@dataclass(frozen=True)
class RewardConfig:
    """Weights of Table 4 and the open constants of Eq. 1-2. A zero weight turns a term off."""

    clear: float = 6.0
    collision: float = 300.0
    guide: float = 2.0
    stuck: float = 1.0
    reach: float = 50.0
    lin_vel_z: float = 10.0
    ang_vel_xy: float = 0.5
    joint_rate: float = 0.01
    track: float = 0.1
    v_sigma: float = 0.5  # m/s, Table 6
    # OPEN: w in Eq. 1. We use v_sigma, the largest value of the far branch, so arriving
    # at the goal never lowers the directional reward.
    w: float = 0.5
    # OPEN: i* = argmax of the rays is ambiguous wherever several rays reach the 5 m cap.
    # "heading": rays within clear_tie_tol m of the longest tie, and the one nearest the
    # heading wins (free space ahead pays for driving on). "first" is plain argmax: the first
    # capped ray, the rightmost, so r_clear paid for turning right in open space. Every run
    # before 2026-12-13 trained with "first", the shipped seanav_base included.
    clear_tie: str = "heading"
    clear_tie_tol: float = 0.05  # m
    # Beyond the paper: r_guide's target direction follows the shortest path to the goal
    # around the room's obstacles (envs/path_guide.py: a distance field on the room's free
    # grid, drawn with the room) instead of the straight line, wherever the two part by more
    # than the grid's error. The policy still observes only the goal vector; rooms without a
    # field (evaluation arenas) use the straight line. Base tier only.
    guide_path: bool = False
    # m: with guide_path, path steps within this distance of an obstacle cost up to 3x as much
    # (path_guide.clearance_weight), so the guided path keeps clear of corners; 0: shortest path.
    guide_clearance: float = 0.0
    d_stuck: float = 0.2  # m, Table 6
    # OPEN: "past 10 steps". At 50 Hz 10 steps are 0.2 s and the 0.2 m threshold would flag
    # any motion slower than 1 m/s, so the position history is sampled at the 10 Hz
    # perception rate: 10 samples span 1 s (stuck = slower than ~0.2 m/s).
    stuck_samples: int = 10
    stuck_period: int = 5  # control steps between samples
    # OPEN: legged_gym convention, reward = sum(weight * term) * dt, so the weights of
    # Table 4 are per second.
    scale_by_dt: bool = True
    # ABS-style terms (rewards/terms.py), 0 in SEA-Nav; the `abs` baseline of
    # experiments/ablations.py sets them. Constants from ABS's Go1 config (He et al., 2024).
    late_reach_soft: float = 0.0  # 1/(1+(d/2)^2) in the last 2 s
    late_reach_tight: float = 0.0  # 1/(1+(d/0.5)^2) in the last 1 s
    agile: float = 0.0  # relu(vx)/v_max towards the goal, 1 within 0.5 m
    no_move: float = 0.0  # standing still facing away from the goal
    collision_flat: float = 0.0  # -1(collision), not speed-scaled
    abs_sigma_soft: float = 2.0  # m
    abs_sigma_tight: float = 0.5  # m
    abs_window: float = 2.0  # s, the soft term's window; the tight term uses half of it
    # OPEN: ABS divides by 4.5 m/s, its Go1's top speed; ours saturates at cx = 2 m/s.
    abs_v_max: float = 2.0
    # Beyond the paper, off by default (rewards/terms.py revisit_penalty): -1 per second spent
    # within revisit_radius of a breadcrumb older than revisit_age (envs/visit_memory.py), away
    # from the goal: an episodic count penalty against driving the same loop again. Needs
    # sensor.visit_memory=true (the crumbs); base tier.
    revisit: float = 0.0
    revisit_radius: float = 0.5  # m, the crumb spacing at 1 m/s
    revisit_age: float = 3.0  # s: younger crumbs are the trail just driven, not a return

    def __post_init__(self):
        if self.revisit < 0.0 or self.revisit_radius <= 0.0 or self.revisit_age < 0.0:
            raise ValueError(f"revisit={self.revisit!r}, revisit_radius={self.revisit_radius!r} m, "
                             f"revisit_age={self.revisit_age!r} s; valid: revisit >= 0 (0: off), radius > 0, age >= 0")
        if self.clear_tie not in CLEAR_TIES:
            raise ValueError(f"clear_tie={self.clear_tie!r}; valid: {', '.join(CLEAR_TIES)}")
        if self.guide_clearance < 0.0:
            raise ValueError(f"guide_clearance={self.guide_clearance!r} m; valid: >= 0 (0: the plain shortest path)")


@dataclass(frozen=True)
class RandomizationConfig:
    """Domain randomization, Table 5. Each switch turns one row off."""

    obs_noise: bool = True
    gravity_noise: float = 0.05
    lin_vel_noise: float = 0.1  # m/s
    ang_vel_noise: float = 0.2  # rad/s
    ray_noise: float = 0.2  # m, added to the distance before clipping and log
    cmd_noise: bool = True
    cmd_lin_noise: float = 0.2  # m/s, fresh each control step
    cmd_ang_noise: float = 0.3  # rad/s
    # Not in Table 5: the share of rays that return nothing (read ray_max) per refresh, for a
    # sparse onboard lidar (`evaluate --ray-dropout`). Independent of obs_noise; 0 in training.
    ray_dropout: float = 0.0
    dynamics: bool = True
    # Table 5 prints U(-0.2, 1.25) for the friction factor; a negative friction is not
    # physical, so we read it as U(0.2, 1.25).
    friction_range: tuple[float, float] = (0.2, 1.25)
    mass_delta: float = 1.5  # kg, U(-1.5, 1.5)

    def __post_init__(self):
        if not 0.0 <= self.ray_dropout < 1.0:
            raise ValueError(f"ray_dropout={self.ray_dropout!r}; valid: [0, 1)")


ARENA_DIFFICULTIES = ("easy", "medium", "hard")  # scenes.DIFFICULTIES' names, for scene.arena_bank_mix


@dataclass(frozen=True)
class SceneConfig:
    """Obstacle slots and the training layout (§3.5, 'Efficient Environment Design')."""

    max_obstacles: int = 64  # K slots per compiled scene, the 4 arena walls included
    wall_thickness: float = 0.1  # m
    # Training layout: a grid of rooms, one room per episode. Rows grow in obstacle
    # density, columns in room size (compact rooms keep interactions frequent).
    grid: tuple[int, int] = (10, 10)
    room_size: tuple[float, float] = (6.0, 10.0)  # m, side of the smallest / largest room
    coverage: tuple[float, float] = (0.02, 0.24)  # fraction of the floor, sparsest / densest row
    trap_min_coverage: float = 0.08  # rooms at least this dense also get concave wall traps
    # OPEN: the training rooms' obstacles: box sides (m), pillar radii (m) and the share of boxes.
    # The evaluation arenas draw larger ones (scenes.eval_arena: 0.5-1.3 m boxes, 0.15-0.35 m
    # pillars, 75 % boxes); at the same coverage the smaller ones leave more 5 cm gaps, and the
    # fan preset's densest rooms hold few reachable cells far from the start (README, 'Detours
    # in training').
    box_side: tuple[float, float] = (0.3, 1.0)
    pillar_radius: tuple[float, float] = (0.1, 0.3)
    box_fraction: float = 0.6
    # OPEN: training obstacles may overlap (< 0, clusters and wide open floor) or keep this gap
    # (m) from each other and the traps, placed one by one as the evaluation arenas' are
    # (scenes._separated_obstacles): a floor of evenly spread obstacles and narrow gaps.
    obstacle_gap: float = -1.0
    start_clearance: float = 0.5  # m, free space around start and goal
    min_goal_distance: float = 2.0  # m, training episodes (evaluation uses 6 m)
    # OPEN: training starts and goals are drawn in the largest free component of the room for
    # a disc of reach_radius m (on a grid of reach_cells^2 cells over the room, envs/flood.py),
    # so that goals are reachable, as the evaluation arenas' are. Without it 22 % of the
    # default rooms' goals could not be reached, and those episodes ran the whole 60 s.
    goal_reachable: bool = True
    # Where the start's component holds no clear cell min_goal_distance away, the goal above
    # falls back to a candidate point, which may lie in another component: 12 % of the fan
    # preset's rooms with 2 m goals and 33 % with its 5 m goals (README, 'Unreachable training
    # goals'). True: the component's farthest clear cell instead, always reachable but nearer.
    # False keeps the rooms every shipped policy trained on.
    reachable_fallback: bool = False
    # Beyond the paper: a share of training goals that need a detour. The hard evaluation trials
    # ask for a path at least 1.1x the straight line in 64 % of trials and 1.3x in 27 %; the
    # fan preset's rooms with reachable_fallback in 29 % and 11 % (README, 'Detours in
    # training'; experiments/room_detours.py). With share > 0,
    # that share of episodes (a per-episode draw) takes its goal uniformly among the start
    # component's clear cells detour_goal_distance m away whose shortest path from the start (a
    # reach_radius m disc on the reach grid, 8-connected: up to 8 % over the straight line in the
    # open) is >= detour_goal_min x the straight distance, or, where none is, the one of largest
    # ratio. The densest rooms rarely hold a cell min_goal_distance away, hence a distance of its own.
    detour_goal_share: float = 0.0
    detour_goal_min: float = 1.3
    detour_goal_distance: float = 2.0  # m
    reach_cells: int = 64  # cells per side: 0.09-0.16 m for 6-10 m rooms
    reach_radius: float = 0.3  # m, as occupancy.sample_reachable_trials
    # Beyond the paper (envs/curriculum.py): each env's rooms come from one density row, one
    # row denser after an episode that reached the goal, one sparser after one that did not
    # (legged_gym's terrain rule; an env past the densest row gets a random row). Levels start
    # uniform in the curriculum_start_rows sparsest rows. False: rows drawn uniformly.
    curriculum: bool = False
    curriculum_start_rows: int = 3
    # Beyond the paper (envs/arena_bank.py): with arena_bank = B > 0 every training episode
    # takes one of arena_bank_trials trials in one of B arenas that the evaluation's own
    # generator (scenes.eval_arena) drew once, on the host, at the difficulties of
    # arena_bank_mix in turn, from seeds apart from the evaluation's (trial_seed(arena_bank_seed,
    # i) against trial_seed(1000 + s, i)). Off (0): the paper trains in its own rooms; the bank
    # tests whether the gap to the evaluation is the rooms'. arena_bank_share < 1 draws only that
    # share of the episodes from the bank and the rest in the rooms above (with the curriculum,
    # whose level then moves with every episode's outcome, the bank's too); 1: the bank alone.
    arena_bank: int = 0
    arena_bank_mix: str = "medium,hard"  # comma-separated difficulties
    arena_bank_trials: int = 8
    arena_bank_seed: int = 7_000_000
    arena_bank_share: float = 1.0

    def __post_init__(self):
        for name in ("arena_bank", "arena_bank_trials"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < (0 if name == "arena_bank" else 1):
                raise ValueError(f"{name}={value!r}; valid: a whole number >= {0 if name == 'arena_bank' else 1}")
        mix = self.arena_bank_mix.split(",")
        if not all(d in ARENA_DIFFICULTIES for d in mix):
            raise ValueError(f"arena_bank_mix={self.arena_bank_mix!r}; valid: comma-separated "
                             f"{', '.join(ARENA_DIFFICULTIES)}, e.g. 'medium,hard'")
        if isinstance(self.arena_bank_seed, bool) or not isinstance(self.arena_bank_seed, int) \
                or self.arena_bank_seed < 10_000:
            raise ValueError(f"arena_bank_seed={self.arena_bank_seed!r}; valid: a whole number >= 10000 "
                             "(the evaluation draws from 1000 + s)")
        if not 0.0 < self.arena_bank_share <= 1.0:
            raise ValueError(f"arena_bank_share={self.arena_bank_share!r}; valid: a share of the episodes in (0, 1] "
                             "(1: the bank alone)")
        for name in ("box_side", "pillar_radius"):
            lo, hi = getattr(self, name)
            if not 0.0 < lo <= hi:
                raise ValueError(f"{name}={getattr(self, name)!r} m; valid: 0 < low <= high")
        if not 0.0 <= self.box_fraction <= 1.0:
            raise ValueError(f"box_fraction={self.box_fraction!r}; valid: 0..1")
        if not 0.0 <= self.detour_goal_share <= 1.0:
            raise ValueError(f"detour_goal_share={self.detour_goal_share!r}; valid: 0..1")
        if self.detour_goal_min < 1.0:
            raise ValueError(f"detour_goal_min={self.detour_goal_min!r} (path / straight distance); valid: >= 1")
        if self.detour_goal_distance < 0.0:
            raise ValueError(f"detour_goal_distance={self.detour_goal_distance!r} m; valid: >= 0")
        if self.detour_goal_share > 0.0 and not self.goal_reachable:
            raise ValueError("detour_goal_share > 0 needs goal_reachable=true (detour goals are drawn in the start's free component)")


@dataclass(frozen=True)
class LeggedConfig:
    """The legged tier (``envs/legged_nav.py``): the Go2 in MJX, walked by a frozen locomotion
    policy that takes the navigation command. The walker's own settings (physics rate, action
    scale, observation layout, fall thresholds) come from its policy file's LocoTrainConfig,
    so they cannot drift from what it was trained with.
    """

    # the walker: a train_locomotion policy file; "" = the shipped seanav_jax/policies/go2_locomotion.npz
    loco_policy: str = ""
    loco_seed: int = 0  # the seed of a multi-seed walker file that walks
    # OPEN: a fall (the locomotion env's definition) ends the episode as a termination and
    # costs this once (reward units, not x dt): about the reach reward of a whole goal dwell
    # (50 x dt x 50 steps), so a fall undoes a reached goal. The paper has no fall term.
    fall_penalty: float = 50.0


@dataclass(frozen=True)
class EnvConfig:
    """The navigation task: timing, termination, and its parts."""

    dt: float = 0.02  # s, 50 Hz control (§3.2)
    physics_substeps: int = 1  # MJX steps per control step
    episode_s: float = 60.0  # s, Table 6
    termination: str = "goal_dwell"  # one of TERMINATIONS
    d_sigma: float = 0.5  # m, Table 6
    t_stay: float = 1.0  # s, Table 6
    clip_to_safe_range: bool = False  # True for the l_reg ablation: hard-clip to Eq. 3 bounds
    # True for the `abs` baseline (ABS ends an episode on a base collision): a collision of
    # the shape `body.expansion` selects terminates the episode. Base tier only.
    terminate_on_collision: bool = False
    # OPEN (not in the paper): an env whose state or reward is not finite, or whose physical
    # footprint is still deeper than this inside an obstacle after contact resolution (m), has
    # blown up; BaseNavEnv.step resets it alone and counts it (env/n_blowups). Resolved
    # contact leaves less than 1 cm, so a healthy step never comes near 0.1 m.
    blowup_depth: float = 0.1
    # OPEN: share of the envs whose spare room is redrawn per PPO update (BaseNavEnv.
    # refresh_spares); used spares go first. 1 redraws all. A 48-step rollout ends a few
    # per cent of the episodes, so 1/4 leaves nearly every new episode a new room.
    spare_refresh_fraction: float = 0.25
    # OPEN (§3.2 runs the low-level controller at 50 Hz and refreshes rays and goal at 10 Hz, but
    # does not say how often the policy decides): control steps per policy decision, the command
    # held in between. 1 (every shipped policy) decides every dt. With k > 1 the learner's
    # transitions are k dt long (ppo/action_hold.py): gamma and gae_lambda then discount per
    # decision, so gamma 0.99 spans k x 2 s, and a 48-step rollout k x 0.96 s; evaluation and the
    # exported Controller hold the command too. Base tier only. Measured with the detour preset
    # on the GPU it does not pay: K = 2 at twice the steps (K = 1's number of PPO updates) reads
    # hard SR 87.84 against 88.00 in more wall time, and at equal steps K = 2 and 5 read 84.00 and
    # 74.67 (README, 'The decision period at equal updates, ...').
    policy_period: int = 1
    body: BodyConfig = field(default_factory=BodyConfig)
    servo: ServoConfig = field(default_factory=ServoConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    tier: str = "base"  # one of TIERS: the planar servo trunk or the legged Go2
    legged: LeggedConfig = field(default_factory=LeggedConfig)

    def __post_init__(self):
        if self.tier not in TIERS:
            raise ValueError(f"tier={self.tier!r}; valid: {', '.join(TIERS)}")
        if self.termination not in TERMINATIONS:
            raise ValueError(f"termination={self.termination!r}; valid: {', '.join(TERMINATIONS)}")
        if not 0.0 < self.spare_refresh_fraction <= 1.0:
            raise ValueError(f"spare_refresh_fraction={self.spare_refresh_fraction!r}; valid: (0, 1]")
        k = self.policy_period
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise ValueError(f"policy_period={k!r}; valid: a whole number of control steps >= 1")
        if k > 1 and self.tier != "base":
            raise ValueError(f"policy_period={k} with tier={self.tier!r}; valid: policy_period > 1 on the base tier only")


@dataclass(frozen=True)
class ActionLossConfig:
    """Eq. 3 (velocity regularization) and Eq. 4 (Lipschitz smoothness) of §3.4."""

    a_min: tuple[float, float, float] = (-0.5, -0.8, -1.2)
    a_max: tuple[float, float, float] = (1.5, 0.8, 1.2)
    tau: tuple[float, float, float] = (1.25, 0.6, 1.0)
    pairs: tuple[tuple[int, int], ...] = ((0, 1), (0, 2), (1, 2))
    # OPEN: the weight of L_reg in the total loss. 1.0: the penalty is quadratic in the
    # excess, so it only bites outside the safe range.
    reg_coef: float = 1.0
    lambda_pi: float = 1.0  # Table 6
    lambda_v: float = 0.1  # Table 6
    # OPEN: the weight of L_smth in the total loss (the paper folds it into lambdas).
    smth_coef: float = 1.0
    # A zero reg_coef / smth_coef still computes its term without gradient, so that ablations
    # log how large it grows (True). False skips a zero-weight term (logged as 0): Eq. 4's extra
    # actor and critic passes are about half the learner's FLOPs (bench's `plain` section).
    compute_disabled: bool = True


@dataclass(frozen=True)
class NetworkConfig:
    """Fig. 2: two history encoders to 16-d latents, actor and critic MLPs [512, 256, 128]."""

    hidden: tuple[int, ...] = (512, 256, 128)
    encoder_hidden: tuple[int, ...] = (64,)  # OPEN: encoder depth; one small hidden layer
    latent: int = 16
    init_log_std: float = -0.5  # OPEN: initial exploration std exp(-0.5) = 0.61 in command units


@dataclass(frozen=True)
class PPOConfig:
    """PPO constants. The paper gives none but the batch (Table 6); OPEN values follow
    common legged-robot PPO practice (rsl_rl / legged_gym defaults)."""

    num_envs: int = 1280  # Table 6
    unroll: int = 48  # Table 6: batch 1280 x 48
    num_minibatches: int = 4  # rsl_rl default
    epochs: int = 5  # rsl_rl default
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    # rsl_rl clips the value loss around V_old by clip_eps too. Our returns are tens in size
    # (collision weight 300), so this clip may slow the critic. Off, in 2M-step CPU fine-tunes
    # with termination at three training seeds, the critic fit better and hard CR fell by about a
    # third on both shapes for 3 points of hard SR (README, 'The value clip off'); from scratch
    # with the detour preset on the GPU the critic fit a little better (explained variance 0.949
    # against 0.940) at the same contacts and hard SR 86.34 against 88.00 (README, 'The decision
    # period at equal updates, the value clip off from scratch, and half the steps').
    clip_value: bool = True
    value_coef: float = 1.0
    # OPEN: 0. With 0.005 the policy std grew from 0.6 to 1.5 over 60M steps on the H100 and
    # training success stalled at 0.7 (results/tuning/entropy_0005_probe.json); the command
    # noise of Table 5 explores too.
    entropy_coef: float = 0.0
    # The starting learning rate of either schedule (rsl_rl's 1e-3 with its adaptive rule; 3e-4
    # is the usual fixed-schedule PPO value). With the detour preset on a card, 6e-4 read hard SR
    # 89.50 against 88.00 at 1e8 steps and 87.16 twice against 84.00 and 86.34 at 5e7 (README,
    # 'The learning rate on the card'): within noise at 1e8, about half the steps to nearly the
    # same level. The detour_fast preset takes it; every other preset keeps 3e-4.
    lr: float = 3e-4
    # OPEN: "linear" decays lr to lr_final_frac * lr over the run; "adaptive" is rsl_rl's
    # KL rule (adam.kl_adaptive_lr, applied before every minibatch step): lr / 1.5 when the
    # policy moved more than 2 desired_kl, x 1.5 below desired_kl / 2, within [lr_min, lr_max].
    # From 1e-3 with the detour preset it read as the linear 3e-4 in two 3M-step CPU runs
    # (README, 'The learning rate on the card').
    lr_schedule: str = "linear"
    lr_final_frac: float = 0.1  # OPEN: linear decay to 10 % over the run, a stable end of training
    desired_kl: float = 0.01  # rsl_rl / legged_gym default
    lr_min: float = 1e-5
    lr_max: float = 1e-2
    max_grad_norm: float = 1.0
    adam_b1: float = 0.9
    adam_b2: float = 0.999
    adam_eps: float = 1e-8
    # With env.policy_period K > 1 a transition's reward is the sum over K control steps, so the
    # returns are about K times those at K = 1 while the value clip stays at clip_eps; 1/K puts
    # them back (README, 'The decision period on the card, and the critic's scale').
    reward_scale: float = 1.0
    # Beyond the paper, off by default: a teacher term in the loss, teacher_coef x the mean over
    # the minibatch of |policy mean - teacher command|^2, where the teacher is the privileged path
    # follower (envs/path_follower.py, the oracle's controller) on the same rollout states: DAgger
    # without a separate data set. It follows the training room's distance-to-goal field, which
    # rooms carry with env.reward.guide_path=true (required; base tier), at teacher_speed m/s.
    # The policy still observes only rays, goal and proprioception. Measured so far it hurts: at
    # 0.1 from scratch hard SR fell from 84 to 74 (README, 'Reachable goals, the teacher ...').
    teacher_coef: float = 0.0
    teacher_speed: float = 1.0  # m/s, the oracle's default
    action_loss: ActionLossConfig = field(default_factory=ActionLossConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)

    def __post_init__(self):
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule={self.lr_schedule!r}; valid: {', '.join(LR_SCHEDULES)}")
        if self.teacher_coef < 0.0 or self.teacher_speed <= 0.0:
            raise ValueError(f"teacher_coef={self.teacher_coef}, teacher_speed={self.teacher_speed} m/s; "
                             "valid: teacher_coef >= 0 (0: off), teacher_speed > 0")


@dataclass(frozen=True)
class TrainConfig:
    """A whole training run."""

    total_steps: int = 60_000_000  # environment steps per seed
    seeds: int = 3  # trained at once with jax.vmap
    chunk_updates: int = 50  # PPO updates per compiled chunk (progress/checkpoint cadence)
    # Data parallelism (ppo/sharding.py): the envs of every seed are split over this many
    # devices, 0 = every device JAX sees. The math is the single-device run's (same batch,
    # same minibatches), so ppo.num_envs is the total over devices. A resume may change it.
    devices: int = 1
    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)


def _checked(cfg, name: str, value):
    """``value`` for field ``name`` of ``cfg`` if it has the field's type (ints widen to
    floats, lists become tuples); else a one-line ValueError."""
    current = getattr(cfg, name)
    where = f"{type(cfg).__name__}.{name}"
    if dataclasses.is_dataclass(current):
        if isinstance(value, type(current)):
            return value
        raise ValueError(f"{where} is a group of fields; set one of them: {', '.join(f.name for f in dataclasses.fields(current))}")
    if isinstance(current, bool):
        ok = isinstance(value, bool)
    elif isinstance(current, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(current, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif isinstance(current, tuple):
        ok = isinstance(value, (list, tuple)) and len(value) == len(current)
        value = tuple(tuple(v) if isinstance(v, list) else v for v in value) if ok else value
    else:
        ok = isinstance(value, type(current))
    if not ok:
        raise ValueError(f"{where} must be {type(current).__name__} like {current!r} (got {value!r})")
    return value


def replace(cfg, **changes):
    """``dataclasses.replace`` that also takes dotted paths: replace(cfg, **{'env.dt': 0.01}).

    Unknown fields and values of the wrong type raise a one-line ValueError naming the
    field and what is valid.
    """
    names = {f.name for f in dataclasses.fields(cfg)}
    nested: dict[str, dict] = {}
    flat = {}
    for k, v in changes.items():
        head, _, rest = k.partition(".")
        if head not in names:
            raise ValueError(f"unknown field {head!r} of {type(cfg).__name__}; valid: {', '.join(sorted(names))}")
        if rest:
            if not dataclasses.is_dataclass(getattr(cfg, head)):
                raise ValueError(f"{type(cfg).__name__}.{head} has no fields (got {k!r})")
            nested.setdefault(head, {})[rest] = v
        else:
            flat[k] = _checked(cfg, k, v)
    for head, sub in nested.items():
        flat[head] = replace(getattr(cfg, head), **sub)
    return dataclasses.replace(cfg, **flat)


# The shipped seanav_fan policy's training (README, 'Second shipped policy'): the paper's learner
# and batch with the episode ended at a collision, no extra head length, a 360° fan of 61
# rays, training goals >= 5 m away, the collision term doubled, training obstacles placed
# 5 cm apart as the evaluation's are, and the density curriculum; 1e8 steps x 3 seeds.
FAN_PRESET = replace(TrainConfig(), **{
    "total_steps": 100_000_000, "env.terminate_on_collision": True, "env.body.head_extra": 0.0,
    "env.sensor.n_rays": 61, "env.sensor.fov": (-math.pi, math.pi), "env.scene.min_goal_distance": 5.0,
    "env.reward.collision": 600.0, "env.scene.obstacle_gap": 0.05, "env.scene.curriculum": True})

# The shipped seanav_detour policy's training (README, 'Third shipped policy'): the fan in the
# detour rooms (half the episodes' goals drawn behind obstacles, the evaluation's box and pillar
# sizes and box share, a reachable fallback goal) with the visit memory and the revisit penalty;
# 1e8 steps x 3 seeds. The shipped file is master seed 1: train --preset detour --seed 1.
DETOUR_PRESET = replace(FAN_PRESET, **{
    "env.scene.reachable_fallback": True, "env.scene.box_side": (0.5, 1.3), "env.scene.pillar_radius": (0.15, 0.35),
    "env.scene.box_fraction": 0.75, "env.scene.detour_goal_share": 0.5, "env.sensor.visit_memory": True,
    "env.reward.revisit": 2.0})

# The detour preset at twice its learning rate and half its steps (850 updates): hard SR 87.16
# over seeds 0-5 with master seeds 1 and 2 alike, in 207-211 s of training on an H200 (README,
# 'The learning rate on the card'), against detour's 88.00 in 395 s on an H100.
DETOUR_FAST_PRESET = replace(DETOUR_PRESET, **{"total_steps": 50_000_000, "ppo.lr": 6e-4})

PRESETS = {
    # The paper's geometry: 1280 envs x 48 steps, three seeds vmapped, on one GPU.
    "paper": TrainConfig(),
    # A CPU run that finishes in about 15 minutes on 2 cores (3.0M steps took 16.6 min
    # with compilation and the final evaluation, at ~3.1k steps/s). It shows the pipeline;
    # a useful policy needs the GPU preset (success rises after ~15M steps).
    "cpu": TrainConfig(total_steps=2_600_000, seeds=1, chunk_updates=10,
                       ppo=PPOConfig(num_envs=128, unroll=48)),
    "fan": FAN_PRESET,
    "detour": DETOUR_PRESET,
    "detour_fast": DETOUR_FAST_PRESET,
    # Seconds, for tests and smoke runs.
    "tiny": TrainConfig(total_steps=2 * 16 * 8, seeds=1, chunk_updates=1,
                        ppo=PPOConfig(num_envs=16, unroll=8, num_minibatches=2, epochs=1,
                                      network=NetworkConfig(hidden=(32, 32), encoder_hidden=(16,), latent=8))),
}


def from_dict(cls, data: dict):
    """Rebuild a (nested) config dataclass from ``dataclasses.asdict`` output (lists -> tuples).

    Unknown keys are an error naming the key and the valid ones; missing keys keep defaults.
    """
    names = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        if key not in names:
            raise ValueError(f"unknown field {key!r} of {cls.__name__}; valid: {', '.join(sorted(names))}")
        default = getattr(cls(), key)
        if dataclasses.is_dataclass(default):
            kwargs[key] = from_dict(type(default), value)
        elif isinstance(value, list):
            kwargs[key] = tuple(tuple(v) if isinstance(v, list) else v for v in value)
        else:
            kwargs[key] = value
    return cls(**kwargs)
