"""scripts/device_piece.sh, the GPU pieces' wrapper, run here on the tiny preset: the packed run,
the log's return code and the checkpoint parts that put the newest checkpoint back; a pack over
PART_BYTES left in parts; a run cut at LIM; and its usage errors (one line, exit 2, nothing
written); scripts/device_wheels.sh's training subset, and scripts/download_wheels.sh asking
for pyproject.toml's pins."""
import io
import os
import re
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest

from seanav_jax.io.checkpoint import latest_checkpoint, verify_checkpoint

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "device_piece.sh"
UPDATES = 6  # tiny preset: 16 envs x 8 steps per update


def _piece(tmp_path, *args, **env):
    full = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}",
                PYTHONPATH=str(ROOT), WHEELS=str(tmp_path / "no_wheels"), **env)
    return subprocess.run(["bash", str(SCRIPT), *args], cwd=tmp_path, env=full,
                          capture_output=True, text=True, timeout=600)


def test_piece_packs_the_run_and_its_newest_checkpoint(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    proc = _piece(tmp_path, "tiny", "runs/tiny", "--preset", "tiny", "--steps", str(16 * 8 * UPDATES),
                  "--no-eval", "--quiet", OUT=str(out), LIM="400")
    log = (out / "tiny.log").read_text()
    assert proc.returncode == 0, proc.stderr + log[-2000:]
    assert re.search(r"^rc 0 after \d+ s$", log.splitlines()[-1]), log[-500:]
    with tarfile.open(out / "tiny.tgz") as tgz:
        names = tgz.getnames()
    assert {"runs/tiny/config.json", "runs/tiny/policy.npz", "runs/tiny/metrics.csv"} <= set(names)
    assert not any("checkpoints" in n for n in names)

    parts = sorted(out.glob("tiny_ckpt.tar.part*"))
    assert parts, sorted(p.name for p in out.iterdir())
    newest = latest_checkpoint(tmp_path / "runs/tiny")
    back = tmp_path / "back"
    with tarfile.open(fileobj=io.BytesIO(b"".join(p.read_bytes() for p in parts))) as tar:
        assert sorted(tar.getnames()) == [f"runs/tiny/checkpoints/{newest.stem}.json",
                                          f"runs/tiny/checkpoints/{newest.name}"]
        tar.extractall(back, filter="data")
    restored = back / "runs/tiny/checkpoints" / newest.name
    assert verify_checkpoint(restored) and restored.read_bytes() == newest.read_bytes()


def test_piece_splits_a_pack_larger_than_part_bytes(tmp_path):
    """The device returns files up to 16 MiB: a larger pack comes back as NAME.tgz.partXX, no
    part over PART_BYTES, and the parts joined are the whole run."""
    out = tmp_path / "out"
    out.mkdir()
    proc = _piece(tmp_path, "big", "runs/big", "--preset", "tiny", "--steps", str(16 * 8 * 2),
                  "--no-eval", "--quiet", OUT=str(out), LIM="400", NOCKPT="1", PART_BYTES="4096")
    assert proc.returncode == 0, proc.stderr + (out / "big.log").read_text()[-2000:]
    parts = sorted(out.glob("big.tgz.part*"))
    assert len(parts) >= 2 and not (out / "big.tgz").exists(), sorted(p.name for p in out.iterdir())
    assert all(p.stat().st_size == 4096 for p in parts[:-1]) and parts[-1].stat().st_size <= 4096
    with tarfile.open(fileobj=io.BytesIO(b"".join(p.read_bytes() for p in parts)), mode="r:gz") as tgz:
        names = set(tgz.getnames())
        policy = tgz.extractfile("runs/big/policy.npz").read()
    assert {"runs/big/config.json", "runs/big/metrics.csv"} <= names, sorted(names)
    assert policy == (tmp_path / "runs/big/policy.npz").read_bytes()
    assert not list(out.glob("*.tmp"))


def test_piece_cut_at_its_limit_still_packs_the_run(tmp_path):
    """A run longer than LIM is stopped by `timeout` (rc 124), and what it wrote comes back."""
    out = tmp_path / "out"
    out.mkdir()
    proc = _piece(tmp_path, "long", "runs/long", "--preset", "tiny", "--steps", str(16 * 8 * 100000),
                  "--no-eval", "--quiet", OUT=str(out), LIM="90", NOCKPT="1")
    log = (out / "long.log").read_text()
    assert proc.returncode == 124, proc.stderr + log[-2000:]
    assert re.search(r"^rc 124 after \d+ s$", log.splitlines()[-1]), log[-500:]
    with tarfile.open(out / "long.tgz") as tgz:
        names = set(tgz.getnames())
    assert {"runs/long/config.json", "runs/long/metrics.csv"} <= names, sorted(names)
    assert not list(out.glob("long_ckpt.tar.part*")) and not list(out.glob("*.tmp"))


@pytest.mark.parametrize("args, env, needle", [
    (["only_name"], {"LIM": "300"}, "needs NAME RUN_DIR"),
    (["n", "runs/n"], {"LIM": "300", "OUT": "/nonexistent/out"}, "OUT must name an existing folder"),
    (["n", "runs/n"], {"LIM": "soon"}, "LIM must be whole seconds >= 60; got 'soon'"),
    (["n", "runs/n"], {"LIM": "30"}, "LIM must be whole seconds >= 60; got '30'"),
    (["a b", "runs/n"], {"LIM": "300"}, "NAME must be letters"),
    (["n", "runs/n"], {"LIM": "300", "PART_BYTES": "15M"}, "PART_BYTES must be whole bytes >= 1024; got '15M'"),
])
def test_piece_usage_errors(tmp_path, args, env, needle):
    out = tmp_path / "out"
    out.mkdir()
    proc = _piece(tmp_path, *args, **{"OUT": str(out), **env})
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and needle in proc.stderr, proc.stderr
    assert list(out.iterdir()) == [] and not (tmp_path / "runs").exists()


WHEELS_SCRIPT = ROOT / "scripts" / "device_wheels.sh"


def test_device_wheels_leaves_out_rendering_and_mesh_only_wheels(tmp_path):
    """The training subset: every wheel but glfw, pyopengl, networkx and shapely, hard-linked
    (same inode, no second copy on disk); a second run replaces the subset instead of adding."""
    src = tmp_path / ".whl"
    src.mkdir()
    keep = ["mujoco-3.17.0-cp312-cp312-manylinux_2_28_x86_64.whl", "brax-0.14.2-py3-none-any.whl",
            "trimesh-5.2.5-py3-none-any.whl"]
    drop = ["glfw-2.11.1-py2.py3-none-manylinux_2_28_x86_64.whl", "PyOpenGL-4.0.0-py3-none-any.whl",
            "networkx-3.7-py3-none-any.whl", "shapely-2.2.0-cp312-cp312-manylinux_2_28_x86_64.whl"]
    for name in keep + drop:
        (src / name).write_bytes(name.encode())
    dst = tmp_path / ".whl_device"
    dst.mkdir()
    (dst / "stale-1.0-py3-none-any.whl").write_bytes(b"old")
    proc = subprocess.run(["bash", str(WHEELS_SCRIPT)], cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in dst.iterdir()) == sorted(keep)
    assert all((dst / n).stat().st_ino == (src / n).stat().st_ino for n in keep)
    assert proc.stdout.startswith("3 wheels in .whl_device"), proc.stdout


def test_device_wheels_without_wheels_is_a_one_line_error(tmp_path):
    proc = subprocess.run(["bash", str(WHEELS_SCRIPT), "missing"], cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "no wheels in 'missing'" in proc.stderr, proc.stderr
    assert not (tmp_path / ".whl_device").exists()


DOWNLOAD_SCRIPT = ROOT / "scripts" / "download_wheels.sh"


def test_download_wheels_asks_for_pyprojects_pins(tmp_path):
    """DRY=1 prints one pip download per wheel into DIR, and every `==` pin of pyproject.toml's
    dependencies is asked for at that version (the device machine runs what CI tests)."""
    import tomllib

    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    pins = {d.replace(" ", "") for d in deps if "==" in d}
    assert pins, deps
    proc = subprocess.run(["bash", str(DOWNLOAD_SCRIPT), "wheels"], cwd=tmp_path, capture_output=True,
                          text=True, env=dict(os.environ, DRY="1"))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert all(" pip download " in ln and " -d wheels " in ln and "--python-version 3.12" in ln for ln in lines)
    asked = [ln.split()[-1] for ln in lines]
    assert pins <= set(asked), (pins, asked)
    assert len(asked) == len({a.split("==")[0] for a in asked})  # one version of each
    assert not (tmp_path / "wheels").exists()


def test_download_wheels_refuses_a_second_version_of_a_pin(tmp_path):
    wheels = tmp_path / "wheels"
    wheels.mkdir()
    stale = wheels / "mujoco_mjx-3.16.0-py3-none-any.whl"
    stale.write_bytes(b"old")
    proc = subprocess.run(["bash", str(DOWNLOAD_SCRIPT), "wheels"], cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "mujoco-mjx 3.16.0, not the pinned 3.17.0" in proc.stderr, proc.stderr
    assert [p.name for p in wheels.iterdir()] == [stale.name]
