"""The two background processes of a training run: the episode collector and the validator.

On a 2-core machine one process cannot keep both cores busy: the gradient step, the env (MuJoCo, the
heading controller, the particle filter) and validation take turns. Here each runs beside the learner in
its own child process (from a fork server, ``_context``) with one torch thread, fed through a pipe and answering in the order it was asked,
so a run that uses them is exactly as deterministic as one that does not:

- ``CollectorProcess`` (``collector.kind = "process"``, the default): episode ``k`` is collected with the
  weights and the curriculum region the learner sent for it, from env and torch generators seeded by
  ``(run seed, k)`` alone (``episode_seed``). The learner keeps two episodes in flight: while it stores
  episode ``k`` and pays its updates, the worker collects ``k + 1`` with the weights of the end of ``k - 1``.
  The in-flight submissions go into every checkpoint, so a resumed run collects the same episodes again.
- ``ValidatorProcess`` (``eval.background``): scores a snapshot of the actor on the run's validation set,
  with the same code as a foreground validation (``saccl.training.validation.validate``); the loop reads the
  result when the next validation is due (``eval.every_episodes`` later), waiting if it is late.

A worker that fails sends its error as one line and stops; one that dies is noticed within half a second.
Workers ignore SIGINT and SIGTERM (the learner stops them) and exit when the learner's end of the pipe
closes.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

__all__ = ["CollectorProcess", "ValidatorProcess", "WorkerError", "episode_seed"]


class WorkerError(RuntimeError):
    """A background process failed or died (one line, naming it)."""


def episode_seed(run_seed: int, episode: int) -> np.random.SeedSequence:
    """The seed sequence of training episode ``episode`` (0-based) of a run seeded ``run_seed``."""
    return np.random.SeedSequence([int(run_seed) % 2**63, int(episode)])


def _context() -> Any:
    """Children fork from a fork server that has imported the training stack once, so a child starts
    without importing it again; spawn where there is no fork server. Never a plain fork of the learner,
    whose torch threads and MuJoCo state a child must not inherit. Either way the child imports the
    caller's ``__main__`` (hence the ``if __name__ == "__main__":`` guard a training script needs)."""
    if "forkserver" not in mp.get_all_start_methods():
        return mp.get_context("spawn")
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(["saccl.training.workers", "saccl.training.loop"])
    return ctx


class _Worker:
    """A child process running ``make_handler(*args)`` on each message, answers in order."""

    def __init__(self, name: str, make_handler: Callable[..., Any], args: tuple) -> None:
        ctx = _context()
        self.name = name
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(make_handler, args, child), name=name, daemon=True)
        self._proc.start()
        child.close()
        self.in_flight = 0

    def send(self, msg: Any) -> None:
        try:
            self._conn.send(msg)
        except (BrokenPipeError, EOFError, OSError):
            raise WorkerError(f"{self.name}: the process is gone (exit code {self._proc.exitcode})") from None
        self.in_flight += 1

    def ready(self) -> bool:
        return self.in_flight > 0 and self._conn.poll(0)

    def recv(self) -> Any:
        """The next answer (blocks)."""
        while not self._conn.poll(0.5):
            if not self._proc.is_alive():
                raise self._died()
        try:
            kind, payload = self._conn.recv()
        except (EOFError, OSError):
            raise self._died() from None
        self.in_flight -= 1
        if kind == "error":
            raise WorkerError(f"{self.name}: {payload}")
        return payload

    def _died(self) -> WorkerError:
        self._proc.join(timeout=2.0)  # the pipe can close before the process is reaped
        return WorkerError(f"{self.name}: the process died (exit code {self._proc.exitcode})")

    def close(self, wait_s: float) -> None:
        """Ask the child to stop after its current work; its answers are dropped, and after ``wait_s`` it is
        killed (an answer larger than the pipe's buffer would otherwise hold it up)."""
        try:
            self._conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        deadline = time.monotonic() + wait_s
        while self._proc.is_alive() and time.monotonic() < deadline:
            try:
                if self._conn.poll(0.05):
                    self._conn.recv()
            except (EOFError, OSError):
                break
        self._proc.join(timeout=max(0.0, deadline - time.monotonic()))
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout=5.0)
        self._conn.close()


def _serve(make_handler: Callable[..., Any], args: tuple, conn: Any) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    torch.set_num_threads(1)
    try:
        handler = make_handler(*args)
    except Exception as err:  # noqa: BLE001 - reported to the learner as one line
        conn.send(("error", f"{type(err).__name__}: {err}"))
        return
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):  # the learner is gone
            return
        if msg is None:
            return
        try:
            out = handler(msg)
        except Exception as err:  # noqa: BLE001
            conn.send(("error", f"{type(err).__name__}: {err}"))
            return
        try:
            conn.send(("ok", out))
        except (BrokenPipeError, OSError):
            return


# ---------------------------------------------------------------------------------------------- collector
class _Collect:
    """In the child: the env, the actor, and the run's random-phase counter."""

    def __init__(self, cfg_dict: dict[str, Any], store_keys: list[Any], env_steps: int, run_dir: str) -> None:
        from saccl.agents.replay import EPISODE_KEY
        from saccl.agents.sac import find_lstm, make_actor
        from saccl.config import from_dict
        from saccl.task.catalog import load_scenario
        from saccl.training.config import TrainConfig
        from saccl.training.envs import EpisodeRecording, make_env, raw_env

        cfg = self.cfg = from_dict(TrainConfig, cfg_dict)
        self.recording = None
        if cfg.log.record_every:
            self.recording = EpisodeRecording(Path(run_dir) / "recordings", cfg.log)
        self.env = make_env(load_scenario(cfg.scenario), cfg.env, seed=cfg.seed, wrap=self.recording)
        self.raw = raw_env(self.env)
        self.actor = make_actor(cfg.agent, self.env.observation_spec["observation"], self.env.action_spec)
        lstm = find_lstm(self.actor)
        if lstm is not None:
            self.env.append_transform(lstm.make_tensordict_primer())
        self.keys = [k for k in store_keys if k != EPISODE_KEY]
        self.env_steps = env_steps

    def __call__(self, msg: dict[str, Any]) -> Any:
        from saccl.training.episodes import collect_episode

        seq = episode_seed(self.cfg.seed, msg["episode"])
        self.raw.np_random = np.random.Generator(np.random.PCG64(seq))
        torch.manual_seed(int(seq.generate_state(1, np.uint64)[0]) % 2**63)
        self.actor.load_state_dict(msg["actor"])
        self.raw.set_source_region(msg["region"])
        self.raw.set_max_sources(msg.get("max_sources"))
        if self.recording is not None:  # numbered by the episode, whenever it is collected
            self.recording.continue_after(msg["episode"])
        ep = collect_episode(
            self.env, self.actor, self.keys, max(0, self.cfg.sac.random_steps - self.env_steps)
        )
        self.env_steps += ep.steps
        return ep


class CollectorProcess:
    """Collects whole training episodes in a child process, in the order they are submitted.

    Args:
        cfg: the run's ``TrainConfig``.
        store_keys: the loop's replay keys.
        run_dir: the run directory (training recordings go under it).
        env_steps: env steps the run has taken (the random phase counts on from here).

    Training recordings (``log.record_every``) are written by the collector as it goes; ``close`` removes
    those of episodes it collected ahead that the run never counted (a resume records them again).
    """

    def __init__(self, cfg: Any, store_keys: list[Any], run_dir: Path, *, env_steps: int) -> None:
        from saccl.config import to_dict

        self.run_dir = Path(run_dir)
        self._worker = _Worker(
            "collector", _Collect, (to_dict(cfg), list(store_keys), int(env_steps), str(run_dir))
        )

    @staticmethod
    def submission(
        episode: int, actor: torch.nn.Module, region: Any, max_sources: int | None = None
    ) -> dict[str, Any]:
        """What episode ``episode`` is collected with: a copy of the weights now, and the curriculum's
        ``region`` and ``max_sources``."""
        weights = {k: v.detach().cpu().clone() for k, v in actor.state_dict().items()}
        plain = None if region is None else (tuple(map(float, region.x)), tuple(map(float, region.y)))
        # (a checkpoint holds it)
        return {"episode": int(episode), "actor": weights, "region": plain, "max_sources": max_sources}

    def submit(self, submission: dict[str, Any]) -> None:
        self._worker.send(submission)

    def next(self) -> Any:
        """The oldest submitted episode, once collected (``CollectedEpisode``)."""
        return self._worker.recv()

    def close(self, episodes_done: int) -> None:
        """Stop the process (it finishes the episodes in flight, about a second); drop the recordings of
        episodes after ``episodes_done``."""
        self._worker.close(wait_s=30.0)
        for rrd in (self.run_dir / "recordings").glob("episode_*.rrd"):
            if rrd.stem[len("episode_") :].isdigit() and int(rrd.stem[len("episode_") :]) > episodes_done:
                rrd.unlink(missing_ok=True)


# ---------------------------------------------------------------------------------------------- validator
class _Validate:
    """In the child: the validation set, the env config and an actor to load snapshots into."""

    def __init__(self, testset_path: str, cfg_dict: dict[str, Any], obs_dim: int, act_dim: int) -> None:
        from torchrl.data import Bounded, Unbounded

        from saccl.agents.sac import make_actor
        from saccl.config import from_dict
        from saccl.task.testset import load_testset
        from saccl.training.config import TrainConfig

        cfg = from_dict(TrainConfig, cfg_dict)
        self.env_cfg = cfg.env
        self.testset = load_testset(testset_path)
        self.actor = make_actor(cfg.agent, Unbounded((obs_dim,)), Bounded(-1.0, 1.0, (act_dim,)))

    def __call__(self, msg: dict[str, Any]) -> dict[str, Any]:
        from saccl.training.validation import validate

        t0 = time.perf_counter()
        self.actor.load_state_dict(msg["actor"])
        m = validate(self.actor, self.testset, self.env_cfg)
        row = {
            "episode": msg["episode"],
            "env_steps": msg["env_steps"],
            **m.row(),
            "eval_s": time.perf_counter() - t0,
        }
        row.pop("group")
        return row


class ValidatorProcess:
    """Validates actor snapshots in a child process, in the order they are submitted."""

    def __init__(self, cfg: Any, testset_path: Path, obs_dim: int, act_dim: int) -> None:
        from saccl.config import to_dict

        self._worker = _Worker(
            "validator", _Validate, (str(testset_path), to_dict(cfg), int(obs_dim), int(act_dim))
        )

    def submit(self, snapshot: dict[str, Any]) -> None:
        """``snapshot``: ``episode``, ``env_steps`` and ``actor`` (a state dict)."""
        self._worker.send({k: snapshot[k] for k in ("episode", "env_steps", "actor")})

    def ready(self) -> bool:
        """Whether the oldest submitted validation is done (its ``next`` will not block)."""
        return self._worker.ready()

    def next(self) -> dict[str, Any]:
        """The oldest submitted validation's row (blocks)."""
        return self._worker.recv()

    def close(self) -> None:
        """Stop the process; a validation still running is dropped (a checkpoint holds its snapshot)."""
        self._worker.close(wait_s=0.5)
