"""Starting a memory network from a policy trained without the memory.

The progress memory (``sensor.progress_memory``) and the visit memory (``sensor.visit_memory``)
add their features at the end of each MLP's input (``networks.encode``), and the critic's
path distance (``sensor.critic_path``) after them in the critic's. ``add_memory_inputs``
gives a policy file's first MLP layers zero rows for them, so the network computes exactly
what the file's did until training on (``train --init-policy``) teaches it to use them.
"""
from __future__ import annotations

import numpy as np


def add_memory_inputs(params: dict, n_new: int, nets: tuple[str, ...] = ("actor", "critic")) -> dict:
    """Seed-stacked policy params (leaves (S, ...)) whose MLPs in ``nets`` take ``n_new`` more
    inputs, appended last with zero weights (``nets=("critic",)`` for ``sensor.critic_path``'s
    3, which only the critic reads). Nothing else changes."""
    out = dict(params)
    for net_name in nets:
        net = dict(params[net_name])
        mlp = [dict(layer) for layer in net["mlp"]]
        w = np.asarray(mlp[0]["w"])
        mlp[0]["w"] = np.concatenate([w, np.zeros((w.shape[0], n_new, w.shape[2]), w.dtype)], axis=1)
        net["mlp"] = mlp
        out[net_name] = net
    return out
