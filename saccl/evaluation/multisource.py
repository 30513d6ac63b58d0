"""Evaluation on cases of several sources: were they all found, how many do the readings say, and where.

Each episode runs like ``saccl.evaluation.protocol.run_episode``: the policy drives the env to the end
(every source found, a declaration, or the step limit). Then the estimator of several sources
(``saccl.estimation.multisource``) reads every reading of the episode and where the robot was at each
find, so every policy is judged by the same estimate of what its readings and finds show. Metrics per
episode (``MultiEpisode``) and per group of the same number of sources (``summarize_multi``):

* all-found success (the env's: every source found, or a right declaration on a case without one), and
  the fraction of sources found;
* count accuracy: the estimate's posterior mode of K equals the truth; the false-alarm rate: on cases
  without a source, a mode of one or more;
* OSPA (Schuhmacher, Vo and Vo 2008) between the estimated and the true positions, cutoff
  ``OSPA_CUTOFF_M`` = 2 m, order 1; and each true source's distance to its estimate under the optimal
  assignment (unassigned sources are left out; OSPA counts them);
* steps, path length and contact steps.

Units: m, CPM.
"""

from __future__ import annotations

import csv
import math
import statistics
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from saccl.config import write_json
from saccl.estimation.multisource import MultiSourceConfig, estimate_sources
from saccl.evaluation.protocol import EnvForCase, Policy, _check_action, _progress, make_env, start_episode
from saccl.task.env import EnvConfig, RadSearchEnv
from saccl.task.testset import TestCase, TestSet

__all__ = [
    "OSPA_CUTOFF_M",
    "MultiEpisode",
    "evaluate_multi",
    "multi_markdown",
    "ospa",
    "run_multi_episode",
    "summarize_multi",
    "write_multi",
]

_COLUMNS = (
    ("group", "group"),
    ("episodes", "n_episodes"),
    ("all found", "all_found"),
    ("found", "fraction_found"),
    ("count right", "count_accuracy"),
    ("false alarms", "false_alarm_rate"),
    ("OSPA m", "median_ospa_m"),
    ("source error m", "median_source_error_m"),
    ("steps", "mean_steps"),
    ("path m", "mean_path_length_m"),
    ("contacts", "mean_collisions"),
)

OSPA_CUTOFF_M = 2.0
"""OSPA's cutoff c, m: a miss or a false source costs this much, and no pair is farther apart."""


def ospa(
    estimates_xy: Sequence[Sequence[float]],
    truth_xy: Sequence[Sequence[float]],
    cutoff_m: float = OSPA_CUTOFF_M,
    order: int = 1,
) -> float:
    """The OSPA distance of order ``order`` between two finite sets of points, m (0 when both are empty)."""
    a = np.asarray(estimates_xy, dtype=float).reshape(-1, 2)
    b = np.asarray(truth_xy, dtype=float).reshape(-1, 2)
    if len(a) > len(b):
        a, b = b, a
    m, n = len(a), len(b)
    if n == 0:
        return 0.0
    if m == 0:
        return float(cutoff_m)
    d = np.minimum(np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1]), cutoff_m) ** order
    rows, cols = linear_sum_assignment(d)
    return float(((d[rows, cols].sum() + cutoff_m**order * (n - m)) / n) ** (1.0 / order))


@dataclass(frozen=True)
class MultiEpisode:
    """One episode on a case of any number of sources."""

    case_id: str
    group: str
    replica: int
    seed: int
    n_sources: int
    found: int
    """Sources the robot came within the success radius of."""
    all_found: bool
    """The env's success: every source found (or a right declaration on a case without one)."""
    count_estimate: int
    """The estimate's posterior mode of the number of sources."""
    count_probability: float
    """Its posterior probability."""
    ospa_m: float
    source_errors_m: tuple[float, ...]
    """Each assigned true source's distance to its estimate, m."""
    steps: int
    path_length_m: float
    collisions: int
    episode_return: float

    def row(self) -> dict:
        out = asdict(self)
        out["source_errors_m"] = " ".join(f"{e:.4f}" for e in self.source_errors_m)
        return out


def run_multi_episode(
    env: RadSearchEnv,
    policy: Policy,
    entry: TestCase,
    replica: int = 0,
    estimator: MultiSourceConfig | None = None,
) -> MultiEpisode:
    """Run one case to its end with ``policy``, then estimate the sources from its readings."""
    seed, site, obs, info = start_episode(env, policy, entry, replica)
    xy, counts, ret = [info["detector_xy"]], [info["counts"]], 0.0
    finds = [info["pose"][:2]] * info["sources_found"]  # where the robot was at each find
    terminated = truncated = False
    while not (terminated or truncated):
        action = _check_action(policy.act(obs), entry.id, env.action_space.shape[0])  # 3 with a declaration
        before = info["sources_found"]
        obs, reward, terminated, truncated, info = env.step(action)
        xy.append(info["detector_xy"])
        counts.append(info["counts"])
        finds += [info["pose"][:2]] * (info["sources_found"] - before)
        ret += float(reward)
    est = estimate_sources(
        site,
        xy,
        counts,
        estimator,
        np.random.default_rng([seed, 0x3A17]),
        found_at_xy=finds,
        found_radius_m=entry.case.success_radius_m,
    )
    truth = [s.xy for s in entry.case.sources]
    mean_xy = [s.mean_xy for s in est.sources]
    errors: tuple[float, ...] = ()
    if truth and mean_xy:
        d = np.hypot(*(np.asarray(mean_xy)[:, None, :] - np.asarray(truth)[None, :, :]).transpose(2, 0, 1))
        rows, cols = linear_sum_assignment(d)
        errors = tuple(float(d[r, c]) for r, c in sorted(zip(rows, cols, strict=True), key=lambda rc: rc[1]))
    return MultiEpisode(
        case_id=entry.id,
        group=entry.group,
        replica=replica,
        seed=seed,
        n_sources=len(truth),
        found=int(info["sources_found"]),
        all_found=bool(info["is_success"]),
        count_estimate=est.count,
        count_probability=float(est.p_count[est.count]),
        ospa_m=ospa(mean_xy, truth),
        source_errors_m=errors,
        steps=int(info["steps"]),
        path_length_m=float(info["path_length_m"]),
        collisions=int(info["collisions"]),
        episode_return=ret,
    )


def summarize_multi(episodes: Sequence[MultiEpisode], group: str) -> dict:
    """The metrics of the module docstring over ``episodes`` (NaN where a metric has no episode)."""
    if not episodes:
        raise ValueError(f"no episodes to summarize for group {group!r}")
    sources = sum(e.n_sources for e in episodes)
    empty = [e for e in episodes if e.n_sources == 0]
    errors = [v for e in episodes for v in e.source_errors_m]
    mean = lambda values: float(np.mean(values))  # noqa: E731
    return {
        "group": group,
        "n_episodes": len(episodes),
        "all_found": mean([e.all_found for e in episodes]),
        "fraction_found": sum(e.found for e in episodes) / sources if sources else math.nan,
        "count_accuracy": mean([e.count_estimate == e.n_sources for e in episodes]),
        "false_alarm_rate": mean([e.count_estimate > 0 for e in empty]) if empty else math.nan,
        "median_ospa_m": float(statistics.median(e.ospa_m for e in episodes)),
        "median_source_error_m": float(statistics.median(errors)) if errors else math.nan,
        "mean_steps": mean([e.steps for e in episodes]),
        "mean_path_length_m": mean([e.path_length_m for e in episodes]),
        "mean_collisions": mean([e.collisions for e in episodes]),
    }


def evaluate_multi(
    policy: Policy,
    testset: TestSet,
    *,
    noise_seeds: int = 1,
    env_config: EnvConfig | None = None,
    estimator: MultiSourceConfig | None = None,
    progress: bool = False,
    env_for_case: EnvForCase | None = None,
) -> tuple[list[MultiEpisode], list[dict], float]:
    """Every case of ``testset`` (``noise_seeds`` episodes each): the episodes, the summary rows (``all``,
    then one per number of sources) and the wall time, s. ``env_for_case`` may route cases through
    recording wrappers, as in ``saccl.evaluation.protocol.evaluate``."""
    env = make_env(env_config, several=True)
    bar = _progress(len(testset) * noise_seeds, testset.name, progress)
    t0 = time.perf_counter()
    episodes = []
    try:
        for i, entry in enumerate(testset):
            for r in range(noise_seeds):
                case_env = env if env_for_case is None else env_for_case(i, entry, r)
                episodes.append(run_multi_episode(case_env, policy, entry, r, estimator))
                bar.update(1)
    finally:
        bar.close()
        env.close()
    rows = [summarize_multi(episodes, "all")]
    for k in sorted({e.n_sources for e in episodes}):
        rows.append(summarize_multi([e for e in episodes if e.n_sources == k], f"{k} sources"))
    return episodes, rows, time.perf_counter() - t0


def multi_markdown(policy: str, testset: str, rows: Sequence[dict]) -> str:
    """The summary rows as a markdown table (medians for OSPA and the source error, means otherwise)."""

    def cell(v) -> str:
        if isinstance(v, (str, int)):
            return str(v)
        return "-" if math.isnan(v) else f"{v:.2f}"

    lines = [
        f"{policy} on {testset}",
        "| " + " | ".join(h for h, _ in _COLUMNS) + " |",
        "|" + "---|" * len(_COLUMNS),
    ]
    lines += ["| " + " | ".join(cell(r[k]) for _, k in _COLUMNS) + " |" for r in rows]
    return "\n".join(lines)


def write_multi(
    out: Path, policy: str, testset: str, episodes: Sequence[MultiEpisode], rows: Sequence[dict]
) -> None:
    """OUT/episodes.csv (a row per episode) and OUT/summary.json (the summary rows)."""
    out.mkdir(parents=True, exist_ok=True)
    with (out / "episodes.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(episodes[0].row()))
        writer.writeheader()
        writer.writerows(e.row() for e in episodes)
    write_json({"policy": policy, "testset": testset, "groups": list(rows)}, out / "summary.json")
