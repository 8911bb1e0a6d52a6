"""Per-update metrics to ``run_dir/metrics.csv`` and, if tensorboardX imports, TensorBoard.

One CSV row per (seed, update): columns ``update, env_steps, seed, wall_time`` then the
metric names, sorted. The header is fixed by the first row written and checked on every
append (a run never changes its metric set). TensorBoard events go to
``run_dir/tb/seed_<i>/`` with the env-step count as the x axis.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

METRICS_FILE = "metrics.csv"
TB_DIR = "tb"
INDEX_COLUMNS = ("update", "env_steps", "seed", "wall_time")

try:  # optional
    from tensorboardX import SummaryWriter
except ImportError:  # pragma: no cover
    SummaryWriter = None


def _fmt(v) -> str:
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    v = float(v)
    return repr(v) if math.isfinite(v) else str(v)


def read_metrics(run_dir) -> list[dict]:
    """Rows of metrics.csv as dicts of floats ([] if missing)."""
    path = Path(run_dir) / METRICS_FILE
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


class MetricsLogger:
    """Appends metric rows to metrics.csv and TensorBoard; use as a context manager or close()."""

    def __init__(self, run_dir, *, tensorboard: bool = True):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.path = self.run_dir / METRICS_FILE
        self.header: list[str] | None = None
        if self.path.exists() and self.path.stat().st_size:
            with self.path.open(newline="") as f:
                self.header = next(csv.reader(f), None)
        self._tb = {} if (tensorboard and SummaryWriter is not None) else None

    def truncate(self, first_update: int) -> None:
        """Drop rows with update > first_update (rows a resumed run will write again), and a
        row that a killed process left half written."""
        if self.header is None:
            return
        with self.path.open(newline="") as f:
            rows = [r for r in csv.reader(f)][1:]
        i = self.header.index("update")

        def update_of(r):
            try:
                return int(float(r[i])) if len(r) == len(self.header) else None
            except ValueError:
                return None

        kept = [r for r in rows if update_of(r) is not None and update_of(r) <= first_update]
        if len(kept) != len(rows):
            with self.path.open("w", newline="") as f:
                w = csv.writer(f)
                w.writerow(self.header)
                w.writerows(kept)

    def log(self, rows: list[dict]) -> None:
        """rows: dicts with the INDEX_COLUMNS and metric name -> scalar."""
        if not rows:
            return
        if self.header is None:
            names = sorted(k for k in rows[0] if k not in INDEX_COLUMNS)
            self.header = list(INDEX_COLUMNS) + names
            with self.path.open("w", newline="") as f:
                csv.writer(f).writerow(self.header)
        for row in rows:
            if set(row) != set(self.header):
                extra = sorted(set(row) ^ set(self.header))
                raise ValueError(f"metric columns differ from {self.path}'s header: {extra}")
        with self.path.open("a", newline="") as f:
            w = csv.writer(f)
            for row in rows:
                w.writerow([_fmt(row[k]) for k in self.header])
        if self._tb is not None:
            for row in rows:
                seed = int(row["seed"])
                if seed not in self._tb:
                    self._tb[seed] = SummaryWriter(str(self.run_dir / TB_DIR / f"seed_{seed}"))
                writer = self._tb[seed]
                for k, v in row.items():
                    if k not in INDEX_COLUMNS:
                        writer.add_scalar(k, float(v), global_step=int(row["env_steps"]), walltime=row["wall_time"])

    def flush(self) -> None:
        for w in (self._tb or {}).values():
            w.flush()

    def close(self) -> None:
        for w in (self._tb or {}).values():
            w.close()
        self._tb = {} if self._tb is not None else None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
