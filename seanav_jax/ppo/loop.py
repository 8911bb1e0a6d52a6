"""The host loop around the compiled program: progress, metrics, checkpoints, resume.

``run_training`` calls the jitted ``train_chunk`` (``cfg.chunk_updates`` updates of every
seed) until the run's ``Trainer.num_updates`` (whole chunks, see ``train.num_updates_of``)
are done. After each chunk it appends the per-update metrics (metrics.csv, TensorBoard) and
then writes a checkpoint of the seed-batched TrainState, in that order, so a crash between
the two at worst duplicates rows, which ``resume`` trims. Resuming loads the latest good
checkpoint and runs the same executable on the same state: the result is bitwise the run
that was never interrupted.

SIGINT and SIGTERM do not interrupt a chunk: the chunk in flight finishes, is logged and
checkpointed, and then ``TrainingInterrupted`` is raised. A second SIGINT raises
KeyboardInterrupt at once (the checkpoint of the chunk before is kept).

On several devices (``cfg.devices``) checkpoints hold the whole state as host arrays, the
same as on one device. A run may be resumed on another device count: ``devices`` is the one
config field that may differ from the run's config.json (the math does not depend on it, to
float rounding); config.json then records the new count.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import shutil
import signal
import threading
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from seanav_jax.config import TrainConfig
from seanav_jax.io.checkpoint import (CHECKPOINT_DIR, atomic_write_bytes, latest_checkpoint, load_checkpoint,
                                      remove_stale_temp_files, save_checkpoint)
from seanav_jax.io.metrics import METRICS_FILE, TB_DIR, MetricsLogger
from seanav_jax.ppo.sharding import host_state
from seanav_jax.ppo.train import NONFINITE, Trainer, TrainState, make_train

CONFIG_FILE = "config.json"
RUN_FILES = (CONFIG_FILE, METRICS_FILE, CHECKPOINT_DIR, TB_DIR)


def config_json(cfg: TrainConfig) -> str:
    return json.dumps(dataclasses.asdict(cfg), indent=1, sort_keys=True)


def _same_run(saved: dict, given: dict) -> bool:
    """Whether two config dicts describe the same run: equal but for ``devices``."""
    strip = lambda d: {k: v for k, v in d.items() if k != "devices"}  # noqa: E731
    return strip(saved) == strip(given)


def _canonical(tree):
    """Host round trip: strong-typed, committed arrays, so fresh and resumed states hit one executable."""

    def one(x):
        if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
            return x
        return jnp.asarray(np.asarray(x))

    return jax.tree.map(one, tree)


def _prepare_run_dir(cfg: TrainConfig, run_dir: Path, resume: bool, overwrite: bool) -> None:
    if resume and overwrite:
        raise ValueError("pass either resume=True or overwrite=True, not both")
    existing = [n for n in RUN_FILES if (run_dir / n).exists()]
    if existing and not (resume or overwrite):
        raise FileExistsError(f"{run_dir} already holds a run; pass resume=True to continue it or overwrite=True to replace it")
    if overwrite:
        for n in existing:
            p = run_dir / n
            shutil.rmtree(p) if p.is_dir() else p.unlink()
    cfg_text = config_json(cfg)
    cfg_path = run_dir / CONFIG_FILE
    if resume and cfg_path.exists():
        if not _same_run(json.loads(cfg_path.read_text()), json.loads(cfg_text)):
            raise ValueError(f"{cfg_path} differs from the given config; resume with the run's own config or use a new run dir")
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(cfg_path, cfg_text.encode())


def _chunk_rows(metrics: dict, first_update: int, steps_per_update: int, wall_time: float) -> list[dict]:
    """metrics: name -> (seeds, n) array; one row per seed and update (update = 1-based count)."""
    seeds, n = next(iter(metrics.values())).shape[:2]
    rows = []
    for s in range(seeds):
        for i in range(n):
            u = first_update + i + 1
            row = {"update": u, "env_steps": u * steps_per_update, "seed": s, "wall_time": wall_time}
            row.update({k: float(v[s, i]) for k, v in metrics.items()})
            rows.append(row)
    return rows


def _summary(metrics: dict) -> dict:
    """Mean reward of the chunk's last update and episode-weighted success over the chunk, over seeds."""
    out = {"reward": float(np.mean(metrics["reward/mean"][:, -1]))}
    if "env/episode_success" in metrics:
        n = metrics["env/episodes"]
        out["success"] = float(np.sum(metrics["env/episode_success"] * n) / max(np.sum(n), 1.0))
    return out


class DivergenceError(RuntimeError):
    """Training produced NaN or Inf; the message names the quantity, update and seed."""


class TrainingInterrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived; the chunk in flight was finished and checkpointed."""

    def __init__(self, signum: int, update: int, checkpoint: Path):
        super().__init__(f"{signal.Signals(signum).name} at update {update}; saved {checkpoint}")
        self.signum, self.update, self.checkpoint = signum, update, checkpoint


@contextlib.contextmanager
def _signals_deferred_to_chunk_end():
    """Yield a list that SIGINT/SIGTERM append their number to instead of raising.

    The first SIGINT puts Python's default handler back, so a second one aborts at once.
    Outside the main thread signals cannot be handled, and nothing changes.
    """
    caught: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield caught
        return

    def note(signum, frame):
        caught.append(signum)
        if signum == signal.SIGINT:
            signal.signal(signal.SIGINT, signal.default_int_handler)

    previous = {s: signal.signal(s, note) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield caught
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _check_finite(metrics: dict, first_update: int, run_dir: Path) -> None:
    """Stop before logging or checkpointing a chunk in which an update went non-finite."""
    code = np.asarray(metrics.get("ppo/nonfinite", 0.0))
    if not np.any(code > 0):
        return
    seed, i = map(int, np.argwhere(code > 0)[0])
    what = NONFINITE[int(code[seed, i])]
    inputs = sorted(k for k, v in metrics.items()
                    if k.startswith(("reward/", "env/")) and not np.isfinite(np.asarray(v)[seed, i]))
    last = latest_checkpoint(run_dir)
    raise DivergenceError(
        f"non-finite {what} at update {first_update + i + 1} (seed {seed})"
        + (f", after non-finite rollout metrics {', '.join(inputs)}" if inputs else "")
        + f"; nothing of this chunk was saved; last good checkpoint: {last if last else 'none'}")


def _resume_state(run_dir: Path, like, log) -> TrainState | None:
    """The latest good checkpoint of run_dir loaded into ``like`` (None if there is none);
    names every newer checkpoint it had to skip and removes temp files of killed writes."""
    for tmp in remove_stale_temp_files(run_dir):
        log(f"removed {tmp.name}, left by a checkpoint write that did not finish")
    skipped: list = []
    path = latest_checkpoint(run_dir, skipped)
    for bad, problem in skipped:
        log(f"skipping checkpoint {bad}: {problem}")
    if path is None:
        log(f"no good checkpoint in {run_dir}; starting at update 0")
        return None
    log(f"resuming from {path}")
    return load_checkpoint(path, like)


def run_training(
    cfg: TrainConfig,
    env,
    run_dir,
    *,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
    log_every_chunk: bool = True,
    seed: int = 0,
    keep_checkpoints: int = 3,
    max_chunks: int | None = None,
    deadline: float | None = None,
    tensorboard: bool = True,
    trainer: Trainer | None = None,
    init_params: dict | None = None,
) -> TrainState:
    """Train ``cfg.seeds`` seeds of ``env`` into ``run_dir``; returns the final seed-batched TrainState.

    resume: continue from the latest good checkpoint (a fresh start if there is none).
    overwrite: delete the run files in run_dir (config.json, metrics.csv, checkpoints/, tb/) first.
    progress: tqdm bar (env steps over all seeds, steps/s, ETA, reward, episode_success).
    log_every_chunk: also print one summary line per chunk.
    seed: the seeds' keys are ``jax.random.split(PRNGKey(seed), cfg.seeds)``.
    max_chunks: stop after this many chunks in this call (time-boxed jobs; resume later).
    deadline: a time.time() by which the call returns: no chunk starts that would end after it,
        judged by the last chunk's duration (at least one chunk runs).
    trainer: a prebuilt ``make_train(cfg, env)`` to reuse its compiled chunk.
    init_params: params (leaves (cfg.seeds, ...), e.g. ``train.seed_params`` of a policy file's)
        that the run starts from instead of a fresh initialisation (fine-tuning); not with resume.
    """
    run_dir = Path(run_dir)
    if resume and init_params is not None:
        raise ValueError("pass either resume=True or init_params, not both: a resumed run starts from its checkpoint")
    _prepare_run_dir(cfg, run_dir, resume, overwrite)
    trainer = trainer or make_train(cfg, env)
    chunk = trainer.chunk_updates
    keys = jax.random.split(jax.random.PRNGKey(seed), cfg.seeds)
    init = trainer.init_seeds

    state = None
    if resume:
        state = _resume_state(run_dir, jax.eval_shape(init, keys), tqdm.write)
    if state is None:
        state = init(keys) if init_params is None else init(keys, init_params)
    state = _canonical(state) if trainer.place_state is None else trainer.place_state(state)
    start = int(np.asarray(state.update_step)[0])
    if start % chunk:
        raise ValueError(f"checkpoint at update {start} is not on a chunk boundary of {chunk} updates")

    raw = max(1, cfg.total_steps // trainer.steps_per_update)
    if raw != trainer.num_updates and start == 0:
        tqdm.write(f"run length: {raw} updates rounded up to {trainer.num_updates} ({trainer.num_updates // chunk} chunks of {chunk})")

    per_chunk_steps = chunk * trainer.steps_per_update * cfg.seeds
    bar = tqdm(
        total=trainer.num_updates * trainer.steps_per_update * cfg.seeds,
        initial=start * trainer.steps_per_update * cfg.seeds,
        unit="step", unit_scale=True, disable=not progress, dynamic_ncols=True,
    )
    done_chunks, dt = 0, 0.0
    with _signals_deferred_to_chunk_end() as signals, MetricsLogger(run_dir, tensorboard=tensorboard) as logger:
        logger.truncate(start)
        update = start
        while update < trainer.num_updates:
            if max_chunks is not None and done_chunks >= max_chunks:
                break
            if deadline is not None and done_chunks and time.time() + dt >= deadline:  # next chunk would overrun
                break
            t0 = time.perf_counter()
            state, metrics = trainer.train_chunk(state, chunk)
            metrics = jax.device_get(metrics)  # waits for the chunk
            dt = time.perf_counter() - t0
            _check_finite(metrics, update, run_dir)
            logger.log(_chunk_rows(metrics, update, trainer.steps_per_update, time.time()))
            logger.flush()
            update += chunk
            saved = save_checkpoint(run_dir, update, state if trainer.devices == 1 else host_state(state),
                                    keep=keep_checkpoints)
            if signals:
                bar.close()
                raise TrainingInterrupted(signals[0], update, saved)
            done_chunks += 1
            summ = _summary(metrics)
            bar.update(per_chunk_steps)
            bar.set_postfix(sps=f"{per_chunk_steps / dt:.3g}", **{k: f"{v:.3f}" for k, v in summ.items()})
            if log_every_chunk:
                tqdm.write(
                    f"update {update}/{trainer.num_updates}  steps {update * trainer.steps_per_update}  "
                    + "  ".join(f"{k} {v:.3f}" for k, v in summ.items())
                    + f"  {per_chunk_steps / dt:.3g} steps/s"
                )
    bar.close()
    return state
