"""The training config: one typed, frozen dataclass tree, one source of defaults, and the variants.

``TrainConfig`` nests ``AgentConfig`` (networks), ``SACConfig`` (algorithm), ``ReplayConfig``,
``CurriculumConfig``, ``EvalConfig``, ``LogConfig``, ``CheckpointConfig`` and the env's ``EnvConfig``.
Files and the CLI only override it (``make_config``); unknown keys and bad values raise ``ConfigError``
naming the field.

The variants (the paper's ablations) differ only in the flags of ``VARIANTS``, set in this one place;
reward, region sizes, budgets and network sizes stay identical:

| variant | curriculum.enabled | replay.prioritized | env.observation.history_steps | env.speed.adaptive | agent.lstm |
|---|---|---|---|---|---|
| ``sac`` | False | False | 0 | False | False |
| ``sac_cl`` | True | False | 0 | False | False |
| ``sac_lstm`` | True | False | 0 | False | True |
| ``saccl`` | True | True | 3 | True | False |
| ``saccl_belief`` (default) | True | True | 3 | True | False |

All but ``saccl_belief`` set ``env.observation.belief`` False; ``saccl_belief`` is ``saccl`` plus the belief
block (a particle filter's source estimate and the first leg of the path to it, ``saccl.estimation.filter``), which
is what makes learning fast (docs/notes.md, "From docs/performance.md: Fast learning (2026-12-15)").

``variant="custom"`` lifts the check, for other combinations.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from saccl.agents.replay import ReplayConfig
from saccl.agents.sac import AgentConfig, SACConfig
from saccl.config import ConfigError, Ge, Gt, In, Le, check_fields, from_dict, override, to_dict
from saccl.evaluation.policy_file import refuse_removed
from saccl.safeio import safe_name, short
from saccl.task.env import EnvConfig, ObservationConfig
from saccl.training.curriculum import CurriculumConfig

__all__ = [
    "VARIANTS",
    "CheckpointConfig",
    "CollectorConfig",
    "EvalConfig",
    "LogConfig",
    "TrainConfig",
    "refuse_removed",
    "get_field",
    "make_config",
    "saved_config",
    "variant_flags",
]

Count = Annotated[int, Ge(1)]

VARIANTS: dict[str, dict[str, Any]] = {
    "sac": {
        "curriculum.enabled": False,
        "replay.prioritized": False,
        "env.observation.history_steps": 0,
        "env.speed.adaptive": False,
        "agent.lstm": False,
        "env.observation.belief": False,
    },
    "sac_cl": {
        "curriculum.enabled": True,
        "replay.prioritized": False,
        "env.observation.history_steps": 0,
        "env.speed.adaptive": False,
        "agent.lstm": False,
        "env.observation.belief": False,
    },
    "sac_lstm": {
        "curriculum.enabled": True,
        "replay.prioritized": False,
        "env.observation.history_steps": 0,
        "env.speed.adaptive": False,
        "agent.lstm": True,
        "env.observation.belief": False,
    },
    "saccl": {
        "curriculum.enabled": True,
        "replay.prioritized": True,
        "env.observation.history_steps": 3,
        "env.speed.adaptive": True,
        "agent.lstm": False,
        "env.observation.belief": False,
    },
}
VARIANTS["saccl_belief"] = {**VARIANTS["saccl"], "env.observation.belief": True}
"""The flags each variant sets (dotted paths into ``TrainConfig``)."""
Variant = Literal[(*VARIANTS, "custom")]  # type: ignore[valid-type]
"""The ``variant`` field's values: the variants above, or ``custom``."""


def get_field(obj: Any, dotted: str) -> Any:
    """A config's value at a dotted path, e.g. ``get_field(cfg, "sac.batch_size")``."""
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def variant_flags(variant: str) -> dict[str, Any]:
    """The dotted overrides of ``variant`` (empty for ``custom``)."""
    if variant == "custom":
        return {}
    if not isinstance(variant, str) or variant not in VARIANTS:
        raise ConfigError(
            f"unknown variant {short(variant)}; valid: {', '.join([*VARIANTS, 'custom'])}", "variant"
        )
    return dict(VARIANTS[variant])


# ---------------------------------------------------------------------------------------------- sections
@dataclass(frozen=True)
class EvalConfig:
    """Periodic evaluation on a fixed validation set, with the deterministic policy (tanh of the mean)."""

    every_episodes: Count = 100
    """Evaluate after every this many training episodes (and at the end)."""
    n_cases: Count = 100
    """Validation cases, sampled once from the scenario (sources anywhere) with ``seed``."""
    seed: int = 20_251_213
    """Seed of the validation set and of each validation episode's measurement noise (case i uses
    ``seed + i``), independent of the training seed: every run of a scenario sees the same set."""
    target_success: Annotated[float, Gt(0), Le(1)] | None = 1.0
    """Early stopping: stop once a validation success rate reaches this (None = never); the run's policy is
    then the validated snapshot. 1.0: a validation with no failure; at 0.95 the first belief runs stopped
    on policies that scored 96% on the test set, against 100% a few hundred episodes later."""
    background: bool = True
    """Validate in a separate process, on a snapshot of the actor, while training goes on; the result of the
    validation of episode N is read at the end of episode N + ``every_episodes``, when the next one is due
    (waiting for it if it is late), so the numbers, the early stop and the chosen policy are the same in
    every run of the same seed. The final validation runs in the foreground."""
    min_train_success: Annotated[float, Ge(0), Le(1)] = 0.5
    """Skip a due validation while the training success rate (``log.window`` episodes) is below this: the
    policy cannot pass yet, and failures run every case to its step limit (0 = always validate). The final
    validation always runs."""

    __post_init__ = check_fields


@dataclass(frozen=True)
class LogConfig:
    """Metrics: CSV files and TensorBoard under the run directory, and the progress bar."""

    csv: bool = True
    """Write ``metrics/episodes.csv``, ``metrics/updates.csv`` and ``metrics/eval.csv``."""
    tensorboard: bool = True
    """Write TensorBoard events under ``tb/``."""
    progress: bool = True
    """Show a tqdm progress bar (episodes)."""
    update_every: Count = 100
    """Log update metrics (losses, alpha, Q, TD error; means over the interval) every this many gradient
    steps; 1 = every step."""
    window: Count = 100
    """Episodes in the moving success rate / return of the progress bar and ``train/success_rate``."""
    record_every: Annotated[int, Ge(0)] = 0
    """Record every N-th training episode (the 1st, the N+1-th, ...) as a rerun file
    ``recordings/episode_NNNNNN.rrd`` in the run directory; 0 = off (no recorder is even built)."""
    record_frames_every: Annotated[int, Ge(0)] = 0
    """In recorded episodes, a top-down camera frame every this many steps; 0 = no frames (a frame costs
    40-55 ms on Mesa's CPU renderer: docs/recording.md, "Cost")."""

    __post_init__ = check_fields


@dataclass(frozen=True)
class CheckpointConfig:
    """Checkpoints under ``checkpoints/ckpt_<episode>/``, written atomically (tmp dir + rename)."""

    every_episodes: Annotated[int, Ge(0)] = 200
    """Save after every this many episodes (and at the end); 0 = only at the end."""
    keep: Count = 2
    """Newest checkpoints kept; older ones are deleted."""

    __post_init__ = check_fields


@dataclass(frozen=True)
class CollectorConfig:
    """Who steps the env: a collector process beside the learner (``process``), the learner's own loop
    (``local``), or Ray workers (``ray``, ``saccl.training.ray_collector``; docs/distributed.md) that each
    collect whole episodes with the latest policy weights and hand them to the learner's replay buffer."""

    kind: Annotated[str, In("local", "process", "ray")] = "process"
    """``process`` (the default): one collector process steps the env while this one learns (both cores
    work; deterministic, ``saccl.training.workers``); ``local``: the env steps here, one transition then its
    update (nothing is spawned); ``ray``: Ray workers."""
    num_workers: Count = 2
    """Ray: env workers (one CPU each), each with one episode in flight."""
    address: str | None = None
    """Ray: the cluster to join (``auto``, ``HOST:PORT``); None starts a local Ray of ``num_workers`` CPUs."""

    __post_init__ = check_fields


# ---------------------------------------------------------------------------------------------- top level
@dataclass(frozen=True)
class TrainConfig:
    """Everything one training run needs; saved as ``config.yaml`` in the run directory."""

    scenario: str = "fixed"
    """Built-in scenario or site-family name (free, fixed, unknown, sites, sites_mix, world) or a path to a
    scenario or family file."""
    variant: Variant = "saccl_belief"
    """Which method: sac, sac_cl, sac_lstm, saccl (the paper's), saccl_belief (the default: saccl with the
    belief observation; see ``VARIANTS``), or custom (flags set freely)."""
    seed: Annotated[int, Ge(0), Le(2**63 - 1)] = 0
    """Seed of the whole run (torch, numpy, the env, the replay sampler)."""
    episodes: Count = 3000
    """Episode budget (the paper's stabilisation point; the default reaches its validation target long before,
    docs/performance.md)."""
    max_env_steps: Count | None = None
    """Optional budget in environment steps (None: none)."""
    max_wall_clock_s: Annotated[float, Gt(0)] = math.inf
    """Stop after this much wall-clock training time, s (inf: no limit); counted over resumes."""
    device: str = "cpu"
    """Torch device of the networks and the replay storage ("cpu", "cuda", "cuda:0")."""
    threads: Count = 1
    """``torch.set_num_threads``. 1 by default: on the 2-core reference machine 2 threads make an update
    ~1.4x faster when the machine is otherwise idle, but up to 50x slower when anything else keeps a core
    busy (OpenMP threads wait for each other; `bench/bench_train.py`, 2026-12-13, docs/notes.md
    "From docs/training.md: Speed (2026-12-13)"). Use 2 on an idle machine."""
    out_dir: Path = Path("runs")
    """Parent of the run directories ``{scenario}__{variant}__{seed}__{timestamp}``."""
    run_name: str | None = None
    """Name of the run directory instead of the generated one."""
    agent: AgentConfig = field(default_factory=AgentConfig)
    """Networks."""
    sac: SACConfig = field(default_factory=SACConfig)
    """SAC hyperparameters."""
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    """Replay buffer."""
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    """Regional curriculum."""
    eval: EvalConfig = field(default_factory=EvalConfig)
    """Validation and early stopping."""
    log: LogConfig = field(default_factory=LogConfig)
    """Metrics and progress bar."""
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    """Checkpoints."""
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    """Experience collection: the local loop or Ray workers."""
    env: EnvConfig = field(default_factory=lambda: EnvConfig(observation=ObservationConfig(belief=True)))
    """The task's interface (observation, reward, speed rule, drive); the default variant's belief is on."""

    def __post_init__(self) -> None:
        check_fields(self)
        if not (self.device == "cpu" or self.device.startswith("cuda")):
            raise ConfigError(f"expected 'cpu' or 'cuda[:N]', got {self.device!r}", "device")
        if self.run_name is not None:
            safe_name(self.run_name, "run_name")  # a directory name: no '..', no separators
        for key, want in variant_flags(self.variant).items():
            have = get_field(self, key)
            if have != want:
                raise ConfigError(
                    f"{key}={have!r} contradicts variant {self.variant!r}, which sets {key}={want!r}; "
                    "use variant='custom' to combine the flags freely",
                    "variant",
                )
        if self.agent.lstm and self.replay.prioritized:
            raise ConfigError("prioritized replay with agent.lstm is not supported", "replay.prioritized")
        if self.agent.lstm and self.sac.batch_size % self.agent.lstm_slice_len:
            raise ConfigError(
                f"must be a multiple of agent.lstm_slice_len={self.agent.lstm_slice_len} with agent.lstm, "
                f"got {self.sac.batch_size}",
                "sac.batch_size",
            )
        if self.replay.capacity < self.sac.batch_size:
            raise ConfigError(
                f"must be >= sac.batch_size={self.sac.batch_size}, got {self.replay.capacity}",
                "replay.capacity",
            )


def _deep_merge(base: dict[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    """``extra`` over ``base``, recursively for mappings; unknown keys are kept for ``from_dict`` to report."""
    out = dict(base)
    for key, value in extra.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def make_config(
    base: Mapping[str, Any] | None = None,
    overrides: Mapping[str, Any] | None = None,
    *,
    variant: str | None = None,
) -> TrainConfig:
    """Defaults, then the variant's flags, then a nested mapping (a config file), then dotted overrides.

    Args:
        base: a nested mapping as in ``config.yaml`` (may contain ``variant``).
        overrides: dotted keys, e.g. ``{"sac.actor_lr": 1e-3, "episodes": 100}``.
        variant: overrides the variant of ``base`` (the CLI's ``--variant``).

    Raises:
        ConfigError: an unknown key, a bad value, or a flag contradicting the variant.
    """
    base = dict(refuse_removed(base or {}))
    overrides = dict(overrides or {})
    chosen = variant or overrides.pop("variant", None) or base.pop("variant", None) or TrainConfig.variant
    flags = variant_flags(chosen)  # validates the name
    # Build as "custom" (no consistency check) so each layer may set the flags; check at the end.
    cfg = override(replace(TrainConfig(), variant="custom"), flags)
    cfg = from_dict(TrainConfig, _deep_merge(to_dict(cfg), {**base, "variant": "custom"}))
    cfg = override(cfg, overrides)
    return from_dict(TrainConfig, {**to_dict(cfg), "variant": chosen})


def replace(cfg: TrainConfig, **changes: Any) -> TrainConfig:
    """``dataclasses.replace`` for the top level."""
    return dataclasses.replace(cfg, **changes)


def saved_config(data: Mapping[str, Any]) -> TrainConfig:
    """The ``TrainConfig`` of a saved run (config.yaml, a checkpoint's or a policy file's copy)."""
    return from_dict(TrainConfig, refuse_removed(data))
