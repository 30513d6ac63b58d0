"""Metrics to CSV and TensorBoard, one call per record.

Three CSV tables under ``RUN_DIR/metrics/``: ``episodes.csv`` (one row per training episode),
``updates.csv`` (one row per ``log.update_every`` gradient steps, means over the interval) and
``eval.csv`` (one row per validation). TensorBoard events go to ``RUN_DIR/tb/``, with the environment
step count as the x-axis of every tag (``train/*``, ``eval/*``, ``time/*``, ``reward/*``).

On resume, rows written after the checkpoint (by the killed process) are dropped, and TensorBoard
purges events past the checkpoint's step, so a resumed run leaves one consistent record.
"""

from __future__ import annotations

import contextlib
import csv
import math
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["MetricLogger", "Progress"]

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
        _rewrite(path, fields, keep)

    @staticmethod
    def _extend_header(path: Path, fields: list[str]) -> list[str]:
        """The table's header, extended by ``fields`` it lacks (a run resumed by a newer saccl whose rows
        have new columns); the file is rewritten with the wider header, old rows leave them empty."""
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            header = list(reader.fieldnames or [])
            missing = [k for k in fields if k not in header]
            rows = list(reader) if missing else []
        if not missing:
            return header or fields
        header += missing
        _rewrite(path, header, rows)
        return header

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
                    fields = self._extend_header(path, fields)
                f = open(path, "a", newline="")  # noqa: SIM115 - kept open for the run
                writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
                if fresh:
                    writer.writeheader()
                self._files[table] = f
                self._writers[table] = writer
            try:
                writer.writerow({k: _plain(v) for k, v in row.items()})
                self._files[table].flush()
            except OSError as err:  # a write to an open file names none: name it (a full disk mid-run)
                raise OSError(err.errno, err.strerror or str(err), str(self.dir / f"{table}.csv")) from None
        if self.tb is not None:
            scalars = {}
            for name, value in row.items():
                if isinstance(value, bool):
                    value = float(value)
                scalars[name if "/" in name or prefix is None else f"{prefix}/{name}"] = value
            self.scalars(scalars, step)

    def scalars(self, values: Mapping[str, float], step: int) -> None:
        """TensorBoard only (e.g. ``time/*``)."""
        if self.tb is not None:
            with self._tb_errors():
                for tag, value in values.items():
                    if isinstance(value, (int, float)) and math.isfinite(value):
                        self.tb.add_scalar(tag, value, step)

    @contextlib.contextmanager
    def _tb_errors(self):
        """TensorBoard's writer thread fails on a full disk, and the next call re-raises it naming no file."""
        try:
            yield
        except OSError as err:
            raise OSError(err.errno, err.strerror or str(err), self.tb.log_dir) from None

    def flush(self) -> None:
        for f in self._files.values():
            f.flush()
        if self.tb is not None:
            with self._tb_errors():
                self.tb.flush()

    def close(self) -> None:
        for f in self._files.values():
            f.close()
        self._files.clear()
        self._writers.clear()
        if self.tb is not None:
            with self._tb_errors():
                self.tb.close()
            self.tb = None


def _rewrite(path: Path, fields: list[str], rows: list[dict[str, Any]]) -> None:
    """Replace the CSV table at ``path`` (through a temporary file and a rename)."""
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


def _plain(value: Any) -> Any:
    if isinstance(value, float):
        return f"{value:.6g}" if math.isfinite(value) else str(value)
    return value


class Progress:
    """The run's clock, timers, update-metric means and progress bar (tqdm with ``log.progress``).

    ``elapsed()`` is the training wall clock over all sessions of the run, s (it starts from the restored
    ``counters.elapsed_s``).
    """

    TIMERS = ("env", "update", "eval", "checkpoint")

    def __init__(self, cfg: Any, state: Any, learner: Any) -> None:
        self.cfg, self.counters, self.learner = cfg, state.counters, learner
        self.state = state  # its update_interval: the sums behind the next updates.csv row, checkpointed
        self.timers = dict.fromkeys(self.TIMERS, 0.0)
        self.last_update: dict[str, float] = {}
        self._t0 = time.perf_counter()
        self._elapsed0 = self.counters.elapsed_s
        self._steps0, self._updates0 = self.counters.env_steps, self.counters.updates
        self.bar = None
        if cfg.log.progress:
            from tqdm import tqdm

            self.bar = tqdm(
                total=cfg.episodes,
                initial=self.counters.episodes,
                unit="ep",
                dynamic_ncols=True,
                smoothing=0.05,
            )

    def elapsed(self) -> float:
        return self._elapsed0 + time.perf_counter() - self._t0

    def time(self, name: str, t0: float) -> None:
        self.timers[name] += time.perf_counter() - t0

    def say(self, msg: str) -> None:
        if self.bar is not None:
            self.bar.write(msg)
        else:
            print(msg, flush=True)

    def add_update(self, values: Mapping[str, float], beta: float | None) -> dict[str, Any] | None:
        """Accumulate one update's metrics; every ``log.update_every`` updates returns the row of means."""
        interval = self.state.update_interval
        sums = interval["sums"]
        for k, v in values.items():
            sums[k] = sums.get(k, 0.0) + float(v)
        interval["n"] += 1
        c = self.counters
        if c.updates % self.cfg.log.update_every:
            return None
        row = {
            "update": c.updates,
            "env_steps": c.env_steps,
            **{k: v / interval["n"] for k, v in sums.items()},
        }
        self.state.update_interval = {"sums": {}, "n": 0}
        if beta is not None:
            row["beta"] = beta
        self.last_update.update(row)
        return row

    def session_timing(self) -> dict[str, float]:
        c = self.counters
        return {
            "env_step_ms": 1e3 * self.timers["env"] / max(c.env_steps - self._steps0, 1),
            "update_ms": 1e3 * self.timers["update"] / max(c.updates - self._updates0, 1),
            "eval_s": self.timers["eval"],
            "checkpoint_s": self.timers["checkpoint"],
        }

    def end_episode(self, row: Mapping[str, Any]) -> dict[str, float]:
        """Advance the bar; returns the ``time/*`` scalars."""
        c, session = self.counters, max(time.perf_counter() - self._t0, 1e-9)
        timing = self.session_timing()
        speeds = {
            "time/env_steps_per_s": (c.env_steps - self._steps0) / session,
            "time/updates_per_s": (c.updates - self._updates0) / session,
            "time/update_ms": timing["update_ms"],
            "time/env_step_ms": timing["env_step_ms"],
            "time/elapsed_s": row["wall_s"],
        }
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(
                f"succ {row['success_rate']:.2f} | {row['region']} | alpha {row['alpha']:.3f} | "
                f"q {row['loss_qvalue']:.3g} | pi {row['loss_actor']:.3g} | "
                f"{speeds['time/env_steps_per_s']:.0f} st/s {speeds['time/updates_per_s']:.0f} up/s",
                refresh=False,
            )
        return speeds

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
