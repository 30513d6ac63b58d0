"""The SACCL training loop: ``train(cfg)`` reads top to bottom.

run dir -> seeding -> envs (TorchRL) -> actor, critics, loss, optimisers -> replay buffer -> curriculum
-> (resume) -> loop { act, step, store, update x UTD; at episode end: log, curriculum, evaluate,
checkpoint, stop? } -> final evaluation, policy and summary.

A hand-written loop over the TorchRL env (no collector): gradient steps are > 90% of the wall time, and
the curriculum has to switch the source region between episodes.
"""

from __future__ import annotations

import json
import math
import random
import signal
import threading
import time
from collections import deque
from contextlib import ExitStack
from dataclasses import asdict, dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from saccl.agents.learner import make_learner
from saccl.agents.policy_file import read_policy
from saccl.agents.replay import (
    EPISODE_KEY,
    NStepWriter,
    ReplayError,
    load_replay_state,
    make_beta_scheduler,
    make_replay_buffer,
    require_segment_tree,
    update_priorities,
)
from saccl.agents.sac import RECURRENT_KEYS, find_lstm, make_actor
from saccl.config import ConfigError, from_dict, load_file, save_file, to_dict
from saccl.safeio import RunLock
from saccl.task.scenario import Case, load_scenario, scenario_stem
from saccl.training.checkpoint import (
    CHECKPOINT_FORMAT,
    POLICY_FORMAT,
    CheckpointError,
    load_checkpoint,
    save_checkpoint,
    write_policy_file,
)
from saccl.training.config import TrainConfig, make_config
from saccl.training.curriculum import RegionCurriculum
from saccl.training.envs import make_env, make_validation_cases, raw_env
from saccl.training.evaluate import EvalResult, evaluate
from saccl.training.guide import Guide
from saccl.training.metrics import MetricLogger

__all__ = ["RESUMABLE_FIELDS", "Counters", "load_policy", "load_run_config", "run_dir_name", "train"]

RESUMABLE_FIELDS = (
    "episodes",
    "max_env_steps",
    "max_wall_clock_s",
    "device",
    "threads",
    "eval.target_success",
    "log",
    "checkpoint",
    "replay.save_in_checkpoint",
)
"""Config entries a resumed run may change (budgets, limits, logging); everything else must match."""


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


# ---------------------------------------------------------------------------------------------- helpers
def run_dir_name(cfg: TrainConfig, now: datetime | None = None) -> str:
    """``{scenario}__{variant}__{seed}__{YYYYmmdd-HHMMSS}`` (a scenario file contributes its stem)."""
    stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    return f"{scenario_stem(cfg.scenario)}__{cfg.variant}__{cfg.seed}__{stamp}"


def load_run_config(run_dir: Path, overrides: dict[str, Any] | None = None) -> TrainConfig:
    """The config saved in ``run_dir/config.yaml``, with (only) resumable overrides applied.

    Raises:
        ConfigError: no or a bad config file, or an override of a field that a resume may not change.
    """
    path = Path(run_dir) / "config.yaml"
    if not Path(run_dir).is_dir():
        raise ConfigError(f"{run_dir}: no such run directory")
    data = load_file(path)
    overrides = dict(overrides or {})
    for key in overrides:
        if not any(key == f or key.startswith(f + ".") for f in RESUMABLE_FIELDS):
            raise ConfigError(
                f"cannot change {key!r} when resuming; resumable: {', '.join(RESUMABLE_FIELDS)}",
                source=str(path),
            )
    try:
        return make_config(data, overrides)
    except ConfigError as err:
        raise err.in_file(path) from None


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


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


def _check_same_run(saved: dict[str, Any], cfg: TrainConfig, where: Path) -> None:
    """A checkpoint must come from this run's config, up to the resumable fields. The saved config is
    read through ``TrainConfig`` first, so fields added since (with their old behaviour as default) are
    not differences."""
    now = to_dict(cfg)
    try:
        saved = to_dict(from_dict(TrainConfig, saved))
    except ConfigError as err:
        raise CheckpointError(f"{where}: the checkpoint's config is not a valid TrainConfig: {err}") from None

    def strip(d: dict[str, Any]) -> dict[str, Any]:
        d = json.loads(json.dumps(d))
        for f in RESUMABLE_FIELDS:
            node = d
            *parents, last = f.split(".")
            for p in parents:
                node = node.get(p, {})
            node.pop(last, None)
        return d

    a, b = strip(saved), strip(now)
    if a != b:
        diffs = _diff(a, b)
        raise CheckpointError(
            f"{where}: checkpoint is from a different run configuration (differs in {', '.join(diffs[:6])}); "
            "resume with the run's own directory and config"
        )


def _diff(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _diff(a.get(k), b.get(k), f"{prefix}.{k}" if prefix else k)
        return out
    return [] if a == b else [prefix or "<root>"]


class _Means:
    """Running means of update metrics over one logging interval."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.n = 0

    def add(self, values: dict[str, float]) -> None:
        for k, v in values.items():
            self.sums[k] = self.sums.get(k, 0.0) + v
        self.n += 1

    def pop(self) -> dict[str, float]:
        out = {k: v / self.n for k, v in self.sums.items()} if self.n else {}
        self.sums, self.n = {}, 0
        return out


def _restore(state, replay, learner, curriculum, guide, rb, beta_scheduler, env_raw) -> None:
    """Load a checkpoint's state into freshly built parts (networks, optimisers, curriculum, buffer, RNGs)."""
    if "learner" in state:
        learner.load_state_dict(state["learner"])
    else:  # written before the Learner: SACLoss's state, which the learners map
        learner.load_state_dict({"loss": state["loss"], "optimizers": state["optimizers"]})
    curriculum.load_state_dict(state["curriculum"])
    if state["replay"]["saved"]:
        try:
            load_replay_state(rb, replay)
        except ReplayError as err:
            raise CheckpointError(str(err)) from None
    if beta_scheduler is not None and state["replay"]["beta_scheduler"] is not None:
        beta_scheduler.load_state_dict(state["replay"]["beta_scheduler"])
        rb.sampler.beta = state["replay"]["beta"]
    _set_rng_state(state["rng"], env_raw, rb)
    if "guide" in state:  # checkpoints from before the guide existed have none (and no guide)
        guide.load_state_dict(state["guide"])


class _EpisodeRecording:
    """``--record-every N``: a rerun recorder around the training env. It records training episodes 1,
    N+1, 2N+1, ... counted over the whole run (a resumed run keeps the rhythm) and names the files by them."""

    def __init__(self, out_dir: Path, log_cfg) -> None:
        self.out_dir = out_dir
        self.cfg = log_cfg
        self.recorder = None

    def wrap(self, env):
        from saccl.review.recording import (  # rerun is imported only when recording
            RecordingConfig,
            RerunRecorder,
        )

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


# ---------------------------------------------------------------------------------------------- train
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
    with ExitStack() as locks:
        return _train(cfg, resume=resume, locks=locks)


def _train(cfg: TrainConfig, *, resume: Path | str | None, locks: ExitStack) -> dict[str, Any]:
    """``train``'s body; ``locks`` holds the run directory's lock until ``train`` returns."""
    t_session = time.perf_counter()
    # -- fail before touching the disk: device, scenario, PER's segment tree
    if cfg.device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(
            f"device: {cfg.device!r} requested but CUDA is not available (torch {torch.__version__})"
        )
    scenario = load_scenario(cfg.scenario)
    scenario.check_sampling((None, *RegionCurriculum(cfg.curriculum, scenario.source_region).regions))
    if cfg.replay.prioritized:
        require_segment_tree()
    # -- run directory
    if resume is not None:
        run_dir = Path(resume)
        if not run_dir.is_dir():
            raise ConfigError(f"{run_dir}: no such run directory")
        locks.enter_context(RunLock(run_dir))
        loaded = load_checkpoint(run_dir, say=lambda msg: print(msg, flush=True))
        ckpt, state = loaded.path, loaded.state
        _check_same_run(state["config"], cfg, ckpt)
        done = state["counters"]["episodes"]
        if cfg.episodes < done:
            raise ConfigError(
                f"{cfg.episodes} is below the {done} episodes the run has done; give more to continue it",
                "episodes",
            )
    else:
        run_dir = Path(cfg.out_dir) / (cfg.run_name or run_dir_name(cfg))
        if run_dir.exists() and any(p.name != RunLock.NAME for p in run_dir.iterdir()):
            raise ConfigError(
                f"{run_dir}: run directory exists and is not empty (use --resume to continue it)"
            )
        run_dir.mkdir(parents=True, exist_ok=True)
        locks.enter_context(RunLock(run_dir))
        state = None
    save_file(cfg, run_dir / "config.yaml")  # after every check: a refused resume leaves it as it was

    # -- seeding, threads
    torch.set_num_threads(cfg.threads)
    _seed_everything(cfg.seed)
    device = torch.device(cfg.device)

    # -- environments and the validation set
    record = _EpisodeRecording(run_dir / "recordings", cfg.log) if cfg.log.record_every else None
    env = make_env(scenario, cfg.env, seed=cfg.seed, device=device, wrap=record.wrap if record else None)
    eval_env = make_env(scenario, cfg.env, seed=cfg.eval.seed, device=device)
    validation: list[Case] = make_validation_cases(scenario, cfg.eval.n_cases, cfg.eval.seed)
    if state is None:
        (run_dir / "validation_cases.json").write_text(json.dumps([c.to_dict() for c in validation]))

    # -- agent: actor, and the learner (twin critics, SAC losses with auto temperature, targets, Adams)
    obs_spec, act_spec = env.observation_spec["observation"], env.action_spec
    actor = make_actor(cfg.agent, obs_spec, act_spec).to(device)
    lstm = find_lstm(actor)
    if lstm is not None:  # the env carries (and resets) the recurrent state
        env.append_transform(lstm.make_tensordict_primer())
        eval_env.append_transform(lstm.make_tensordict_primer())
    learner = make_learner(cfg.agent, cfg.sac, actor, obs_spec, act_spec)

    # -- replay buffer (PER / uniform / LSTM slices)
    rb_generator = torch.Generator().manual_seed(cfg.seed)
    rb = make_replay_buffer(
        cfg.replay,
        cfg.sac.batch_size,
        slice_len=cfg.agent.lstm_slice_len if lstm is not None else None,
        generator=rb_generator,
        device=device,
    )
    writer = NStepWriter(rb, cfg.replay.n_step, cfg.sac.gamma)
    beta_scheduler = make_beta_scheduler(cfg.replay, rb)
    store_keys: list[Any] = ["observation", "action", "is_init", EPISODE_KEY]
    if cfg.guide.enabled:  # the flag only exists in runs with a guide (older buffers stay loadable)
        store_keys.append("guided")
    store_keys += [("next", k) for k in ("observation", "reward", "done", "terminated", "truncated")]
    if lstm is not None:
        store_keys += [*RECURRENT_KEYS, *[("next", k) for k in RECURRENT_KEYS], ("next", "is_init")]

    # -- curriculum, and the guide that drives some exploration episodes
    curriculum = RegionCurriculum(cfg.curriculum, scenario.source_region)
    guide = Guide(cfg.guide, cfg.env, scenario.arena, seed=cfg.seed)

    # -- statistics
    counters = Counters()
    recent_success: deque[bool] = deque(maxlen=cfg.log.window)
    recent_return: deque[float] = deque(maxlen=cfg.log.window)
    evals: list[dict[str, Any]] = []

    # -- resume
    if state is not None:
        try:
            _restore(state, loaded.replay, learner, curriculum, guide, rb, beta_scheduler, raw_env(env))
            counters = Counters(**state["counters"])
            recent_success.extend(state["stats"]["recent_success"])
            recent_return.extend(state["stats"]["recent_return"])
            evals = list(state["stats"]["evals"])
        except CheckpointError:
            raise
        except (KeyError, TypeError, ValueError, RuntimeError, OSError) as err:
            raise CheckpointError(
                f"{ckpt}: incomplete or incompatible checkpoint: {type(err).__name__}: {err}"
            ) from None
    if record is not None:
        record.continue_after(counters.episodes)
    raw_env(env).set_source_region(curriculum.region)

    logger = MetricLogger(
        run_dir,
        csv_enabled=cfg.log.csv,
        tensorboard=cfg.log.tensorboard,
        resume_at=None
        if state is None
        else {"episode": counters.episodes, "update": counters.updates, "env_steps": counters.env_steps},
    )
    pbar = _progress(cfg, counters.episodes)
    _say(pbar, f"run dir: {run_dir}")
    _say(
        pbar,
        f"curriculum: {curriculum.describe() if cfg.curriculum.enabled else 'off'}; now {curriculum.stage_name}",
    )
    if state is not None:
        _say(
            pbar,
            f"resumed from {ckpt.name}: episode {counters.episodes}, {counters.env_steps} env steps, "
            f"{counters.updates} updates, region {curriculum.stage_name}, replay {len(rb)} transitions",
        )

    # -- one gradient step
    means = _Means()

    def update() -> None:
        batch = rb.sample()
        values = learner.update(batch, cfg.guide.bc_weight_at(counters.episodes))  # writes td_error
        counters.skipped_updates += int(values.pop("skipped"))
        counters.nonfinite_td += update_priorities(rb, batch)
        if beta_scheduler is not None:
            beta_scheduler.step()
        counters.updates += 1
        if cfg.guide.bc_weight > 0:  # a fixed column: 0 when the batch held no guided transition
            values.setdefault("loss_bc", 0.0)
        means.add(values)
        if counters.updates % cfg.log.update_every == 0:
            row = {"update": counters.updates, "env_steps": counters.env_steps, **means.pop()}
            if beta_scheduler is not None:
                row["beta"] = float(rb.sampler.beta)
            last_update.update(row)
            logger.log("updates", row, counters.env_steps, prefix="train")

    # -- the loop
    last_update: dict[str, float] = {}
    timers = {"env": 0.0, "update": 0.0, "eval": 0.0, "checkpoint": 0.0}
    best: dict[str, Any] | None = max(evals, key=lambda e: e["success_rate"]) if evals else None
    last_eval_episode = evals[-1]["episode"] if evals else -1
    t_start = time.perf_counter()
    elapsed0 = counters.elapsed_s
    steps0, updates0 = counters.env_steps, counters.updates

    def elapsed() -> float:
        return elapsed0 + time.perf_counter() - t_start

    def run_eval() -> EvalResult:
        nonlocal best, last_eval_episode
        t0 = time.perf_counter()
        result, _ = evaluate(actor, eval_env, validation, cfg.eval.seed)
        timers["eval"] += time.perf_counter() - t0
        row = {
            "episode": counters.episodes,
            "env_steps": counters.env_steps,
            **result.to_dict(),
            "eval_s": time.perf_counter() - t0,
        }
        evals.append(row)
        last_eval_episode = counters.episodes
        # Every validated policy is kept (small: the actor only), so a later test-set evaluation can pick
        # the policy of any moment of the run (bench/time_to_success.py scores them at fixed wall times).
        snapshots = run_dir / "snapshots"
        snapshots.mkdir(exist_ok=True)
        torch.save(policy_state(), snapshots / f"policy_ep{counters.episodes:06d}.pt")
        if best is None or row["success_rate"] > best["success_rate"]:
            best = row
        logger.log("eval", row, counters.env_steps, prefix="eval")
        _say(
            pbar,
            f"eval @ episode {counters.episodes}: success {result.success_rate:.2f}, "
            f"error {result.final_error_m:.2f} m, {result.steps:.0f} steps ({row['eval_s']:.0f} s)",
        )
        return result

    def policy_state() -> dict[str, Any]:
        return {
            "format": POLICY_FORMAT,
            "actor": actor.state_dict(),
            "config": to_dict(cfg),
            "observation_dim": int(obs_spec.shape[-1]),
            "action_dim": int(act_spec.shape[-1]),
        }

    def checkpoint() -> None:
        t0 = time.perf_counter()
        counters.elapsed_s = elapsed()
        ckpt_state = {
            "format": CHECKPOINT_FORMAT,
            "config": to_dict(cfg),
            "learner": learner.state_dict(),
            "curriculum": curriculum.state_dict(),
            "guide": guide.state_dict(),
            "counters": asdict(counters),
            "stats": {
                "recent_success": list(recent_success),
                "recent_return": list(recent_return),
                "evals": evals,
            },
            "rng": _rng_state(raw_env(env), rb),
            "replay": {
                "saved": cfg.replay.save_in_checkpoint,
                "len": len(rb),
                "beta": float(rb.sampler.beta) if beta_scheduler is not None else None,
                "beta_scheduler": _plain_state(beta_scheduler.state_dict())
                if beta_scheduler is not None
                else None,
            },
        }
        save_checkpoint(
            run_dir,
            counters.episodes,
            ckpt_state,
            replay=rb if cfg.replay.save_in_checkpoint else None,
            keep=cfg.checkpoint.keep,
            extra={"policy.pt": policy_state()},
        )
        timers["checkpoint"] += time.perf_counter() - t0

    def budget_spent(wall: float) -> str | None:
        if counters.episodes >= cfg.episodes:
            return "budget"
        if cfg.max_env_steps is not None and counters.env_steps >= cfg.max_env_steps:
            return "max_env_steps"
        if wall >= cfg.max_wall_clock_s:
            return "wall_clock"
        return None

    stop_reason = budget_spent(elapsed())  # a resumed run may have nothing left to do
    stop_signal = _StopOnSignal()
    td = env.reset()
    guided = guide.begin_episode(counters.episodes)
    ep_terms: TensorDictBase | None = None
    with stop_signal:  # SIGTERM / SIGINT: finish the episode, checkpoint, write the policy, exit
        while stop_reason is None:
            # act (the actor also runs in the random phase, so an LSTM state keeps moving) and step
            t0 = time.perf_counter()
            with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
                td = actor(td)
                if guided:
                    td.set("action", guide.act(td["observation"]))
                elif counters.env_steps < cfg.sac.random_steps:
                    td.set("action", act_spec.rand())
            td = env.step(td)
            td.set(EPISODE_KEY, torch.tensor(counters.episodes, device=device))
            if cfg.guide.enabled:
                td.set("guided", torch.tensor(guided, device=device))
            writer.add(td.select(*store_keys))
            counters.env_steps += 1
            nxt = td["next"]
            terms = nxt["reward_terms"]
            ep_terms = terms.clone() if ep_terms is None else ep_terms + terms
            timers["env"] += time.perf_counter() - t0

            # learn
            if counters.env_steps >= cfg.sac.learning_starts and len(rb) >= cfg.sac.batch_size:
                t0 = time.perf_counter()
                counters.update_debt += cfg.sac.utd_ratio
                while counters.update_debt >= 1.0:
                    update()
                    counters.update_debt -= 1.0
                timers["update"] += time.perf_counter() - t0

            if not bool(nxt["done"]):
                td = step_mdp(td)
                if cfg.max_env_steps is not None and counters.env_steps >= cfg.max_env_steps:
                    stop_reason = "max_env_steps"  # mid-episode: the partial episode is not counted
                continue

            # ---- episode end: log, curriculum, evaluate, checkpoint, stop?
            success = bool(nxt["is_success"])
            region_name, stage = curriculum.stage_name, curriculum.stage
            counters.episodes += 1
            if not guided:  # the curriculum and the success window measure the actor, not the guide
                recent_success.append(success)
                recent_return.append(float(nxt["episode_reward"]))
            if not guided and curriculum.record(success):
                raw_env(env).set_source_region(curriculum.region)
                _say(
                    pbar,
                    f"curriculum -> {curriculum.stage_name} after episode {counters.episodes} "
                    f"({curriculum.history[-1]['reason']})",
                )
            wall = elapsed()
            row = {
                "episode": counters.episodes,
                "env_steps": counters.env_steps,
                "updates": counters.updates,
                "episode_reward": float(nxt["episode_reward"]),
                "final_error_m": float(nxt["distance_m"]),
                "success": success,
                "steps": int(nxt["step_count"]),
                "path_length_m": float(nxt["path_length_m"]),
                "collisions": int(nxt["collisions"]),
                "region": region_name,
                "stage": stage,
                "guided": guided,
                "success_rate": sum(recent_success) / len(recent_success) if recent_success else math.nan,
                "alpha": learner.alpha,
                "loss_qvalue": last_update.get("loss_qvalue", math.nan),
                "loss_actor": last_update.get("loss_actor", math.nan),
                "wall_s": wall,
                **{f"reward/{k}": float(v) for k, v in ep_terms.items()},
            }
            ep_terms = None
            logger.log("episodes", row, counters.env_steps, prefix="train")
            session = time.perf_counter() - t_start
            speeds = {
                "time/env_steps_per_s": (counters.env_steps - steps0) / max(session, 1e-9),
                "time/updates_per_s": (counters.updates - updates0) / max(session, 1e-9),
                "time/update_ms": 1e3 * timers["update"] / max(counters.updates - updates0, 1),
                "time/env_step_ms": 1e3 * timers["env"] / max(counters.env_steps - steps0, 1),
                "time/elapsed_s": wall,
            }
            logger.scalars(speeds, counters.env_steps)
            if pbar is not None:
                pbar.update(1)
                pbar.set_postfix_str(
                    f"succ {row['success_rate']:.2f} | {region_name} | alpha {row['alpha']:.3f} | "
                    f"q {row['loss_qvalue']:.3g} | pi {row['loss_actor']:.3g} | "
                    f"{speeds['time/env_steps_per_s']:.0f} st/s {speeds['time/updates_per_s']:.0f} up/s",
                    refresh=False,
                )

            stop_reason = budget_spent(wall)
            if stop_reason is None and stop_signal.received:
                stop_reason = f"signal {stop_signal.received}"
            if counters.episodes % cfg.eval.every_episodes == 0:
                result = run_eval()
                if cfg.eval.target_success is not None and result.success_rate >= cfg.eval.target_success:
                    stop_reason = "target_success"
            if (
                stop_reason is None
                and cfg.checkpoint.every_episodes
                and counters.episodes % cfg.checkpoint.every_episodes == 0
            ):
                checkpoint()
            if stop_reason is None:
                td = env.reset()
                guided = guide.begin_episode(counters.episodes)

    # -- the end: final evaluation, checkpoint, policy, summary
    if pbar is not None:
        pbar.close()
    final = evals[-1] if evals and last_eval_episode == counters.episodes else None
    if final is None and not stop_signal.received:
        run_eval()
        final = evals[-1]
    elif final is None:  # asked to stop: no final validation, report the last one (if any)
        final = evals[-1] if evals else None
    writer.flush()  # a stop in mid-episode (max_env_steps) leaves n-step transitions held back
    checkpoint()
    write_policy_file(policy_state(), run_dir / "policy.pt")
    session = time.perf_counter() - t_session
    summary = {
        "run_dir": str(run_dir),
        "scenario": cfg.scenario,
        "variant": cfg.variant,
        "seed": cfg.seed,
        "stop_reason": stop_reason,
        "early_stopped": stop_reason in ("target_success", "wall_clock"),
        "target_success": cfg.eval.target_success,
        "reached_target": cfg.eval.target_success is not None
        and final is not None
        and final["success_rate"] >= cfg.eval.target_success,
        "max_wall_clock_s": cfg.max_wall_clock_s if math.isfinite(cfg.max_wall_clock_s) else None,
        "episodes": counters.episodes,
        "env_steps": counters.env_steps,
        "updates": counters.updates,
        "wall_clock_s": counters.elapsed_s,
        "curriculum": {"stage": curriculum.stage_name, "history": curriculum.history},
        "final_eval": None if final is None else {k: final[k] for k in final if k not in ("eval_s",)},
        "best_eval": best,
        "skipped_updates": counters.skipped_updates,
        "nonfinite_td_errors": counters.nonfinite_td,
        "timing_this_session": {
            "session_s": session,
            "env_step_ms": 1e3 * timers["env"] / max(counters.env_steps - steps0, 1),
            "update_ms": 1e3 * timers["update"] / max(counters.updates - updates0, 1),
            "eval_s": timers["eval"],
            "checkpoint_s": timers["checkpoint"],
        },
    }
    (run_dir / "summary.json").write_text(json.dumps(_jsonable(summary), indent=2) + "\n")
    logger.close()
    env.close()
    eval_env.close()
    return summary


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


def _plain_state(sd: dict[str, Any]) -> dict[str, Any]:
    return {k: (v.item() if isinstance(v, torch.Tensor) and v.numel() == 1 else v) for k, v in sd.items()}


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _progress(cfg: TrainConfig, initial: int):
    if not cfg.log.progress:
        return None
    from tqdm import tqdm

    return tqdm(total=cfg.episodes, initial=initial, unit="ep", dynamic_ncols=True, smoothing=0.05)


def _say(pbar, msg: str) -> None:
    if pbar is not None:
        pbar.write(msg)
    else:
        print(msg, flush=True)


def load_policy(path: Path | str, device: str = "cpu") -> tuple[torch.nn.Module, TrainConfig]:
    """The trained actor (``saccl.agents.policy_file.read_policy``: a run, a checkpoint folder or a
    ``policy.pt``) and its ``TrainConfig``. Build the env with ``make_env(cfg.scenario, cfg.env)``; for an
    LSTM actor also append ``find_lstm(actor).make_tensordict_primer()``, so the recurrent state is carried."""
    policy = read_policy(path, device)
    return policy.actor, from_dict(TrainConfig, dict(policy.config))
