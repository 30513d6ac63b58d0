"""The SACCL training loop: ``train(cfg)`` reads top to bottom.

open the run directory -> seed -> build (env, actor, learner, replay buffer, curriculum, validation set)
-> restore a checkpoint -> loop { collect an episode, store it, update x UTD per step; at episode end: log,
curriculum, validate, checkpoint, stop? } -> final validation, checkpoint, policy and summary.

Who steps the env (``collector.kind``): ``process`` (the default) collects whole episodes in a second
process while this one learns (``saccl.training.workers``), so both cores work; ``local`` steps the env here,
one transition then its update; ``ray`` takes episodes from Ray workers. Validation runs in a third process
on a snapshot (``eval.background``) and its result is read when the next validation is due. Episodes
rather than TorchRL's frame collectors, because the curriculum switches the source region between episodes
and all of the run's bookkeeping happens at episode ends.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from saccl.agents.learner import make_learner
from saccl.agents.replay import (
    EPISODE_KEY,
    make_beta_scheduler,
    make_replay_buffer,
    require_segment_tree,
    update_priorities,
)
from saccl.agents.sac import RECURRENT_KEYS, find_lstm, make_actor
from saccl.config import ConfigError, to_dict, write_json
from saccl.evaluation.policy_file import read_policy, snapshot_path
from saccl.provenance import machine_description, source_commit
from saccl.task.catalog import load_scenario
from saccl.task.scenario import Scenario
from saccl.task.testset import TestSet
from saccl.training.checkpoint import (
    POLICY_FORMAT,
    CheckpointError,
    new_writer,
    save_checkpoint,
    write_policy_file,
)
from saccl.training.config import TrainConfig, saved_config
from saccl.training.curriculum import RegionCurriculum
from saccl.training.envs import EpisodeRecording, make_env, raw_env
from saccl.training.episodes import to_store
from saccl.training.metrics import MetricLogger, Progress
from saccl.training.rundir import OpenRun, open_run
from saccl.training.state import TrainState, seed_everything
from saccl.training.validation import VALIDATION_FILE, run_validation_set, validate
from saccl.training.workers import CollectorProcess, ValidatorProcess

__all__ = ["load_policy", "train"]


@dataclass
class Parts:
    """What ``build`` makes for one run."""

    scenario: Scenario
    env: Any
    actor: Any
    learner: Any
    rb: Any
    curriculum: RegionCurriculum
    validation: TestSet
    store_keys: list[Any]


def build(cfg: TrainConfig, run: OpenRun, scenario: Scenario) -> tuple[Parts, TrainState]:
    """The env (TorchRL), the actor and its learner, the replay buffer, the curriculum, the validation set,
    and the ``TrainState`` over them (restored from ``run.checkpoint`` on a resume)."""
    device = torch.device(cfg.device)
    wrap = None
    if cfg.log.record_every:
        wrap = EpisodeRecording(run.run_dir / "recordings", cfg.log)
    env = make_env(scenario, cfg.env, seed=cfg.seed, device=device, wrap=wrap)
    obs_spec, act_spec = env.observation_spec["observation"], env.action_spec
    actor = make_actor(cfg.agent, obs_spec, act_spec).to(device)
    lstm = find_lstm(actor)
    if lstm is not None:  # the env carries (and resets) the recurrent state
        env.append_transform(lstm.make_tensordict_primer())
    learner = make_learner(cfg.agent, cfg.sac, actor, obs_spec, act_spec)
    rb = make_replay_buffer(
        cfg.replay,
        cfg.sac.batch_size,
        slice_len=cfg.agent.lstm_slice_len if lstm is not None else None,
        generator=torch.Generator().manual_seed(cfg.seed),
        device=device,
    )
    beta_scheduler = make_beta_scheduler(cfg.replay, rb)
    store_keys: list[Any] = ["observation", "action", "is_init", EPISODE_KEY]
    store_keys += [("next", k) for k in ("observation", "reward", "done", "terminated", "truncated")]
    if lstm is not None:
        store_keys += [*RECURRENT_KEYS, *[("next", k) for k in RECURRENT_KEYS], ("next", "is_init")]
    curriculum = RegionCurriculum(cfg.curriculum, scenario.source_region)
    validation = run_validation_set(run.run_dir, scenario, cfg.eval)
    parts = Parts(scenario, env, actor, learner, rb, curriculum, validation, store_keys)
    state = TrainState(
        cfg,
        learner=learner,
        curriculum=curriculum,
        rb=rb,
        beta_scheduler=beta_scheduler,
        env_raw=raw_env(env),
    )
    if run.checkpoint is not None:
        try:
            state.load_state_dict(run.checkpoint.state, run.checkpoint.replay)
        except CheckpointError as err:
            raise CheckpointError(f"{run.checkpoint.path}: {err}") from None
        if wrap is not None:
            wrap.continue_after(state.counters.episodes)
    raw_env(env).set_source_region(curriculum.region)
    raw_env(env).set_max_sources(curriculum.max_sources)
    return parts, state


def train(cfg: TrainConfig, *, resume: Path | str | None = None) -> dict[str, Any]:
    """Train one variant; returns the summary (also written to ``RUN_DIR/summary.json``).

    The run directory is locked (``RUN_DIR/.lock``) from before its checkpoint is read until the run
    ends, so a second ``--resume`` of it fails at once, naming the holder's pid.

    Args:
        cfg: the run's config (for a resume: ``load_run_config(run_dir, overrides)``).
        resume: a run directory to continue from its newest usable checkpoint.

    Raises:
        ConfigError: invalid config or run directory, or the run directory in use.
        CheckpointError: no usable, or a foreign, checkpoint; a failed checkpoint write.
        ReplayError: PER without TorchRL's segment tree.
    """
    t_session = time.perf_counter()
    if cfg.device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(
            f"device: {cfg.device!r} requested but CUDA is not available (torch {torch.__version__})"
        )
    scenario = load_scenario(cfg.scenario)  # fail before touching the disk
    if scenario.source.count != (1, 1) and not (cfg.env.observation.found and cfg.env.declare):
        raise ConfigError(  # without them the agent cannot tell a find, nor end a search without a source
            f"scenario {scenario.name!r} draws {scenario.source.count} sources per case: a searcher of several "
            "sources needs env.observation.found and env.declare",
            "source.count",
        )
    counts, most = cfg.curriculum.source_counts, scenario.source.count[1]
    if counts and cfg.curriculum.enabled and (most < 2 or counts[-1] >= most):
        raise ConfigError(
            f"needs a scenario of several sources and must stay below its most ({most}), got {list(counts)}",
            "curriculum.source_counts",
        )
    scenario.check_sampling((None, *RegionCurriculum(cfg.curriculum, scenario.source_region).regions))
    if cfg.replay.prioritized:
        require_segment_tree()
    with ExitStack() as locks:
        run = open_run(cfg, resume, locks)
        torch.set_num_threads(cfg.threads)
        seed_everything(cfg.seed)
        parts, state = build(cfg, run, scenario)
        loop_class = {"local": _Loop, "process": _ProcessLoop, "ray": _RayLoop}[cfg.collector.kind]
        loop = loop_class(cfg, run.run_dir, parts, state, resumed_from=run.checkpoint)
        locks.callback(loop.close_workers)
        stop_reason = loop.run()
        return loop.finish(stop_reason, time.perf_counter() - t_session)


class _Loop:
    """The step loop and what happens at an episode's end; ``run()`` is the loop itself."""

    def __init__(
        self, cfg: TrainConfig, run_dir: Path, parts: Parts, state: TrainState, resumed_from
    ) -> None:
        self.cfg, self.run_dir, self.p, self.s = cfg, run_dir, parts, state
        self.writer = new_writer()  # this session's checkpoints (see save_checkpoint)
        self.code_commit = source_commit()  # the code this session runs (the tree may move on meanwhile)
        c = state.counters
        self.logger = MetricLogger(
            run_dir,
            csv_enabled=cfg.log.csv,
            tensorboard=cfg.log.tensorboard,
            resume_at=None
            if resumed_from is None
            else {"episode": c.episodes, "update": c.updates, "env_steps": c.env_steps},
        )
        self.progress = Progress(cfg, state, parts.learner)
        self.stop_signal = _StopOnSignal()
        self.last_eval_episode = state.evals[-1]["episode"] if state.evals else -1
        self.target_policy: dict[str, Any] | None = None  # the snapshot that reached eval.target_success
        self.validator: ValidatorProcess | None = None
        self._arrived: list[dict[str, Any]] = []  # background validations done but not yet read
        if cfg.eval.background:
            obs_dim = parts.env.observation_spec["observation"].shape[-1]
            act_dim = parts.env.action_spec.shape[-1]
            self.validator = ValidatorProcess(cfg, run_dir / VALIDATION_FILE, obs_dim, act_dim)
            for snap in state.pending_evals:  # submitted before the checkpoint, never read
                self.validator.submit(snap)
        self.progress.say(f"run dir: {run_dir}")
        cur = parts.curriculum
        self.progress.say(
            f"curriculum: {cur.describe() if cfg.curriculum.enabled else 'off'}; now {cur.stage_name}"
        )
        if resumed_from is not None:
            self.progress.say(
                f"resumed from {resumed_from.path.name}: episode {c.episodes}, {c.env_steps} env steps, "
                f"{c.updates} updates, region {cur.stage_name}, replay {len(parts.rb)} transitions"
            )

    def run(self) -> str:
        cfg, p, c = self.cfg, self.p, self.s.counters
        act_spec = p.env.action_spec
        stop_reason = self.start()
        td = p.env.reset()
        ep_terms: TensorDictBase | None = None
        with self.stop_signal:  # SIGTERM / SIGINT: finish the episode, checkpoint, write the policy, exit
            while stop_reason is None:
                # act (the actor also runs in the random phase, so an LSTM state keeps moving) and step
                t0 = time.perf_counter()
                with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
                    td = p.actor(td)
                    if c.env_steps < cfg.sac.random_steps:
                        td.set("action", act_spec.rand())
                td = p.env.step(td)
                td.set(EPISODE_KEY, torch.tensor(c.episodes, device=td.device))
                p.rb.add(td.select(*p.store_keys))
                c.env_steps += 1
                nxt = td["next"]
                ep_terms = nxt["reward_terms"].clone() if ep_terms is None else ep_terms + nxt["reward_terms"]
                self.progress.time("env", t0)

                self.learn(1)

                if not bool(nxt["done"]):
                    td = step_mdp(td)
                    if cfg.max_env_steps is not None and c.env_steps >= cfg.max_env_steps:
                        stop_reason = "max_env_steps"  # mid-episode: the partial episode is not counted
                    continue

                # episode end: log, curriculum, validate, checkpoint, stop?
                self.end_episode(nxt, ep_terms)
                ep_terms = None
                stop_reason = self.after_episode()
                if stop_reason is None:
                    td = p.env.reset()
        return stop_reason

    def learn(self, new_steps: int) -> None:
        """Pay the updates owed for the last ``new_steps`` stored transitions (``sac.utd_ratio`` each, once
        ``sac.learning_starts`` env steps are in and the buffer holds a batch)."""
        c, cfg = self.s.counters, self.cfg
        t0 = time.perf_counter()
        first = c.env_steps - new_steps + 1
        for step in range(max(first, cfg.sac.learning_starts), c.env_steps + 1):
            if len(self.p.rb) - (c.env_steps - step) >= cfg.sac.batch_size:
                c.update_debt += cfg.sac.utd_ratio
        while c.update_debt >= 1.0:
            self.update()
            c.update_debt -= 1.0
        self.progress.time("update", t0)

    def start(self) -> str | None:
        """Before a session's first episode: the stop reason, if any. A resumed run may have nothing left to
        do, or hold a validation that was due when a signal stopped it: read here, waiting for it, as the
        run would have read it had it not stopped."""
        stop_reason = self.budget_spent(start=True)
        if self.read_validations(self.s.counters.episodes - self.cfg.eval.every_episodes):
            stop_reason = "target_success"
        return stop_reason

    def after_episode(self) -> str | None:
        """After an episode's end: the stop reason (budget, signal, validation target) or None; reads the
        background validations due, validates and checkpoints when due."""
        c, cfg = self.s.counters, self.cfg
        stop_reason = self.budget_spent()
        signalled = self.stop_signal.received
        if stop_reason is None and signalled:
            stop_reason = f"signal {signalled}"
        # (a validation of several sources can take minutes: a stop does not wait, the resume reads it)
        if self.read_validations(c.episodes - cfg.eval.every_episodes, wait=not signalled):
            stop_reason = "target_success"
        due = c.episodes % cfg.eval.every_episodes == 0 and stop_reason != "target_success"
        if due and self.worth_validating():
            if self.validate(self.snapshot()):
                stop_reason = "target_success"
        every = cfg.checkpoint.every_episodes
        if stop_reason is None and every and c.episodes % every == 0:
            self.checkpoint()
        return stop_reason

    # ------------------------------------------------------------------------------------------ steps
    def update(self) -> None:
        """Sample, take one gradient step, write the batch's TD errors back as priorities, step PER's beta."""
        rb, beta_scheduler, c = self.p.rb, self.s.beta_scheduler, self.s.counters
        batch = rb.sample()
        values = self.p.learner.update(batch)
        c.nonfinite_td += update_priorities(rb, batch)  # (PER only)
        beta = None
        if beta_scheduler is not None:
            beta_scheduler.step()
            beta = float(rb.sampler.beta)
        c.skipped_updates += int(values.pop("skipped"))
        c.updates += 1
        row = self.progress.add_update(values, beta)
        if row is not None:
            self.logger.log("updates", row, c.env_steps, prefix="train")

    def end_episode(self, nxt: TensorDictBase, ep_terms: TensorDictBase) -> None:
        s, c, cur = self.s, self.s.counters, self.p.curriculum
        success = bool(nxt["is_success"])
        region_name, stage = cur.stage_name, cur.stage
        c.episodes += 1
        s.recent_success.append(success)
        s.recent_return.append(float(nxt["episode_reward"]))
        if cur.record(success):
            raw_env(self.p.env).set_source_region(cur.region)
            raw_env(self.p.env).set_max_sources(cur.max_sources)
            self.progress.say(
                f"curriculum -> {cur.stage_name} after episode {c.episodes} ({cur.history[-1]['reason']})"
            )
        row = {
            "episode": c.episodes,
            "env_steps": c.env_steps,
            "updates": c.updates,
            "episode_reward": float(nxt["episode_reward"]),
            "final_error_m": float(nxt["distance_m"]),
            "success": success,
            "steps": int(nxt["step_count"]),
            "path_length_m": float(nxt["path_length_m"]),
            "collisions": int(nxt["collisions"]),
            "region": region_name,
            "stage": stage,
            "success_rate": s.success_rate,
            "alpha": self.p.learner.alpha,
            "loss_qvalue": self.progress.last_update.get("loss_qvalue", math.nan),
            "loss_actor": self.progress.last_update.get("loss_actor", math.nan),
            "wall_s": self.progress.elapsed(),
            **{f"reward/{k}": float(v) for k, v in ep_terms.items()},
        }
        self.logger.log("episodes", row, c.env_steps, prefix="train")
        self.logger.scalars(self.progress.end_episode(row), c.env_steps)

    def worth_validating(self) -> bool:
        """False while the training success is below ``eval.min_train_success``: such a policy cannot pass
        (a validation of failures runs every case to its step limit, the dearest validation there is)."""
        rate, floor = self.s.success_rate, self.cfg.eval.min_train_success
        if floor <= 0.0 or rate >= floor:
            return True
        self.progress.say(
            f"eval @ episode {self.s.counters.episodes}: skipped (training success {rate:.2f} < "
            f"eval.min_train_success {floor:g})"
        )
        return False

    def stage(self) -> tuple[Any, int | None]:
        """The curriculum's source region and cap on the number of sources, for the next episode."""
        return self.p.curriculum.region, self.p.curriculum.max_sources

    def snapshot(self) -> dict[str, Any]:
        """Keep the actor as it is now as ``snapshots/policy_ep<N>.pt`` (small: the actor only), so a later
        test-set evaluation can pick the policy of any validated moment of the run
        (``bench/time_to_success.py``); the snapshot to validate."""
        c = self.s.counters
        path = snapshot_path(self.run_dir, c.episodes)
        path.parent.mkdir(exist_ok=True)
        write_policy_file(self.policy_state(), path)  # (+ .sha256)
        return {"episode": c.episodes, "env_steps": c.env_steps, "actor": _copy(self.p.actor.state_dict())}

    def validate(self, snap: dict[str, Any], *, foreground: bool = False) -> bool:
        """Validate a ``snapshot``: here, or (``eval.background``, unless ``foreground``) in the validator
        process, read later by ``read_validations``. Returns whether a validation done here reached
        ``eval.target_success``."""
        c = self.s.counters
        if self.validator is not None and not foreground:
            self.validator.submit(snap)
            self.s.pending_evals.append(snap)
            return False
        t0 = time.perf_counter()
        m = validate(self.p.actor, self.p.validation, self.cfg.env)
        row = {"episode": c.episodes, "env_steps": c.env_steps, **m.row(), "eval_s": time.perf_counter() - t0}
        row.pop("group")
        self.progress.time("eval", t0)
        return self.record_eval({**row, "done_wall_s": self.progress.elapsed()}, snap["actor"])

    def read_validations(self, up_to_episode: float, *, wait: bool = True) -> bool:
        """Take in the background validations that are done, then read those of snapshots up to episode
        ``up_to_episode`` (waiting for them unless not ``wait``: a run asked to stop leaves the rest to its
        checkpoint). Returns whether one reached ``eval.target_success``."""
        if self.validator is None:
            return False
        while self.validator.ready():
            self._arrived.append({**self.validator.next(), "done_wall_s": self.progress.elapsed()})
        reached = False
        pending = self.s.pending_evals
        while pending and pending[0]["episode"] <= up_to_episode and not reached:
            if not self._arrived and not wait:
                break
            if not self._arrived:
                t0 = time.perf_counter()
                self._arrived.append({**self.validator.next(), "done_wall_s": self.progress.elapsed()})
                self.progress.time("eval", t0)
            row, snap = self._arrived.pop(0), pending.pop(0)
            reached = self.record_eval(row, snap["actor"])
        return reached

    def record_eval(self, row: dict[str, Any], actor_state: dict[str, Any]) -> bool:
        """Log one validation; returns whether it reached ``eval.target_success`` (its actor becomes the
        run's policy)."""
        self.s.evals.append(row)
        self.last_eval_episode = row["episode"]
        self.logger.log("eval", row, row["env_steps"], prefix="eval")
        self.progress.say(
            f"eval @ episode {row['episode']}: success {row['success_rate']:.2f}, error "
            f"{row['mean_error_m']:.2f} m, {row['mean_steps']:.0f} steps ({row['eval_s']:.0f} s)"
        )
        target = self.cfg.eval.target_success
        if target is not None and row["success_rate"] >= target:
            self.target_policy = actor_state
            return True
        return False

    def budget_spent(self, *, start: bool = False) -> str | None:
        """The budget that is spent, if any; at a session's ``start`` the wall clock counts only the earlier
        sessions (so spawning the workers cannot use up a short limit before the first episode)."""
        c, cfg = self.s.counters, self.cfg
        if c.episodes >= cfg.episodes:
            return "budget"
        if cfg.max_env_steps is not None and c.env_steps >= cfg.max_env_steps:
            return "max_env_steps"
        if (c.elapsed_s if start else self.progress.elapsed()) >= cfg.max_wall_clock_s:
            return "wall_clock"
        return None

    def policy_state(self, actor_state: dict[str, Any] | None = None) -> dict[str, Any]:
        """The policy file's content: the actor now, or ``actor_state``."""
        obs_dim = self.p.env.observation_spec["observation"].shape[-1]
        return {
            "format": POLICY_FORMAT,
            "actor": self.p.actor.state_dict() if actor_state is None else actor_state,
            "config": to_dict(self.cfg),
            "observation_dim": int(obs_dim),
            "action_dim": int(self.p.env.action_spec.shape[-1]),
        }

    def checkpoint(self) -> None:
        t0 = time.perf_counter()
        self.s.counters.elapsed_s = self.progress.elapsed()
        save_checkpoint(
            self.run_dir,
            self.s.counters.episodes,
            self.s.state_dict(),
            replay=self.p.rb if self.cfg.replay.save_in_checkpoint else None,
            keep=self.cfg.checkpoint.keep,
            extra={"policy.pt": self.policy_state()},
            writer=self.writer,
        )
        self.progress.time("checkpoint", t0)

    # ------------------------------------------------------------------------------------------ the end
    def finish(self, stop_reason: str, session_s: float) -> dict[str, Any]:
        """Final validation (unless asked to stop), checkpoint, policy and ``summary.json``. The policy is
        the actor now, or the validated snapshot that reached ``eval.target_success``."""
        cfg, s, c = self.cfg, self.s, self.s.counters
        self.progress.close()
        if not self.stop_signal.received and stop_reason != "target_success":
            self.read_validations(up_to_episode=math.inf)  # (a signal leaves them to the checkpoint)
        if stop_reason == "target_success":
            final = s.evals[-1]
        else:
            final = s.evals[-1] if s.evals and self.last_eval_episode == c.episodes else None
            if final is None and not self.stop_signal.received:
                self.validate(self.snapshot(), foreground=True)
                final = s.evals[-1]
            elif final is None:  # asked to stop: no final validation, report the last one (if any)
                final = s.evals[-1] if s.evals else None
        self.checkpoint()
        write_policy_file(self.policy_state(self.target_policy), self.run_dir / "policy.pt")
        summary = {
            "run_dir": str(self.run_dir),
            "scenario": cfg.scenario,
            "variant": cfg.variant,
            "seed": cfg.seed,
            "code_commit": self.code_commit,
            "machine": machine_description(),
            "stop_reason": stop_reason,
            "early_stopped": stop_reason in ("target_success", "wall_clock"),
            "target_success": cfg.eval.target_success,
            "reached_target": cfg.eval.target_success is not None
            and final is not None
            and final["success_rate"] >= cfg.eval.target_success,
            "max_wall_clock_s": cfg.max_wall_clock_s if math.isfinite(cfg.max_wall_clock_s) else None,
            "episodes": c.episodes,
            "env_steps": c.env_steps,
            "updates": c.updates,
            "wall_clock_s": c.elapsed_s,
            "curriculum": {"stage": self.p.curriculum.stage_name, "history": self.p.curriculum.history},
            "final_eval": None if final is None else {k: v for k, v in final.items() if k != "eval_s"},
            "best_eval": s.best_eval,
            "skipped_updates": c.skipped_updates,
            "nonfinite_td_errors": c.nonfinite_td,
            "timing_this_session": {"session_s": session_s, **self.progress.session_timing()},
        }
        write_json(summary, self.run_dir / "summary.json")
        self.logger.close()
        self.p.env.close()
        return summary

    def close_workers(self) -> None:
        """Stop the background processes (also after an error)."""
        if self.validator is not None:
            self.validator.close()
            self.validator = None


class _ProcessLoop(_Loop):
    """The loop with experience from a collector process (``collector.kind = "process"``,
    ``saccl.training.workers.CollectorProcess``): while this process stores episode ``k`` and pays its
    updates, the collector steps episode ``k + 1``, with the weights and region sent at the end of
    ``k - 1``. The episode end is the local loop's."""

    collector: CollectorProcess | None = None

    def run(self) -> str:
        p, c, s = self.p, self.s.counters, self.s
        stop_reason = self.start()
        if stop_reason is not None:
            return stop_reason
        self.collector = collector = CollectorProcess(
            self.cfg, p.store_keys, self.run_dir, env_steps=c.env_steps
        )
        if not s.in_flight:  # a fresh run: the first two episodes with the initial weights
            s.in_flight = [collector.submission(c.episodes + i, p.actor, *self.stage()) for i in (0, 1)]
        for sub in s.in_flight:
            collector.submit(sub)
        with self.stop_signal:
            while stop_reason is None:
                t0 = time.perf_counter()
                ep = collector.next()
                s.in_flight.pop(0)
                store = to_store(ep, c.episodes)
                left = math.inf if self.cfg.max_env_steps is None else self.cfg.max_env_steps - c.env_steps
                if ep.steps > left:  # as the local loop: the steps up to the budget, the episode not counted
                    p.rb.extend(store[: int(left)])
                    c.env_steps += int(left)
                    self.learn(int(left))
                    return "max_env_steps"
                p.rb.extend(store)
                c.env_steps += ep.steps
                self.progress.time("env", t0)
                self.learn(ep.steps)
                self.end_episode(*ep.end())
                sub = collector.submission(c.episodes + 1, p.actor, *self.stage())
                collector.submit(sub)
                s.in_flight.append(sub)
                stop_reason = self.after_episode()
        return stop_reason

    def close_workers(self) -> None:
        if self.collector is not None:
            self.collector.close(self.s.counters.episodes)  # in flight: dropped (a checkpoint holds them)
            self.collector = None
        super().close_workers()


class _RayLoop(_Loop):
    """The loop with experience from Ray workers (``collector.kind = "ray"``,
    ``saccl.training.ray_collector``): whole episodes arrive, are stored, and pay for their updates; the
    episode end is the local loop's."""

    def run(self) -> str:
        from saccl.training.ray_collector import RayEpisodeCollector

        cfg, p, c = self.cfg, self.p, self.s.counters
        stop_reason = self.start()
        if stop_reason is not None:
            return stop_reason
        collector = RayEpisodeCollector(cfg, p.store_keys, episodes_done=c.episodes)
        self.progress.say(f"collector: {cfg.collector.num_workers} Ray workers")
        submitted_steps = (
            c.env_steps
        )  # random phase, counted at submission (estimated: 1 episode = max steps)

        def send(worker: int, weights: Any) -> None:
            nonlocal submitted_steps
            random_steps = max(0, cfg.sac.random_steps - submitted_steps)
            collector.submit(worker, weights, *self.stage(), random_steps)
            submitted_steps += p.scenario.max_steps if random_steps else 0

        try:
            with self.stop_signal:
                weights = collector.weights(p.actor)
                for k in collector.idle:
                    send(k, weights)
                while stop_reason is None:
                    t0 = time.perf_counter()
                    ep = collector.next()
                    p.rb.extend(to_store(ep, c.episodes))
                    c.env_steps += ep.steps
                    self.progress.time("env", t0)
                    self.learn(ep.steps)
                    self.end_episode(*ep.end())
                    stop_reason = self.after_episode()
                    if stop_reason is None:
                        send(ep.worker, collector.weights(p.actor))  # the newest weights
        finally:
            collector.close()  # episodes still in flight are dropped (never stored, never counted)
        return stop_reason


# ---------------------------------------------------------------------------------------------- small bits
class _StopOnSignal:
    """While active, SIGTERM and SIGINT ask the loop to stop at the end of the current episode; the run then
    writes its checkpoint, policy and summary as at any other stop (without a final validation). A second
    signal is handled as it would have been without this (SIGINT: KeyboardInterrupt, SIGTERM: exit).
    Signals that are ignored (SIGINT in a background shell job) stay ignored; off the main thread it does
    nothing (Python allows handlers only there)."""

    SIGNALS = (signal.SIGTERM, signal.SIGINT)

    def __init__(self) -> None:
        self.received: str | None = None
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _StopOnSignal:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                old = signal.getsignal(sig)
                if old is not signal.SIG_IGN:
                    self._old[sig] = old
                    signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, _frame: Any) -> None:
        if self.received is not None:
            self._restore()
            signal.raise_signal(signum)
            return
        self.received = signal.Signals(signum).name
        print(
            f"{self.received}: stopping at the end of this episode (checkpoint, policy, summary)", flush=True
        )

    def _restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old = {}

    def __exit__(self, *_exc: Any) -> None:
        self._restore()


def _copy(state: dict[str, Any]) -> dict[str, Any]:
    return {k: v.detach().clone() for k, v in state.items()}


def load_policy(path: Path | str, device: str = "cpu") -> tuple[torch.nn.Module, TrainConfig]:
    """The trained actor (``saccl.evaluation.policy_file.read_policy``: a run, a checkpoint folder or a
    ``policy.pt``) and its ``TrainConfig``. Build the env with ``make_env(cfg.scenario, cfg.env)``; for an
    LSTM actor also append ``find_lstm(actor).make_tensordict_primer()``, so the recurrent state is carried.

    Raises:
        CheckpointError: missing, corrupt or foreign file.
    """
    policy = read_policy(path, device)
    try:
        return policy.actor, saved_config(policy.config)
    except ConfigError as err:
        raise CheckpointError(f"{path}: {err}") from None
