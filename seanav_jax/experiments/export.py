"""Export a policy for deployment: the actor's weights, a NumPy-only inference module, and
an ONNX model (when the ``onnx`` package is installed).

    python -m seanav_jax.experiments.export --out deploy/seanav_base

DIR receives
  policy_weights.npz  one seed's actor weights and the sensor / command settings, no pickles;
  seanav_policy.py    imports only numpy: ``Controller.load(DIR / "policy_weights.npz")``
                      keeps the ray (10 Hz) and proprio (50 Hz) histories and maps raw ray
                      distances (m), proprio and goal to the command (cx, cy, cyaw), keeping
                      the progress memory and the visit memory's breadcrumbs too for a
                      policy trained with them (the latter from an odometry pose);
  policy.onnx         the actor on already-stacked, log-scaled observations (and the memories,
                      inputs "memory" (N, 2) and "visits" (N, K + 1), for such a policy);
                      outputs the mean and the saturated command;
  export.json         what was exported, from which policy file, and the provenance.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import jax
import numpy as np

from seanav_jax.config import ActionLossConfig, TrainConfig
from seanav_jax.deploy import numpy_policy
from seanav_jax.experiments.cli import ArgumentParser, fail, load_policy_or_fail
from seanav_jax.io.checkpoint import atomic_write_bytes
from seanav_jax.io.policy import POLICY_HELP, SHIPPED_POLICY
from seanav_jax.io.provenance import provenance

WEIGHTS, MODULE, ONNX, MANIFEST = "policy_weights.npz", "seanav_policy.py", "policy.onnx", "export.json"


def command_range(cfg: TrainConfig) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) (3,) of the command the env executes: the physical saturation, tightened to
    Eq. 3's safe range where the config hard-clips to it (the l_reg ablation)."""
    low = np.asarray(cfg.env.servo.cmd_low, np.float32)
    high = np.asarray(cfg.env.servo.cmd_high, np.float32)
    if cfg.env.clip_to_safe_range:
        safe = ActionLossConfig()
        low, high = np.maximum(low, safe.a_min), np.minimum(high, safe.a_max)
    return low.astype(np.float32), high.astype(np.float32)


def deployment_arrays(params, cfg: TrainConfig, seed: int = 0) -> dict[str, np.ndarray]:
    """Flat arrays of seed ``seed``'s actor (params leaves (S, ...)) and the settings the
    NumPy module reads (keys as in ``numpy_policy.Policy``)."""
    actor = jax.tree.map(lambda x: np.asarray(x[seed], np.float32), jax.device_get(params["actor"]))
    s = cfg.env.sensor
    low, high = command_range(cfg)
    out = {"format": np.array(numpy_policy.FORMAT)}
    for part in numpy_policy.PARTS:
        out[f"actor/{part}/layers"] = np.array(len(actor[part]))
        for i, layer in enumerate(actor[part]):
            out[f"actor/{part}/{i}/w"], out[f"actor/{part}/{i}/b"] = layer["w"], layer["b"]
    out.update({
        "sensor/n_rays": np.array(s.n_rays), "sensor/fov": np.asarray(s.fov, np.float32),
        "sensor/ray_min": np.array(s.ray_min), "sensor/ray_max": np.array(s.ray_max),
        "sensor/ray_period": np.array(s.ray_period), "sensor/ray_history": np.array(s.ray_history),
        "sensor/proprio_history": np.array(s.proprio_history), "sensor/use_proprio": np.array(s.use_proprio),
        "sensor/progress_memory": np.array(s.progress_memory), "sensor/progress_eps": np.array(s.progress_eps),
        "sensor/visit_memory": np.array(s.visit_memory), "sensor/visit_sectors": np.array(s.visit_sectors),
        "sensor/visit_radius": np.array(s.visit_radius), "sensor/visit_here": np.array(s.visit_here),
        "sensor/visit_period": np.array(s.visit_period), "sensor/visit_slots": np.array(s.visit_slots),
        "control/dt": np.array(cfg.env.dt), "control/policy_period": np.array(cfg.env.policy_period),
        "command/low": low, "command/high": high,
    })
    return out


def _npz_bytes(arrays: dict) -> bytes:
    import io

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def onnx_available() -> bool:
    try:
        import onnx  # noqa: F401
    except ImportError:
        return False
    return True


def export_policy(params, cfg: TrainConfig, out_dir, seed: int = 0, with_onnx: bool | None = None,
                  manifest: dict | None = None) -> list[Path]:
    """Write the deployment files of seed ``seed`` into ``out_dir``; returns their paths.

    ``with_onnx`` None means: when ``onnx`` is importable. Each file is written atomically.
    """
    out_dir = Path(out_dir)
    arrays = deployment_arrays(params, cfg, seed)
    with_onnx = onnx_available() if with_onnx is None else with_onnx
    files = {WEIGHTS: _npz_bytes(arrays), MODULE: Path(numpy_policy.__file__).read_bytes()}
    if with_onnx:
        from seanav_jax.deploy.onnx_graph import actor_model

        files[ONNX] = actor_model(arrays).SerializeToString()
    elif (out_dir / ONNX).exists():
        (out_dir / ONNX).unlink()  # a stale graph of an earlier export would not match these weights
    info = {"format": numpy_policy.FORMAT, "files": sorted(files) + [MANIFEST], "policy_seed": seed,
            "inputs": {"ray_distances_m": [cfg.env.sensor.n_rays], "proprio": [12], "goal_xy_body": [2]},
            "output": "command (cx m/s, cy m/s, cyaw rad/s), saturated",
            # the Controller holds the command between decisions; an ONNX caller must hold it too
            "control_dt_s": cfg.env.dt, "decide_every_control_steps": cfg.env.policy_period,
            "onnx_inputs": {"rays": ["N", cfg.env.sensor.ray_history, cfg.env.sensor.n_rays],
                            "proprio": ["N", cfg.env.sensor.proprio_history, 12], "goal": ["N", 2]},
            **(manifest or {})}
    files[MANIFEST] = (json.dumps(info, indent=1) + "\n").encode()
    paths = []
    for name, data in files.items():
        atomic_write_bytes(out_dir / name, data)
        paths.append(out_dir / name)
    return paths


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m seanav_jax.experiments.export", description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", default=str(SHIPPED_POLICY), help=POLICY_HELP)
    p.add_argument("--out", required=True, metavar="DIR", help="directory to write the deployment files into")
    p.add_argument("--policy-seed", type=int, default=0, help="which of the policy's seeds to export (default 0)")
    p.add_argument("--no-onnx", action="store_true", help="skip policy.onnx even when onnx is installed")
    p.add_argument("--overwrite", action="store_true", help="write into a non-empty --out directory")
    return p


def main(argv=None) -> int:
    t0 = time.time()
    args = build_parser().parse_args(argv)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        fail(f"--out {out} is a file; give a directory")
    if out.is_dir() and any(out.iterdir()) and not args.overwrite:
        fail(f"--out {out} exists and is not empty; pass --overwrite to replace the export files in it")
    params, cfg, prov = load_policy_or_fail(args.policy, args.policy_seed)
    manifest = {"policy": str(args.policy), "policy_provenance": prov, "provenance": provenance(time.time() - t0)}
    paths = export_policy(params, cfg, out, args.policy_seed, with_onnx=False if args.no_onnx else None,
                          manifest=manifest)
    if not args.no_onnx and not onnx_available():
        print("onnx is not installed: skipped policy.onnx (pip install 'seanav_jax[onnx]')")
    for p in paths:
        print(f"wrote {p} ({p.stat().st_size / 1e3:.1f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
