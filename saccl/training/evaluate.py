"""Deterministic evaluation of a policy on fixed cases (the validation set)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import torch
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from saccl.task.scenario import Case

__all__ = ["EvalResult", "evaluate"]


@dataclass(frozen=True)
class EvalResult:
    """Aggregates over the cases (means unless noted)."""

    n_cases: int
    success_rate: float
    """Fraction of episodes ending within the success radius."""
    final_error_m: float
    """Mean distance robot-source at the end of the episode, m."""
    final_error_success_m: float
    """Mean final distance over the successful episodes only (NaN if none), m."""
    steps: float
    """Mean episode length, steps."""
    path_length_m: float
    """Mean distance driven, m."""
    episode_reward: float
    """Mean return."""

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def evaluate(
    actor: torch.nn.Module, env: EnvBase, cases: Sequence[Case], seed: int
) -> tuple[EvalResult, list[dict]]:
    """Run each case once with the deterministic policy (tanh of the Gaussian mean).

    Case ``i`` is replayed with ``reset(seed=seed + i, options={"case": case})``, so the measurement noise is
    the same every time too: the result depends on the policy only.

    Returns:
        the aggregate and one dict per episode (success, final_error_m, steps, path_length_m, episode_reward).
    """
    episodes = []
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for i, case in enumerate(cases):
            td = env.reset(seed=seed + i, options={"case": case})
            rollout = env.rollout(
                max_steps=case.max_steps + 1,
                policy=actor,
                auto_reset=False,
                tensordict=td,
                break_when_any_done=True,
            )
            last = rollout[-1]["next"]
            episodes.append(
                {
                    "success": bool(last["is_success"]),
                    "final_error_m": float(last["distance_m"]),
                    "steps": int(last["step_count"]),
                    "path_length_m": float(last["path_length_m"]),
                    "episode_reward": float(last["episode_reward"]),
                }
            )
    n = len(episodes)
    succ = [e for e in episodes if e["success"]]
    result = EvalResult(
        n_cases=n,
        success_rate=len(succ) / n,
        final_error_m=sum(e["final_error_m"] for e in episodes) / n,
        final_error_success_m=(sum(e["final_error_m"] for e in succ) / len(succ)) if succ else math.nan,
        steps=sum(e["steps"] for e in episodes) / n,
        path_length_m=sum(e["path_length_m"] for e in episodes) / n,
        episode_reward=sum(e["episode_reward"] for e in episodes) / n,
    )
    return result, episodes
