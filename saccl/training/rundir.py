"""The run directory: naming, opening a new or a resumed run (locked), and its saved config.

A new run gets ``out_dir/{scenario}__{variant}__{seed}__{YYYYmmdd-HHMMSS}`` (or ``run_name``); a resume
reads the newest usable checkpoint, which must come from the same config up to ``RESUMABLE_FIELDS``.
"""

from __future__ import annotations

import json
from contextlib import ExitStack
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

from saccl.config import ConfigError, load_file, save_file, to_dict
from saccl.safeio import RunLock
from saccl.task.catalog import scenario_stem
from saccl.training.checkpoint import CheckpointError, LoadedCheckpoint, load_checkpoint
from saccl.training.config import TrainConfig, make_config, saved_config

__all__ = ["RESUMABLE_FIELDS", "OpenRun", "load_run_config", "open_run", "run_dir_name"]

RESUMABLE_FIELDS = (
    "episodes",
    "max_env_steps",
    "max_wall_clock_s",
    "device",
    "threads",
    "eval.every_episodes",
    "eval.target_success",
    "eval.min_train_success",
    "log",
    "checkpoint",
    "replay.save_in_checkpoint",
    "collector",
)
"""Config entries a resumed run may change (budgets, limits, when to validate and stop, logging); everything
else must match."""

LOCATION_FIELDS = ("out_dir", "run_name")
"""Where the run was created: no difference between a checkpoint's config and the run's (a run copied to
another folder records its new place there)."""


@dataclass
class OpenRun:
    run_dir: Path
    checkpoint: LoadedCheckpoint | None
    """The checkpoint a resume continues from (None for a new run)."""


def _why_not_a_run(path: Path) -> str:
    return "a file, not a run directory" if path.exists() else "no such run directory"


def run_dir_name(cfg: TrainConfig, now: datetime | None = None) -> str:
    """``{scenario}__{variant}__{seed}__{YYYYmmdd-HHMMSS}`` (a scenario file contributes its stem)."""
    stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    return f"{scenario_stem(cfg.scenario)}__{cfg.variant}__{cfg.seed}__{stamp}"


def load_run_config(run_dir: Path, overrides: dict[str, Any] | None = None) -> TrainConfig:
    """The config saved in ``run_dir/config.yaml``, with (only) resumable overrides applied.

    Raises:
        ConfigError: no or a bad config file, or an override of a field that a resume may not change.
    """
    path = Path(run_dir) / "config.yaml"
    if not Path(run_dir).is_dir():
        raise ConfigError(f"{run_dir}: {_why_not_a_run(Path(run_dir))}")
    data = load_file(path)
    overrides = dict(overrides or {})
    for key in overrides:
        if not any(key == f or key.startswith(f + ".") for f in RESUMABLE_FIELDS):
            raise ConfigError(
                f"cannot change {key!r} when resuming; resumable: {', '.join(RESUMABLE_FIELDS)}",
                source=str(path),
            )
    try:
        return make_config(data, overrides)
    except ConfigError as err:
        raise err.in_file(path) from None


def open_run(cfg: TrainConfig, resume: Path | str | None, locks: ExitStack) -> OpenRun:
    """Create (or, for a resume, check) the run directory, lock it into ``locks``, load the checkpoint,
    and write ``config.yaml`` last, so that a refused resume leaves the directory as it was.

    Raises:
        ConfigError: a missing, non-empty (new run) or locked directory; a budget below what is done.
        CheckpointError: no usable checkpoint, or one from another config.
    """
    loaded = None
    if resume is not None:
        run_dir = Path(resume)
        if not run_dir.is_dir():
            raise ConfigError(f"{run_dir}: {_why_not_a_run(run_dir)}")
        locks.enter_context(RunLock(run_dir))
        loaded = load_checkpoint(run_dir, say=lambda msg: print(msg, flush=True))
        check_same_run(loaded.state["config"], cfg, loaded.path)
        done = loaded.state["counters"]["episodes"]
        if cfg.episodes < done:
            raise ConfigError(
                f"{cfg.episodes} is below the {done} episodes the run has done; give more to continue it",
                "episodes",
            )
    else:
        run_dir = Path(cfg.out_dir) / (cfg.run_name or run_dir_name(cfg))
        if run_dir.exists() and any(p.name != RunLock.NAME for p in run_dir.iterdir()):
            raise ConfigError(
                f"{run_dir}: run directory exists and is not empty (use --resume to continue it)"
            )
        run_dir.mkdir(parents=True, exist_ok=True)
        locks.enter_context(RunLock(run_dir))
    save_file(cfg, run_dir / "config.yaml")
    return OpenRun(run_dir, loaded)


def check_same_run(saved: dict[str, Any], cfg: TrainConfig, where: Path) -> None:
    """A checkpoint must come from this run's config, up to the resumable fields. The saved config is
    read through ``TrainConfig`` first, so fields added since (with their old behaviour as default) and
    options removed since (at their off value) are not differences."""
    try:
        saved = to_dict(saved_config(saved))
    except ConfigError as err:
        raise CheckpointError(f"{where}: the checkpoint's config is not a valid TrainConfig: {err}") from None

    def strip(d: dict[str, Any]) -> dict[str, Any]:
        d = json.loads(json.dumps(d))
        for f in (*RESUMABLE_FIELDS, *LOCATION_FIELDS):
            node = d
            *parents, last = f.split(".")
            for p in parents:
                node = node.get(p, {})
            node.pop(last, None)
        return d

    a, b = strip(saved), strip(to_dict(cfg))
    if a != b:
        diffs = _diff(a, b)
        raise CheckpointError(
            f"{where}: checkpoint is from a different run configuration (differs in {', '.join(diffs[:6])}); "
            "resume with the run's own directory and config"
        )


def _diff(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _diff(a.get(k), b.get(k), f"{prefix}.{k}" if prefix else k)
        return out
    return [] if a == b else [prefix or "<root>"]
