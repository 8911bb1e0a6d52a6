"""Provenance of a result: commit, command, device, date, wall time."""
from __future__ import annotations

import datetime
import os
import shlex
import subprocess
import sys
from pathlib import Path

import jax

REPO = Path(__file__).resolve().parents[2]


def git_commit() -> str:
    """HEAD of the checkout this package runs from, with '-dirty' if tracked files changed.

    A copy without git history (the GPU machine gets the working tree, not the repository)
    names its commit in SEANAV_COMMIT."""
    if os.environ.get("SEANAV_COMMIT"):
        return os.environ["SEANAV_COMMIT"]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True, timeout=10)
        if head.returncode != 0:
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return head.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def device_name() -> str:
    """The first JAX device, e.g. 'NVIDIA H100 80GB HBM3 (gpu)' or 'cpu (2 cores)'."""
    d = jax.devices()[0]
    if d.platform == "cpu":
        return f"cpu ({os.cpu_count()} cores)"
    return f"{d.device_kind} ({d.platform})"


def provenance(wall_s: float, **extra) -> dict:
    """The provenance block every results file carries."""
    out = {
        "commit": git_commit(),
        "command": " ".join(shlex.quote(a) for a in [Path(sys.argv[0]).name if sys.argv[0] else "python"] + sys.argv[1:]),
        "device": device_name(),
        "wall_s": round(float(wall_s), 2),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
    out.update(extra)
    return out
