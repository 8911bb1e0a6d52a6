"""Crash safety of `python -m seanav_jax.experiments.train` (tiny preset, real env), end to end:
SIGKILL in the middle of a run, during a checkpoint write (the worst moment: the chunk is
logged, its checkpoint half written), then SIGINT, and --resume after each. The resumed run
loses at most the chunk in flight and ends bitwise equal to a run never interrupted.

The processes share a persistent compilation cache: the reference run compiles, the rest load.
"""
import os
import signal
import subprocess
import sys
import time

import numpy as np

from seanav_jax.io.checkpoint import STALL_ENV, latest_checkpoint, list_checkpoints
from seanav_jax.io.metrics import read_metrics

UPDATES = 40  # tiny preset: 16 envs x 8 steps per update, one update per chunk
ARGS = ["--preset", "tiny", "--steps", str(16 * 8 * UPDATES), "--no-eval", "--quiet"]


def _env(cache, **extra):
    env = {k: v for k, v in os.environ.items() if k != STALL_ENV}
    env.update(JAX_COMPILATION_CACHE_DIR=str(cache), JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
               JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="-1", **extra)
    return env


def _start(args, cache, cwd, **extra):
    return subprocess.Popen([sys.executable, "-m", "seanav_jax.experiments.train", *args], env=_env(cache, **extra),
                            cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for(proc, ready, what, timeout=240.0):
    t0 = time.time()
    while not ready():
        if proc.poll() is not None:
            raise AssertionError(f"exited ({proc.returncode}) before {what}: {proc.stderr.read()[-2000:]}")
        if time.time() - t0 > timeout:
            proc.kill()
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


def _kill(proc):
    proc.send_signal(signal.SIGKILL)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    return out, err


def _step(run):
    path = latest_checkpoint(run)
    return int(path.stem.split("_")[1]) if path else 0


def _logged(run):
    return max((int(r["update"]) for r in read_metrics(run)), default=0)


def _half_written(ckpts, name):
    """True once the temp file of ``name``'s atomic write exists and holds bytes."""
    try:
        return any(f.name.startswith(f".{name}.") and f.stat().st_size > 0 for f in ckpts.iterdir())
    except FileNotFoundError:  # the directory does not exist yet, or a file went away while looking
        return False


def _leaves(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def test_sigkill_mid_write_then_sigint_then_resume_bitwise(tmp_path):
    cache, run, ref = tmp_path / "cache", tmp_path / "run", tmp_path / "ref"

    # 1. SIGKILL while checkpoint 3's .npz is half written (the write stalls there on purpose).
    #    The uninterrupted reference run starts first; once it has saved a checkpoint its
    #    programs are in the cache, and the runs after it load them instead of compiling.
    ref_proc = _start(ARGS + ["--run-dir", str(ref)], cache, tmp_path)
    _wait_for(ref_proc, lambda: _step(ref) >= 1, "the reference run's first checkpoint")
    p = _start(ARGS + ["--run-dir", str(run)], cache, tmp_path, **{STALL_ENV: "ckpt_000000003.npz"})
    ckpts = run / "checkpoints"
    _wait_for(p, lambda: _half_written(ckpts, "ckpt_000000003.npz"), "the stalled write")
    _kill(p)
    assert [c.name for c in list_checkpoints(run)] == ["ckpt_000000001.npz", "ckpt_000000002.npz"]
    assert _step(run) == 2 and _logged(run) == 3  # update 3 was logged, its checkpoint never completed

    # 2. resume from checkpoint 2 (the one chunk in flight is lost; the temp file is cleaned up),
    #    then SIGINT: the chunk in flight finishes and is saved, exit code 130, one line
    p = _start(["--resume", str(run), "--quiet", "--no-eval"], cache, tmp_path)
    _wait_for(p, lambda: _step(run) >= 4, "checkpoint 4")
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, err[-2000:]
    assert f"resuming from {ckpts / 'ckpt_000000002.npz'}" in out and "removed .ckpt_000000003.npz." in out
    assert not [f for f in ckpts.iterdir() if f.name.startswith(".ckpt_000000003")]
    stopped = _step(run)
    assert 4 <= stopped < UPDATES and _logged(run) == stopped  # nothing logged beyond the saved checkpoint
    last = out.strip().splitlines()[-1]
    assert last.startswith(f"interrupted by SIGINT at update {stopped}; saved ") and "--resume" in last, out
    assert "Traceback" not in err

    # 3. resume to the end: bitwise the uninterrupted run, every update logged once
    p = _start(["--resume", str(run), "--quiet", "--no-eval"], cache, tmp_path)
    out, err = p.communicate(timeout=300)
    assert p.returncode == 0 and "run complete" in out, err[-2000:]
    out, err = ref_proc.communicate(timeout=300)
    assert ref_proc.returncode == 0, err[-2000:]
    final = f"ckpt_{UPDATES:09d}.npz"
    for a, b in ((ckpts / final, ref / "checkpoints" / final), (run / "policy.npz", ref / "policy.npz")):
        la, lb = _leaves(a), _leaves(b)
        assert la.keys() == lb.keys()
        for k in la.keys() - {"__meta__"}:  # __meta__: the provenance differs (commands, wall time)
            np.testing.assert_array_equal(la[k], lb[k], err_msg=f"{a.name}: {k}")
    rows, ref_rows = read_metrics(run), read_metrics(ref)
    assert [int(r["update"]) for r in rows] == list(range(1, UPDATES + 1))
    for r, q in zip(rows, ref_rows):
        assert {k: v for k, v in r.items() if k != "wall_time"} == {k: v for k, v in q.items() if k != "wall_time"}


def test_resume_drops_a_metrics_row_that_a_kill_left_half_written(tmp_path):
    from seanav_jax.io.metrics import MetricsLogger

    with MetricsLogger(tmp_path, tensorboard=False) as log:
        log.log([{"update": u, "env_steps": u, "seed": 0, "wall_time": 0.0, "a": 0.5} for u in (1, 2)])
    with (tmp_path / "metrics.csv").open("a") as f:
        f.write("1")  # the first byte of update 13's row: parses as update 1
    with MetricsLogger(tmp_path, tensorboard=False) as log:
        log.truncate(2)
        log.log([{"update": 3, "env_steps": 3, "seed": 0, "wall_time": 0.0, "a": 0.5}])
    assert [r["update"] for r in read_metrics(tmp_path)] == [1, 2, 3]
