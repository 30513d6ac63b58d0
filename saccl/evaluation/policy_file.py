"""The trained policy file, ``policy.pt``: its format, checked reading, and the actor it holds.

A run's final ``RUN_DIR/policy.pt`` and its snapshots (each with a ``.sha256`` sidecar) and each checkpoint's
``policy.pt`` (checksummed in the folder's ``manifest.json``) are a plain dict read with
``torch.load(weights_only=True)`` (no pickled code) after their checksum is checked; a file with neither is
not loaded. The dict holds the format tag
``POLICY_FORMAT``, the run's config (a plain mapping, as ``config.yaml``), ``observation_dim``,
``action_dim`` and the actor's ``state_dict``. Training writes it (``saccl.training.checkpoint``); evaluation
reads it here, without the training package.
"""

from __future__ import annotations

import hashlib
import json
import pickle
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from saccl.agents.sac import AgentConfig, make_actor
from saccl.config import ConfigError, UserError, from_dict
from saccl.task.env import EnvConfig

__all__ = [
    "POLICY_FORMAT",
    "READS_OLD_FILES",
    "CheckpointError",
    "PolicyFile",
    "read_policy",
    "read_pt",
    "refuse_removed",
    "snapshot_path",
    "verify_checkpoint",
]

POLICY_FORMAT = "saccl-policy-v1"
LAYOUT_FORMAT = "saccl-checkpoint-v2"
"""A checkpoint folder's layout: checksummed manifest, pickle-free ``replay.pt``."""
MANIFEST = "manifest.json"
ALLOWED_FILES = ("state.pt", "policy.pt", "replay.pt")
_MAX_MANIFEST_BYTES = 64 * 1024
_MAX_PT_BYTES = 64 * 1024**3
_LOAD_ERRORS = (
    RuntimeError,
    pickle.UnpicklingError,
    EOFError,
    zipfile.BadZipFile,
    ValueError,
    OSError,
    AttributeError,
    IndexError,
    KeyError,
    TypeError,
    UnicodeDecodeError,
    MemoryError,
    OverflowError,
    ImportError,
)
"""What ``torch.load(weights_only=True)`` raises on files it cannot read (random bytes give IndexError)."""


class CheckpointError(RuntimeError, UserError):
    """A checkpoint or policy file is missing, unreadable, corrupt, or from another kind of run."""


def snapshot_path(run_dir: Path, episode: int) -> Path:
    """A run's snapshot of the actor at the end of ``episode``, written when a validation is due
    (``saccl.training.loop``): ``RUN_DIR/snapshots/policy_ep<N>.pt``, N zero-padded to 6 digits."""
    return Path(run_dir) / "snapshots" / f"policy_ep{episode:06d}.pt"


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _is_zip(file: Path) -> bool:
    try:
        with open(file, "rb") as f:  # is_zipfile(path) would call an unreadable file "not a zip"
            return zipfile.is_zipfile(f)
    except OSError as err:
        raise CheckpointError(f"{file}: not readable: {err.strerror or err}") from None


def torch_load(file: Path) -> Any:
    """``torch.load(weights_only=True)`` on the CPU; any failure as a one-line ``CheckpointError``."""
    if Path(file).is_file() and not _is_zip(file):  # torch's own error for these says "101"
        raise CheckpointError(
            f"{file}: not a readable checkpoint: not a PyTorch zip archive (a truncated or corrupt file, or "
            "not one saccl wrote)"
        )
    try:
        return torch.load(file, map_location="cpu", weights_only=True)
    except _LOAD_ERRORS as err:
        text = str(err).strip()
        if "Weights only load failed" in text:  # torch's advice to unpickle anyway is not for us
            detail = next((ln for ln in text.splitlines() if "WeightsUnpickler error" in ln), "")
            detail = detail.split("error:", 1)[-1].strip()[:120]
            reason = "refused by the weights-only loader (not only tensors and plain data; unpickling it could run code)"
            reason += f": {detail}" if detail else ""
        else:
            reason = text.splitlines()[0] if text else type(err).__name__
        raise CheckpointError(
            f"{file}: not a readable checkpoint (corrupt, truncated, or not written by saccl): {reason[:200]}"
        ) from None


def verify_sidecar(file: Path, required: bool = False) -> None:
    """Check ``file`` against ``<file>.sha256`` (size and digest); a missing sidecar is an error if
    ``required``, else nothing is checked."""
    side = file.with_name(file.name + ".sha256")
    if not side.is_file():
        if required:
            raise CheckpointError(
                f"{file}: no checksum ({side.name} is missing): weights that cannot be verified are not loaded "
                "(saccl writes one beside every policy; a policy from before 2026-12-15 needs one written by hand, "
                "docs/hardening.md)"
            )
        return
    try:
        digest, size = side.read_text()[:200].split()
        size = int(size)
    except (OSError, ValueError):
        raise CheckpointError(f"{side}: malformed checksum file") from None
    if file.stat().st_size != size:
        raise CheckpointError(
            f"{file}: truncated or padded ({file.stat().st_size} bytes, {side.name} says {size})"
        )
    if sha256(file) != digest:
        raise CheckpointError(f"{file}: checksum mismatch against {side.name} (corrupt)")


def verify_checkpoint(ckpt: Path) -> dict[str, Any]:
    """Check a checkpoint folder against its manifest; returns the manifest.

    Raises:
        CheckpointError: no or a malformed manifest (a v1 checkpoint), a file not listed in it (e.g. a
            grafted TorchRL ``replay/`` folder), or a listed file missing, of the wrong size or checksum.
    """
    ckpt = Path(ckpt)
    mpath = ckpt / MANIFEST
    if not mpath.is_file():
        if (ckpt / "replay").exists() or (ckpt / "state.pt").exists():
            raise CheckpointError(
                f"{ckpt}: a checkpoint of the old format (v1, no {MANIFEST}) is not loaded: its replay "
                "folder is restored by TorchRL with pickle, which can run code; retrain, or resume from a "
                "v2 checkpoint"
            )
        raise CheckpointError(f"{ckpt}: no {MANIFEST} (incomplete or not a saccl checkpoint)")
    try:
        if mpath.stat().st_size > _MAX_MANIFEST_BYTES:
            raise ValueError("manifest too large")
        manifest = json.loads(mpath.read_text(encoding="utf-8"))
        files = manifest["files"]
        if manifest.get("format") != LAYOUT_FORMAT or not isinstance(files, dict):
            raise ValueError(f"format {str(manifest.get('format'))[:40]!r}")
        for fname, entry in files.items():
            if fname not in ALLOWED_FILES:
                raise ValueError(f"lists an unexpected file {fname[:40]!r}")
            if not (
                isinstance(entry, dict)
                and type(entry.get("bytes")) is int
                and 0 <= entry["bytes"] <= _MAX_PT_BYTES
                and isinstance(entry.get("sha256"), str)
                and len(entry["sha256"]) == 64
            ):
                raise ValueError(f"bad entry for {fname}")
        if "state.pt" not in files:
            raise ValueError("no state.pt")
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError) as err:
        raise CheckpointError(f"{mpath}: malformed manifest ({str(err)[:120]})") from None
    present = {p.name for p in ckpt.iterdir()}
    unexpected = sorted(present - set(files) - {MANIFEST})
    if unexpected:
        raise CheckpointError(
            f"{ckpt}: unexpected entr{'y' if len(unexpected) == 1 else 'ies'} {', '.join(unexpected[:4])} "
            "(not in the manifest); refusing to load anything else from a checkpoint"
        )
    for fname, entry in files.items():
        p = ckpt / fname
        if not p.is_file() or p.is_symlink():
            raise CheckpointError(f"{p}: missing (listed in the manifest)")
        size = p.stat().st_size
        if size != entry["bytes"]:
            raise CheckpointError(
                f"{p}: truncated or padded ({size} bytes, the manifest says {entry['bytes']})"
            )
        if sha256(p) != entry["sha256"]:
            raise CheckpointError(f"{p}: checksum mismatch (corrupt: bit flips or a modified file)")
    return manifest


def nonfinite(obj: Any, where: str = "") -> str | None:
    """The path of the first non-finite floating-point tensor in ``obj`` (statistics and RNG skipped)."""
    if isinstance(obj, torch.Tensor):
        if obj.is_floating_point() and not bool(torch.isfinite(obj).all()):
            return where or "<root>"
        return None
    if isinstance(obj, dict):
        items = obj.items()
    elif isinstance(obj, (list, tuple)):
        items = enumerate(obj)
    else:
        return None
    for k, v in items:
        if k in ("stats", "rng"):  # statistics may hold NaN (no eval yet); RNG states are bytes
            continue
        found = nonfinite(v, f"{where}.{k}" if where else str(k))
        if found:
            return found
    return None


def read_pt(file: Path, expected_format: str, *, verified: bool = False) -> dict[str, Any]:
    """A saccl ``.pt`` file: its checksum checked (the sidecar, which must exist unless ``verified``: the
    caller checked the file against a manifest), read ``weights_only``, of ``expected_format``, finite.

    Raises:
        CheckpointError: missing, without a checksum, truncated/corrupt, not a saccl file, of another
            format, non-finite.
    """
    if not file.exists():
        raise CheckpointError(f"{file}: no such checkpoint file")
    if not verified:
        verify_sidecar(file, required=True)
    state = torch_load(file)
    if not isinstance(state, dict) or state.get("format") != expected_format:
        found = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise CheckpointError(f"{file}: not a {expected_format} file (found format {str(found)[:40]!r})")
    bad = nonfinite(state)
    if bad:
        raise CheckpointError(f"{file}: non-finite values in {bad} (a diverged or corrupt checkpoint)")
    return state


@dataclass
class PolicyFile:
    """A loaded ``policy.pt``: the actor (eval mode) and the run's config as saved."""

    actor: torch.nn.Module
    config: Mapping[str, Any]
    """The run's whole config, a plain mapping (``saccl.training`` parses it into a ``TrainConfig``)."""
    env: EnvConfig
    """Its ``env`` section: the observation layout the actor takes."""


def read_policy(path: Path | str, device: str = "cpu") -> PolicyFile:
    """The actor of a run directory (its ``policy.pt``), a checkpoint folder or a ``policy.pt`` file.

    Raises:
        CheckpointError: missing, corrupt or foreign file, or an observation size that this version's
            layout no longer gives.
        ConfigError: its config's ``env`` or ``agent`` section is invalid.
    """
    from torchrl.data import Bounded, Unbounded

    path = Path(path)
    file = path / "policy.pt" if path.is_dir() else path
    folder = file.parent
    in_checkpoint = (folder / MANIFEST).is_file()
    if in_checkpoint:  # a checkpoint's policy: its manifest holds the checksum, as on resume
        if file.name not in verify_checkpoint(folder)["files"]:
            raise CheckpointError(f"{file}: not listed in {folder / MANIFEST}")
    state = read_pt(file, POLICY_FORMAT, verified=in_checkpoint)
    config = refuse_removed(state["config"])
    env = from_dict(EnvConfig, config.get("env", {}), "env")
    if int(state["observation_dim"]) != env.observation.size():
        raise CheckpointError(
            f"{file}: the policy takes {state['observation_dim']} observation entries but its config gives "
            f"{env.observation.size()} with this version of saccl (the observation layout changed since "
            "it was trained); retrain it"
        )
    agent = from_dict(AgentConfig, config.get("agent", {}), "agent")
    actor = make_actor(
        agent, Unbounded((state["observation_dim"],)), Bounded(-1.0, 1.0, (state["action_dim"],))
    )
    actor.load_state_dict(state["actor"])
    return PolicyFile(actor.to(device).eval(), config, env)


READS_OLD_FILES = "14b4eb3"
"""The last commit that reads files of the older formats refused here (removed options, pre-Learner checkpoints)."""
_REMOVED_OPTIONS = (
    "guide",
    "env.reward.approach",
    "env.reward.explore",
    "env.observation.time_feature",
    "env.observation.visit_grid",
    "replay.n_step",
    "sac.min_alpha",
)
"""Options deleted because they measured no gain (docs/notes.md, the speed and "one house" entries)."""
_RETIRED = {
    "sac.compile": (False, "51eb230"),
    "env.drive.allow_reverse": (True, "51eb230"),
    "env.reward.obstacle_range_m": (1.2, "51eb230"),
    "env.declare_below_p": (0.05, "9466903"),
}
"""Options with one value saccl now always uses, each with the last commit that has the option: a saved
config without it, or with it at that value, reads as before; any other value is refused."""


def refuse_removed(data: Mapping[str, Any]) -> dict[str, Any]:
    """``data`` (a saved config) without the retired options at their fixed value, or ``ConfigError`` naming
    the first removed option it holds, or a retired one set otherwise, and the commit that still reads it."""
    for dotted in (*_REMOVED_OPTIONS, *_RETIRED):
        node: Any = data
        for part in dotted.split("."):
            node = node.get(part, _MISSING) if isinstance(node, Mapping) else _MISSING
        value, commit = _RETIRED.get(dotted, (_MISSING, READS_OLD_FILES))
        if node is _MISSING or (node == value and type(node) is type(value)):
            continue
        why = "it measured no gain" if value is _MISSING else f"saccl now always uses {value!r}"
        raise ConfigError(
            f"option removed ({why}); this file comes from an older saccl: commit {commit} still reads it "
            f"(git checkout {commit})",
            dotted,
        )
    return _without(data, _RETIRED)


def _without(data: Mapping[str, Any], dotted: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of ``data`` with the ``dotted`` keys left out (the mappings on their paths copied)."""
    out = dict(data)
    for key in dotted:
        *head, last = key.split(".")
        node = out
        for part in head:
            child = node.get(part)
            if not isinstance(child, Mapping):
                break
            node[part] = node = dict(child)
        else:
            node.pop(last, None)
    return out


_MISSING = object()
