"""The actor as an ONNX graph, written node by node with ``onnx.helper`` from exported weights.

Inputs (float32, batch N free): ``rays`` (N, H_rho, R) log-scaled ray history, ``proprio``
(N, H_i, 12), ``goal`` (N, 2) m, and for a policy trained with the progress memory ``memory``
(N, 2) = (m behind the best goal distance, s since), and for one trained with the visit memory
``visits`` (N, K + 1) crumb counts; newest frames last, exactly the env's Observation.
Outputs: ``mean`` (N, 3), the policy's mean command, and ``command`` (N, 3), the same
clipped to the robot's command range. The histories are the caller's job here (the NumPy
module's Controller keeps them).
"""
from __future__ import annotations

import numpy as np

from seanav_jax.deploy.numpy_policy import GOAL_EPS

OPSET = 17
IR_VERSION = 8  # readable by onnxruntime releases from 1.10 on


def actor_model(arrays: dict):
    """An ``onnx.ModelProto`` of the actor in the exported weights ``arrays`` (see export.py)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    nodes, inits = [], []

    def const(name, value, dtype=np.float32):
        inits.append(numpy_helper.from_array(np.asarray(value, dtype), name))
        return name

    def node(op, inputs, output, **attrs):
        nodes.append(helper.make_node(op, inputs, [output], name=output, **attrs))
        return output

    def mlp(part, x):
        n = int(np.asarray(arrays[f"actor/{part}/layers"]))
        for i in range(n):
            w = const(f"{part}.{i}.w", arrays[f"actor/{part}/{i}/w"])
            b = const(f"{part}.{i}.b", arrays[f"actor/{part}/{i}/b"])
            x = node("Add", [node("MatMul", [x, w], f"{part}.{i}.matmul"), b], f"{part}.{i}.add")
            if i < n - 1:
                x = node("Elu", [x], f"{part}.{i}.elu", alpha=1.0)
        return x

    h_rho = int(np.asarray(arrays["sensor/ray_history"]))
    h_i = int(np.asarray(arrays["sensor/proprio_history"]))
    n_rays = int(np.asarray(arrays["sensor/n_rays"]))
    z_rho = mlp("ray_encoder", node("Flatten", ["rays"], "rays_flat", axis=1))
    z_i = mlp("proprio_encoder", node("Flatten", ["proprio"], "proprio_flat", axis=1))
    ray_now = node("Gather", ["rays", const("ray_newest_index", h_rho - 1, np.int64)], "rays_newest", axis=1)
    prop_now = node("Gather", ["proprio", const("proprio_newest_index", h_i - 1, np.int64)], "proprio_newest", axis=1)
    sq = node("ReduceSum", [node("Mul", ["goal", "goal"], "goal_sq"), const("last_axis", [-1], np.int64)],
              "goal_sq_sum", keepdims=1)
    dist = node("Sqrt", [node("Max", [sq, const("goal_eps_sq", GOAL_EPS**2)], "goal_sq_floor")], "goal_dist")
    direction = node("Div", ["goal", dist], "goal_dir")
    log_dist = node("Log", [node("Add", [dist, const("one", 1.0)], "goal_dist_p1")], "goal_log1p")
    parts = [z_rho, z_i, ray_now, prop_now, direction, log_dist]
    memory = "sensor/progress_memory" in arrays and bool(np.asarray(arrays["sensor/progress_memory"]))
    if memory:  # (log1p(m behind the best goal distance), s since / 10)
        behind = node("Gather", ["memory", const("memory_behind_index", [0], np.int64)], "memory_behind", axis=1)
        since = node("Gather", ["memory", const("memory_since_index", [1], np.int64)], "memory_since", axis=1)
        parts += [node("Log", [node("Add", [behind, const("one_m", 1.0)], "memory_behind_p1")], "memory_log1p"),
                  node("Mul", [since, const("tenth", 0.1)], "memory_since_scaled")]
    visits = "sensor/visit_memory" in arrays and bool(np.asarray(arrays["sensor/visit_memory"]))
    if visits:  # log1p(max(counts, 0))
        floor = node("Max", ["visits", const("zero_crumbs", 0.0)], "visits_floor")
        parts.append(node("Log", [node("Add", [floor, const("one_crumb", 1.0)], "visits_p1")], "visits_log1p"))
    feats = node("Concat", parts, "features", axis=-1)
    mean = node("Identity", [mlp("mlp", feats)], "mean")
    low = const("command_low", arrays["command/low"])
    high = const("command_high", arrays["command/high"])
    node("Min", [node("Max", [mean, low], "command_floor"), high], "command")

    f32 = TensorProto.FLOAT
    graph = helper.make_graph(
        nodes, "seanav_actor",
        inputs=[helper.make_tensor_value_info("rays", f32, ["N", h_rho, n_rays]),
                helper.make_tensor_value_info("proprio", f32, ["N", h_i, 12]),
                helper.make_tensor_value_info("goal", f32, ["N", 2])]
        + ([helper.make_tensor_value_info("memory", f32, ["N", 2])] if memory else [])
        + ([helper.make_tensor_value_info("visits", f32, ["N", int(np.asarray(arrays["sensor/visit_sectors"])) + 1])]
           if visits else []),
        outputs=[helper.make_tensor_value_info("mean", f32, ["N", 3]),
                 helper.make_tensor_value_info("command", f32, ["N", 3])],
        initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="seanav_jax")
    model.ir_version = IR_VERSION
    onnx.checker.check_model(model)
    return model
