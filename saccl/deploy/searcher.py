"""``Searcher``: an exported policy driving a robot, from its readings to a motion command.

    searcher = Searcher.load("exported/saccl-sites", site="site.json")
    searcher.reset()
    while True:                                    # once per control period (searcher.control_period_s)
        cmd = searcher.step(pose_xy_m, heading_rad, reading_cpm, ranges_m)
        drive(cmd.heading_rad, cmd.speed_m_s)      # None: hold still for this period

It builds the observation with the env's own code (``saccl.task.observation.Observer``: the history, the
scaling, the particle filter's belief), runs the actor in onnxruntime on one thread, and applies the env's
direction and speed rules (``saccl.task.motion``). Imports numpy, onnxruntime and the light parts of saccl
only: no torch, TorchRL, MuJoCo or gym.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from saccl.deploy.bundle import Bundle, read_bundle
from saccl.deploy.site import as_site
from saccl.errors import ConfigError
from saccl.estimation.filter import SiteMap
from saccl.task.motion import direction_of, slide
from saccl.task.observation import Observer

__all__ = ["POSE_TOLERANCE_M", "Command", "Searcher"]

POSE_TOLERANCE_M = 0.5
"""How far outside the site's walls a pose may lie (localisation noise) before ``step`` refuses it, m."""


def _onnxruntime():
    try:
        import onnxruntime
    except ImportError:
        raise ImportError(
            "saccl.deploy needs onnxruntime: pip install onnxruntime (or pip install saccl[deploy])"
        ) from None
    return onnxruntime


@dataclass(frozen=True)
class Command:
    """What to do for the next control period, and what the searcher believes. Site frame, m, rad."""

    heading_rad: float | None
    """The direction to drive, in the site frame; None: hold still."""
    direction_xy: tuple[float, float]
    """The same as a unit vector ((0, 0) for hold still)."""
    speed_m_s: float
    """Speed from the paper's rule on the reading (``SpeedConfig``), m/s."""
    speed_tier: int
    """0 low, 1 medium, 2 high radiation."""
    action: tuple[float, float]
    """The policy's raw output in [-1, 1]^2."""
    estimate_xy_m: tuple[float, float] | None
    """Posterior mean of the source position, m (None without the belief)."""
    region_95: tuple[float, float, float] | None
    """The 95% credible ellipse: (semi-major m, semi-minor m, angle of the major axis rad)."""
    intensity_cpm: float | None
    """Posterior intensity at 1 m, CPM."""
    mass_within_1m: float | None
    """Posterior probability that the source lies within 1 m of ``estimate_xy_m``: a concentration in [0, 1]."""
    observation: np.ndarray = field(repr=False)
    """The vector the policy acted on (float32), for logs and parity checks."""


class Searcher:
    """An exported policy with its observation, belief and speed rule (module docstring)."""

    def __init__(self, bundle: Bundle, site: SiteMap, threads: int = 1) -> None:
        ort = _onnxruntime()
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        self.bundle = bundle
        self._session = ort.InferenceSession(bundle.actor_onnx, options, providers=["CPUExecutionProvider"])
        self._input = self._session.get_inputs()[0].name
        self.observation_config = bundle.observation
        self.speed = bundle.speed
        self.slide = bundle.slide
        self.control_period_s = bundle.control_period_s
        self._observer = Observer(bundle.observation)
        self.site = site
        self.reset()

    @classmethod
    def load(cls, folder: str | Path, site: Any, *, threads: int = 1) -> Searcher:
        """An exported folder (checked by checksum, ``saccl.deploy.bundle``) in ``site``: a site file, its
        data, a ``SiteMap`` or a ``Case`` (``saccl.deploy.site.as_site``)."""
        bundle = read_bundle(folder, parity=False)
        verdict = bundle.spec.get("parity", {})
        if verdict.get("passed") is not True:
            raise ConfigError(
                "this export has not passed its parity check (python eval/export.py writes only bundles that do)",
                source=str(Path(folder) / "searcher.json"),
            )
        return cls(bundle, as_site(site), threads)

    @property
    def estimator(self):
        """The belief's particle filter (None without the belief)."""
        return self._observer.estimator

    def reset(self, seed: int | Sequence[int] | None = None, site: Any = None) -> None:
        """A new search (optionally in another ``site``); ``seed`` seeds the belief's filter
        (``np.random.default_rng(seed)``; the env's episodes use ``RadSearchEnv.estimator_seed``)."""
        if site is not None:
            self.site = as_site(site)
        if self.speed.reference == "case" and self.site.background_cpm is None:
            raise ConfigError("this policy's speed rule subtracts the site's background: give background_cpm")
        self._observer.reset(self.site, np.random.default_rng(seed))
        self._readings_cpm: list[float] = []

    def step(
        self,
        pose_xy_m: Sequence[float],
        heading_rad: float,
        reading_cpm: float,
        ranges_m: Sequence[float] | None = None,
        *,
        detector_xy_m: Sequence[float] | None = None,
    ) -> Command:
        """One control period: the reading taken at the pose over the site's dwell, then the command.

        Args:
            pose_xy_m: the robot's (x, y) in the site frame, m.
            heading_rad: its yaw in the site frame, rad (counter-clockwise from +x).
            reading_cpm: the detector's count rate over the last dwell, CPM (counts * 60 / dwell_s).
            ranges_m: ``n_ranges`` distances to the nearest wall or obstacle, m, ahead first and
                counter-clockwise at 2 pi k / n_ranges; ``inf`` (no return) and values beyond
                ``range_max_m`` read as the cap. Required when the policy uses ranges.
            detector_xy_m: where the reading was taken, if not at ``pose_xy_m`` (a mounting offset), m.

        Raises:
            ValueError: a non-finite pose or heading, a negative or non-finite reading, ranges of the wrong
                length or NaN, or a pose more than ``POSE_TOLERANCE_M`` outside the site.
        """
        if len(pose_xy_m) != 2:
            raise ValueError(
                f"pose_xy_m must be (x_m, y_m), got {len(pose_xy_m)} values (the heading is its own argument)"
            )
        x, y = (float(v) for v in pose_xy_m)
        yaw = float(heading_rad)
        cpm = float(reading_cpm)
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise ValueError(f"pose and heading must be finite, got ({x}, {y}) m, {yaw} rad")
        if not (math.isfinite(cpm) and cpm >= 0):
            raise ValueError(f"reading must be finite and >= 0 CPM, got {cpm}")
        self._check_inside("pose", x, y)
        ranges = self._ranges(ranges_m)
        detector = (x, y) if detector_xy_m is None else tuple(float(v) for v in detector_xy_m)
        if detector_xy_m is not None:
            if len(detector) != 2 or not all(math.isfinite(v) for v in detector):
                raise ValueError(f"detector_xy_m must be two finite numbers, got {detector_xy_m!r}")
            self._check_inside("detector position", *detector)
        dwell = self.site.dwell_s
        counts = round(cpm * dwell / 60.0)  # the env's readings are counts * 60 / dwell exactly
        self._observer.absorb(detector, counts, dwell)
        self._readings_cpm.append(cpm)
        obs = self._observer.observe(cpm, (x, y, yaw), ranges, self.site.arena_m)
        action = self.act(obs)
        direction, heading = direction_of(action)
        if self.slide.clearance_m > 0 and heading is not None:  # the env's rule, on the same rays
            direction = slide(direction, ranges, self._observer.range_angles_rad + yaw, yaw, self.slide)
            heading = math.atan2(direction[1], direction[0])
        background = self.speed.reference_cpm(self._readings_cpm, dwell, self.site.background_cpm)
        speed, tier = self.speed.speed(cpm, background), self.speed.tier(cpm, background)
        self._observer.advance(cpm, direction)
        est = self._observer.estimate
        return Command(
            heading_rad=heading,
            direction_xy=(float(direction[0]), float(direction[1])),
            speed_m_s=float(speed),
            speed_tier=int(tier),
            action=(float(action[0]), float(action[1])),
            estimate_xy_m=None if est is None else (float(est.mean_xy[0]), float(est.mean_xy[1])),
            region_95=None if est is None else tuple(float(v) for v in est.region_axes()),
            intensity_cpm=None if est is None else float(est.intensity_cpm),
            mass_within_1m=None if est is None else float(est.mass_within_1m),
            observation=obs,
        )

    def act(self, observation: np.ndarray) -> np.ndarray:
        """The actor's deterministic action (float64, 2 values) for one observation, through onnxruntime."""
        obs = np.asarray(observation, dtype=np.float32)[None, :]
        return self._session.run(None, {self._input: obs})[0][0].astype(np.float64)

    def _check_inside(self, what: str, x: float, y: float) -> None:
        if not self.site.holds(x, y, POSE_TOLERANCE_M):
            w, h = self.site.arena_m
            raise ValueError(f"{what} ({x:.2f}, {y:.2f}) m lies outside the site [0, {w}] x [0, {h}] m")

    def _ranges(self, ranges_m: Sequence[float] | None) -> np.ndarray | None:
        cfg = self.observation_config
        if cfg.n_ranges == 0:
            return None
        if ranges_m is None:
            raise ValueError(f"this policy reads {cfg.n_ranges} ranges; pass ranges_m")
        r = np.asarray(ranges_m, dtype=np.float64).reshape(-1)
        if r.shape != (cfg.n_ranges,) or np.isnan(r).any() or (r < 0).any():
            raise ValueError(
                f"ranges_m must be {cfg.n_ranges} distances >= 0 m (inf for no return), got {r.tolist()}"
            )
        return np.minimum(r, cfg.range_max_m)
