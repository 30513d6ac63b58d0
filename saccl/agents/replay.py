"""Replay buffers from TorchRL: uniform, prioritized (PER, the paper's Eq. 12-14), or sequence slices (LSTM).

- Uniform: ``TensorDictReplayBuffer`` over a ``LazyTensorStorage`` with a ``RandomSampler``.
- Prioritized: ``TensorDictPrioritizedReplayBuffer`` (a ``PrioritizedSampler`` over TorchRL's C++
  segment trees). Priority ``p_i = |delta_i| + eps`` from the TD error the loss writes under
  ``"td_error"``; sampling probability ``P(i) = p_i^alpha / sum_k p_k^alpha``; new transitions enter at
  the largest priority seen so far. ``sample()`` adds ``"index"`` and ``"priority_weight"``
  ``w_i = (N P(i))^-beta / max_j w_j`` (normalised by the largest weight, so ``w_i <= 1``, which is the
  paper's ``min(w_i, 1)``). ``SACLoss`` reads ``"priority_weight"`` and applies it to all three losses as
  ``sum_i w_i l_i / sum_i w_i``. ``beta`` anneals linearly to ``beta_final`` (``make_beta_scheduler``),
  and ``update_priorities`` writes the new TD errors back after every gradient step; a non-finite TD
  error (which would corrupt the sum tree: "Range exceeds valid bounds") is replaced by the current
  largest priority and counted.
- Slices (``agent.lstm``): ``SliceSampler`` draws ``batch_size // slice_len`` contiguous, within-episode
  sequences (trajectories are told apart by the ``"episode"`` entry each transition carries); the batch
  comes back as [slices, time] with ``("collector", "mask")`` for the padding of short episodes, which
  ``SACLoss`` honours. The LSTM's recurrent state is stored with every transition, so a sequence starts
  from the state the actor had at collection time (the "stored state" strategy of R2D2).

PER never falls back to uniform sampling: ``make_replay_buffer`` checks the segment tree first and
raises ``ReplayError`` if TorchRL's extension is missing (run ``scripts/build_torchrl_ext.py``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Annotated

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictPrioritizedReplayBuffer, TensorDictReplayBuffer
from torchrl.data.replay_buffers import PrioritizedSampler, RandomSampler, SliceSampler
from torchrl.data.replay_buffers.scheduler import LinearScheduler

from saccl.config import ConfigError, Ge, PositiveFloat, UnitInterval, UserError, check_fields

__all__ = [
    "EPISODE_KEY",
    "ReplayConfig",
    "ReplayError",
    "make_beta_scheduler",
    "make_replay_buffer",
    "REPLAY_FORMAT",
    "check_replay_state",
    "load_replay_state",
    "replay_nbytes",
    "replay_state",
    "require_segment_tree",
    "update_priorities",
]

EPISODE_KEY = "episode"
"""Integer episode id stored with each transition (the slice sampler's trajectory key)."""


class ReplayError(RuntimeError, UserError):
    """The replay buffer cannot be built as configured (e.g. PER without TorchRL's segment tree)."""


@dataclass(frozen=True)
class ReplayConfig:
    """Experience replay. ``prioritized`` is set by the variant (only ``saccl`` uses PER)."""

    capacity: Annotated[int, Ge(1)] = 1_000_000
    """Transitions kept (oldest overwritten first)."""
    prioritized: bool = True
    """Prioritized experience replay (TD-error priorities); False = uniform."""
    alpha: UnitInterval = 0.6
    """PER exponent alpha_per: 0 = uniform, 1 = fully proportional to priority."""
    beta: UnitInterval = 0.4
    """Initial importance-sampling exponent beta."""
    beta_final: UnitInterval = 1.0
    """beta at the end of the annealing."""
    beta_anneal_updates: Annotated[int, Ge(1)] = 200_000
    """Gradient steps over which beta goes linearly from ``beta`` to ``beta_final``."""
    eps: PositiveFloat = 1e-4
    """epsilon of p_i = |delta_i| + epsilon (keeps zero-error transitions sampleable)."""
    save_in_checkpoint: bool = True
    """Write the buffer's contents (and priorities) into every checkpoint, so a resumed run really
    continues; it costs disk in proportion to the stored transitions: 216 B each with the paper's 22-D
    observation, 2.2 kB with ``sac_lstm``'s stored recurrent state (the ``paper`` and ``lstm`` grids'
    checkpoints, ``replay.pt`` over the env steps, 2026-12-25)."""

    __post_init__ = check_fields


def require_segment_tree() -> None:
    """Raise ``ReplayError`` unless TorchRL's C++ segment trees (needed by PER) import and work."""
    try:
        from torchrl._torchrl import MinSegmentTreeFp32, SumSegmentTreeFp32
    except ImportError as err:
        raise ReplayError(
            "prioritized replay needs TorchRL's C++ extension (SumSegmentTreeFp32), which does not load "
            f"against this torch ({torch.__version__}): {err}. Rebuild it with "
            "`.venv/bin/python scripts/build_torchrl_ext.py` (about 90 s), or set replay.prioritized=false "
            "(the 'sac' or 'sac_cl' variants) to train with uniform replay."
        ) from None
    tree = SumSegmentTreeFp32(4)
    tree[1] = 2.0
    if abs(tree.query(0, 4) - 2.0) > 1e-6 or MinSegmentTreeFp32 is None:
        raise ReplayError("TorchRL's SumSegmentTreeFp32 loaded but gives wrong sums; rebuild the extension")


def make_replay_buffer(
    cfg: ReplayConfig,
    batch_size: int,
    *,
    slice_len: int | None = None,
    generator: torch.Generator | None = None,
    device: str | torch.device = "cpu",
) -> TensorDictReplayBuffer:
    """The buffer for one variant.

    Args:
        cfg: capacity and PER settings.
        batch_size: transitions per ``sample()``.
        slice_len: if given, sample [batch_size // slice_len, slice_len] within-episode sequences (LSTM);
            incompatible with ``cfg.prioritized``.
        generator: the sampler's RNG (seeded by the trainer, saved in checkpoints). Without it the
            prioritized sampler would draw from NumPy's global RNG.
        device: where the storage lives.

    Raises:
        ReplayError: PER requested but TorchRL's segment tree is unavailable.
        ConfigError: PER combined with sequence sampling.
    """
    storage = LazyTensorStorage(cfg.capacity, device=device)
    if slice_len is not None:
        if cfg.prioritized:
            raise ConfigError(
                "prioritized replay with the LSTM's sequence sampling is not supported", "replay.prioritized"
            )
        if batch_size % slice_len:
            raise ConfigError(
                f"sac.batch_size={batch_size} must be a multiple of agent.lstm_slice_len={slice_len}",
                "sac.batch_size",
            )
        sampler = SliceSampler(
            slice_len=slice_len,
            traj_key=EPISODE_KEY,
            strict_length=False,
            output_layout="batch_time",
        )
        rb = TensorDictReplayBuffer(
            storage=storage, sampler=sampler, batch_size=batch_size, generator=generator
        )
    elif cfg.prioritized:
        require_segment_tree()
        rb = TensorDictPrioritizedReplayBuffer(
            alpha=cfg.alpha,
            beta=cfg.beta,
            eps=cfg.eps,
            storage=storage,
            batch_size=batch_size,
            priority_key="td_error",
            generator=generator,
        )
        if not isinstance(rb.sampler, PrioritizedSampler):  # pragma: no cover - TorchRL contract
            raise ReplayError(f"expected a PrioritizedSampler, got {type(rb.sampler).__name__}")
    else:
        rb = TensorDictReplayBuffer(
            storage=storage, sampler=RandomSampler(), batch_size=batch_size, generator=generator
        )
    return rb


def make_beta_scheduler(cfg: ReplayConfig, rb: TensorDictReplayBuffer) -> LinearScheduler | None:
    """Linear beta annealing ``beta -> beta_final`` over ``beta_anneal_updates`` calls of ``.step()``
    (one per gradient step); None for non-prioritized buffers."""
    if not isinstance(rb.sampler, PrioritizedSampler):
        return None
    return LinearScheduler(rb, "beta", final_value=cfg.beta_final, num_steps=cfg.beta_anneal_updates)


def update_priorities(rb: TensorDictReplayBuffer, batch: TensorDictBase, key: str = "td_error") -> int:
    """Write the loss's TD errors back as priorities (PER only); returns how many were non-finite.

    Non-finite errors are replaced by the largest finite error of the batch (or 1.0), so one diverged
    sample neither crashes the sum tree nor falls out of the sampling.
    """
    if not isinstance(rb.sampler, PrioritizedSampler):
        return 0
    td_error = batch.get(key).detach()
    finite = torch.isfinite(td_error)
    n_bad = int((~finite).sum())
    if n_bad:
        fill = td_error[finite].abs().max() if finite.any() else torch.ones(())
        td_error = torch.where(finite, td_error.abs(), fill)
        batch.set(key, td_error)
    rb.update_tensordict_priority(batch)
    return n_bad


# ---------------------------------------------------------------------------------------------- save / load
REPLAY_FORMAT = "saccl-replay-v1"
"""Format tag of ``replay_state``: plain tensors, numbers, strings, lists and dicts (no pickled objects)."""

_KEY_PART = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,63}$")
_DTYPES = {
    str(t): t
    for t in (
        torch.float16,
        torch.bfloat16,
        torch.float32,
        torch.float64,
        torch.int8,
        torch.int16,
        torch.int32,
        torch.int64,
        torch.uint8,
        torch.bool,
    )
}
_REPLAY_KEYS = {"format", "capacity", "len", "cursor", "write_count", "last_cursor", "entries", "sampler"}


def _sampler_kind(rb: TensorDictReplayBuffer) -> str:
    if isinstance(rb.sampler, PrioritizedSampler):
        return "prioritized"
    if isinstance(rb.sampler, SliceSampler):
        return "slice"
    if isinstance(rb.sampler, RandomSampler):
        return "random"
    raise ReplayError(f"cannot save a replay buffer with a {type(rb.sampler).__name__}")


def replay_state(rb: TensorDictReplayBuffer) -> dict:
    """The buffer's content as a ``torch.load(weights_only=True)``-safe dict, sized to what is filled.

    Only the first ``len(rb)`` slots are kept (the storage fills 0, 1, ... and then wraps), with the write
    cursor, the write count, the storage's last cursor (where a full buffer wraps, read by the slice
    sampler) and, for PER, the sum/min-tree leaves of those slots and the running max priority. The
    sampler's RNG lives in the training state (``rb._rng``). ``load_replay_state`` restores it exactly.
    """
    storage = rb.storage
    n = len(storage)
    entries = []
    if n:
        data = storage._storage[:n]
        for key in sorted(data.keys(include_nested=True, leaves_only=True), key=str):
            parts = [key] if isinstance(key, str) else list(key)
            value = data.get(key)
            if not isinstance(value, torch.Tensor):
                raise ReplayError(f"replay entry {parts} is a {type(value).__name__}, not a tensor")
            entries.append({"key": parts, "tensor": value.detach().cpu().contiguous().clone()})
    last = storage._last_cursor_index if n else None
    sampler: dict = {"kind": _sampler_kind(rb)}
    if sampler["kind"] == "prioritized":
        s = rb.sampler
        idx = torch.arange(n, dtype=torch.long)
        value, index = s._max_priority
        sampler.update(
            sum_tree=torch.as_tensor(s._sum_tree[idx]).clone() if n else torch.zeros(0),
            min_tree=torch.as_tensor(s._min_tree[idx]).clone() if n else torch.zeros(0),
            max_priority=None if value is None else torch.as_tensor(value).detach().cpu().clone(),
            max_priority_index=None if index is None else int(index),
            alpha=float(s.alpha),
            beta=float(s.beta),
            eps=float(s._eps),
        )
    return {
        "format": REPLAY_FORMAT,
        "capacity": int(storage.max_size),
        "len": int(n),
        "cursor": int(rb.writer._cursor),
        "write_count": int(rb.writer._write_count),
        "last_cursor": -1 if last is None else int(last),
        "entries": entries,
        "sampler": sampler,
    }


def replay_nbytes(rb: TensorDictReplayBuffer) -> int:
    """Approximate size of ``replay_state(rb)`` on disk, bytes (for the free-space check)."""
    n = len(rb.storage)
    if not n:
        return 4096
    data = rb.storage._storage
    per_row = sum(
        v.element_size() * (v[0].numel() if v.ndim else 1)
        for v in data.values(include_nested=True, leaves_only=True)
        if isinstance(v, torch.Tensor)
    )
    return n * (per_row + 16) + 65536


def check_replay_state(state: object, capacity: int | None = None) -> dict:
    """Check a loaded replay dict against the schema of ``replay_state``; raise ``ReplayError`` if it is not.

    Every entry must be a tensor of an allowed dtype with ``len`` rows, keys plain identifiers, floating
    values finite, counters in range and priorities finite and >= 0.
    """

    def bad(msg: str) -> ReplayError:
        return ReplayError(f"replay state: {msg}")

    if not isinstance(state, dict) or state.get("format") != REPLAY_FORMAT:
        found = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise bad(f"not a {REPLAY_FORMAT} dict (found {str(found)[:40]!r})")
    extra = set(state) - _REPLAY_KEYS
    missing = _REPLAY_KEYS - set(state)
    if extra or missing:
        raise bad(f"unexpected keys {sorted(map(str, extra))[:5]}, missing {sorted(missing)}")
    ints = {k: state[k] for k in ("capacity", "len", "cursor", "write_count", "last_cursor")}
    for k, v in ints.items():
        if type(v) is not int:
            raise bad(f"{k} must be an int, got {type(v).__name__}")
    cap, n = ints["capacity"], ints["len"]
    if capacity is not None and cap != capacity:
        raise bad(f"capacity {cap} differs from the configured replay.capacity {capacity}")
    if not (1 <= cap and 0 <= n <= cap and 0 <= ints["cursor"] < cap and ints["write_count"] >= n):
        raise bad(
            f"inconsistent counters (capacity {cap}, len {n}, cursor {ints['cursor']}, "
            f"write_count {ints['write_count']})"
        )
    if n < cap and ints["cursor"] != n % cap:
        raise bad(f"cursor {ints['cursor']} does not follow len {n} of a buffer that is not full")
    if not -1 <= ints["last_cursor"] < cap:
        raise bad(f"last_cursor {ints['last_cursor']} outside [-1, {cap})")
    entries = state["entries"]
    if not isinstance(entries, list) or (n and not entries):
        raise bad("entries must be a non-empty list when len > 0")
    seen = set()
    for i, e in enumerate(entries):
        if not (isinstance(e, dict) and set(e) == {"key", "tensor"}):
            raise bad(f"entries[{i}] must be a dict with 'key' and 'tensor'")
        key, t = e["key"], e["tensor"]
        if not (
            isinstance(key, list)
            and 1 <= len(key) <= 4
            and all(isinstance(p, str) and _KEY_PART.match(p) for p in key)
        ):
            raise bad(f"entries[{i}].key must be 1-4 identifiers, got {str(key)[:60]!r}")
        if tuple(key) in seen:
            raise bad(f"duplicate entry {'.'.join(key)}")
        seen.add(tuple(key))
        if type(t) is not torch.Tensor or str(t.dtype) not in _DTYPES:
            raise bad(f"{'.'.join(key)} must be a plain tensor of a numeric dtype")
        if t.ndim < 1 or t.shape[0] != n or t.ndim > 6:
            raise bad(f"{'.'.join(key)} has shape {tuple(t.shape)}, expected ({n}, ...)")
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            raise bad(f"{'.'.join(key)} holds non-finite values")
    sampler = state["sampler"]
    if not isinstance(sampler, dict) or sampler.get("kind") not in ("prioritized", "random", "slice"):
        raise bad("sampler.kind must be prioritized, random or slice")
    if sampler["kind"] == "prioritized":
        want = {"kind", "sum_tree", "min_tree", "max_priority", "max_priority_index", "alpha", "beta", "eps"}
        if set(sampler) != want:
            raise bad(f"sampler keys must be {sorted(want)}")
        for name in ("sum_tree", "min_tree"):
            t = sampler[name]
            if type(t) is not torch.Tensor or not t.is_floating_point() or tuple(t.shape) != (n,):
                raise bad(f"sampler.{name} must be a float tensor of shape ({n},)")
            if not bool((torch.isfinite(t) & (t >= 0)).all()):
                raise bad(f"sampler.{name} holds non-finite or negative priorities")
            if n and not bool((t > 0).all()):
                raise bad(f"sampler.{name} holds zero priorities for stored transitions")
        mp, mpi = sampler["max_priority"], sampler["max_priority_index"]
        if mp is not None and not (
            type(mp) is torch.Tensor and mp.numel() == 1 and bool(torch.isfinite(mp).all()) and float(mp) >= 0
        ):
            raise bad("sampler.max_priority must be None or a finite scalar tensor >= 0")
        if mpi is not None and not (type(mpi) is int and 0 <= mpi < cap):
            raise bad("sampler.max_priority_index must be None or an index into the buffer")
        for name in ("alpha", "beta", "eps"):
            v = sampler[name]
            if type(v) is not float or not math.isfinite(v) or v < 0:
                raise bad(f"sampler.{name} must be a finite float >= 0")
    elif set(sampler) != {"kind"}:
        raise bad(f"a {sampler['kind']} sampler has no state, got keys {sorted(map(str, sampler))[:5]}")
    return state


def load_replay_state(rb: TensorDictReplayBuffer, state: dict) -> None:
    """Restore ``replay_state`` output into a freshly built, empty ``rb`` of the same config (checked first)."""
    check_replay_state(state, capacity=int(rb.storage.max_size))
    kind = _sampler_kind(rb)
    if state["sampler"]["kind"] != kind:
        raise ReplayError(
            f"replay state: saved with a {state['sampler']['kind']} sampler, this buffer has {kind}"
        )
    if len(rb.storage):
        raise ReplayError("replay state: the buffer to restore into is not empty")
    n = state["len"]
    storage = rb.storage
    if n:
        data = TensorDict({tuple(e["key"]): e["tensor"] for e in state["entries"]}, batch_size=[n])
        storage.set(torch.arange(n), data.to(storage.device) if storage.device is not None else data)
        storage._set_last_cursor(None if state["last_cursor"] < 0 else state["last_cursor"])
    rb.writer._cursor = state["cursor"]
    rb.writer._write_count = state["write_count"]
    if kind == "prioritized":
        s, saved = rb.sampler, state["sampler"]
        s._alpha, s._beta, s._eps = saved["alpha"], saved["beta"], saved["eps"]
        if n:
            idx = torch.arange(n, dtype=torch.long)
            s._sum_tree[idx] = saved["sum_tree"]
            s._min_tree[idx] = saved["min_tree"]
        mp = saved["max_priority"]
        s._max_priority = (
            None if mp is None else mp.clone(),
            None if saved["max_priority_index"] is None else torch.tensor(saved["max_priority_index"]),
        )
        if mp is None and saved["max_priority_index"] is None:
            s._max_priority = None
