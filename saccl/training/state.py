"""``TrainState``: everything a checkpoint holds, with ``state_dict`` / ``load_state_dict``.

It owns the progress counters and the statistics (success window, returns, validations) and reads and
writes the state of the parts the loop builds: the learner (networks, optimisers, temperature), the
curriculum, the replay buffer's PER schedule, and every RNG (torch, NumPy, Python, the env's, the
replay sampler's), so a resumed run continues exactly where it stopped.
"""

from __future__ import annotations

import random
from collections import deque
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

from saccl.agents.replay import ReplayError, load_replay_state
from saccl.config import to_dict
from saccl.training.checkpoint import CHECKPOINT_FORMAT, CheckpointError

__all__ = ["Counters", "TrainState", "seed_everything"]


@dataclass
class Counters:
    """Progress counters, saved in checkpoints."""

    episodes: int = 0
    env_steps: int = 0
    updates: int = 0
    update_debt: float = 0.0
    """Gradient steps owed (UTD ratios below 1 accumulate here)."""
    elapsed_s: float = 0.0
    """Wall-clock training time over all sessions of the run, s."""
    skipped_updates: int = 0
    """Gradient steps skipped because the loss was not finite."""
    nonfinite_td: int = 0
    """Non-finite TD errors replaced before the priority update."""


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


class TrainState:
    """The run's mutable state. ``parts`` are the loop's built objects it saves and restores:
    ``learner``, ``curriculum``, ``rb`` (the replay buffer), ``beta_scheduler`` (None without PER) and
    ``env_raw`` (the ``RadSearchEnv`` whose RNG draws the training cases)."""

    def __init__(self, cfg: Any, *, learner, curriculum, rb, beta_scheduler, env_raw) -> None:
        self.cfg = cfg
        self.learner, self.curriculum, self.rb = learner, curriculum, rb
        self.beta_scheduler, self.env_raw = beta_scheduler, env_raw
        self.counters = Counters()
        self.recent_success: deque[bool] = deque(maxlen=cfg.log.window)
        self.recent_return: deque[float] = deque(maxlen=cfg.log.window)
        self.evals: list[dict[str, Any]] = []
        self.pending_evals: list[dict[str, Any]] = []
        """Background validations submitted but not yet read: ``episode``, ``env_steps``, ``actor``."""
        self.in_flight: list[dict[str, Any]] = []
        """The collector process's submissions not yet returned: ``episode``, ``actor``, ``region``."""
        self.update_interval: dict[str, Any] = {"sums": {}, "n": 0}
        """Update metrics summed since the last ``updates.csv`` row (so a row that spans a resume is exact)."""

    @property
    def best_eval(self) -> dict[str, Any] | None:
        return max(self.evals, key=lambda e: e["success_rate"]) if self.evals else None

    @property
    def success_rate(self) -> float:
        """Training success over the last ``log.window`` episodes (NaN before the first)."""
        return sum(self.recent_success) / len(self.recent_success) if self.recent_success else float("nan")

    def state_dict(self) -> dict[str, Any]:
        rb, beta = self.rb, self.beta_scheduler
        return {
            "format": CHECKPOINT_FORMAT,
            "config": to_dict(self.cfg),
            "learner": self.learner.state_dict(),
            "curriculum": self.curriculum.state_dict(),
            "counters": asdict(self.counters),
            "stats": {
                "recent_success": list(self.recent_success),
                "recent_return": list(self.recent_return),
                "evals": self.evals,
                "update_interval": {
                    "sums": dict(self.update_interval["sums"]),
                    "n": self.update_interval["n"],
                },
            },
            "background": {"pending_evals": self.pending_evals, "in_flight": self.in_flight},
            "rng": _rng_state(self.env_raw, rb),
            "replay": {
                "saved": self.cfg.replay.save_in_checkpoint,
                "len": len(rb),
                "beta": float(rb.sampler.beta) if beta is not None else None,
                "beta_scheduler": _plain_state(beta.state_dict()) if beta is not None else None,
            },
        }

    def load_state_dict(self, state: dict[str, Any], replay: Any = None) -> None:
        """Restore a checkpoint's ``state`` (and its replay payload, when it saved the buffer).

        Raises:
            CheckpointError: a part of the state is missing or does not fit the built parts.
        """
        try:
            if "learner" not in state:
                raise CheckpointError(
                    "a checkpoint from before the Learner (no 'learner' state); commit 14b4eb3 reads it"
                )
            self.learner.load_state_dict(state["learner"])
            self.curriculum.load_state_dict(state["curriculum"])
            if state["replay"]["saved"]:
                load_replay_state(self.rb, replay)
            if self.beta_scheduler is not None and state["replay"]["beta_scheduler"] is not None:
                self.beta_scheduler.load_state_dict(state["replay"]["beta_scheduler"])
                self.rb.sampler.beta = state["replay"]["beta"]
            _set_rng_state(state["rng"], self.env_raw, self.rb)
            self.counters = Counters(**state["counters"])
            self.recent_success.extend(state["stats"]["recent_success"])
            self.recent_return.extend(state["stats"]["recent_return"])
            self.evals = list(state["stats"]["evals"])
            interval = state["stats"].get("update_interval", {"sums": {}, "n": 0})  # (older checkpoints)
            self.update_interval = {
                "sums": {str(k): float(v) for k, v in interval["sums"].items()},
                "n": int(interval["n"]),
            }
            background = state.get("background", {})  # (checkpoints from before the background workers)
            self.pending_evals = list(background.get("pending_evals", []))
            self.in_flight = [
                {**sub, "region": _as_tuple(sub["region"])} for sub in background.get("in_flight", [])
            ]
        except ReplayError as err:
            raise CheckpointError(str(err)) from None
        except (KeyError, TypeError, ValueError, RuntimeError, OSError) as err:
            raise CheckpointError(
                f"incomplete or incompatible checkpoint: {type(err).__name__}: {err}"
            ) from None


def _rng_state(env_raw, rb) -> dict[str, Any]:
    np_state = np.random.get_state()
    return {
        "torch": torch.get_rng_state(),
        "numpy": {
            "keys": torch.from_numpy(np_state[1].astype(np.int64)),
            "pos": int(np_state[2]),
            "has_gauss": int(np_state[3]),
            "cached_gaussian": float(np_state[4]),
        },
        "python": random.getstate(),
        "env": env_raw.np_random.bit_generator.state,
        "replay": rb._rng.get_state() if rb._rng is not None else None,
    }


def _set_rng_state(state: dict[str, Any], env_raw, rb) -> None:
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state(
        ("MT19937", n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["cached_gaussian"])
    )
    random.setstate(_as_tuple(state["python"]))
    env_raw.np_random.bit_generator.state = state["env"]
    if state["replay"] is not None and rb._rng is not None:
        rb._rng.set_state(state["replay"])


def _as_tuple(x: Any) -> Any:
    return tuple(_as_tuple(v) for v in x) if isinstance(x, (list, tuple)) else x


def _plain_state(sd: dict[str, Any]) -> dict[str, Any]:
    return {k: (v.item() if isinstance(v, torch.Tensor) and v.numel() == 1 else v) for k, v in sd.items()}
