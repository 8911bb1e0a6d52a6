"""Checkpoints of a pytree (a TrainState) as ``.npz`` with a JSON sidecar.

Layout under ``run_dir/checkpoints/``:
  ckpt_<step:09d>.npz    leaves ``leaf_00000`` ... in ``jax.tree.leaves`` order
  ckpt_<step:09d>.json   {"format", "step", "sha256" of the .npz bytes, "treedef", "leaves": [shape, dtype, key_impl]}
Both are written atomically (temp file in the same dir, flush + fsync, os.replace), the .npz
first: a checkpoint counts only once its .json exists and the checksum matches, so a crash
mid-write leaves the previous checkpoint as the latest good one. Typed PRNG keys are stored
as their key data and re-wrapped on load.

Test hook: with ``SEANAV_TEST_STALL_WRITE=<file name>`` in the environment, the atomic write
of that file stalls (for an hour) after half its bytes are in the temp file, so that a test
can SIGKILL the process in the middle of a checkpoint write (tests/test_crash.py).
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import re
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

CHECKPOINT_DIR = "checkpoints"
FORMAT = 1
_NAME = re.compile(r"^ckpt_(\d+)\.npz$")
_TMP = re.compile(r"^\.ckpt_\d+\.(npz|json)\..*\.tmp$")
_ADDRESS = re.compile(r" at 0x[0-9a-fA-F]+")
STALL_ENV = "SEANAV_TEST_STALL_WRITE"
_UMASK = os.umask(0)
os.umask(_UMASK)


def checkpoint_dir(run_dir) -> Path:
    return Path(run_dir) / CHECKPOINT_DIR


def checkpoint_path(run_dir, step: int) -> Path:
    """Path of the .npz of ``step`` (its sidecar: ``.with_suffix('.json')``)."""
    return checkpoint_dir(run_dir) / f"ckpt_{step:09d}.npz"


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: temp file in the same dir, fsync, os.replace."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the file the usual permissions
        with os.fdopen(fd, "wb") as f:
            if os.environ.get(STALL_ENV) == path.name:
                f.write(data[: len(data) // 2])
                f.flush()
                time.sleep(3600.0)
                data = data[len(data) // 2:]
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    try:  # make the rename itself durable
        dfd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass


def treedef_text(treedef) -> str:
    """The tree structure as text, without the memory addresses that some static fields print
    (mjx.Data's contact holds such objects), so that another process compares equal."""
    return _ADDRESS.sub("", str(treedef))


def _is_key(x) -> bool:
    return hasattr(x, "dtype") and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)


def _leaf_to_numpy(x):
    """(array, key_impl or None)."""
    if _is_key(x):
        return np.asarray(jax.random.key_data(x)), str(jax.random.key_impl(x))
    return np.asarray(x), None


def save_checkpoint(run_dir, step: int, tree, *, keep: int | None = 3, extra: dict | None = None) -> Path:
    """Save ``tree`` as checkpoint ``step``; keep only the newest ``keep`` (None: all). Returns the .npz path."""
    leaves, treedef = jax.tree.flatten(jax.device_get(tree))
    arrays, meta = {}, []
    for i, leaf in enumerate(leaves):
        arr, impl = _leaf_to_numpy(leaf)
        arrays[f"leaf_{i:05d}"] = arr
        meta.append({"shape": list(arr.shape), "dtype": arr.dtype.str, "key_impl": impl})
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    data = buf.getvalue()
    path = checkpoint_path(run_dir, step)
    atomic_write_bytes(path, data)
    sidecar = {
        "format": FORMAT,
        "step": int(step),
        "sha256": hashlib.sha256(data).hexdigest(),
        "bytes": len(data),
        "treedef": treedef_text(treedef),
        "leaves": meta,
        "extra": extra or {},
    }
    atomic_write_bytes(path.with_suffix(".json"), json.dumps(sidecar, indent=1).encode())
    if keep is not None:
        for old in list_checkpoints(run_dir)[:-keep]:
            old.with_suffix(".json").unlink(missing_ok=True)
            old.unlink(missing_ok=True)
    return path


def list_checkpoints(run_dir) -> list[Path]:
    """Every ``ckpt_*.npz`` under run_dir/checkpoints, oldest first (not verified)."""
    d = checkpoint_dir(run_dir)
    if not d.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in d.iterdir() if (m := _NAME.match(p.name))]
    return [p for _, p in sorted(found)]


def read_sidecar(path) -> dict:
    return json.loads(Path(path).with_suffix(".json").read_text())


def checkpoint_problem(path) -> str | None:
    """What is wrong with checkpoint ``path`` (missing or unreadable sidecar, truncated, checksum
    mismatch), or None if its sidecar parses and the .npz has the recorded size and sha256."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        return f"unreadable ({e.strerror})"
    try:
        side = read_sidecar(path)
    except FileNotFoundError:
        return "no sidecar .json (the write did not finish)"
    except (OSError, ValueError):
        return "unreadable sidecar .json"
    if not isinstance(side, dict) or side.get("format") != FORMAT:
        return f"sidecar is not checkpoint format {FORMAT}"
    if len(data) != side.get("bytes"):
        return f"truncated ({len(data)} of {side.get('bytes')} bytes)"
    if hashlib.sha256(data).hexdigest() != side.get("sha256"):
        return "checksum mismatch"
    return None


def verify_checkpoint(path) -> bool:
    """True if the sidecar parses and the .npz has its size and sha256."""
    return checkpoint_problem(path) is None


def latest_checkpoint(run_dir, skipped: list | None = None) -> Path | None:
    """Newest checkpoint whose checksum verifies; corrupted or half-written ones are skipped
    (appended to ``skipped`` as (path, problem) when given)."""
    for path in reversed(list_checkpoints(run_dir)):
        problem = checkpoint_problem(path)
        if problem is None:
            return path
        if skipped is not None:
            skipped.append((path, problem))
    return None


def remove_stale_temp_files(run_dir) -> list[Path]:
    """Delete the temp files that writes killed mid-way left in run_dir/checkpoints; returns them."""
    d = checkpoint_dir(run_dir)
    stale = [p for p in d.iterdir() if _TMP.match(p.name)] if d.is_dir() else []
    for p in stale:
        p.unlink(missing_ok=True)
    return stale


def load_checkpoint(path, like):
    """Load checkpoint ``path`` into the structure of ``like`` (a pytree of arrays or
    ``jax.ShapeDtypeStruct``, e.g. from ``jax.eval_shape``). Raises ValueError if the file is
    corrupted or its structure, shapes or dtypes differ from ``like``."""
    path = Path(path)
    problem = checkpoint_problem(path)
    if problem is not None:
        raise ValueError(f"checkpoint {path} is corrupted or incomplete: {problem}")
    side = read_sidecar(path)
    like_leaves, treedef = jax.tree.flatten(like)
    same_tree = treedef_text(treedef) == _ADDRESS.sub("", str(side.get("treedef")))
    if not same_tree or not isinstance(side.get("leaves"), list) or len(side["leaves"]) != len(like_leaves):
        raise ValueError(f"checkpoint {path} holds a different tree structure than expected")
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = [npz[f"leaf_{i:05d}"] for i in range(len(like_leaves))]
    except Exception as e:  # a checksum-valid file that is no .npz: zip and npy errors come in many types
        raise ValueError(f"checkpoint {path} is not a readable .npz ({type(e).__name__})") from None
    leaves = []
    for i, (arr, ref, meta) in enumerate(zip(arrays, like_leaves, side["leaves"])):
        impl = meta.get("key_impl") if isinstance(meta, dict) else None
        if impl is not None:
            try:
                leaf = jax.random.wrap_key_data(arr, impl=impl)
            except Exception as e:
                raise ValueError(f"checkpoint {path} leaf {i}: not PRNG key data of {impl!r} ({type(e).__name__})") from None
        else:
            leaf = arr
        if tuple(leaf.shape) != tuple(ref.shape) or leaf.dtype != ref.dtype:
            raise ValueError(
                f"checkpoint {path} leaf {i}: {leaf.dtype}{list(leaf.shape)} != expected {ref.dtype}{list(ref.shape)}"
            )
        leaves.append(leaf)
    return jax.tree.unflatten(treedef, leaves)
