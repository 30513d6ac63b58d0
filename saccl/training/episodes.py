"""One whole training episode, collected away from the learner: what a collector worker runs and returns.

Both episode collectors (``saccl.training.workers.CollectorProcess``, the default, and
``saccl.training.ray_collector``) step a TorchRL env from ``make_env`` with a copy of the actor and send back
a ``CollectedEpisode``: the transitions under the learner's store keys as plain dicts of tensors (cheap to
pickle: 4 ms against 53 ms for a TensorDict of 150 steps), the last step's readings and the summed reward
terms. ``to_store`` turns it back into what the replay buffer takes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from saccl.agents.replay import EPISODE_KEY

__all__ = ["END_KEYS", "CollectedEpisode", "collect_episode", "to_store"]

#: What ``end_episode`` reads from the last step's ``next``.
END_KEYS = ("is_success", "episode_reward", "distance_m", "step_count", "path_length_m", "collisions")


@dataclass
class CollectedEpisode:
    """One episode from a worker."""

    worker: int
    steps: int
    transitions: dict[str, Any]
    """[T] transitions (the loop's ``store_keys`` without the episode index), as nested plain dicts of
    tensors."""
    last: dict[str, Any]
    """The last step's ``next`` (``END_KEYS``)."""
    terms: dict[str, Any]
    """Reward terms summed over the episode."""
    seconds: float
    """Time the worker spent on it, s."""

    def end(self) -> tuple[TensorDictBase, TensorDictBase]:
        """(last step's ``next``, summed reward terms) as the loop's ``end_episode`` reads them."""
        return TensorDict(self.last, batch_size=[]), TensorDict(self.terms, batch_size=[])


def collect_episode(
    env: Any, actor: Any, keys: list[Any], random_steps: int, worker: int = 0
) -> CollectedEpisode:
    """Reset ``env`` and run ``actor`` (stochastic) to the episode's end; the first ``random_steps`` actions
    are uniform instead (the actor still runs, so an LSTM state keeps moving)."""
    t0 = time.perf_counter()
    act_spec = env.action_spec
    td = env.reset()
    steps, terms = [], None
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        while True:
            td = actor(td)
            if len(steps) < random_steps:
                td.set("action", act_spec.rand())
            td = env.step(td)
            steps.append(td.select(*keys).clone())
            nxt = td["next"]
            terms = nxt["reward_terms"].clone() if terms is None else terms + nxt["reward_terms"]
            if bool(nxt["done"]):
                break
            td = step_mdp(td)
    last = nxt.select(*END_KEYS).clone()
    return CollectedEpisode(
        worker,
        len(steps),
        torch.stack(steps).to_dict(),
        last.to_dict(),
        terms.to_dict(),
        time.perf_counter() - t0,
    )


def to_store(ep: CollectedEpisode, episode_index: int) -> TensorDictBase:
    """The episode's transitions with the loop's episode index (``EPISODE_KEY``)."""
    out = TensorDict(ep.transitions, batch_size=[ep.steps])
    out.set(EPISODE_KEY, torch.full((ep.steps,), episode_index, dtype=torch.int64))
    return out
