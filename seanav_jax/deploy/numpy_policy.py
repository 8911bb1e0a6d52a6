"""SEA-Nav policy inference with NumPy alone (no JAX): the actor of Fig. 2 and the sensor
histories it expects. ``python -m seanav_jax.experiments.export`` copies this file next to
the weights it writes (``policy_weights.npz``).

    from seanav_policy import Controller
    ctrl = Controller.load("policy_weights.npz")
    ctrl.reset()                        # at the start of every episode
    while running:                      # every control step, dt = ctrl.policy.dt (20 ms)
        proprio = ctrl.proprio_frame(gravity_body, lin_vel_body, ang_vel_body)
        cx, cy, cyaw = ctrl.act(ray_distances_m, proprio, goal_xy_body)

Inputs of ``act`` (robot frame: x forward, y left, z up):
  ray_distances_m: (n_rays,) raw ray distances in metres, evenly spaced over the bearings
    policy.fov, right to left (seanav_base: 31 over -pi/2 .. pi/2; seanav_fan, seanav_detour: 61 over
    -pi .. pi);
  proprio: (12,) = gravity direction (3), previous command (3), linear velocity (3, m/s),
    angular velocity (3, rad/s);
  goal_xy_body: (2,) m, the goal relative to the robot.
A policy trained with the progress memory (``policy.progress_memory``) also reads how far the
robot is behind its least goal distance of the episode and the time since that distance last
fell by more than ``policy.progress_eps`` m; the controller keeps both from the goal inputs.
A policy trained with the visit memory (``policy.visit_memory``) also reads how many of the
episode's breadcrumbs lie around the robot by sector; pass ``act(..., pose=(x, y, yaw))``,
the odometry pose (m, rad) in any frame fixed for the episode, and the controller drops the
crumbs (every ``visit_period`` calls) and counts them.
It returns the command (cx m/s, cy m/s, cyaw rad/s), saturated to the robot's range.

Timing as in training: proprio frames enter a history every call (50 Hz); ray frames and
the goal are taken every ``ray_period``-th call (10 Hz), starting with the first call after
``reset``, and held in between; the first call fills every history slot with its frame.
Rays are clipped to [ray_min, ray_max] m and log-scaled. A policy trained to decide every
``policy.policy_period`` control steps (1 for the shipped ones) computes its command on the
first call and every policy_period-th after it, and returns the same command in between.
"""
import numpy as np

FORMAT = "seanav-numpy-policy/1"
GOAL_EPS = 1e-6  # m, floor of |goal| in the direction features
SINCE_CAP = 30.0  # s, the progress memory's clock stops here
FAR = 1.0e4  # m, an empty breadcrumb slot
PARTS = ("ray_encoder", "proprio_encoder", "mlp")


def elu(x):
    """ELU with alpha 1."""
    return np.where(x > 0, x, np.expm1(np.minimum(x, 0)))


def mlp(layers, x):
    """ELU after every (w, b) layer but the last. x: (..., n_in) -> (..., n_out)."""
    for w, b in layers[:-1]:
        x = elu(x @ w + b)
    w, b = layers[-1]
    return x @ w + b


def goal_features(goal):
    """(..., 2) m -> (..., 3) = (goal / max(|goal|, 1e-6), log1p(|goal|))."""
    dist = np.sqrt(np.maximum(np.sum(goal * goal, axis=-1, keepdims=True), GOAL_EPS**2))
    return np.concatenate([goal / dist, np.log1p(dist)], axis=-1)


def memory_features(memory):
    """(..., 2) = (m behind the best goal distance, s since) -> (..., 2) = (log1p(m), s / 10)."""
    return np.concatenate([np.log1p(memory[..., :1]), memory[..., 1:] / 10.0], axis=-1)


def visit_features(visits):
    """(..., K + 1) crumb counts -> (..., K + 1) log1p(max(counts, 0))."""
    return np.log1p(np.maximum(visits, 0.0))


def visit_counts(crumbs, pose, sectors, radius, here):
    """(K + 1,) crumbs (M, 2) m within ``radius`` of pose (x, y, yaw) per sector around the
    heading (sector k centred on the bearing -pi + 2 pi k / K), and those within ``here``, last."""
    rel = np.asarray(crumbs, np.float32) - np.asarray(pose[:2], np.float32)
    dist = np.linalg.norm(rel, axis=-1)
    bearing = np.arctan2(rel[:, 1], rel[:, 0]) - np.float32(pose[2])
    width = 2.0 * np.pi / sectors
    sector = np.mod(np.floor((bearing + np.pi + 0.5 * width) / width), sectors).astype(int)
    ring = (dist < radius) & (dist >= here)
    counts = np.bincount(sector[ring], minlength=sectors).astype(np.float32)
    return np.concatenate([counts, [np.float32(np.sum(dist < here))]]).astype(np.float32)


class Policy:
    """The actor's weights and the sensor settings it was trained with."""

    def __init__(self, arrays):
        def scalar(k, kind=float):
            return kind(np.asarray(arrays[k]).reshape(()))

        fmt = str(np.asarray(arrays["format"]))
        if fmt != FORMAT:
            raise ValueError(f"weights format {fmt!r}; this module reads {FORMAT!r}")
        self.layers = {}
        for part in PARTS:
            n = scalar(f"actor/{part}/layers", int)
            self.layers[part] = [(np.asarray(arrays[f"actor/{part}/{i}/w"], np.float32),
                                  np.asarray(arrays[f"actor/{part}/{i}/b"], np.float32)) for i in range(n)]
        self.n_rays = scalar("sensor/n_rays", int)
        self.fov = tuple(float(v) for v in np.asarray(arrays["sensor/fov"]).reshape(2))  # rad, first and last ray
        self.ray_min, self.ray_max = scalar("sensor/ray_min"), scalar("sensor/ray_max")
        self.ray_period = scalar("sensor/ray_period", int)
        self.ray_history = scalar("sensor/ray_history", int)
        self.proprio_history = scalar("sensor/proprio_history", int)
        self.use_proprio = scalar("sensor/use_proprio", bool)
        # files exported before the progress memory existed have no such key
        self.progress_memory = "sensor/progress_memory" in arrays and scalar("sensor/progress_memory", bool)
        self.progress_eps = scalar("sensor/progress_eps") if self.progress_memory else 0.0
        self.visit_memory = "sensor/visit_memory" in arrays and scalar("sensor/visit_memory", bool)
        if self.visit_memory:
            self.visit_sectors = scalar("sensor/visit_sectors", int)
            self.visit_radius, self.visit_here = scalar("sensor/visit_radius"), scalar("sensor/visit_here")
            self.visit_period, self.visit_slots = scalar("sensor/visit_period", int), scalar("sensor/visit_slots", int)
        self.dt = scalar("control/dt")
        # control steps per decision; files exported before env.policy_period existed decide every step
        self.policy_period = scalar("control/policy_period", int) if "control/policy_period" in arrays else 1
        self.command_low = np.asarray(arrays["command/low"], np.float32)
        self.command_high = np.asarray(arrays["command/high"], np.float32)

    @classmethod
    def load(cls, path):
        with np.load(path, allow_pickle=False) as z:
            return cls({k: z[k] for k in z.files})

    def log_rays(self, distances):
        """log(clip(d, ray_min, ray_max)) for raw distances (..., R) in metres."""
        return np.log(np.clip(np.asarray(distances, np.float32), self.ray_min, self.ray_max))

    def mean(self, rays, proprio, goal, memory=None, visits=None):
        """The policy's mean command (..., 3) from stacked observations, newest frame last:
        rays (..., H_rho, R) log-scaled, proprio (..., H_i, 12), goal (..., 2) m, with the
        progress memory memory (..., 2) = (m behind the best goal distance, s since), and
        with the visit memory visits (..., K + 1) crumb counts."""
        if self.progress_memory and memory is None:
            raise ValueError("this policy reads the progress memory: pass memory (..., 2) = (m behind the best, s since)")
        if self.visit_memory and visits is None:
            raise ValueError(f"this policy reads the visit memory: pass visits (..., {self.visit_sectors + 1}) crumb counts")
        rays, proprio, goal = (np.asarray(a, np.float32) for a in (rays, proprio, goal))
        flat = lambda x: x.reshape(x.shape[:-2] + (x.shape[-2] * x.shape[-1],))
        z_rho = mlp(self.layers["ray_encoder"], flat(rays))
        z_i = mlp(self.layers["proprio_encoder"], flat(proprio))
        parts = [z_rho, z_i, rays[..., -1, :], proprio[..., -1, :], goal_features(goal)]
        if self.progress_memory:
            parts.append(memory_features(np.asarray(memory, np.float32)))
        if self.visit_memory:
            parts.append(visit_features(np.asarray(visits, np.float32)))
        return mlp(self.layers["mlp"], np.concatenate(parts, axis=-1))

    def saturate(self, command):
        """The command the robot executes: clipped to [command_low, command_high]."""
        return np.clip(command, self.command_low, self.command_high)


class RingBuffer:
    """The last H frames of D values; ``ordered()`` returns them oldest first, (H, D)."""

    def __init__(self, frames, size):
        self.data = np.zeros((frames, size), np.float32)
        self.next = 0  # slot the next frame overwrites (the oldest one)

    def fill(self, frame):
        self.data[:] = frame
        self.next = 0

    def push(self, frame):
        self.data[self.next] = frame
        self.next = (self.next + 1) % self.data.shape[0]

    def ordered(self):
        return self.data[(self.next + np.arange(self.data.shape[0])) % self.data.shape[0]]


class Controller:
    """The policy with its own ray, proprio and goal histories; call ``act`` every dt."""

    def __init__(self, policy):
        self.policy = policy
        self.rays = RingBuffer(policy.ray_history, policy.n_rays)
        self.proprio = RingBuffer(policy.proprio_history, 12)
        self.reset()

    @classmethod
    def load(cls, path):
        return cls(Policy.load(path))

    def reset(self):
        """Start a new episode: the next ``act`` fills the histories; previous command zero."""
        self.calls = 0
        self.goal = np.zeros(2, np.float32)
        self.last_command = np.zeros(3, np.float32)
        self.best = np.float32(0.0)  # m, the least goal distance (progress memory)
        self.since = np.float32(0.0)  # s since it last fell by more than progress_eps
        self.memory = np.zeros(2, np.float32)
        if self.policy.visit_memory:
            self.crumbs = np.full((self.policy.visit_slots, 2), FAR, np.float32)
            self.visits = np.zeros(self.policy.visit_sectors + 1, np.float32)

    def proprio_frame(self, gravity, lin_vel, ang_vel):
        """The 12-d frame from gravity (3), linear (3, m/s) and angular velocity (3, rad/s),
        with this controller's previous (saturated) command."""
        return np.concatenate([np.asarray(gravity, np.float32), self.last_command,
                               np.asarray(lin_vel, np.float32), np.asarray(ang_vel, np.float32)])

    def observation(self):
        """The stacked observation the policy sees now: rays (H_rho, R), proprio (H_i, 12), goal (2,),
        with the progress memory memory (2,), and with the visit memory visits (K + 1,)."""
        obs = (self.rays.ordered(), self.proprio.ordered(), self.goal.copy())
        if self.policy.progress_memory:
            obs += (self.memory.copy(),)
        if self.policy.visit_memory:
            obs += (self.visits.copy(),)
        return obs

    def _update_progress(self, goal_dist):
        """The best goal distance and the clock after this call's goal_dist (m)."""
        if goal_dist < self.best - np.float32(self.policy.progress_eps):
            self.best, self.since = goal_dist, np.float32(0.0)
        else:
            self.since = np.minimum(self.since + np.float32(self.policy.dt), np.float32(SINCE_CAP))

    def _update_visits(self, pose):
        """Drop a crumb at pose (x, y, yaw) every visit_period calls; count them at the 10 Hz refresh."""
        p = self.policy
        if self.calls % p.visit_period == 0:
            self.crumbs = np.concatenate([self.crumbs[1:], np.asarray(pose[:2], np.float32)[None]])
        if self.calls % p.ray_period == 0:
            self.visits = visit_counts(self.crumbs, pose, p.visit_sectors, p.visit_radius, p.visit_here)

    def act(self, ray_distances, proprio, goal, pose=None):
        """Update the histories with this step's inputs (and with the visit memory the odometry
        pose (3,) = (x m, y m, yaw rad)); return the command (3,)."""
        p = self.policy
        if p.visit_memory and pose is None:
            raise ValueError("this policy reads the visit memory: pass pose=(x, y, yaw), the odometry pose (m, rad)")
        frame = np.asarray(proprio, np.float32) if p.use_proprio else np.zeros(12, np.float32)
        goal = np.asarray(goal, np.float32)
        goal_dist = np.sqrt(np.sum(goal * goal, dtype=np.float32))
        if self.calls == 0:
            self.rays.fill(p.log_rays(ray_distances))
            self.proprio.fill(frame)
            self.goal = goal.copy()
            self.best, self.since = goal_dist, np.float32(0.0)
            self.memory = np.zeros(2, np.float32)
        else:
            self.proprio.push(frame)
            self._update_progress(goal_dist)
            if self.calls % p.ray_period == 0:
                self.rays.push(p.log_rays(ray_distances))
                self.goal = goal.copy()
                self.memory = np.array([max(goal_dist - self.best, 0.0), self.since], np.float32)
            if p.visit_memory:
                self._update_visits(np.asarray(pose, np.float32))
        self.calls += 1
        if (self.calls - 1) % p.policy_period:  # between decisions the last command is held
            return self.last_command.copy()
        mean = p.mean(self.rays.ordered(), self.proprio.ordered(), self.goal,
                      memory=self.memory if p.progress_memory else None,
                      visits=self.visits if p.visit_memory else None)
        self.last_command = p.saturate(mean).astype(np.float32)
        return self.last_command.copy()
