"""Checkpoints: atomic, safe to load, and checked against the run's config.

Layout of one checkpoint, ``RUN_DIR/checkpoints/ckpt_<episode:08d>/``:

- ``state.pt``: a plain dict of tensors, numbers, strings, lists and dicts, written by ``torch.save`` and
  read with ``torch.load(weights_only=True)`` (no pickled code): the format tag, the config, the
  learner's state (actor, twin critics, target critics, log-alpha, its three Adams), the curriculum,
  the counters, the statistics windows, the RNG states and the beta schedule;
- ``replay/`` (if ``replay.save_in_checkpoint``): the buffer's storage as memory-mapped tensors with JSON
  metadata, the sampler's priority trees and the sampler RNG (TorchRL's ``dumps``, minus its pickled
  prefetch queue, which is refused on load).

A checkpoint is written into ``ckpt_<episode>.tmp/`` and renamed into place, so a run killed while
saving leaves at worst a ``.tmp`` folder, which is ignored and cleaned up.
"""

from __future__ import annotations

import os
import pickle
import shutil
import zipfile
from pathlib import Path
from typing import Any

import torch

__all__ = [
    "CHECKPOINT_FORMAT",
    "CheckpointError",
    "latest_checkpoint",
    "list_checkpoints",
    "load_state",
    "save_checkpoint",
]

CHECKPOINT_FORMAT = "saccl-checkpoint-v1"
POLICY_FORMAT = "saccl-policy-v1"
_PREFIX = "ckpt_"
_UNSAFE_FILES = ("prefetch.pkl", "transform.t")


class CheckpointError(RuntimeError):
    """A checkpoint is missing, unreadable, corrupt, or from another kind of run."""


def checkpoint_root(run_dir: Path) -> Path:
    return Path(run_dir) / "checkpoints"


def list_checkpoints(run_dir: Path) -> list[Path]:
    """Complete checkpoints of a run, oldest first (``.tmp`` leftovers excluded)."""
    root = checkpoint_root(run_dir)
    if not root.is_dir():
        return []
    found = [
        p for p in root.iterdir() if p.is_dir() and p.name.startswith(_PREFIX) and not p.name.endswith(".tmp")
    ]
    return sorted(found, key=lambda p: p.name)


def latest_checkpoint(run_dir: Path) -> Path | None:
    ckpts = list_checkpoints(run_dir)
    return ckpts[-1] if ckpts else None


def save_checkpoint(
    run_dir: Path,
    episode: int,
    state: dict[str, Any],
    replay: Any | None = None,
    keep: int = 2,
    extra: dict[str, dict[str, Any]] | None = None,
) -> Path:
    """Write ``state`` (and optionally the replay buffer) as ``ckpt_<episode>`` atomically; prune old ones.

    Args:
        run_dir: the run directory.
        episode: the episode count, used in the folder name.
        state: a ``weights_only``-loadable dict (tensors, numbers, strings, lists, dicts).
        replay: a TorchRL replay buffer to dump alongside, or None.
        keep: how many of the newest checkpoints to keep.
        extra: more ``weights_only``-loadable files to write into the checkpoint, by file name (the
            policy, so that ``load_policy`` and ``eval/evaluate.py`` accept a checkpoint directory).
    """
    root = checkpoint_root(run_dir)
    root.mkdir(parents=True, exist_ok=True)
    name = f"{_PREFIX}{episode:08d}"
    final = root / name
    for leftover in root.glob(f"{_PREFIX}*.tmp"):
        shutil.rmtree(leftover, ignore_errors=True)
    if final.exists():  # already saved at this episode (e.g. periodic + final)
        return final
    tmp = root / f"{name}.tmp"
    tmp.mkdir()
    torch.save(state, tmp / "state.pt")
    for file_name, content in (extra or {}).items():
        torch.save(content, tmp / file_name)
    if replay is not None:
        replay.dumps(tmp / "replay")
        for unsafe in _UNSAFE_FILES:
            (tmp / "replay" / unsafe).unlink(missing_ok=True)
    _fsync_dir(tmp)
    os.replace(tmp, final)
    _fsync_dir(root)
    for old in list_checkpoints(run_dir)[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def _fsync_dir(path: Path) -> None:
    try:
        for child in path.iterdir():
            if child.is_file():
                with open(child, "rb") as f:
                    os.fsync(f.fileno())
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:  # pragma: no cover - best effort (some filesystems refuse directory fsync)
        pass


def load_state(path: Path, expected_format: str = CHECKPOINT_FORMAT) -> dict[str, Any]:
    """Read ``state.pt`` of a checkpoint folder (or a ``.pt`` file) with ``weights_only=True``.

    Raises:
        CheckpointError: the file is missing, truncated/corrupt, not a saccl file, or of another format.
    """
    path = Path(path)
    file = path / "state.pt" if path.is_dir() else path
    if not file.exists():
        raise CheckpointError(f"{file}: no such checkpoint file")
    try:
        state = torch.load(file, map_location="cpu", weights_only=True)
    except (
        RuntimeError,
        pickle.UnpicklingError,
        EOFError,
        zipfile.BadZipFile,
        ValueError,
        OSError,
        AttributeError,
    ) as err:
        reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise CheckpointError(
            f"{file}: not a readable checkpoint (corrupt, truncated, or not written by saccl): {reason[:300]}"
        ) from None
    if not isinstance(state, dict) or state.get("format") != expected_format:
        found = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise CheckpointError(f"{file}: not a {expected_format} file (found format {found!r})")
    return state


def check_replay_dir(path: Path) -> None:
    """Refuse replay folders carrying pickled files (TorchRL's prefetch queue or transforms)."""
    for unsafe in _UNSAFE_FILES:
        if (path / unsafe).exists():
            raise CheckpointError(f"{path / unsafe}: refusing to load a pickled file from a checkpoint")
    if not (path / "storage").is_dir():
        raise CheckpointError(f"{path}: replay folder without storage/ (incomplete checkpoint?)")
