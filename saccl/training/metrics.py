"""Metrics to CSV and TensorBoard, one call per record.

Three CSV tables under ``RUN_DIR/metrics/``: ``episodes.csv`` (one row per training episode),
``updates.csv`` (one row per ``log.update_every`` gradient steps, means over the interval) and
``eval.csv`` (one row per validation). TensorBoard events go to ``RUN_DIR/tb/``, with the environment
step count as the x-axis of every tag (``train/*``, ``eval/*``, ``time/*``, ``reward/*``).

On resume, rows written after the checkpoint (by the killed process) are dropped, and TensorBoard
purges events past the checkpoint's step, so a resumed run leaves one consistent record.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["MetricLogger"]

_TABLES = {"episodes": "episode", "updates": "update", "eval": "episode"}
"""CSV table -> its counter column (used to truncate on resume)."""


class MetricLogger:
    """CSV + TensorBoard writer.

    Args:
        run_dir: the run directory.
        csv_enabled: write the CSV tables.
        tensorboard: write TensorBoard events.
        resume_at: ``{"episode": e, "update": u, "env_steps": s}`` of the checkpoint a resumed run
            starts from (rows beyond it are dropped), or None for a fresh run.
    """

    def __init__(
        self,
        run_dir: Path,
        *,
        csv_enabled: bool = True,
        tensorboard: bool = True,
        resume_at: Mapping[str, int] | None = None,
    ) -> None:
        self.dir = Path(run_dir) / "metrics"
        self.csv_enabled = csv_enabled
        self._files: dict[str, Any] = {}
        self._writers: dict[str, csv.DictWriter] = {}
        if csv_enabled:
            self.dir.mkdir(parents=True, exist_ok=True)
            if resume_at is not None:
                for table, column in _TABLES.items():
                    self._truncate(self.dir / f"{table}.csv", column, int(resume_at[column]))
        self.tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            purge = int(resume_at["env_steps"]) + 1 if resume_at is not None else None
            self.tb = SummaryWriter(str(Path(run_dir) / "tb"), purge_step=purge)

    @staticmethod
    def _truncate(path: Path, column: str, last: int) -> None:
        if not path.exists():
            return
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
            fields = list(rows[0].keys()) if rows else None
        if fields is None:
            return
        keep = [r for r in rows if r.get(column) not in (None, "") and int(float(r[column])) <= last]
        tmp = path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields)
            w.writeheader()
            w.writerows(keep)
        tmp.replace(path)

    def log(self, table: str, row: Mapping[str, Any], step: int, prefix: str | None = None) -> None:
        """Append ``row`` to ``table``.csv and write its numeric fields to TensorBoard as ``prefix/name``.

        Args:
            table: "episodes", "updates" or "eval".
            row: column -> value (numbers, bools or strings; strings go to the CSV only).
            step: the TensorBoard x value (environment steps).
            prefix: TensorBoard tag prefix per row (``train``, ``eval``); names containing "/" are used as is.
        """
        if self.csv_enabled:
            writer = self._writers.get(table)
            if writer is None:
                path = self.dir / f"{table}.csv"
                fresh = not path.exists() or path.stat().st_size == 0
                fields = list(row.keys())
                if not fresh:
                    with open(path, newline="") as f:
                        header = next(csv.reader(f), None)
                    fields = header or fields
                f = open(path, "a", newline="")  # noqa: SIM115 - kept open for the run
                writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
                if fresh:
                    writer.writeheader()
                self._files[table] = f
                self._writers[table] = writer
            writer.writerow({k: _plain(v) for k, v in row.items()})
            self._files[table].flush()
        if self.tb is not None:
            for name, value in row.items():
                if isinstance(value, bool):
                    value = float(value)
                if isinstance(value, (int, float)) and math.isfinite(value):
                    tag = name if "/" in name or prefix is None else f"{prefix}/{name}"
                    self.tb.add_scalar(tag, value, step)

    def scalars(self, values: Mapping[str, float], step: int) -> None:
        """TensorBoard only (e.g. ``time/*``)."""
        if self.tb is not None:
            for tag, value in values.items():
                if isinstance(value, (int, float)) and math.isfinite(value):
                    self.tb.add_scalar(tag, value, step)

    def flush(self) -> None:
        for f in self._files.values():
            f.flush()
        if self.tb is not None:
            self.tb.flush()

    def close(self) -> None:
        for f in self._files.values():
            f.close()
        self._files.clear()
        self._writers.clear()
        if self.tb is not None:
            self.tb.close()
            self.tb = None


def _plain(value: Any) -> Any:
    if isinstance(value, float):
        return f"{value:.6g}" if math.isfinite(value) else str(value)
    return value
