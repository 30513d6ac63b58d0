"""Checkpoints: nothing in them can run code, every file is checksummed, writes are all-or-nothing.

Layout of one checkpoint, ``RUN_DIR/checkpoints/ckpt_<episode:08d>/`` (format ``saccl-checkpoint-v2``):

- ``state.pt``: a plain dict of tensors, numbers, strings, lists and dicts, written by ``torch.save`` and
  read with ``torch.load(weights_only=True)`` (no pickled code): the format tag, the config, the
  learner's state (actor, twin critics, target critics, log-alpha, its three Adams), the curriculum,
  the counters, the statistics windows, the RNG states and the beta schedule;
- ``policy.pt``: the actor alone (``load_policy`` and ``eval/evaluate.py`` accept a checkpoint folder);
- ``replay.pt`` (if ``replay.save_in_checkpoint``): the *filled* part of the replay buffer, its write
  cursor, the PER tree leaves and max priority (``saccl.agents.replay.replay_state``), also ``weights_only``
  and checked against an explicit schema on load;
- ``manifest.json``: the format, the episode and, per file, its size and SHA-256.

Loading verifies the manifest first: a file that is missing, truncated, bit-flipped or not listed (e.g.
a TorchRL ``replay/`` folder, whose ``loads`` would unpickle ``NonTensorData`` and ``rng_state``) is
refused. ``load_checkpoint`` falls back from a corrupt newest checkpoint to the previous one and says so.

Writing: free space is checked first; the files go into ``ckpt_<episode>.tmp/``, are fsynced, the
manifest last, and the folder is renamed into place. A failed write (ENOSPC, EIO, EFBIG) removes the
``.tmp`` folder, leaves the previous checkpoints untouched and raises ``CheckpointError`` (one line).

Checkpoints of format v1 (TorchRL's ``dumps`` folder, no manifest) are refused with a clear error:
their replay folder is restored with pickle, which can run code.
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import shutil
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from saccl.evaluation.policy_file import (
    ALLOWED_FILES,
    LAYOUT_FORMAT,
    MANIFEST,
    POLICY_FORMAT,
    CheckpointError,
    read_pt,
    torch_load,
    verify_checkpoint,
)

__all__ = [
    "CHECKPOINT_FORMAT",
    "CheckpointError",
    "LoadedCheckpoint",
    "checkpoint_episode",
    "POLICY_FORMAT",
    "latest_checkpoint",
    "list_checkpoints",
    "load_checkpoint",
    "load_state",
    "new_writer",
    "save_checkpoint",
    "verify_checkpoint",
]

CHECKPOINT_FORMAT = "saccl-checkpoint-v1"
"""The format tag inside ``state.pt`` (its content; unchanged since v1)."""
REPLAY_FILE = "replay.pt"
_PREFIX = "ckpt_"


def checkpoint_root(run_dir: Path) -> Path:
    return Path(run_dir) / "checkpoints"


def list_checkpoints(run_dir: Path) -> list[Path]:
    """Complete checkpoints of a run, oldest first (``.tmp`` leftovers excluded)."""
    root = checkpoint_root(run_dir)
    if not root.is_dir():
        return []
    found = [
        p
        for p in root.iterdir()
        if p.is_dir()
        and p.name.startswith(_PREFIX)
        and not p.name.endswith(".tmp")
        and checkpoint_episode(p) >= 0
    ]
    return sorted(found, key=lambda p: p.name)


def checkpoint_episode(path: Path) -> int:
    """The episode a ``ckpt_<episode:08d>`` folder was saved at (-1 for any other name)."""
    tail = path.name[len(_PREFIX) :]
    return int(tail) if tail.isdigit() and len(tail) == 8 else -1


def latest_checkpoint(run_dir: Path) -> Path | None:
    ckpts = list_checkpoints(run_dir)
    return ckpts[-1] if ckpts else None


# ---------------------------------------------------------------------------------------------- writing
class _HashingWriter:
    """The file object ``torch.save`` writes to: every byte goes to the fd (whole, or an ``OSError`` with its
    errno, which torch would otherwise wrap into an opaque RuntimeError) and into a SHA-256."""

    def __init__(self, fd: int) -> None:
        self.fd, self.hash, self.size, self.error = fd, hashlib.sha256(), 0, None

    def write(self, data: Any) -> int:
        view = memoryview(data).cast("B")
        done = 0
        try:
            while done < len(view):
                done += os.write(self.fd, view[done:])
        except OSError as err:
            self.error = err
            raise
        self.hash.update(view)
        self.size += len(view)
        return len(view)

    def flush(self) -> None:
        pass


def _write_pt(obj: Any, path: Path) -> dict[str, Any]:
    """``torch.save`` through ``_HashingWriter``, then fsync; the manifest entry (size, sha256)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        out = _HashingWriter(fd)
        try:
            torch.save(obj, out)
        except RuntimeError:
            if out.error is not None:
                raise out.error from None
            raise
        os.fsync(fd)
    finally:
        os.close(fd)
    return {"bytes": out.size, "sha256": out.hash.hexdigest()}


def _tensor_bytes(obj: Any) -> int:
    if isinstance(obj, torch.Tensor):
        return obj.element_size() * obj.numel()
    if isinstance(obj, dict):
        return sum(_tensor_bytes(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return sum(_tensor_bytes(v) for v in obj)
    return 64


def check_free_space(folder: Path, need: int) -> None:
    """``CheckpointError`` unless ``folder``'s filesystem has ``need`` bytes (plus 10% and 1 MiB) free."""
    free = shutil.disk_usage(folder).free
    want = int(need * 1.1) + (1 << 20)
    if free < want:
        raise CheckpointError(
            f"{folder}: not enough free disk space for a checkpoint (needs about {want / 2**20:.1f} MiB, "
            f"{free / 2**20:.1f} MiB free); the previous checkpoint is intact"
        )


def save_checkpoint(
    run_dir: Path,
    episode: int,
    state: dict[str, Any],
    replay: Any | None = None,
    keep: int = 2,
    extra: dict[str, dict[str, Any]] | None = None,
    writer: str | None = None,
) -> Path:
    """Write ``state`` (and optionally the replay buffer) as ``ckpt_<episode>`` atomically; prune old ones.

    Args:
        run_dir: the run directory.
        episode: the episode count, used in the folder name.
        state: a ``weights_only``-loadable dict (tensors, numbers, strings, lists, dicts).
        replay: a TorchRL replay buffer (saved as ``saccl.agents.replay.replay_state``), or None.
        keep: how many of the newest checkpoints to keep.
        extra: more ``weights_only``-loadable files by name (only ``policy.pt``).
        writer: who saves (one token per training session, kept in the manifest). A checkpoint already
            at this episode by the same writer is kept (periodic, then final); any other is replaced: it
            is the corrupt one a resume fell back past, as a valid one would have been resumed from.

    Raises:
        CheckpointError: not enough free space, or a write failed (ENOSPC, EIO...); the partial folder
            is removed and earlier checkpoints are untouched.
    """
    from saccl.agents.replay import replay_nbytes, replay_state

    root = checkpoint_root(run_dir)
    root.mkdir(parents=True, exist_ok=True)
    name = f"{_PREFIX}{episode:08d}"
    final = root / name
    for leftover in root.glob(f"{_PREFIX}*.tmp"):
        shutil.rmtree(leftover, ignore_errors=True)
    if final.exists() and writer is not None and _writer_of(final) == writer:
        return final  # this session saved this episode already (periodic, then final)
    files: dict[str, Any] = {"state.pt": state, **(extra or {})}
    unknown = set(files) - set(ALLOWED_FILES)
    if unknown:
        raise ValueError(f"unexpected checkpoint files {sorted(unknown)}")
    need = sum(_tensor_bytes(v) for v in files.values()) + (
        replay_nbytes(replay) if replay is not None else 0
    )
    check_free_space(root, need)
    tmp = root / f"{name}.tmp"
    try:
        tmp.mkdir()
        manifest: dict[str, Any] = {
            "format": LAYOUT_FORMAT,
            "episode": int(episode),
            "writer": writer,
            "files": {},
        }
        for file_name, content in files.items():
            manifest["files"][file_name] = _write_pt(content, tmp / file_name)
        if replay is not None:
            manifest["files"][REPLAY_FILE] = _write_pt(replay_state(replay), tmp / REPLAY_FILE)
        with open(tmp / MANIFEST, "w") as f:
            json.dump(manifest, f, indent=1)
            f.flush()
            os.fsync(f.fileno())
        _fsync_dir(tmp)
        if final.exists():
            # Another session's checkpoint at this episode: the corrupt one a resume fell back past (a
            # valid one would have been resumed from). Left in place it would shadow this one.
            aside = root / f"{name}.replaced"
            shutil.rmtree(aside, ignore_errors=True)
            os.replace(final, aside)
            os.replace(tmp, final)
            shutil.rmtree(aside, ignore_errors=True)
        else:
            os.replace(tmp, final)
        _fsync_dir(root)
    except (OSError, RuntimeError) as err:
        shutil.rmtree(tmp, ignore_errors=True)
        raise CheckpointError(
            f"{final}: writing the checkpoint failed ({_why(err)}); removed the partial folder, the "
            "previous checkpoint is intact"
        ) from None
    for old in list_checkpoints(run_dir)[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def new_writer() -> str:
    """A token for ``save_checkpoint(writer=...)``: one per training session."""
    return uuid.uuid4().hex


def _writer_of(ckpt: Path) -> str | None:
    try:
        return str(json.loads((ckpt / MANIFEST).read_text(encoding="utf-8")).get("writer"))
    except (OSError, ValueError, AttributeError):
        return None


def _why(err: BaseException) -> str:
    code = getattr(err, "errno", None)
    if code is None:  # torch.save wraps the OS error in a RuntimeError: look for the errno's text
        text = str(err)
        for code_ in (errno.ENOSPC, errno.EIO, errno.EFBIG, errno.EDQUOT, errno.EROFS):
            if os.strerror(code_) in text:
                code = code_
                break
        else:
            return text.strip().splitlines()[0][:200] if text.strip() else type(err).__name__
    return f"{errno.errorcode.get(code, code)}: {os.strerror(code)}"


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:  # pragma: no cover - best effort (some filesystems refuse directory fsync)
        pass


def write_policy_file(obj: dict[str, Any], path: Path) -> None:
    """The run's final ``policy.pt`` plus ``policy.pt.sha256``, each through a temporary file and a rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        entry = _write_pt(obj, tmp)
        os.replace(tmp, path)
        side = path.with_name(path.name + ".sha256")
        side_tmp = side.with_name(f".{side.name}.tmp")
        side_tmp.write_text(f"{entry['sha256']}  {entry['bytes']}\n")
        os.replace(side_tmp, side)
    except (OSError, RuntimeError) as err:
        tmp.unlink(missing_ok=True)
        raise CheckpointError(f"{path}: writing the policy failed ({_why(err)})") from None


# ---------------------------------------------------------------------------------------------- reading
def load_state(path: Path, expected_format: str = CHECKPOINT_FORMAT) -> dict[str, Any]:
    """``state.pt`` of a checkpoint folder, verified against its manifest first, or a ``.pt`` file
    (``saccl.evaluation.policy_file.read_pt``: its sidecar or its folder's manifest checked, ``weights_only``,
    finite); ``CheckpointError`` if not."""
    path = Path(path)
    folder, file = (path, path / "state.pt") if path.is_dir() else (path.parent, path)
    if (folder / MANIFEST).is_file() or path.is_dir():
        verify_checkpoint(folder)
        return read_pt(file, expected_format, verified=True)
    return read_pt(file, expected_format)


def _check_counters(state: dict[str, Any], file: Path) -> None:
    counters = state.get("counters")
    if not isinstance(counters, dict):
        raise CheckpointError(f"{file}: incomplete checkpoint (no counters)")
    for k, v in counters.items():
        ok = (type(v) is int and v >= 0) or (type(v) is float and math.isfinite(v) and v >= 0)
        if not ok:
            raise CheckpointError(
                f"{file}: counter {str(k)[:40]} = {str(v)[:40]} is not a finite number >= 0"
            )


@dataclass
class LoadedCheckpoint:
    """What ``load_checkpoint`` found: the folder, its state, its replay dict (or None) and the checkpoints
    it skipped on the way (newest first, with the reason)."""

    path: Path
    state: dict[str, Any]
    replay: dict[str, Any] | None
    skipped: list[str] = field(default_factory=list)


def load_one(ckpt: Path) -> LoadedCheckpoint:
    """Verify and read one checkpoint folder (state, counters, replay schema)."""
    from saccl.agents.replay import ReplayError, check_replay_state

    state = load_state(ckpt)
    _check_counters(state, ckpt / "state.pt")
    replay = None
    if (ckpt / REPLAY_FILE).exists():
        replay = torch_load(ckpt / REPLAY_FILE)
        try:
            check_replay_state(replay)
        except ReplayError as err:
            raise CheckpointError(f"{ckpt / REPLAY_FILE}: {err}") from None
    elif isinstance(state.get("replay"), dict) and state["replay"].get("saved"):
        raise CheckpointError(
            f"{ckpt}: the state says the replay buffer was saved, but {REPLAY_FILE} is missing"
        )
    return LoadedCheckpoint(ckpt, state, replay)


def load_checkpoint(run_dir: Path, say: Callable[[str], None] | None = None) -> LoadedCheckpoint:
    """The newest checkpoint of ``run_dir`` that verifies; corrupt newer ones are skipped (and ``say``-ed).

    Raises:
        CheckpointError: no checkpoint, or none that verifies (the message lists why each failed).
    """
    ckpts = list_checkpoints(run_dir)
    if not ckpts:
        raise CheckpointError(f"{run_dir}: no checkpoint to resume from (checkpoints/ckpt_* missing)")
    skipped: list[str] = []
    for ckpt in reversed(ckpts):
        try:
            loaded = load_one(ckpt)
        except CheckpointError as err:
            skipped.append(str(err))
            if say is not None and ckpt != ckpts[0]:
                say(f"warning: {err}; falling back to the previous checkpoint")
            continue
        loaded.skipped = skipped
        return loaded
    if len(skipped) == 1:
        raise CheckpointError(skipped[0])
    raise CheckpointError(f"{run_dir}: no usable checkpoint ({len(skipped)} tried; newest: {skipped[0]})")
