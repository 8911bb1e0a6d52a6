"""Plots with matplotlib (no display needed): learning curves from a run's metrics.csv, trial
trajectories over their arena (paper Fig. 4) and velocity-command profiles (Fig. 6)."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np


def read_metrics(path) -> dict[str, np.ndarray]:
    """metrics.csv -> column name -> float array (rows of all seeds)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    return {k: np.array([float(r[k]) if r[k] not in ("", None) else np.nan for r in rows]) for k in rows[0]}


LEARNING_PANELS = (("reward/mean", "reward per step"), ("env/episode_success", "success rate (episodes reaching the goal)"),
                   ("env/episode_collided", "episodes with a collision"), ("loss/l_reg", "L_reg (Eq. 3)"),
                   ("loss/l_smth", "L_smth (Eq. 4)"), ("ppo/approx_kl", "approx. KL"),
                   ("loss/policy", "policy loss"), ("loss/value", "value loss"))
REQUIRED_COLUMNS = ("env_steps", "seed", "reward/mean", "env/episode_success")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png_path(out_png) -> Path:
    out_png = Path(out_png)
    if out_png.suffix.lower() != ".png":
        raise ValueError(f"{out_png}: plots are written as .png files")
    return out_png


def _save(fig, out_png, dpi: int = 90) -> Path:
    out_png = _png_path(out_png)
    fig.savefig(out_png, dpi=dpi)
    _pyplot().close(fig)
    return out_png


def plot_learning_curves(metrics_csv, out_png) -> Path:
    """Reward, success rate, collisions, the loss pieces and every reward term (one panel
    each, ``reward/r_*``) against env steps, one line per seed.

    Raises ValueError when the CSV lacks rows or any of ``REQUIRED_COLUMNS``.
    """
    _png_path(out_png)
    m = read_metrics(metrics_csv)
    missing = [c for c in REQUIRED_COLUMNS if c not in m]
    if missing:
        raise ValueError(f"{metrics_csv}: no rows or missing columns {', '.join(missing)}; "
                         f"a run's metrics.csv has {', '.join(REQUIRED_COLUMNS)}")
    plt = _pyplot()
    steps, seeds = m["env_steps"], m["seed"].astype(int)
    terms = sorted(k for k in m if k.startswith("reward/r_"))
    panels = list(LEARNING_PANELS) + [(k, f"{k.split('/')[1]} (weighted, per step)") for k in terms]
    cols = 4
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
    axes = axes.ravel()
    for ax, (key, title) in zip(axes, panels):
        if key in m:
            for s in np.unique(seeds):
                ax.plot(steps[seeds == s], m[key][seeds == s], lw=1, label=f"seed {s}")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("env steps per seed", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes[len(panels):]:
        ax.axis("off")
    axes[0].legend(fontsize=7)
    # Fixed margins (in inches, so that they hold at any row count) instead of tight_layout,
    # which measured every label of the ~20 panels and took half the plot's time.
    height = 3.0 * rows
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.5 / height, top=1 - 0.35 / height, wspace=0.28, hspace=0.6)
    return _save(fig, out_png)


# --------------------------------------------------------------------------- arenas and trials

def _scene_arrays(scene) -> dict:
    """Host arrays of one scene (no leading axis)."""
    o = scene.obstacles
    half = np.asarray(scene.half_size, np.float64)
    if half.shape != (2,):
        raise ValueError(f"plots take one scene (half_size (2,)), got half_size {half.shape}; index the batch")
    return {"center": np.asarray(o.center, np.float64), "half": np.asarray(o.half, np.float64),
            "yaw": np.asarray(o.yaw, np.float64), "circle": np.asarray(o.is_circle, bool),
            "active": np.asarray(o.active, bool), "half_size": half, "origin": np.asarray(scene.origin, np.float64)}


def draw_scene(ax, scene, color: str = "0.35") -> None:
    """Filled obstacles (walls included) of one scene on a matplotlib axis, in metres."""
    from matplotlib.patches import Circle, Polygon

    s = _scene_arrays(scene)
    for i in np.flatnonzero(s["active"]):
        c, h = s["center"][i], s["half"][i]
        if s["circle"][i]:
            ax.add_patch(Circle(c, h[0], color=color, lw=0))
        else:
            co, si = np.cos(s["yaw"][i]), np.sin(s["yaw"][i])
            local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * h
            ax.add_patch(Polygon(c + local @ np.array([[co, si], [-si, co]]), color=color, lw=0))
    lo = s["origin"] - s["half_size"] - 0.2
    hi = s["origin"] + s["half_size"] + 0.2
    ax.set_xlim(lo[0], hi[0]), ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")


def _check_trajectories(trajectories, what: str) -> None:
    if not isinstance(trajectories, (list, tuple)) or not trajectories:
        raise ValueError(f"{what} takes a non-empty list of trajectories (dicts from trajectory.trial_trajectories)")
    for i, tr in enumerate(trajectories):
        pose, command = np.asarray(tr.get("pose", [])), np.asarray(tr.get("command", []))
        if pose.ndim != 2 or pose.shape[1] != 3 or len(pose) < 1:
            raise ValueError(f"trajectory {i}: pose must be (T + 1, 3) x, y, yaw (got shape {pose.shape})")
        if command.ndim != 2 or command.shape != (len(pose) - 1, 3):
            raise ValueError(f"trajectory {i}: command must be (T, 3) with T = len(pose) - 1 = {len(pose) - 1} "
                             f"(got shape {command.shape})")
        if not (np.all(np.isfinite(pose)) and np.all(np.isfinite(command))):
            raise ValueError(f"trajectory {i}: pose and command must be finite")


def plot_trajectories(scene, trajectories, out_png, title: str = "", labels=None) -> Path:
    """Fig. 4: the arena from above with each trial's path, start (circle) and goal (star).

    scene: one Scene; trajectories: dicts with pose (T + 1, 3), goal (2,), and optional
    success / collision (T + 1,) (collision frames are marked with x); labels: one legend
    name per trajectory (default 'trial i'). Raises ValueError on bad input.
    """
    _png_path(out_png)
    _check_trajectories(trajectories, "plot_trajectories")
    if labels is not None and len(labels) != len(trajectories):
        raise ValueError(f"labels: {len(labels)} given for {len(trajectories)} trajectories")
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 6))
    draw_scene(ax, scene)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, tr in enumerate(trajectories):
        c = colors[i % len(colors)]
        pose, goal = np.asarray(tr["pose"]), np.asarray(tr["goal"], np.float64).reshape(2)
        ok = tr.get("success")
        name = f"trial {i}" if labels is None else labels[i]
        label = name + ("" if ok is None else (" (reached)" if ok else " (timeout)"))
        ax.plot(pose[:, 0], pose[:, 1], color=c, lw=1.6, label=label)
        ax.plot(*pose[0, :2], "o", color=c, ms=7, mec="k")
        ax.plot(*goal, "*", color=c, ms=14, mec="k")
        hit = np.asarray(tr.get("collision", np.zeros(len(pose), bool)), bool)
        if hit.any():
            ax.plot(pose[hit, 0], pose[hit, 1], "x", color="red", ms=5)
    ax.set_xlabel("x (m)"), ax.set_ylabel("y (m)")
    ax.set_title(title or "trajectories (o start, * goal, x contact of the expanded shape)", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return _save(fig, out_png, dpi=110)


def plot_velocity_profiles(trajectories, out_png, dt: float = 0.02, labels=None, title: str = "") -> Path:
    """Fig. 6: the commands cx, cy (m/s) and cyaw (rad/s) against the control step, one line
    per trajectory (dicts with command (T, 3)); ``dt`` s per step labels the top axis."""
    _png_path(out_png)
    _check_trajectories(trajectories, "plot_velocity_profiles")
    if labels is not None and len(labels) != len(trajectories):
        raise ValueError(f"labels: {len(labels)} given for {len(trajectories)} trajectories")
    if not dt > 0:
        raise ValueError(f"dt must be positive seconds per step (got {dt})")
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    names = (("cx (m/s)", 0), ("cy (m/s)", 1), ("cyaw (rad/s)", 2))
    for i, tr in enumerate(trajectories):
        cmd = np.asarray(tr["command"])
        label = labels[i] if labels is not None else f"trial {i}"
        for ax, (_, j) in zip(axes, names):
            ax.plot(np.arange(len(cmd)), cmd[:, j], lw=1.2, label=label)
    for ax, (name, _) in zip(axes, names):
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel(f"step ({dt:g} s each)")
    axes[0].set_title(title or "velocity commands (policy mean)", fontsize=9)
    axes[0].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return _save(fig, out_png)
