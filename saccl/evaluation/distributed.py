"""The evaluation protocol sharded over Ray workers: exactly the episodes of a serial ``evaluate``.

An episode depends only on the policy, the case and the replica's seed (``run_episode``: ``policy.reset``
and ``env.reset`` are both seeded, a reused env replays a case exactly), so the cases can run anywhere, in
any order. ``evaluate_distributed`` hands each case (all its noise replicas) to one of ``num_workers`` Ray
actors and puts the results back in test-set order: the same ``EvalResult`` (rows, order, summary) as
``evaluate``, only ``wall_time_s`` differs.

Workers get the policy by *name or path* (a baseline name, a shipped policy, a run directory or
``policy.pt``) and load it themselves (``load_policy``: ``weights_only`` reading), so no torch module is
pickled; on a multi-node cluster a path must be readable on every node (a shared file system), and so
must ``--record`` / ``--video`` folders, which the workers write.

Faults: a worker actor that dies (``ray.kill``, SIGKILL, a lost node) is restarted by Ray
(``max_restarts``) and its pending case is run again (``max_task_retries``); a case's episodes reach the
driver only when the whole case has finished, so a case cut short is never counted, and each case index
is kept once. When Ray gives up on a worker the driver starts a new one and resubmits the case
(``max_case_attempts`` in all).

Ray is imported here only (an optional extra: ``pip install -e .[ray]``).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from saccl.config import ConfigError
from saccl.evaluation.protocol import EpisodeResult, EvalConfig, EvalResult, _progress, require_one_source
from saccl.task.testset import TestSet

__all__ = ["RayEvalPool", "RecordOptions", "evaluate_distributed", "init_ray", "require_ray"]


def require_ray() -> Any:
    """The ``ray`` module, or a ``ConfigError`` that says how to install it."""
    try:
        import ray
    except ImportError:
        raise ConfigError("Ray is not installed: pip install -e '.[ray]'", "--ray") from None
    return ray


def init_ray(address: str | None = None, *, num_cpus: int | None = None) -> bool:
    """Connect to the cluster at ``address`` (``auto``, ``HOST:PORT``, ``ray://HOST:PORT``), or start a
    local one with ``num_cpus`` when ``address`` is None. Returns whether this call started Ray (so the
    caller shuts it down); an already initialised Ray is reused."""
    ray = require_ray()
    if ray.is_initialized():
        return False
    # Workers must import saccl: the driver's sys.path (a source checkout) goes to them. On a multi-node
    # cluster the same checkout path must exist on every node (or saccl be installed there).
    root = str(Path(__file__).resolve().parents[2])
    path = os.pathsep.join([root, *[p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]])
    runtime_env = {"env_vars": {"PYTHONPATH": path, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}}
    kwargs: dict[str, Any] = {"runtime_env": runtime_env, "log_to_driver": False}
    if address is None:
        # Ray runs its workers at niceness 15 by default (on top of the driver's): on a machine shared with
        # other work they then get a tenth of a core. A local cluster's workers keep the driver's priority.
        os.environ.setdefault("RAY_worker_niceness", "0")
        kwargs.update(num_cpus=num_cpus, include_dashboard=False)
    else:
        kwargs["address"] = address
    ray.init(**kwargs)
    return True


@dataclass(frozen=True)
class RecordOptions:
    """``--record`` / ``--video`` for the workers (``saccl.review.recorder.RecordingEnvs``); the video case
    indices are positions in the evaluated test set."""

    record_dir: str | None = None
    record_frames_every: int = 1
    video_dir: str | None = None
    video_cases: tuple[int, ...] = ()
    video_fps: int = 4
    video_format: str = "gif"

    @property
    def active(self) -> bool:
        return self.record_dir is not None or self.video_dir is not None or bool(self.video_cases)


class _Worker:
    """One Ray actor: loads the policy by name/path once, keeps one env (or the recording envs), runs cases."""

    def __init__(
        self, policy: str, seed: int, testset: TestSet, config: EvalConfig, record: RecordOptions
    ) -> None:
        from saccl.evaluation.protocol import load_policy, make_env, set_single_thread

        self.loaded = load_policy(policy, seed=seed, arena_m=testset[0].case.arena)
        set_single_thread()
        self.testset, self.config = testset, config
        if record.active:
            from saccl.review.envs import RecordingEnvs

            self.envs: Any = RecordingEnvs(
                self.loaded.env_config,
                testset,
                record_dir=record.record_dir,
                record_frames_every=record.record_frames_every,
                video_dir=record.video_dir,
                video_cases=record.video_cases,
                video_fps=record.video_fps,
                video_format=record.video_format,
            )
        else:
            env = make_env(self.loaded.env_config)
            self.envs = lambda _i, _e, _r: env
            self.envs.close = env.close

    def pid(self) -> int:
        return os.getpid()

    def run_case(self, index: int) -> tuple[int, list[EpisodeResult]]:
        """Every noise replica of case ``index`` (a position in the test set)."""
        from saccl.evaluation.protocol import run_episode

        entry, cfg = self.testset[index], self.config
        out = []
        for r in range(cfg.noise_seeds):
            env = self.envs(index, entry, r)
            out.append(
                run_episode(
                    env, self.loaded.policy, entry, r, keep_path=cfg.keep_paths, observer=cfg.observer
                )
            )
        return index, out

    def close(self) -> None:
        self.envs.close()


class RayEvalPool:
    """``num_workers`` evaluation actors (``num_cpus`` each) for one policy and test set.

    ``run(on_case)`` evaluates every case; ``actors`` are the live handles (tests kill them)."""

    def __init__(
        self,
        policy: str | Path,
        testset: TestSet,
        config: EvalConfig,
        *,
        num_workers: int,
        num_cpus: float = 1.0,
        seed: int = 0,
        record: RecordOptions | None = None,
        max_restarts: int = 3,
        max_case_attempts: int = 4,
    ) -> None:
        ray = require_ray()
        if num_workers < 1:
            raise ConfigError(f"must be >= 1, got {num_workers}", "num_workers")
        self._ray = ray
        self.testset, self.config = testset, config
        self.max_case_attempts = max_case_attempts
        self._remote = ray.remote(_Worker).options(
            num_cpus=num_cpus, max_restarts=max_restarts, max_task_retries=max_restarts
        )
        # Passed by value (a test set is small): an actor restart must not depend on an object-store ref.
        self._args = (str(policy), seed, testset, config, record or RecordOptions())
        self.actors = [self._remote.remote(*self._args) for _ in range(min(num_workers, len(testset)))]
        self._inflight: dict[Any, tuple[int, Any]] = {}

    def busy(self) -> list[int]:
        """Positions in ``actors`` of the workers in the middle of a case (e.g. while ``on_case`` runs)."""
        return [self.actors.index(actor) for _, actor in self._inflight.values()]

    def _replace(self, dead: Any) -> Any:
        new = self._remote.remote(*self._args)
        self.actors[self.actors.index(dead)] = new
        return new

    def run(self, on_case: Callable[[int, list[EpisodeResult]], None] | None = None) -> list[EpisodeResult]:
        """Every case, one in flight per worker, reassembled in test-set order."""
        ray = self._ray
        pending = list(range(len(self.testset)))
        attempts = dict.fromkeys(pending, 0)
        results: dict[int, list[EpisodeResult]] = {}
        inflight = self._inflight = {}  # object ref -> (case index, actor)

        def submit(actor: Any) -> None:
            if pending:
                index = pending.pop(0)
                attempts[index] += 1
                inflight[actor.run_case.remote(index)] = (index, actor)

        for actor in self.actors:
            submit(actor)
        while inflight:
            done, _ = ray.wait(list(inflight), num_returns=1)
            ref = done[0]
            index, actor = inflight.pop(ref)
            try:
                got, episodes = ray.get(ref)
            except ray.exceptions.RayActorError:  # Ray gave up on this worker: a new one, the case again
                if attempts[index] >= self.max_case_attempts:
                    raise RuntimeError(
                        f"case {index} ({self.testset[index].id}) failed on {attempts[index]} workers"
                    ) from None
                pending.insert(0, index)
                submit(self._replace(actor))
                continue
            if got != index or index in results:  # cannot happen: one result per case, in its own slot
                raise RuntimeError(f"case {index}: unexpected or duplicate result")
            results[index] = episodes
            if on_case is not None:
                on_case(index, episodes)
            submit(actor)
        return [ep for i in range(len(self.testset)) for ep in results[i]]

    def close(self) -> None:
        """Finish the workers' recordings and end them."""
        ray = self._ray
        try:
            ray.get([a.close.remote() for a in self.actors], timeout=120)
        except ray.exceptions.RayError:
            pass
        for actor in self.actors:
            ray.kill(actor, no_restart=True)


def evaluate_distributed(
    policy: str | Path,
    testset: TestSet,
    config: EvalConfig | None = None,
    *,
    name: str | None = None,
    num_workers: int | None = None,
    num_cpus: float = 1.0,
    seed: int = 0,
    record: RecordOptions | None = None,
    on_case: Callable[[int, list[EpisodeResult]], None] | None = None,
) -> EvalResult:
    """``evaluate(load_policy(policy, seed=seed), testset, config)`` on the running Ray cluster
    (``init_ray`` first): the same episodes in the same order. ``num_workers`` defaults to the cluster's
    CPUs / ``num_cpus``; ``name`` labels the result (default: the loaded policy's name)."""
    ray = require_ray()
    config = config or EvalConfig()
    require_one_source(testset)
    if name is None:
        from saccl.evaluation.protocol import load_policy

        name = load_policy(policy, seed=seed, arena_m=testset[0].case.arena).name
    if num_workers is None:
        num_workers = max(1, int(ray.cluster_resources().get("CPU", 1) // num_cpus))
    bar = _progress(len(testset) * config.noise_seeds, f"{name} on {testset.name} (ray)", config.progress)
    ok = [0, 0]

    def progress(index: int, episodes: list[EpisodeResult]) -> None:
        ok[0] += sum(e.success for e in episodes)
        ok[1] += len(episodes)
        bar.update(len(episodes))
        bar.set_postfix(success=f"{ok[0]}/{ok[1]}", refresh=False)
        if on_case is not None:
            on_case(index, episodes)

    t0 = time.perf_counter()
    pool = RayEvalPool(
        policy, testset, config, num_workers=num_workers, num_cpus=num_cpus, seed=seed, record=record
    )
    try:
        episodes = pool.run(progress)
    finally:
        bar.close()
        pool.close()
    return EvalResult(name, testset, config, episodes, time.perf_counter() - t0)
