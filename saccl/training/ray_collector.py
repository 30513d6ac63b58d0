"""Experience from Ray workers: ``collector.kind = "ray"`` (``train/sac.py --collector ray --num-workers N``).

Each worker is a Ray actor around its own TorchRL env (``make_env``, the same transforms as the learner's)
and a copy of the actor network. It collects one *whole episode* per call, with the policy weights the
learner pushed with that call and the curriculum's current source region, and returns the episode's
transitions (the learner's ``store_keys``) and its end-of-episode readings. The learner keeps one episode
in flight per worker: it stores each returned episode in its replay buffer, owes ``utd_ratio`` updates per
transition, runs the same episode-end logic as the local loop (metrics, curriculum, validation,
checkpoints) and sends the worker off again with the newest weights. The policy that collected an episode
is therefore up to one episode per worker old (off-policy SAC does not mind).

Why episodes and not TorchRL's ``RayCollector`` (fixed-size frame batches over auto-resetting envs): the
curriculum switches the source region between episodes and every episode end drives the run's
bookkeeping, which whole episodes give directly.

Differences from the local loop, by design: a resumed run restarts its workers' env streams (seeded by the
run seed, the worker index and the episode count), so it continues correctly but not bit-identically; an
``max_env_steps`` budget ends after the episode that crosses it (episodes arrive whole); the random phase
(``sac.random_steps``) is counted at submission.

Ray is imported here only (an optional extra).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from saccl.agents.replay import EPISODE_KEY
from saccl.config import ConfigError, from_dict, to_dict
from saccl.training.episodes import CollectedEpisode, collect_episode

__all__ = ["RayEpisodeCollector"]


class _EnvWorker:
    """A Ray actor: the env and an actor network built from the run's config."""

    def __init__(self, cfg_dict: dict[str, Any], index: int, seed: int, store_keys: list[Any]) -> None:
        from saccl.agents.sac import find_lstm, make_actor
        from saccl.task.catalog import load_scenario
        from saccl.training.config import TrainConfig
        from saccl.training.envs import make_env

        torch.set_num_threads(1)
        cfg = from_dict(TrainConfig, cfg_dict)
        self.env = make_env(load_scenario(cfg.scenario), cfg.env, seed=seed, device=torch.device("cpu"))
        obs_spec, self.act_spec = self.env.observation_spec["observation"], self.env.action_spec
        self.actor = make_actor(cfg.agent, obs_spec, self.act_spec)
        lstm = find_lstm(self.actor)
        if lstm is not None:
            self.env.append_transform(lstm.make_tensordict_primer())
        self.index = index
        self.keys = [k for k in store_keys if k != EPISODE_KEY]

    def pid(self) -> int:
        return os.getpid()

    def episode(
        self, weights: dict[str, torch.Tensor], region: Any, max_sources: int | None, random_steps: int
    ) -> CollectedEpisode:
        from saccl.training.envs import raw_env

        self.actor.load_state_dict(weights)
        raw_env(self.env).set_source_region(region)
        raw_env(self.env).set_max_sources(max_sources)
        return collect_episode(self.env, self.actor, self.keys, random_steps, self.index)

    def close(self) -> None:
        self.env.close()


class RayEpisodeCollector:
    """``num_workers`` env actors, one episode in flight each. ``submit(worker, ...)`` sends one off,
    ``next()`` returns the first finished one. A worker that dies is restarted by Ray and its episode
    collected again (``max_restarts`` / ``max_task_retries``); an episode is only returned whole."""

    def __init__(self, cfg: Any, store_keys: list[Any], *, episodes_done: int = 0) -> None:
        from saccl.evaluation.distributed import init_ray, require_ray

        self.ray = ray = require_ray()
        c = cfg.collector
        self._started = init_ray(c.address, num_cpus=c.num_workers)
        remote = ray.remote(_EnvWorker).options(num_cpus=1, max_restarts=3, max_task_retries=3)
        cfg_dict = to_dict(cfg)
        cfg_dict["out_dir"] = str(Path(cfg.out_dir))
        # Each worker its own env stream; a resume (episodes_done > 0) starts new streams.
        seeds = [hash((cfg.seed, k, episodes_done)) % (2**31) for k in range(c.num_workers)]
        self.workers = [remote.remote(cfg_dict, k, seeds[k], list(store_keys)) for k in range(c.num_workers)]
        self._inflight: dict[Any, int] = {}

    @property
    def idle(self) -> list[int]:
        busy = set(self._inflight.values())
        return [k for k in range(len(self.workers)) if k not in busy]

    def weights(self, actor: torch.nn.Module) -> Any:
        """The actor's weights in the object store (put once, read by every worker)."""
        return self.ray.put({k: v.detach().cpu() for k, v in actor.state_dict().items()})

    def submit(
        self, worker: int, weights: Any, region: Any, max_sources: int | None, random_steps: int
    ) -> None:
        ref = self.workers[worker].episode.remote(weights, region, max_sources, int(random_steps))
        self._inflight[ref] = worker

    def next(self) -> CollectedEpisode:
        if not self._inflight:
            raise ConfigError("no episode in flight", "collector")
        done, _ = self.ray.wait(list(self._inflight), num_returns=1)
        self._inflight.pop(done[0])
        return self.ray.get(done[0])

    def close(self) -> None:
        ray = self.ray
        self._inflight.clear()  # killing the actors ends their episodes in flight
        for w in self.workers:
            ray.kill(w, no_restart=True)
        if self._started:
            ray.shutdown()
