"""Parity: the exported searcher must act as the env-driven policy did, step by step.

``saccl.deploy.export`` records evaluation episodes of the policy in the env (the torch actor, MuJoCo's
poses, ranges and readings) into the bundle's ``parity.json``; ``check_parity`` feeds the same measurements
through ``Searcher`` and compares two things. The exported actor alone: on the env's own observation its
action is at most ``ACTION_TOLERANCE`` from the torch actor's, per component. The whole searcher, closed
loop: its own observations (``OBSERVATION_TOLERANCE``), its actions on them
(``CLOSED_LOOP_ACTION_TOLERANCE``), its speeds and tiers (exactly) and its source estimates: mean, 95%
region and intensity (``ESTIMATE_TOLERANCE_M``). Runs with numpy, pydantic and onnxruntime alone.

``parity.json`` (format ``saccl-parity-v1``): ``episodes``, each with its ``case_id``, its ``site``
(``saccl.deploy.site``), the filter's ``estimator_seed``, and per step ``pose`` (x m, y m, yaw rad),
``detector_xy`` (m), ``reading_cpm``, ``ranges_m``, and the env's ``observation``, the torch policy's
``action``, the env's ``speed_m_s`` and ``speed_tier`` for it, and the env's ``estimate`` (mean m, 95%
axes m, intensity CPM).
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from saccl.deploy.bundle import Bundle, read_bundle
from saccl.deploy.searcher import Command, Searcher
from saccl.deploy.site import as_site
from saccl.errors import ConfigError

__all__ = [
    "ACTION_TOLERANCE",
    "CLOSED_LOOP_ACTION_TOLERANCE",
    "ESTIMATE_TOLERANCE_M",
    "OBSERVATION_TOLERANCE",
    "PARITY_FORMAT",
    "ParityReport",
    "check_parity",
]

PARITY_FORMAT = "saccl-parity-v1"
ACTION_TOLERANCE = 1e-5
"""Largest difference of an action component between the exported actor and the torch actor, both on the
env's observation (onnxruntime and torch differ by about 1e-6 in float32)."""
OBSERVATION_TOLERANCE = 1e-4
"""Largest difference of an observation entry. The history holds unit directions a / |a|, which magnify
the float32 difference of onnxruntime and torch (about 1e-6) by 1 / |a| for a short action."""
CLOSED_LOOP_ACTION_TOLERANCE = 1e-4
"""Largest difference of an action component between the searcher (on its own observation) and the
env-driven policy: the actor carries the observation's difference on, so it gets the same bound."""
ESTIMATE_TOLERANCE_M = 1e-6
"""Largest distance between their source estimates, m (the same filter on the same inputs and seed)."""


@dataclass(frozen=True)
class ParityReport:
    episodes: int
    steps: int
    max_observation_diff: float
    """Largest difference of an observation entry (the env's and the searcher's own)."""
    max_action_diff: float
    """Largest difference of an action component, closed loop (the searcher on its own observation)."""
    max_estimate_diff_m: float
    step_ms: float
    """Mean wall time of one ``Searcher.step``, ms (filter and actor included)."""
    speed_mismatches: int = 0
    """Steps whose speed or speed tier differ from the env's (the rule must agree exactly)."""
    max_actor_diff: float = 0.0
    """Largest difference of an action component, open loop (the exported actor on the env's observation)."""

    def summary(self) -> dict:
        return {
            "passed": self.passed,
            "episodes": self.episodes,
            "steps": self.steps,
            "max_observation_diff": self.max_observation_diff,
            "max_actor_diff": self.max_actor_diff,
            "max_action_diff": self.max_action_diff,
            "max_estimate_diff_m": self.max_estimate_diff_m,
            "speed_mismatches": self.speed_mismatches,
        }

    @property
    def passed(self) -> bool:
        return (
            self.max_actor_diff <= ACTION_TOLERANCE
            and self.max_observation_diff <= OBSERVATION_TOLERANCE
            and self.max_action_diff <= CLOSED_LOOP_ACTION_TOLERANCE
            and self.max_estimate_diff_m <= ESTIMATE_TOLERANCE_M
            and self.speed_mismatches == 0
        )

    def line(self) -> str:
        verdict = "ok" if self.passed else "FAILED"
        return (
            f"parity {verdict}: {self.episodes} episodes, {self.steps} steps; max |difference| of the "
            f"actor's action on the env's observation {self.max_actor_diff:.2e} (tolerance "
            f"{ACTION_TOLERANCE:.0e}); closed loop, of an observation entry {self.max_observation_diff:.2e}, "
            f"of an action component {self.max_action_diff:.2e} (tolerances {OBSERVATION_TOLERANCE:.0e}, "
            f"{CLOSED_LOOP_ACTION_TOLERANCE:.0e}), of the estimate "
            f"{self.max_estimate_diff_m:.2e} m (tolerance {ESTIMATE_TOLERANCE_M:.0e} m); "
            f"{self.speed_mismatches} speed mismatches; "
            f"{self.step_ms:.2f} ms per step"
        )


def recorded_episodes(bundle: Bundle) -> list[dict]:
    """The episodes of the bundle's ``parity.json`` (module docstring)."""
    source = str(bundle.folder / "parity.json")
    if bundle.parity_json is None:
        raise ConfigError("the export holds no recorded episodes (parity.json)", source=source)
    try:  # the checksum matched the spec, but a hand-made bundle could match too: parse with care
        data = json.loads(bundle.parity_json)
    except (ValueError, RecursionError) as err:
        raise ConfigError(f"not JSON: {str(err)[:120]}", source=source) from None
    if not isinstance(data, dict) or data.get("format") != PARITY_FORMAT:
        raise ConfigError(f"not a {PARITY_FORMAT} file", source=source)
    episodes = data.get("episodes")
    if not isinstance(episodes, list) or not episodes:
        raise ConfigError("holds no episodes", source=source)
    return episodes


def replay(searcher: Searcher, episodes: list[dict]) -> Iterator[tuple[dict, int, Command, float]]:
    """Each recorded step through ``searcher``: (its episode's steps, the index, the command, seconds)."""
    for ep in episodes:
        searcher.reset(seed=ep["estimator_seed"], site=ep["site"])
        s = ep["steps"]
        for i in range(len(s["action"])):
            pose = s["pose"][i]
            t0 = time.perf_counter()
            cmd = searcher.step(
                pose[:2], pose[2], s["reading_cpm"][i], s["ranges_m"][i], detector_xy_m=s["detector_xy"][i]
            )
            yield s, i, cmd, time.perf_counter() - t0


def check_parity(folder: str | Path | Bundle) -> ParityReport:
    """Replay the bundle's recorded episodes through a ``Searcher`` built from it (module docstring)."""
    bundle = folder if isinstance(folder, Bundle) else read_bundle(folder)
    episodes = recorded_episodes(bundle)
    max_obs = max_action = max_actor = max_est = 0.0
    speed_mismatches = steps = 0
    elapsed = 0.0
    try:
        searcher = Searcher(bundle, as_site(episodes[0]["site"]))
        for s, i, cmd, seconds in replay(searcher, episodes):
            elapsed += seconds
            steps += 1
            max_obs = max(max_obs, float(np.max(np.abs(cmd.observation - np.asarray(s["observation"][i])))))
            max_action = max(max_action, float(np.max(np.abs(np.subtract(cmd.action, s["action"][i])))))
            open_loop = searcher.act(np.asarray(s["observation"][i], dtype=np.float32))
            max_actor = max(max_actor, float(np.max(np.abs(open_loop - np.asarray(s["action"][i])))))
            speed_mismatches += (cmd.speed_m_s, cmd.speed_tier) != (s["speed_m_s"][i], s["speed_tier"][i])
            max_est = max(max_est, _estimate_diff(cmd, s["estimate"][i]))
    except ConfigError:
        raise
    except (KeyError, IndexError, TypeError, ValueError) as err:  # a hand-made file, not an export's
        raise ConfigError(
            f"a malformed recorded episode: {err!r}"[:200], source=str(bundle.folder / "parity.json")
        ) from None
    step_ms = 1000.0 * elapsed / max(steps, 1)
    return ParityReport(
        len(episodes), steps, max_obs, max_action, max_est, step_ms, speed_mismatches, max_actor
    )


def _estimate_diff(cmd, want: dict | None) -> float:
    """Largest difference of the estimate's mean and 95% axes (m), and of its intensity relative to it (so
    1e-6 of it counts as 1e-6 m); inf when only one side has an estimate."""
    if want is None or cmd.estimate_xy_m is None:
        return 0.0 if want is None and cmd.estimate_xy_m is None else float("inf")
    mean = float(np.hypot(*np.subtract(cmd.estimate_xy_m, want["mean_xy_m"])))
    axes = float(np.max(np.abs(np.subtract(cmd.region_95[:2], want["region_95"][:2]))))
    intensity = abs(cmd.intensity_cpm / want["intensity_cpm"] - 1.0)
    return max(mean, axes, intensity)
