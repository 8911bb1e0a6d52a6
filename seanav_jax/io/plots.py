"""Learning-curve plots from a run's metrics.csv (matplotlib, no display needed)."""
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


def plot_learning_curves(metrics_csv, out_png) -> Path:
    """Reward, success rate, each reward term and the loss pieces against env steps, per seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = read_metrics(metrics_csv)
    steps, seeds = m["env_steps"], m["seed"].astype(int)
    panels = [("reward/mean", "reward per step"), ("env/episode_success", "episode success"),
              ("env/episode_collided", "episodes with a collision"), ("loss/l_reg", "L_reg (Eq. 3)"),
              ("loss/l_smth", "L_smth (Eq. 4)"), ("ppo/approx_kl", "approx. KL")]
    terms = sorted(k for k in m if k.startswith("reward/r_"))
    fig, axes = plt.subplots(3, 3, figsize=(13, 10))
    axes = axes.ravel()
    for ax, (key, title) in zip(axes, panels):
        if key in m:
            for s in np.unique(seeds):
                ax.plot(steps[seeds == s], m[key][seeds == s], lw=1, label=f"seed {s}")
        ax.set_title(title)
        ax.set_xlabel("env steps per seed")
    ax = axes[6]
    for key in terms:
        sel = seeds == seeds.min()
        ax.plot(steps[sel], m[key][sel], lw=1, label=key.split("/")[1])
    ax.set_title("reward terms (seed 0, per step)")
    ax.legend(fontsize=7)
    for key, ax in zip(("loss/policy", "loss/value"), axes[7:]):
        if key in m:
            for s in np.unique(seeds):
                ax.plot(steps[seeds == s], m[key][seeds == s], lw=1)
        ax.set_title(key)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    out_png = Path(out_png)
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return out_png
