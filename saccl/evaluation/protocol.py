"""Evaluation: run a policy on every case of a test set, seeded, and reduce the episodes to metrics.

The protocol (``docs/evaluation.md``): for every case of the test set and every noise replica ``r`` in
``range(noise_seeds)``, ``seed = replica_seed(case.seed, r)``, ``policy.reset(seed)``, then
``env.reset(seed=seed, options={"case": case})`` and the policy's deterministic action each step until
the episode ends (success within the case's radius, or its ``max_steps``). The same policy, test set and
config give identical numbers, whatever the order or subset of cases run.

Metrics per test set and per subgroup (``TestCase.group``): success rate; mean and median localization
error (the final robot-source distance, m, as in the paper); steps; path length (m); collisions (control
periods with contact). Writers for CSV/Markdown/plots live in ``saccl.evaluation.reports``.

Every episode also carries an *observer*: a particle filter (``saccl.estimation.filter``) that absorbs each
reading the policy's robot takes, with the case's site map (known obstacles only) and a generator seeded
by the episode seed, whatever the policy is. It gives the estimate columns: the posterior-mean error at
the end, whether the 95% credible region covers the source, and the first step from which the estimate
stays within 0.5 m until the end.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Protocol, runtime_checkable

import numpy as np

from saccl.config import ConfigError, Ge, check_fields
from saccl.estimation.filter import EstimatorConfig, ParticleFilter, SiteMap
from saccl.task.catalog import replay_scenario
from saccl.task.env import EnvConfig, RadSearchEnv
from saccl.task.testset import TestCase, TestSet, replica_seed

__all__ = [
    "EpisodeResult",
    "EvalConfig",
    "EvalResult",
    "GroupMetrics",
    "LoadedPolicy",
    "Policy",
    "evaluate",
    "load_policy",
    "make_env",
    "TorchActorPolicy",
    "set_single_thread",
    "run_episode",
    "summarize",
]

ALL = "all"  #: the label of the whole-test-set row in summaries
SETTLE_RADIUS_M = 0.5  #: the estimate has "settled" once it stays this close to the source, m


# ---------------------------------------------------------------------------------------------- policy
@runtime_checkable
class Policy(Protocol):
    """What ``evaluate`` drives: baselines and trained agents alike.

    ``reset(seed)`` starts an episode (clears memory such as an LSTM state or a reading history, and
    seeds any randomness); ``act(obs)`` returns the action for the env's observation, a direction in
    [-1, 1]^2 (float), deterministically given the seed and the observations so far.
    """

    def reset(self, seed: int | None) -> None: ...

    def act(self, obs: np.ndarray) -> np.ndarray: ...


@dataclass
class LoadedPolicy:
    """A policy plus what is needed to evaluate it faithfully."""

    policy: Policy
    name: str
    """Label for reports, e.g. ``"gradient"`` or ``"saccl (runs/x)"``."""
    env_config: EnvConfig | None = None
    """The env settings the policy was trained with (observation layout!); None = defaults."""
    source: str = ""
    """Where it came from (checkpoint path or ``baseline:<name>``)."""


def load_policy(
    name_or_path: str | Path, *, seed: int = 0, arena_m: Sequence[float] = (20.0, 20.0), several: bool = False
) -> LoadedPolicy:
    """A baseline by name (``random``, ``gradient``) or a trained agent from a run dir / checkpoint.

    With ``several`` a baseline runs in ``baselines.SEVERAL_SOURCES_ENV`` (it sees the finds and may
    declare the search complete); a trained agent always in its own env.

    Trained agents are read from a run directory's ``policy.pt`` (``saccl.evaluation.policy_file``), which
    brings the config saved with it; its ``env`` section becomes the evaluation's env config (observation
    layout, speed rule).

    Raises:
        ConfigError: an unknown baseline name that is also not a path, or an unreadable policy file.
    """
    from saccl.evaluation import baselines

    text = str(name_or_path)
    if text in baselines.BASELINES and not Path(text).exists():
        env = baselines.SEVERAL_SOURCES_ENV if several else None
        policy = baselines.make_baseline(text, seed=seed, env_config=env, arena_m=arena_m)
        return LoadedPolicy(policy, text, env, f"baseline:{text}")
    from saccl.paths import shipped_names, shipped_policy

    path, label = Path(name_or_path), None
    if not path.exists() and shipped_policy(text) is not None:
        path, label = shipped_policy(text), text
    if not path.exists():
        raise ConfigError(
            f"{text!r} is neither a baseline ({', '.join(baselines.BASELINES)}), a shipped policy "
            f"({', '.join(shipped_names()) or 'none'}) nor an existing checkpoint or run directory"
        )
    from saccl.evaluation.policy_file import CheckpointError, read_policy

    try:
        trained = read_policy(path)
    except CheckpointError as err:
        raise ConfigError(str(err)) from None
    run = path if path.is_dir() else path.parent
    name = label or f"{trained.config.get('variant', 'trained')} ({run.name})"
    return LoadedPolicy(TorchActorPolicy(trained.actor), name, env_config=trained.env, source=str(path))


class TorchActorPolicy:
    """A TorchRL actor (``saccl.agents.make_actor``) as a ``Policy``: the deterministic action (tanh of
    the Gaussian mean), one observation at a time; an LSTM's hidden state is carried between steps and
    cleared by ``reset`` (``is_init`` is set on the first step of an episode)."""

    def __init__(self, actor: Any) -> None:
        import torch

        from saccl.agents.sac import find_lstm

        self.actor = actor.eval()
        self._torch = torch
        lstm = find_lstm(actor)
        # (input key, output key) of each recurrent state: ("recurrent_state_h", ("next", "recurrent_state_h")).
        self._state_keys = []
        if lstm is not None:
            ins = [k for k in lstm.in_keys if k not in ("is_init", lstm.in_keys[0])]
            self._state_keys = list(zip(ins, lstm.out_keys[1:], strict=True))
        self._state: dict[Any, Any] = {}
        self._first = True

    def reset(self, seed: int | None) -> None:
        self._state = {}
        self._first = True

    def act(self, obs: np.ndarray) -> np.ndarray:
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        torch = self._torch
        td = TensorDict({"observation": torch.as_tensor(np.asarray(obs), dtype=torch.float32)}, batch_size=[])
        if self._state_keys:
            td.set("is_init", torch.tensor([self._first]))
            for key, value in self._state.items():
                td.set(key, value)
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            out = self.actor(td)
        for in_key, out_key in self._state_keys:
            self._state[in_key] = out.get(out_key)
        self._first = False
        return out.get("action").detach().cpu().numpy().astype(np.float64)


# ---------------------------------------------------------------------------------------------- config
@dataclass(frozen=True)
class EvalConfig:
    """How to evaluate (the test set and the policy are arguments of ``evaluate``)."""

    noise_seeds: Annotated[int, Ge(1)] = 1
    """Episodes per case: replica 0 uses the case's own seed, replicas 1.. derived seeds."""
    keep_paths: bool = True
    """Keep each episode's (x, y) path in memory (for path plots)."""
    progress: bool = True
    """Show a tqdm progress bar (on stderr)."""
    observer: bool = True
    """Run the particle-filter observer behind the ``estimate_*`` columns (about 1 ms per step). Training's
    validation turns it off: it reports success, error, steps and path only."""

    __post_init__ = check_fields


# ---------------------------------------------------------------------------------------------- results
@dataclass
class EpisodeResult:
    """One episode of one case. Distances in m, angles in rad."""

    case_id: str
    group: str
    replica: int
    seed: int
    success: bool
    """Ended within the case's success radius (the env's ``terminated``)."""
    final_error_m: float
    """Final robot-source distance, m: the paper's localization error."""
    min_error_m: float
    """Closest approach to the source during the episode, m."""
    steps: int
    path_length_m: float
    collisions: int
    """Control periods in which the robot touched a wall or obstacle."""
    episode_return: float
    source_xy: tuple[float, float]
    start_xy: tuple[float, float]
    end_xy: tuple[float, float]
    estimate_error_m: float = math.nan
    """Observer's posterior-mean error at the end of the episode, m."""
    estimate_covered: bool = False
    """The observer's 95% credible region at the end contains the source."""
    estimate_settled_step: int = -1
    """First step from which the observer's estimate stays within ``SETTLE_RADIUS_M`` of the source to the
    end (0 = from the first reading); -1 if it is not within it at the end."""
    path_xy: np.ndarray | None = field(default=None, repr=False, compare=False)
    """(steps + 1, 2) robot positions, m, start first; None unless ``keep_paths``."""

    def row(self) -> dict[str, Any]:
        """The CSV row (no path)."""
        return {
            "case_id": self.case_id,
            "group": self.group,
            "replica": self.replica,
            "seed": self.seed,
            "success": int(self.success),
            "final_error_m": self.final_error_m,
            "min_error_m": self.min_error_m,
            "steps": self.steps,
            "path_length_m": self.path_length_m,
            "collisions": self.collisions,
            "return": self.episode_return,
            "source_x_m": self.source_xy[0],
            "source_y_m": self.source_xy[1],
            "start_x_m": self.start_xy[0],
            "start_y_m": self.start_xy[1],
            "end_x_m": self.end_xy[0],
            "end_y_m": self.end_xy[1],
            "estimate_error_m": self.estimate_error_m,
            "estimate_covered": int(self.estimate_covered),
            "estimate_settled_step": self.estimate_settled_step,
        }


@dataclass(frozen=True)
class GroupMetrics:
    """Aggregates over the episodes of one (sub)group."""

    group: str
    n_cases: int
    n_episodes: int
    success_rate: float
    """Fraction of episodes that succeeded, in [0, 1]."""
    mean_error_m: float
    median_error_m: float
    mean_steps: float
    mean_steps_success: float
    """Mean steps over the successful episodes only (NaN if none)."""
    mean_path_length_m: float
    mean_collisions: float
    mean_return: float
    mean_estimate_error_m: float = math.nan
    """Observer's final posterior-mean error, mean over episodes, m."""
    median_estimate_error_m: float = math.nan
    estimate_coverage: float = math.nan
    """Fraction of episodes whose final 95% credible region covers the source."""
    mean_settled_step: float = math.nan
    """Mean first step of a settled estimate, over the episodes that settled (NaN if none)."""

    def row(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def summarize(episodes: Sequence[EpisodeResult], group: str = ALL) -> GroupMetrics:
    """Reduce ``episodes`` to ``GroupMetrics`` labelled ``group``."""
    if not episodes:
        raise ValueError(f"no episodes to summarize for group {group!r}")
    err = [e.final_error_m for e in episodes]
    ok = [e for e in episodes if e.success]
    return GroupMetrics(
        group=group,
        n_cases=len({e.case_id for e in episodes}),
        n_episodes=len(episodes),
        success_rate=len(ok) / len(episodes),
        mean_error_m=float(np.mean(err)),
        median_error_m=float(statistics.median(err)),
        mean_steps=float(np.mean([e.steps for e in episodes])),
        mean_steps_success=float(np.mean([e.steps for e in ok])) if ok else math.nan,
        mean_path_length_m=float(np.mean([e.path_length_m for e in episodes])),
        mean_collisions=float(np.mean([e.collisions for e in episodes])),
        mean_return=float(np.mean([e.episode_return for e in episodes])),
        mean_estimate_error_m=float(np.mean([e.estimate_error_m for e in episodes])),
        median_estimate_error_m=float(statistics.median([e.estimate_error_m for e in episodes])),
        estimate_coverage=float(np.mean([e.estimate_covered for e in episodes]))
        if not all(math.isnan(e.estimate_error_m) for e in episodes)
        else math.nan,  # no observer ran
        mean_settled_step=float(np.mean(settled))
        if (settled := [e.estimate_settled_step for e in episodes if e.estimate_settled_step >= 0])
        else math.nan,
    )


@dataclass
class EvalResult:
    """Every episode of one policy on one test set, plus the metrics."""

    policy: str
    testset: TestSet
    config: EvalConfig
    episodes: list[EpisodeResult]
    wall_time_s: float = 0.0

    def summary(self) -> list[GroupMetrics]:
        """``all`` first, then one row per subgroup (in test-set order) when there is more than one."""
        rows = [summarize(self.episodes, ALL)]
        groups = self.testset.groups
        if len(groups) > 1 or groups[0] != ALL:
            for g in groups:
                eps = [e for e in self.episodes if e.group == g]
                if eps:
                    rows.append(summarize(eps, g))
        return rows

    @property
    def episodes_per_s(self) -> float:
        return len(self.episodes) / self.wall_time_s if self.wall_time_s > 0 else math.nan


# ---------------------------------------------------------------------------------------------- running
def make_env(
    env_config: EnvConfig | None = None, render_mode: str | None = None, several: bool = False
) -> RadSearchEnv:
    """The env every case is replayed in (the case brings arena, obstacles and sources; ``several``: cases
    of any number of them, up to ``MAX_SOURCES``)."""
    return RadSearchEnv(replay_scenario(several), config=env_config or EnvConfig(), render_mode=render_mode)


def _check_action(action: Any, case_id: str, size: int = 2) -> np.ndarray:
    if np.iscomplexobj(action):
        raise ValueError(f"case {case_id}: the policy returned {action!r}; expected {size} real numbers")
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    if a.shape != (size,) or not np.all(np.isfinite(a)):
        raise ValueError(f"case {case_id}: the policy returned {action!r}; expected {size} finite numbers")
    return np.clip(a, -1.0, 1.0).astype(np.float32)


def start_episode(env: Any, policy: Policy, entry: TestCase, replica: int) -> tuple[int, SiteMap, Any, dict]:
    """Reset ``policy`` and ``env`` to case ``entry``'s replica: (its noise seed, the site map, obs, info)."""
    seed = replica_seed(entry.seed, replica)
    site = SiteMap.from_case(entry.case)
    if hasattr(policy, "set_site"):  # map-aware policies (pf_*) get what a responder knows
        policy.set_site(site)
    policy.reset(seed)
    obs, info = env.reset(seed=seed, options={"case": entry.case})
    return seed, site, obs, info


def run_episode(
    env: Any,
    policy: Policy,
    entry: TestCase,
    replica: int = 0,
    *,
    keep_path: bool = True,
    observer: bool = True,
) -> EpisodeResult:
    """Run one case to its end with ``policy`` (``env`` may be wrapped, e.g. by a recorder); ``observer``
    runs a particle filter beside it for the ``estimate_*`` fields (NaN / False / -1 without)."""
    seed, site, obs, info = start_episode(env, policy, entry, replica)
    one = len(entry.case.sources) == 1  # else success and steps only: the error is to the nearest unfound
    if observer and not one:
        raise ValueError(
            f"case {entry.id}: the estimate observer is of one source, the case holds another number"
        )
    source = entry.case.source_xy if one else (math.nan, math.nan)
    pf = ParticleFilter(site, EstimatorConfig(), np.random.default_rng([seed, 0x0B5E])) if observer else None
    settled = -1
    if pf is not None:
        pf.update(info["detector_xy"], info["counts"])
        settled = 0 if pf.estimate().error_m(source) <= SETTLE_RADIUS_M else -1
    path = [info["pose"][:2]]
    min_err = info["distance_m"]
    ret = 0.0
    terminated = truncated = False
    while not (terminated or truncated):
        action = _check_action(policy.act(obs), entry.id, env.action_space.shape[0])  # 3 with a declaration
        obs, reward, terminated, truncated, info = env.step(action)
        ret += float(reward)
        min_err = min(min_err, info["distance_m"])
        if pf is not None:
            pf.update(info["detector_xy"], info["counts"])
            if pf.estimate().error_m(source) <= SETTLE_RADIUS_M:
                settled = info["steps"] if settled < 0 else settled
            else:
                settled = -1
        if keep_path:
            path.append(info["pose"][:2])
    x, y = info["pose"][:2]
    estimate = pf.estimate() if pf is not None else None
    return EpisodeResult(
        case_id=entry.id,
        group=entry.group,
        replica=replica,
        seed=seed,
        success=bool(info["is_success"]),  # a declaration also ends an episode
        final_error_m=float(info["distance_m"]),
        min_error_m=float(min_err),
        steps=int(info["steps"]),
        path_length_m=float(info["path_length_m"]),
        collisions=int(info["collisions"]),
        episode_return=ret,
        source_xy=tuple(source),
        start_xy=tuple(entry.case.start_xy),
        end_xy=(float(x), float(y)),
        estimate_error_m=estimate.error_m(source) if estimate is not None else math.nan,
        estimate_covered=estimate.region_contains(source) if estimate is not None else False,
        estimate_settled_step=settled,
        path_xy=np.asarray(path, dtype=np.float64) if keep_path else None,
    )


EnvForCase = Callable[[int, TestCase, int], Any]
"""``(index, entry, replica) -> env``: lets a caller route chosen cases through recording wrappers."""


def require_one_source(testset: TestSet) -> None:
    """The estimate metrics here are of one source per case; a test set with other cases is refused up
    front (training's validation, without them, takes any number: ``saccl.training.validation``)."""
    several = [e.id for e in testset if len(e.case.sources) != 1]
    if several:
        raise ConfigError(
            f"{len(several)} case(s), the first {several[0]!r}, hold other than one source: the evaluation "
            "scores cases of one source",
            source=testset.name,
        )


def evaluate(
    policy: Policy | LoadedPolicy,
    testset: TestSet,
    config: EvalConfig | None = None,
    *,
    env_config: EnvConfig | None = None,
    env_for_case: EnvForCase | None = None,
    on_episode: Callable[[EpisodeResult], None] | None = None,
) -> EvalResult:
    """Run ``policy`` on every case of ``testset`` (``config.noise_seeds`` episodes each).

    Args:
        policy: a ``Policy`` or a ``LoadedPolicy`` (whose ``env_config`` is then the default).
        testset: the cases.
        config: evaluation settings.
        env_config: env settings (observation layout etc.); must match what the policy expects.
        env_for_case: choose the env per case (e.g. a recording wrapper for some cases); default: one
            plain env for all.
        on_episode: called after every episode (e.g. to log).
    """
    import time

    config = config or EvalConfig()
    if config.observer:
        require_one_source(testset)
    name = "policy"
    if isinstance(policy, LoadedPolicy):
        env_config = env_config or policy.env_config
        name = policy.name
        policy = policy.policy
    own_env = None
    if env_for_case is None:
        own_env = make_env(env_config, several=testset.several_sources)

        def env_for_case(_i: int, _e: TestCase, _r: int) -> Any:
            return own_env

    total = len(testset) * config.noise_seeds
    bar = _progress(total, f"{name} on {testset.name}", config.progress)
    episodes: list[EpisodeResult] = []
    t0 = time.perf_counter()
    try:
        for i, entry in enumerate(testset):
            for r in range(config.noise_seeds):
                env = env_for_case(i, entry, r)
                ep = run_episode(env, policy, entry, r, keep_path=config.keep_paths, observer=config.observer)
                episodes.append(ep)
                if on_episode is not None:
                    on_episode(ep)
                bar.update(1)
                ok = sum(e.success for e in episodes)
                bar.set_postfix(success=f"{ok}/{len(episodes)}", refresh=False)
    finally:
        bar.close()
        if own_env is not None:
            own_env.close()
    return EvalResult(name, testset, config, episodes, time.perf_counter() - t0)


def _progress(total: int, desc: str, enabled: bool) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="ep", disable=not enabled, dynamic_ncols=True, leave=False)


def set_single_thread() -> None:
    """One core for evaluation: torch (if loaded) to one thread, so float sums do not depend on the
    machine's thread count."""
    import sys

    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
