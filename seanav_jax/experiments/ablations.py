"""The paper's Table 1 ablations as config changes (never code branches).

Each name maps to the dotted-field changes that turn one piece of SEA-Nav off.
"""
from __future__ import annotations

from seanav_jax.config import TrainConfig, replace

ABLATIONS: dict[str, tuple[str, dict]] = {
    "r_guide": ("no goal-guidance reward (Table 1a)", {"env.reward.guide": 0.0}),
    "r_clear": ("no clear-path exploration reward (Table 1a)", {"env.reward.clear": 0.0}),
    "r_stuck": ("no stuck penalty (Table 1a)", {"env.reward.stuck": 0.0}),
    "goal_dwell": ("immediate reset on reaching the goal (Table 1b)", {"env.termination": "immediate"}),
    "fixed_timeout": ("episodes end only at the 60 s timeout (Table 1b)", {"env.termination": "fixed_timeout"}),
    "l_reg": ("Eq. 3 replaced by hard clipping of the command (Table 1c, §4.3)",
              {"ppo.action_loss.reg_coef": 0.0, "env.clip_to_safe_range": True}),
    "l_smth": ("no Lipschitz smoothness loss, Eq. 4 (Table 1c)", {"ppo.action_loss.smth_coef": 0.0}),
    "proprio": ("no proprioceptive input (Table 1d)", {"env.sensor.use_proprio": False}),
    "history": ("no history encoding: only the current frame (Table 1d)",
                {"env.sensor.ray_history": 1, "env.sensor.proprio_history": 1}),
    "expansion": ("collision shape not enlarged (Table 1e)", {"env.body.expansion": False}),
}


def apply_ablations(cfg: TrainConfig, names) -> TrainConfig:
    """``cfg`` with every named ablation applied; unknown names raise ValueError listing valid ones."""
    changes: dict = {}
    for name in names:
        if name not in ABLATIONS:
            raise ValueError(f"unknown ablation {name!r}; valid: {', '.join(ABLATIONS)}")
        for key, value in ABLATIONS[name][1].items():
            if key in changes and changes[key] != value:
                raise ValueError(f"ablations conflict on {key}: {names}")
            changes[key] = value
    return replace(cfg, **changes) if changes else cfg
