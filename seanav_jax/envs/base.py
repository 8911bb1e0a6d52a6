"""The base dynamics tier: the Go2 trunk on planar joints in MJX, a velocity servo, analytic
obstacle contact, rays, rewards and termination, as pure functions.

``BaseNavEnv(cfg)`` holds only static things (the config, the compiled MJX model); every
method is a pure function of its arguments:

- ``reset(key) -> EnvState``: a fresh training room (``scenes.training_room``).
- ``reset_to(key, scene, trial) -> EnvState``: a given arena and start/goal (evaluation).
- ``physics_step(state, action) -> (EnvState, Transition)``: one 50 Hz control step, no reset.
- ``step(state, action) -> (EnvState, Transition)``: ``physics_step`` plus auto-reset where
  the episode ended or the physics blew up; ``Transition.next_obs`` is the observation
  before the reset.
- ``refresh_spares(states, key) -> states``: batched; draws the rooms that the next
  auto-resets will use. Drawing a room costs more than a physics step, so the trainer
  calls this once per rollout instead of drawing one inside every step.

Frames: world x/y on the floor; the command and velocities in observations are in the
robot frame (x forward, y left).
"""
from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
from jax import lax
import numpy as np
from mujoco import mjx

from seanav_jax.config import ActionLossConfig, EnvConfig
from seanav_jax.envs import (arena_bank, curriculum, geometry, path_guide, progress_memory, randomization, sensors,
                             termination, visit_memory)
from seanav_jax.envs.assets import base_trunk_mjcf
from seanav_jax.envs.types import Observation, Obstacles, Scene, Transition, Trial
from seanav_jax.rewards.table import RewardInputs, weighted_terms


class EnvState(NamedTuple):
    """Per-environment state of the base tier (no batch axis; vmap adds one).

    data: mjx.Data, qpos = (x, y, yaw), qvel = (vx, vy, yaw rate), world frame.
    scene: the arena. goal: (2,) m. obs: the current Observation.
    prev_action: (3,) last saturated command. pos_hist: (S, 2) positions sampled every
    ``stuck_period`` steps; yaw_rate_hist: (S,) yaw rates sampled alike.
    step: control steps since reset. dwell: consecutive steps within d_sigma.
    dynamics: friction and mass of this episode. collided / reached: flags over the
    episode so far. spare_scene / spare_trial: the episode the next auto-reset starts
    (drawn in batches by ``refresh_spares``, off the per-step path); spare_fresh: whether
    that spare is a newly drawn room not yet started (False after a reset, which leaves
    the current episode as the spare). level: int32, the density row the env's next rooms
    come from (``envs/curriculum.py``; 0 and unused without ``scene.curriculum``).
    key: PRNG key. path: (n, n) float16 m, this episode's distance-to-goal field (``Trial.path``)
    with ``reward.guide_path`` or ``sensor.critic_path``, all inf in a room drawn without one;
    None without them.
    progress: (2,) = (best goal distance m, s since it fell) with ``sensor.progress_memory``
    (``envs/progress_memory.py``); None without it.
    crumbs: (M, 2) m, the episode's last breadcrumbs (``envs/visit_memory.py``) with
    ``sensor.visit_memory``; None without it.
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
    dynamics: randomization.Dynamics
    collided: jax.Array
    reached: jax.Array
    spare_scene: Scene
    spare_trial: Trial
    spare_fresh: jax.Array
    level: jax.Array
    key: jax.Array
    path: jax.Array | None = None
    progress: jax.Array | None = None
    crumbs: jax.Array | None = None


class Progress(NamedTuple):
    """Task bookkeeping of one control step (either tier): to_goal (2,) m world frame,
    goal_dist m, inside (within d_sigma), dwell and step counters after the step, the stuck
    window's pos_hist (S, 2) and yaw_rate_hist (S,), and whether the robot is stuck."""

    to_goal: jax.Array
    goal_dist: jax.Array
    inside: jax.Array
    dwell: jax.Array
    step: jax.Array
    pos_hist: jax.Array
    yaw_rate_hist: jax.Array
    stuck: jax.Array


# m: a circle this close to a surface touches it. ``_block`` leaves a footprint that pressed
# into an obstacle on its surface to within float rounding (~1e-7 m), so "inside" alone
# missed a contact on about half the pressing steps, and 22 of the 99 trials of one policy
# that touched with the footprint (experiments.contacts, hard, 3 x 100).
CONTACT_TOL = 1e-4


def body_circles(cfg: EnvConfig, expanded: bool) -> tuple[np.ndarray, np.ndarray]:
    """Collision circles of the trunk in the body frame: centres (C, 2) m and radii (C,) m.

    ``expanded`` grows every circle by ``expand_margin`` and the head (front) circle by
    ``head_extra`` more, moved ``head_shift`` forward (paper Fig. 3), and the rear circle by
    ``tail_extra`` more.
    """
    b = cfg.body
    xs = np.asarray(b.circle_x, np.float32)
    centers = np.stack([xs, np.zeros_like(xs)], -1)
    radii = np.full(xs.shape, b.circle_r, np.float32)
    if expanded:
        radii = radii + b.expand_margin
        head = int(np.argmax(xs))
        radii[head] += b.head_extra
        radii[int(np.argmin(xs))] += b.tail_extra
        centers[head, 0] += b.head_shift
    return centers, radii


def room_field(cfg: EnvConfig) -> dict:
    """``training_room``'s distance-field arguments for ``cfg``: the rooms carry the field for
    r_guide's path (``reward.guide_path``) and the critic's path distance (``sensor.critic_path``)."""
    return dict(path_field=cfg.reward.guide_path or cfg.sensor.critic_path, path_clearance=cfg.reward.guide_clearance)


def _clip_norm(v: jax.Array, limit) -> jax.Array:
    n = jnp.linalg.norm(v)
    return v * jnp.minimum(1.0, limit / jnp.maximum(n, 1e-9))


def cut_blowup(tr: Transition, obs: Observation, blowup: jax.Array) -> Transition:
    """Where ``blowup``: the step as a truncation with zero reward, terms and metrics (the
    blow-up count kept) whose next_obs is ``obs``, the last finite observation, so nothing
    non-finite reaches the learner; the bootstrap target becomes V(obs)."""

    def zero(x):
        return jnp.where(blowup, jnp.zeros_like(x), x)

    return tr._replace(
        reward=zero(tr.reward), terms=jax.tree.map(zero, tr.terms),
        metrics={k: v if k == "n_blowups" else zero(v) for k, v in tr.metrics.items()},
        next_obs=jax.tree.map(lambda a, b: jnp.where(blowup, a, b), obs, tr.next_obs),
        terminated=tr.terminated & ~blowup, truncated=tr.truncated | blowup,
    )


class BaseNavEnv:
    """SEA-Nav on the planar trunk. See the module docstring for the interface."""

    action_size = 3

    def __init__(self, cfg: EnvConfig = EnvConfig()):
        self.cfg = cfg
        sub_dt = cfg.dt / cfg.physics_substeps
        mj_model = mujoco.MjModel.from_xml_string(base_trunk_mjcf(cfg.body, sub_dt))
        mj_data = mujoco.MjData(mj_model)
        mujoco.mj_forward(mj_model, mj_data)
        full_m = np.zeros((mj_model.nv, mj_model.nv))
        mujoco.mj_fullM(mj_model, mj_data, full_m)
        self.mass_matrix = jnp.asarray(full_m, jnp.float32)  # (3, 3), constant for this body
        self.mj_model = mj_model
        self.model = mjx.put_model(mj_model)
        self._data0 = mjx.make_data(self.model)
        self.episode_steps = int(round(cfg.episode_s / cfg.dt))
        self.dwell_needed = int(round(cfg.t_stay / cfg.dt))
        phys_c, phys_r = body_circles(cfg, expanded=False)
        exp_c, exp_r = body_circles(cfg, expanded=True)
        self._phys_circles = (jnp.asarray(phys_c), jnp.asarray(phys_r))
        self._exp_circles = (jnp.asarray(exp_c), jnp.asarray(exp_r))
        self._same_centres = bool(np.array_equal(phys_c, exp_c))  # then one SDF serves both shapes
        if cfg.scene.arena_bank:
            alone = cfg.scene.arena_bank_share >= 1.0
            clash = [name for name, on in (("scene.curriculum", cfg.scene.curriculum and alone),
                                           ("reward.guide_path", cfg.reward.guide_path),
                                           ("sensor.critic_path", cfg.sensor.critic_path)) if on]
            if clash:
                raise ValueError(f"scene.arena_bank={cfg.scene.arena_bank} with arena_bank_share="
                                 f"{cfg.scene.arena_bank_share:g} cannot take {', '.join(clash)}: the bank's arenas "
                                 "have no distance fields, and the bank alone no density rows (a share < 1 "
                                 f"keeps the curriculum's rooms); switch {'them' if len(clash) > 1 else 'it'} off")
        if cfg.reward.revisit > 0.0 and not cfg.sensor.visit_memory:
            raise ValueError(f"reward.revisit={cfg.reward.revisit} needs sensor.visit_memory=true (its breadcrumbs)")
        # crumbs younger than revisit_age s are left out of r_revisit's count
        self._revisit_skip = math.ceil(cfg.reward.revisit_age / (cfg.sensor.visit_period * cfg.dt) - 1e-9)
        safe = ActionLossConfig()
        self._safe_low, self._safe_high = jnp.asarray(safe.a_min), jnp.asarray(safe.a_max)

    # ------------------------------------------------------------------ reset
    def reset(self, key: jax.Array) -> EnvState:
        """A new episode in a freshly drawn training room (with ``scene.curriculum``, from a
        row drawn by ``curriculum.initial_level``)."""
        from seanav_jax.envs.scenes import training_room

        sc = self.cfg.scene
        k_room, k_rest, k_level = jax.random.split(key, 3)
        if sc.arena_bank and sc.arena_bank_share >= 1.0:
            return self.reset_to(k_rest, *arena_bank.draw_from_bank(self._bank, k_room))
        field = room_field(self.cfg)
        level = curriculum.initial_level(k_level, sc.curriculum_start_rows, sc.grid[0]) if sc.curriculum else None
        room = training_room(k_room, sc, row=level, **field)
        if sc.arena_bank:
            room = arena_bank.bank_or_room(self._bank, sc.arena_bank_share, k_room, room)
        state = self.reset_to(k_rest, *room)
        return state if level is None else state._replace(level=level)

    def reset_to(self, key: jax.Array, scene: Scene, trial: Trial) -> EnvState:
        """A new episode in ``scene`` starting at trial.start = (x, y, yaw), goal trial.goal."""
        cfg = self.cfg
        k_dyn, k_prop, k_ray, k_next = jax.random.split(key, 4)
        start = jnp.asarray(trial.start, jnp.float32)
        data = self._data0.replace(qpos=start, qvel=jnp.zeros(3))
        dynamics = randomization.sample_dynamics(k_dyn, cfg.randomization, cfg.servo, cfg.body)
        prev_action = jnp.zeros(3)
        goal = jnp.asarray(trial.goal, jnp.float32)
        s = cfg.reward.stuck_samples
        path = None
        if room_field(cfg)["path_field"]:
            n = cfg.scene.reach_cells
            path = jnp.full((n, n), jnp.inf, jnp.float16) if trial.path is None else jnp.asarray(trial.path, jnp.float16)
        proprio = self._proprio(k_prop, prev_action, jnp.zeros(2), jnp.float32(0.0))
        obs = self._first_obs(k_ray, scene, start, goal, proprio, path)
        progress = None
        if cfg.sensor.progress_memory:
            progress = progress_memory.initial_progress(jnp.linalg.norm(goal - start[:2]))
        crumbs = visit_memory.initial_crumbs(cfg.sensor.visit_slots) if cfg.sensor.visit_memory else None
        return EnvState(
            data=data, scene=scene, goal=goal, obs=obs, prev_action=prev_action,
            pos_hist=jnp.tile(start[:2], (s, 1)), yaw_rate_hist=jnp.zeros(s),
            step=jnp.int32(0), dwell=jnp.int32(0), dynamics=dynamics,
            collided=jnp.bool_(False), reached=jnp.bool_(False),
            spare_scene=scene, spare_trial=Trial(start, goal, path), spare_fresh=jnp.bool_(False),
            level=jnp.int32(0), key=k_next, path=path, progress=progress, crumbs=crumbs,
        )

    def refresh_spares(self, states: EnvState, key: jax.Array) -> EnvState:
        """New training rooms for the next auto-resets (states with a leading batch axis of n).

        Only ceil(spare_refresh_fraction * n) rooms are drawn, for the envs whose spare was
        used (random among them, then random among the rest): a room costs far more than a
        step, and a 48-step rollout ends only a few per cent of the episodes. An env that
        ends an episode before its spare is refreshed replays its last room and trial. With
        ``scene.curriculum`` each room comes from its env's current level (row).
        """
        from seanav_jax.envs.scenes import training_room

        n = states.step.shape[0]
        m = min(n, max(1, math.ceil(self.cfg.spare_refresh_fraction * n)))
        k_pick, k_rooms = jax.random.split(key)
        priority = (~states.spare_fresh).astype(jnp.float32) + 0.5 * jax.random.uniform(k_pick, (n,))
        _, idx = lax.top_k(priority, m)
        sc = self.cfg.scene
        field = room_field(self.cfg)
        keys = jax.random.split(k_rooms, m)
        if sc.arena_bank and sc.arena_bank_share >= 1.0:
            scenes, trials = jax.vmap(lambda k: arena_bank.draw_from_bank(self._bank, k))(keys)
        elif sc.curriculum:
            scenes, trials = jax.vmap(lambda k, r: training_room(k, sc, row=r, **field))(keys, states.level[idx])
        else:
            scenes, trials = jax.vmap(lambda k: training_room(k, sc, **field))(keys)
        if sc.arena_bank and sc.arena_bank_share < 1.0:
            scenes, trials = jax.vmap(lambda k, room: arena_bank.bank_or_room(self._bank, sc.arena_bank_share, k, room))(
                keys, (scenes, trials))
        put = lambda old, new: old.at[idx].set(new)  # noqa: E731
        return states._replace(spare_scene=jax.tree.map(put, states.spare_scene, scenes),
                               spare_trial=jax.tree.map(put, states.spare_trial, trials),
                               spare_fresh=states.spare_fresh.at[idx].set(True))

    @functools.cached_property
    def _bank(self):
        """``arena_bank.arena_bank`` of the scene config, drawn on first use (a reset or refresh
        that is traced), so that evaluating such a policy, which only calls ``reset_to``, never draws it."""
        with jax.ensure_compile_time_eval():  # the generator's jnp calls run now, not into the trace
            return arena_bank.arena_bank(self.cfg.scene)

    # ------------------------------------------------------------------ pieces
    def _rays(self, pose: jax.Array, obstacles: Obstacles) -> tuple[jax.Array, jax.Array]:
        """True ray distances (m), (31,), from the trunk centre at pose (x, y, yaw), and the
        rays' world directions (31, 2)."""
        s = self.cfg.sensor
        dirs = geometry.ray_directions(pose[2], s.n_rays, s.fov)
        return geometry.ray_distances(pose[:2], dirs, obstacles, s.ray_max), dirs

    def _proprio(self, key, prev_action, vel_body_xy, yaw_rate) -> jax.Array:
        """Noisy 12-d proprio frame; zeros when the proprio input is ablated."""
        if not self.cfg.sensor.use_proprio:
            return jnp.zeros(12)
        clean = sensors.proprio_frame(
            jnp.array([0.0, 0.0, -1.0]), prev_action,
            jnp.concatenate([vel_body_xy, jnp.zeros(1)]), jnp.stack([0.0, 0.0, yaw_rate]),
        )
        return clean + randomization.proprio_noise(key, self.cfg.randomization)

    def _servo_force(self, data, command, dynamics) -> jax.Array:
        """Generalized force (3,) that realises the servo's acceleration on the MJX body.

        The servo aims at command (robot frame) with lags tau and acceleration limits; it
        sizes force for the nominal mass, so the real acceleration scales by
        m_nominal / m; traction caps the linear acceleration at friction * g.
        """
        sv, body = self.cfg.servo, self.cfg.body
        yaw = data.qpos[2]
        v_body = sensors.world_to_body(data.qvel[:2], yaw)
        acc = _clip_norm((command[:2] - v_body) / sv.tau_lin, sv.accel_lin)
        acc_yaw = jnp.clip((command[2] - data.qvel[2]) / sv.tau_yaw, -sv.accel_yaw, sv.accel_yaw)
        mass_ratio = body.mass / dynamics.mass
        grip = dynamics.friction * sv.gravity
        acc = _clip_norm(acc * mass_ratio, grip)
        acc_yaw = jnp.clip(acc_yaw * mass_ratio, -sv.accel_yaw * grip / (sv.friction * sv.gravity),
                           sv.accel_yaw * grip / (sv.friction * sv.gravity))
        qacc = jnp.concatenate([sensors.body_to_world(acc, yaw), acc_yaw[None]])
        return self.mass_matrix @ qacc

    def _block(self, qpos, qvel, obstacles: Obstacles):
        """Push the physical (unexpanded) footprint out of obstacles and cancel the velocity
        into them; returns corrected (qpos, qvel)."""
        centers, radii = self._phys_circles
        for _ in range(2):  # two passes settle corners where two surfaces meet
            world = qpos[:2] + sensors.body_to_world(centers, qpos[2])  # (C, 2)
            depth = radii[:, None] - geometry.obstacle_sdf(world, obstacles)  # (C, K)
            normals = geometry.obstacle_normals(world, obstacles)  # (C, K, 2)
            deepest = jnp.argmax(depth, axis=0)  # per obstacle, its deepest circle
            d = jnp.maximum(jnp.take_along_axis(depth, deepest[None], 0)[0], 0.0)  # (K,)
            n = jnp.take_along_axis(normals, deepest[None, :, None], 0)[0]  # (K, 2)
            qpos = qpos.at[:2].add(jnp.sum(d[:, None] * n, axis=0))
            inward = jnp.minimum(n @ qvel[:2], 0.0) * (d > 0.0)
            qvel = qvel.at[:2].add(-jnp.sum(inward[:, None] * n, axis=0))
        return qpos, qvel

    def _sdf(self, pose, obstacles: Obstacles, centers) -> jax.Array:
        """Signed distance (C, K) m from each circle centre (body frame) at pose to each obstacle."""
        return geometry.obstacle_sdf(pose[:2] + sensors.body_to_world(centers, pose[2]), obstacles)

    @staticmethod
    def _move_obstacles(scene: Scene, dt: float) -> Scene:
        """Constant-velocity obstacles that bounce off the arena border (walls don't move).

        A velocity component flips when the obstacle's world-frame extent (a rotated box's
        bounding box) passes the border while moving outwards; obstacles pass through each
        other. The overshoot is at most |v| dt."""
        ob = scene.obstacles
        center = ob.center + ob.velocity * dt
        c, s = jnp.abs(jnp.cos(ob.yaw)), jnp.abs(jnp.sin(ob.yaw))
        hx, hy = ob.half[..., 0], ob.half[..., 1]
        box_extent = jnp.stack([c * hx + s * hy, s * hx + c * hy], -1)
        extent = jnp.where(ob.is_circle[..., None], ob.half, box_extent)
        limit = scene.origin + scene.half_size - extent
        low = scene.origin - scene.half_size + extent
        out = ((center > limit) & (ob.velocity > 0)) | ((center < low) & (ob.velocity < 0))
        velocity = jnp.where(out, -ob.velocity, ob.velocity)
        return scene._replace(obstacles=ob._replace(center=center, velocity=velocity))

    # ------------------------------------------------------------------ task pieces shared by the tiers
    def _footprint(self, pose: jax.Array, obstacles):
        """Rays and obstacle contact at the planar pose (x, y, yaw): ray distances (R,) m, ray
        directions (R, 2), the deepest penetration of the physical footprint (m), contact of
        the expanded shape, and the collision as scored (expanded or physical, per config)."""
        dist, dirs = self._rays(pose, obstacles)
        sdf = self._sdf(pose, obstacles, self._phys_circles[0])
        sdf_exp = sdf if self._same_centres else self._sdf(pose, obstacles, self._exp_circles[0])
        depth = jnp.max(self._phys_circles[1][:, None] - sdf)
        collision_expanded = jnp.any(sdf_exp < self._exp_circles[1][:, None] + CONTACT_TOL)
        collision = collision_expanded if self.cfg.body.expansion else depth > -CONTACT_TOL
        return dist, dirs, depth, collision_expanded, collision

    def _clear_dir(self, dist: jax.Array, dirs: jax.Array, forward: jax.Array) -> jax.Array:
        """r_clear's longest-ray direction (2,) from ray distances (R,) and directions (R, 2).

        Only rays in the front half-plane compete: Eq. 1 pays forward motion along û_{i*}, and a
        fan wider than the paper's ±90° (``sensor.fov``) must not point r_clear backwards. The
        paper's fan has no ray behind, so the mask is built only for a wider one."""
        lo, hi = self.cfg.sensor.fov
        if lo < -math.pi / 2 - 1e-6 or hi > math.pi / 2 + 1e-6:
            dist = jnp.where(sensors.front_rays(dirs, forward), dist, -jnp.inf)
        if self.cfg.reward.clear_tie == "first":
            return dirs[jnp.argmax(dist)]
        return sensors.clear_direction(dist, dirs, forward, self.cfg.reward.clear_tie_tol)

    def _ray_frame(self, key: jax.Array, dist: jax.Array) -> jax.Array:
        """One observed ray frame (R,): noisy, sparse (``ray_dropout``), clipped and log-scaled."""
        cfg = self.cfg
        noisy = dist + randomization.ray_noise(key, cfg.sensor.n_rays, cfg.randomization)
        noisy = randomization.drop_rays(jax.random.fold_in(key, 1), noisy, cfg.sensor.ray_max, cfg.randomization)
        return sensors.log_rays(noisy, cfg.sensor)

    def _critic_obs(self, path: jax.Array, scene: Scene, pos: jax.Array, to_goal: jax.Array) -> jax.Array:
        """Observation.critic (3,) at ``pos`` (2,) m with ``to_goal`` = goal - pos (2,) m, from the
        episode's distance field ``path`` (n, n) m (all inf: the straight line, known 0). The
        path is at least the straight line: the window's nearest cell can sit past ``pos``."""
        straight = jnp.linalg.norm(to_goal)
        d = path_guide.path_distance(path, scene.half_size[0], pos - scene.origin)
        known = jnp.isfinite(d)
        return jnp.stack([jnp.where(known, jnp.maximum(d, straight), straight), straight, known.astype(jnp.float32)])

    def _first_obs(self, key: jax.Array, scene: Scene, start: jax.Array, goal: jax.Array,
                   proprio_frame: jax.Array, path: jax.Array | None = None) -> Observation:
        """The observation at reset from pose ``start`` (x, y, yaw): one noisy ray frame and
        ``proprio_frame`` repeated over their histories, and the body-frame goal (and with
        ``sensor.critic_path`` the critic's path distance over the field ``path``)."""
        cfg = self.cfg
        dist, _ = self._rays(start, scene.obstacles)
        ray_frame = self._ray_frame(key, dist)
        return Observation(
            rays=jnp.tile(ray_frame, (cfg.sensor.ray_history, 1)),
            proprio=jnp.tile(proprio_frame, (cfg.sensor.proprio_history, 1)),
            goal=sensors.world_to_body(goal - start[:2], start[2]),
            memory=jnp.zeros(progress_memory.MEMORY_SIZE) if cfg.sensor.progress_memory else None,
            visits=jnp.zeros(cfg.sensor.visit_sectors + 1) if cfg.sensor.visit_memory else None,
            critic=self._critic_obs(path, scene, start[:2], goal - start[:2]) if cfg.sensor.critic_path else None,
        )

    def _progress(self, state, pos: jax.Array, yaw_rate: jax.Array) -> "Progress":
        """Goal distance, dwell and the stuck window after a step that ends at ``pos`` (2,) m
        with yaw rate ``yaw_rate`` rad/s."""
        rc = self.cfg.reward
        to_goal = state.goal - pos
        goal_dist = jnp.linalg.norm(to_goal)
        inside = goal_dist < self.cfg.d_sigma
        step = state.step + 1
        sample = step % rc.stuck_period == 0
        pos_hist = jnp.where(sample, sensors.push_history(state.pos_hist, pos), state.pos_hist)
        yaw_rate_hist = jnp.where(sample, sensors.push_history(state.yaw_rate_hist[:, None], yaw_rate[None])[:, 0],
                                  state.yaw_rate_hist)
        stuck = jnp.max(jnp.linalg.norm(pos_hist - pos, axis=-1)) < rc.d_stuck
        return Progress(to_goal=to_goal, goal_dist=goal_dist, inside=inside,
                        dwell=termination.dwell_steps_after(state.dwell, inside), step=step,
                        pos_hist=pos_hist, yaw_rate_hist=yaw_rate_hist, stuck=stuck)

    def _episode_end(self, pr: "Progress", collision: jax.Array, fell: jax.Array | None = None):
        """(terminated, truncated): the goal termination of ``cfg.termination`` (or a fall, or a
        collision where ``cfg.terminate_on_collision``, the `abs` baseline), else the time limit."""
        cfg = self.cfg
        terminated = termination.goal_terminated(cfg.termination, pr.inside, pr.dwell, self.dwell_needed)
        if fell is not None:
            terminated = terminated | fell
        if cfg.terminate_on_collision:
            terminated = terminated | collision
        return terminated, termination.time_truncated(pr.step, self.episode_steps) & ~terminated

    def _next_obs(self, state, pr: "Progress", key: jax.Array, dist: jax.Array, proprio_frame: jax.Array,
                  yaw: jax.Array, progress: jax.Array | None = None, crumbs: jax.Array | None = None,
                  pos: jax.Array | None = None, critic: jax.Array | None = None) -> Observation:
        """The next observation: rays (noisy, log-scaled), the body-frame goal and (with
        ``progress``, the state's after this step) the progress memory and (with ``crumbs``,
        the state's after this step, and the position ``pos`` (2,) m) the visit counts
        refreshed every ``sensor.ray_period`` steps, ``proprio_frame`` pushed every step;
        ``critic`` (Observation.critic, or None) as given, every step."""
        cfg = self.cfg
        refresh = pr.step % cfg.sensor.ray_period == 0
        ray_frame = self._ray_frame(key, dist)
        memory = None
        if progress is not None:
            memory = jnp.where(refresh, progress_memory.memory_observation(progress, pr.goal_dist), state.obs.memory)
        visits = None
        if crumbs is not None:
            s = cfg.sensor
            now = visit_memory.visit_counts(crumbs, jnp.concatenate([pos, yaw[None]]), s.visit_sectors,
                                            s.visit_radius, s.visit_here)
            visits = jnp.where(refresh, now, state.obs.visits)
        return Observation(
            rays=jnp.where(refresh, sensors.push_history(state.obs.rays, ray_frame), state.obs.rays),
            proprio=sensors.push_history(state.obs.proprio, proprio_frame),
            goal=jnp.where(refresh, sensors.world_to_body(pr.to_goal, yaw), state.obs.goal),
            memory=memory,
            visits=visits,
            critic=critic,
        )

    # ------------------------------------------------------------------ step
    def physics_step(self, state: EnvState, action: jax.Array) -> tuple[EnvState, Transition]:
        """One control step (dt) without auto-reset."""
        cfg = self.cfg
        k_cmd, k_prop, k_ray, k_next = jax.random.split(state.key, 4)
        command = jnp.asarray(action, jnp.float32)
        if cfg.clip_to_safe_range:
            command = jnp.clip(command, self._safe_low, self._safe_high)
        command = jnp.clip(command, jnp.asarray(cfg.servo.cmd_low), jnp.asarray(cfg.servo.cmd_high))
        executed = command + randomization.command_noise(k_cmd, cfg.randomization)

        data = state.data
        for _ in range(cfg.physics_substeps):
            data = data.replace(qfrc_applied=self._servo_force(data, executed, state.dynamics))
            data = mjx.step(self.model, data)
        scene = self._move_obstacles(state.scene, cfg.dt)
        qpos, qvel = self._block(data.qpos, data.qvel, scene.obstacles)
        data = data.replace(qpos=qpos, qvel=qvel)

        pos, yaw = qpos[:2], qpos[2]
        v_body = sensors.world_to_body(qvel[:2], yaw)
        yaw_rate = qvel[2]
        dist, dirs, depth, collision_expanded, collision = self._footprint(qpos, scene.obstacles)
        pr = self._progress(state, pos, yaw_rate)

        forward = jnp.stack([jnp.cos(yaw), jnp.sin(yaw)])
        guide_dir = None
        if cfg.reward.guide_path:
            guide_dir = path_guide.path_direction(state.path, state.scene.half_size[0],
                                                  pos - state.scene.origin, pr.to_goal)
        inputs = RewardInputs(
            vx=v_body[0], vz=jnp.float32(0.0), forward_xy=forward,
            clear_dir_xy=self._clear_dir(dist, dirs, forward), goal_dir_xy=pr.to_goal, goal_dist=pr.goal_dist,
            collision=collision, stuck=pr.stuck, mean_yaw_rate=jnp.mean(pr.yaw_rate_hist),
            speed=jnp.linalg.norm(v_body), ang_vel_xy=jnp.zeros(2),
            joint_pos=jnp.zeros(0), joint_pos_prev=jnp.zeros(0),
            command=command, velocity=jnp.concatenate([v_body, yaw_rate[None]]),
            time_left=(self.episode_steps - pr.step).astype(jnp.float32) * cfg.dt,
            guide_dir_xy=guide_dir,
            revisits=(visit_memory.old_crumbs_near(state.crumbs, pos, cfg.reward.revisit_radius, self._revisit_skip)
                      if cfg.reward.revisit > 0.0 else 0.0),
        )
        terms = weighted_terms(inputs, cfg.reward, cfg.d_sigma, cfg.dt)
        reward = sum(terms.values())
        blowup = ~(jnp.all(jnp.isfinite(qpos)) & jnp.all(jnp.isfinite(qvel)) & jnp.isfinite(reward)) | (
            depth > cfg.blowup_depth)
        terminated, truncated = self._episode_end(pr, collision)
        progress = None
        if cfg.sensor.progress_memory:
            progress = progress_memory.update_progress(state.progress, pr.goal_dist, cfg.dt, cfg.sensor.progress_eps)
        crumbs = None
        if cfg.sensor.visit_memory:
            crumbs = jnp.where(pr.step % cfg.sensor.visit_period == 0, visit_memory.drop_crumb(state.crumbs, pos),
                               state.crumbs)
        critic = (self._critic_obs(state.path, state.scene, pos, pr.to_goal) if cfg.sensor.critic_path else None)
        obs = self._next_obs(state, pr, k_ray, dist, self._proprio(k_prop, command, v_body, yaw_rate), yaw, progress,
                             crumbs, pos, critic)
        collided = state.collided | collision_expanded
        reached = state.reached | pr.inside
        new_state = EnvState(
            data=data, scene=scene, goal=state.goal, obs=obs, prev_action=command,
            pos_hist=pr.pos_hist, yaw_rate_hist=pr.yaw_rate_hist, step=pr.step, dwell=pr.dwell,
            dynamics=state.dynamics, collided=collided, reached=reached,
            spare_scene=state.spare_scene, spare_trial=state.spare_trial, spare_fresh=state.spare_fresh,
            level=state.level, key=k_next, path=state.path, progress=progress, crumbs=crumbs,
        )
        metrics = self._task_metrics(pr, collision, collision_expanded, inputs.speed, collided, reached, blowup)
        transition = Transition(
            obs=state.obs, action=jnp.asarray(action, jnp.float32), reward=reward, next_obs=obs,
            terminated=terminated, truncated=truncated, terms=terms, metrics=metrics,
        )
        return new_state, transition

    def _task_metrics(self, pr: "Progress", collision, collision_expanded, speed, collided, reached,
                      blowup) -> dict[str, jax.Array]:
        """The per-step metrics both tiers log (float32 scalars): goal distance (m), contact of
        the scored and the expanded shape, speed (m/s), stuck, the episode's success and
        collision so far, its age (s), and whether the step blew up."""
        f32 = lambda x: x.astype(jnp.float32)
        return {
            "goal_dist": pr.goal_dist,
            "collision": f32(collision),
            "collision_expanded": f32(collision_expanded),
            "speed": speed,
            "stuck": f32(pr.stuck),
            "episode_success": f32(reached),
            "episode_collided": f32(collided),
            "episode_seconds": f32(pr.step) * self.cfg.dt,
            "n_blowups": f32(blowup),
        }

    def step(self, state: EnvState, action: jax.Array) -> tuple[EnvState, Transition]:
        """``physics_step``, then a fresh episode (in the spare room) wherever this one ended
        or blew up (``transition.metrics['n_blowups']``, see ``cut_blowup``). With
        ``scene.curriculum`` an ended episode moves the env's level (``curriculum.next_level``),
        and ``transition.metrics['curriculum_level']`` is the level before the step."""
        new_state, transition = self.physics_step(state, action)
        transition = cut_blowup(transition, state.obs, transition.metrics["n_blowups"] > 0)
        done = transition.terminated | transition.truncated
        k_reset, k_keep = jax.random.split(new_state.key)
        fresh = self.reset_to(k_reset, state.spare_scene, state.spare_trial)
        level = None
        if self.cfg.scene.curriculum:
            k_keep, k_level = jax.random.split(k_keep)
            level = curriculum.next_level(new_state.level, new_state.reached, done, self.cfg.scene.grid[0], k_level)
            transition = transition._replace(metrics={**transition.metrics,
                                                      "curriculum_level": state.level.astype(jnp.float32)})
        new_state = new_state._replace(key=k_keep)
        new_state = jax.tree.map(lambda a, b: jnp.where(done, a, b), fresh, new_state)
        return (new_state if level is None else new_state._replace(level=level)), transition
