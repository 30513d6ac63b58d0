"""The task wrapped for TorchRL, and the fixed validation set.

``make_env`` builds ``RadSearchEnv`` (scenario + ``EnvConfig``), wraps it with ``GymWrapper`` and adds the
standard transforms: ``InitTracker`` (``is_init``, for the LSTM), ``StepCounter``, ``DoubleToFloat`` and
``RewardSum`` (``episode_reward``). An info reader copies ``is_success``, ``distance_m`` (the final error,
m), ``path_length_m``, ``collisions`` and the reward terms (``("reward_terms", name)``) from the env's
``info`` into the tensordict.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import (
    Compose,
    DoubleToFloat,
    EnvBase,
    GymWrapper,
    InitTracker,
    RewardSum,
    StepCounter,
    TransformedEnv,
)
from torchrl.envs.gym_like import BaseInfoDictReader

from saccl.task.env import EnvConfig, RadSearchEnv
from saccl.task.scenario import Scenario

__all__ = ["INFO_KEYS", "EpisodeRecording", "make_env", "raw_env"]

INFO_KEYS: tuple[tuple[str, torch.dtype], ...] = (
    ("is_success", torch.bool),
    ("distance_m", torch.float32),
    ("path_length_m", torch.float32),
    ("collisions", torch.int64),
)
"""Scalars copied from ``info`` (name, dtype)."""


class _InfoReader(BaseInfoDictReader):
    """Copies a fixed set of scalar infos and the reward terms into the tensordict."""

    def __init__(self, term_names: Sequence[str], device: torch.device | str | None = None) -> None:
        self.term_names = tuple(term_names)
        specs: dict[str, Any] = {name: Unbounded((), dtype=dtype, device=device) for name, dtype in INFO_KEYS}
        specs["reward_terms"] = Composite(
            {name: Unbounded((), dtype=torch.float32, device=device) for name in self.term_names}, shape=()
        )
        self._spec = Composite(specs, shape=())

    def __call__(self, info_dict: dict[str, Any], tensordict: TensorDictBase) -> TensorDictBase:
        for name, dtype in INFO_KEYS:
            tensordict.set(name, torch.tensor(info_dict[name], dtype=dtype))
        terms = info_dict["reward_terms"]
        for name in self.term_names:
            tensordict.set(("reward_terms", name), torch.tensor(float(terms[name]), dtype=torch.float32))
        return tensordict

    @property
    def info_spec(self) -> Composite:
        return self._spec


def make_env(
    scenario: str | Scenario,
    env_cfg: EnvConfig,
    *,
    seed: int | None = None,
    device: str | torch.device = "cpu",
    wrap: Callable[[gym.Env], gym.Env] | None = None,
) -> TransformedEnv:
    """``RadSearchEnv`` in TorchRL with ``InitTracker``, ``StepCounter``, ``DoubleToFloat``, ``RewardSum``.

    Args:
        scenario: a built-in name, a scenario file, a ``Scenario`` or a ``SiteFamily``.
        env_cfg: the task's interface config.
        seed: seeds the env's ``np_random`` (the only randomness of cases and measurements).
        device: device of the tensordicts the env returns.
        wrap: an optional Gymnasium wrapper factory applied to the raw env before TorchRL wraps it (the
            episode recorder); it sees every reset and step that training makes.
    """
    raw = RadSearchEnv(scenario=scenario, config=env_cfg)
    _, info = raw.reset(seed=seed)
    base = GymWrapper(raw if wrap is None else wrap(raw), device=device)
    base.set_info_dict_reader(_InfoReader(tuple(info["reward_terms"]), device=device))
    env = TransformedEnv(base, Compose(InitTracker(), StepCounter(), DoubleToFloat(), RewardSum()))
    _RAW[env] = raw
    return env


_RAW: weakref.WeakKeyDictionary[EnvBase, RadSearchEnv] = weakref.WeakKeyDictionary()
"""The ``RadSearchEnv`` of every env ``make_env`` built (so nothing reaches into TorchRL's private ``_env``)."""


def raw_env(env: EnvBase) -> RadSearchEnv:
    """The ``RadSearchEnv`` inside a TorchRL env built by ``make_env`` (where the curriculum sets regions)."""
    try:
        return _RAW[env]
    except KeyError:
        raise TypeError(f"not an env built by saccl.training.envs.make_env: {type(env).__name__}") from None


class EpisodeRecording:
    """``log.record_every = N``: a rerun recorder around the training env (a ``make_env`` ``wrap``). It
    records training episodes 1, N+1, 2N+1, ... counted over the whole run (a resumed run keeps the rhythm)
    and names the files by them."""

    def __init__(self, out_dir: Path, log_cfg: Any) -> None:
        self.out_dir, self.cfg, self.recorder = out_dir, log_cfg, None

    def __call__(self, env: gym.Env) -> gym.Env:
        from saccl.review.recording import RecordingConfig, RerunRecorder  # rerun only when recording

        self.recorder = RerunRecorder(
            env,
            self.out_dir,
            config=RecordingConfig(frames_every=self.cfg.record_frames_every),
            record_every=self.cfg.record_every,
            name_fn=lambda i, _env: f"episode_{i + 1:06d}",  # the recorder's 0-based index = episode - 1
        )
        return self.recorder

    def continue_after(self, episodes_done: int) -> None:
        self.recorder.episode_index = episodes_done - 1  # its next reset is episode number episodes_done + 1
