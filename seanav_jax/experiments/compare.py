"""What the policy comparisons share (corridor case study, dynamic obstacles): named policy
sets, and rollouts of every trial of every evaluation seed with per-step trajectories.

``--policy NAME=PATH`` (repeatable) replaces the default set; PATH ``shipped`` is the
shipped policy. A default policy whose file is missing is a one-line error naming the
command that makes it; with ``--skip-missing`` its row says 'not run' instead.

``seed_trajectories`` is the evaluator's rollout (``evaluate.make_trial_runner``: seed s
acts with policy seed s % P and the keys are split the same way, so the outcomes are the
evaluator's) with the frames kept (``trajectory.make_trajectory_runner``, which scans the
evaluator's ``trial_step``).
"""
from __future__ import annotations

import functools
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from seanav_jax.config import EnvConfig, TrainConfig
from seanav_jax.envs import geometry
from seanav_jax.envs.types import Scene, Trial
from seanav_jax.experiments.cli import fail, load_policy_or_fail
from seanav_jax.experiments.evaluate import TrialOutcome
from seanav_jax.experiments.trajectory import Trajectory, make_trajectory_runner
from seanav_jax.io.policy import SHIPPED_POLICIES, SHIPPED_POLICY, policy_path

SHIPPED = "shipped"
RESERVED = ("provenance", "corridor")  # other keys of the results JSONs


class PolicySource(NamedTuple):
    """name: row label; path: the .npz; make: the command that writes it (None: none known)."""

    name: str
    path: str
    make: str | None


KNOWN = {
    "SEA-Nav": PolicySource("SEA-Nav", str(SHIPPED_POLICY), None),
    "ABS": PolicySource("ABS", "runs/baseline_abs/policy.npz",
                        "python -m seanav_jax.experiments.ablate --baseline abs"),
    "l_reg": PolicySource("l_reg", "runs/ablate_l_reg/policy.npz",
                          "python -m seanav_jax.experiments.ablate --disable l_reg"),
    "l_smth": PolicySource("l_smth", "runs/ablate_l_smth/policy.npz",
                           "python -m seanav_jax.experiments.ablate --disable l_smth"),
}


def policy_sources(specs: list[str] | None, defaults: tuple[str, ...]) -> list[PolicySource]:
    """``--policy`` values ('NAME=PATH') -> sources, or the ``defaults`` names of ``KNOWN``
    when none are given. Bad specs and repeated names exit with a one-line error."""
    if not specs:
        return [KNOWN[n] for n in defaults]
    out: list[PolicySource] = []
    for spec in specs:
        name, eq, path = spec.partition("=")
        name, path = name.strip(), path.strip()
        if not eq or not name or not path:
            fail(f"--policy {spec!r} must be NAME=PATH (PATH a policy .npz, '{SHIPPED}' or a shipped policy's name: "
                 f"{', '.join(SHIPPED_POLICIES)}), e.g. ABS=runs/baseline_abs/policy.npz")
        if name in RESERVED or "/" in name:
            fail(f"--policy {name!r}: a NAME may not contain '/' or be one of {', '.join(RESERVED)}")
        if any(s.name == name for s in out):
            fail(f"--policy {name} is given twice; each NAME once")
        path = str(SHIPPED_POLICY) if path == SHIPPED else str(policy_path(path))
        known = KNOWN.get(name)
        out.append(PolicySource(name, path, known.make if known is not None and known.path == path else None))
    return out


def load_policy_set(sources: list[PolicySource], skip_missing: bool):
    """Check every file first, then load -> [(source, (params, cfg, provenance) or None, reason)].

    A missing file exits with a one-line error unless ``skip_missing`` (then its entry is
    None and ``reason`` says why it was not run); a file that exists but does not load, or
    a policy of another tier than the base tier, always exits."""
    missing = {}
    for s in sources:
        if not Path(s.path).exists():
            how = f"make it with `{s.make}`" if s.make else "give an existing policy .npz"
            missing[s.name] = f"{s.path} does not exist; {how}"
            if not skip_missing:
                fail(f"policy {s.name}: {missing[s.name]} (or pass --skip-missing to leave it out)")
    if len(missing) == len(sources):
        fail(f"no policy to run: {'; '.join(f'{k}: {v}' for k, v in missing.items())}")
    out = []
    for s in sources:
        if s.name in missing:
            out.append((s, None, missing[s.name]))
            continue
        loaded = load_policy_or_fail(s.path)
        tier = getattr(loaded[1].env, "tier", "base")
        if tier != "base":
            fail(f"policy {s.name}: {s.path} runs on the {tier} tier; these comparisons roll out the base tier only "
                 "(experiments/trajectory.py)")
        out.append((s, loaded, ""))
    return out


# --------------------------------------------------------------------------- rollouts

@functools.lru_cache(maxsize=8)
def _seed_runner(env_cfg: EnvConfig, horizon_s: float):
    """``make_trajectory_runner`` vmapped over a leading seed axis of every argument, jitted;
    keyed by the env config alone (the rollout depends on nothing else), so policies with
    one env config share a compile."""
    return jax.jit(jax.vmap(make_trajectory_runner(TrainConfig(env=env_cfg), horizon_s)))


def seed_trajectories(params, cfg: TrainConfig, scenes: Scene, trials: Trial, seed: int = 0,
                      horizon_s: float = 20.0) -> Trajectory:
    """Every trial of every seed in one jitted call -> host Trajectory with leaves (S, N, ...).

    params: leaves (P, ...); scenes / trials: leaves (S, N, ...) (numpy or jax).
    """
    s, n = np.shape(trials.goal)[:2]
    n_policy = jax.tree.leaves(params)[0].shape[0]
    # host-side (numpy) preparation: eager jnp ops here would each compile once per shape
    p = jax.tree.map(lambda x: np.asarray(x)[np.arange(s) % n_policy], params)
    seed_keys = jax.random.split(jax.random.PRNGKey(seed), s)
    keys = np.stack([np.asarray(jax.random.split(k, n)) for k in seed_keys])  # as evaluate.make_trial_runner
    return jax.device_get(_seed_runner(cfg.env, float(horizon_s))(p, scenes, trials, keys))


def cut_trajectory(traj: Trajectory, index) -> dict:
    """Trial ``index`` (a tuple into the leading axes) of a host Trajectory, cut at its end as
    ``trajectory.trial_trajectories`` cuts: pose (k + 1, 3), command (k, 3), ... for k = steps."""
    k = int(traj.steps[index])
    one = {f: np.asarray(getattr(traj, f)[index]) for f in Trajectory._fields}
    for f in ("pose", "rays", "collision", "goal_dist"):
        one[f] = one[f][:k + 1]
    one["command"] = one["command"][:k]
    one["success"], one["steps"] = bool(one["success"]), k
    return one


def cut_all(traj: Trajectory) -> list[list[dict]]:
    """[seed][trial] ``cut_trajectory`` of a Trajectory with leaves (S, N, ...)."""
    s, n = np.shape(traj.steps)
    return [[cut_trajectory(traj, (i, j)) for j in range(n)] for i in range(s)]


def trajectory_outcome(trajs: list[list[dict]], dt: float, horizon_s: float) -> TrialOutcome:
    """The evaluator's TrialOutcome (S, N) of [seed][trial] cut trajectories: success, any
    contact of the expanded shape until the trial ended, time to goal (s; the horizon when
    none), path length (m) until the trial ended."""
    field = lambda f: np.array([[f(t) for t in row] for row in trajs])  # noqa: E731
    return TrialOutcome(
        success=field(lambda t: t["success"]), collided=field(lambda t: bool(np.any(t["collision"]))),
        time_to_goal=field(lambda t: t["steps"] * dt if t["success"] else horizon_s),
        path_length=field(lambda t: float(np.sum(np.linalg.norm(np.diff(t["pose"][:, :2], axis=0), axis=1)))))


def footprint_sdf(pose, obstacles, centers, radii):
    """Clearance (m) of a footprint of circles (centres (C, 2) in the body frame, radii (C,))
    at poses (..., 3) = x, y, yaw from ``obstacles`` (unbatched) -> (...); < 0 overlapping."""
    c, s = jnp.cos(pose[..., 2])[..., None], jnp.sin(pose[..., 2])[..., None]
    world = pose[..., None, :2] + jnp.stack([c * centers[:, 0] - s * centers[:, 1],
                                             s * centers[:, 0] + c * centers[:, 1]], -1)
    return jnp.min(geometry.scene_sdf(world, obstacles) - radii, axis=-1)
