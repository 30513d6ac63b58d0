"""Guided exploration: some training episodes are driven by a classical searcher instead of the actor.

SAC is off-policy, so transitions from any behaviour policy are valid training data. Early on, the actor
almost never finds a source 10-15 m away, and the critic then never sees what finding one is worth. A
``guide`` (the ``gradient`` baseline: lawn-mower sweep, then gradient climb) drives a fraction of the
episodes, ``start_prob`` at first and falling linearly to ``end_prob`` over ``decay_episodes``; its
successful episodes fill the replay buffer with the high-value transitions the actor has yet to find.

Guided episodes are training data only: they do not count towards the curriculum's success window or
the reported training success rate (both measure the actor), and they are marked ``guided`` in
``metrics/episodes.csv``. The guide sees exactly the actor's observation (no source, no case).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import torch

from saccl.config import ConfigError

__all__ = ["Guide", "GuideConfig", "bc_loss"]


@dataclass(frozen=True)
class GuideConfig:
    """Which classical policy drives some training episodes, and how often."""

    policy: Literal["none", "gradient"] = "none"
    """The guide: ``none`` (off) or ``gradient`` (the sweep-and-climb baseline of ``saccl.evaluation.baselines``)."""
    start_prob: float = 0.5
    """Probability that an episode is guided, at the first episode."""
    end_prob: float = 0.0
    """Probability after ``decay_episodes`` (linear in between)."""
    decay_episodes: int = 1500
    """Episodes over which the probability falls from ``start_prob`` to ``end_prob``."""
    action_noise: float = 0.2
    """Std of Gaussian noise added to each component of the guide's unit direction (then clipped to
    [-1, 1]), so that the critic also sees actions around the guide's."""
    bc_weight: float = 0.0
    """Weight of a behaviour-cloning term in the actor loss: ``bc_weight * prob(episode) / max(start_prob,
    end_prob) * mean(1 - cos(actor direction, guide direction))`` over the guided transitions of each
    batch, so it fades out with the guide (0 = off: the guide's data only enters the replay buffer)."""

    def __post_init__(self) -> None:
        for name in ("start_prob", "end_prob"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"must lie in [0, 1], got {v}", name)
        if self.decay_episodes < 1:
            raise ConfigError(f"must be >= 1, got {self.decay_episodes}", "decay_episodes")
        if not (self.action_noise >= 0 and math.isfinite(self.action_noise)):
            raise ConfigError(f"must be a finite std >= 0, got {self.action_noise}", "action_noise")
        if not (self.bc_weight >= 0 and math.isfinite(self.bc_weight)):
            raise ConfigError(f"must be a finite weight >= 0, got {self.bc_weight}", "bc_weight")

    @property
    def enabled(self) -> bool:
        return self.policy != "none" and (self.start_prob > 0 or self.end_prob > 0)

    def prob(self, episode: int) -> float:
        """Probability that episode number ``episode`` (0-based) is guided."""
        if not self.enabled:
            return 0.0
        f = min(1.0, episode / self.decay_episodes)
        return self.start_prob + f * (self.end_prob - self.start_prob)

    def bc_weight_at(self, episode: int) -> float:
        """The behaviour-cloning weight at episode ``episode``: ``bc_weight``, fading with ``prob``."""
        if not self.enabled or self.bc_weight == 0:
            return 0.0
        return self.bc_weight * self.prob(episode) / max(self.start_prob, self.end_prob)


def bc_loss(actor, batch) -> torch.Tensor | None:
    """Mean ``1 - cos`` between the actor's deterministic direction and the stored guide action, over the
    guided transitions of ``batch`` (key ``"guided"``); None if the batch has none. Differentiable in the
    actor's parameters (which the SAC loss shares)."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    mask = batch.get("guided").reshape(-1)
    if not bool(mask.any()):
        return None
    sub = batch.reshape(-1)[mask]
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        mine = actor(sub.select("observation").clone())["action"]
    theirs = sub.get("action")
    cos = (mine * theirs).sum(-1) / (mine.norm(dim=-1) * theirs.norm(dim=-1)).clamp_min(1e-6)
    return (1.0 - cos).mean()


class Guide:
    """Decides per episode whether the guide drives, and gives the guide's actions.

    Its random stream (``seed``) is its own, so switching the guide on does not change the env's cases;
    ``state_dict`` holds that stream for an exact resume (checkpoints fall on episode ends, where the guide
    holds no episode memory).
    """

    def __init__(self, cfg: GuideConfig, env_config, arena_m, seed: int) -> None:
        from saccl.evaluation.baselines import make_baseline

        self.cfg = cfg
        self.rng = np.random.default_rng([seed, 0x6D1DE])
        self.policy = (
            make_baseline(cfg.policy, env_config=env_config, arena_m=arena_m) if cfg.enabled else None
        )

    def begin_episode(self, episode: int) -> bool:
        """Draw whether episode ``episode`` (0-based) is guided; resets the guide's memory if so."""
        guided = self.policy is not None and bool(self.rng.random() < self.cfg.prob(episode))
        if guided:
            self.policy.reset(int(self.rng.integers(2**31)))
        return guided

    def act(self, observation: torch.Tensor) -> torch.Tensor:
        """The guide's action for one observation, with the configured noise, as a float32 tensor."""
        a = np.asarray(self.policy.act(observation.detach().cpu().numpy()), dtype=np.float64)
        if self.cfg.action_noise > 0:
            a = a + self.rng.normal(0.0, self.cfg.action_noise, size=a.shape)
        return torch.as_tensor(np.clip(a, -1.0, 1.0), dtype=torch.float32, device=observation.device)

    def state_dict(self) -> dict[str, Any]:
        return {"rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]
