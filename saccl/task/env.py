"""The radiation-source search task as a Gymnasium environment."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from saccl.config import Ge, NonNegativeFloat, PositiveFloat, check_fields, from_dict
from saccl.estimation.filter import SiteMap
from saccl.sim.drive import DiffDriveController, DriveConfig
from saccl.sim.radiation import ChordTracer, measure
from saccl.sim.world import GROUP_OBSTACLES, World
from saccl.task.catalog import Site, load_scenario
from saccl.task.family import SiteFamily
from saccl.task.fields import FieldBuilder
from saccl.task.motion import SlideConfig, SpeedConfig, check_slide_rays, direction_of, slide
from saccl.task.observation import BELIEF_SIZE, METRIC_SCALE_M, ObservationConfig, Observer, metric_distance
from saccl.task.scenario import Case, Region, Scenario

__all__ = [
    "BELIEF_SIZE",
    "METRIC_SCALE_M",
    "EnvConfig",
    "ObservationConfig",
    "RadSearchEnv",
    "RewardConfig",
    "SlideConfig",
    "SpeedConfig",
    "metric_distance",
]

OBSTACLE_RANGE_M = 1.2  # R_o's activation distance along the intended direction, m (the paper's)
DECLARE_ABOVE = 0.99
"""A declaration is a third action component above this: a uniformly random action declares in 0.5% of
its steps, so that an untrained agent still searches for about 200 steps before it ends an episode."""
DECLARE_BELOW_P = 0.05
"""With the belief of the next source, a declaration counts only while the P(another source) that the agent
observed is below this; else the search goes on. It turns a several-source searcher's early declarations
into finds; 0.01 starves the cases without a source (notes log, 2026-12-21)."""


# ---------------------------------------------------------------------------------------------- config
@dataclass(frozen=True)
class RewardConfig:
    """Weights of the paper's reward terms. Each term is reported in ``info["reward_terms"]``."""

    success: NonNegativeFloat = 10.0
    """R_s: paid once when the robot comes within the success radius of the source."""
    rise: NonNegativeFloat = 0.1
    """R_d: paid when the reading is higher than the previous step's."""
    new_max: NonNegativeFloat = 0.2
    """R_i: paid when the reading exceeds every earlier reading of the episode."""
    obstacle: NonNegativeFloat = 0.5
    """R_o magnitude: an obstacle or wall at distance d < ``OBSTACLE_RANGE_M`` (the paper's 1.2 m) along the
    intended direction costs ``obstacle * (1 - d / 1.2 m)`` (0 at the threshold, the full weight at contact)."""
    time: NonNegativeFloat = 0.05
    """R_t: cost of every step."""

    __post_init__ = check_fields  # weights >= 0: each term's sign is fixed


@dataclass(frozen=True)
class EnvConfig:
    """Task settings: everything about the agent's interface that is not the site (the Scenario)."""

    observation: ObservationConfig = field(default_factory=ObservationConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    speed: SpeedConfig = field(default_factory=SpeedConfig)
    drive: DriveConfig = field(default_factory=DriveConfig)
    slide: SlideConfig = field(default_factory=SlideConfig)
    """Sliding along obstacles that the range rays see within ``clearance_m`` (``saccl.task.motion.slide``);
    off by default and in every policy trained before 2026-12-25."""
    r_min_m: PositiveFloat = 0.1
    """Distances below this are clamped in the inverse-square law, m (keeps the rate finite)."""
    control_period_s: PositiveFloat = 1.0
    """Time per env step, s (the paper's Δt = 1 s; the dwell time is the scenario's)."""
    render_size: Annotated[tuple[int, int], Ge(1)] = (480, 480)
    """(height, width) of ``render()`` frames, px."""
    declare: bool = False
    """Add a third action component: above ``DECLARE_ABOVE`` (0.99) it declares the search complete and
    ends the episode (several sources, docs/multisource.md); with the belief of the next source, only while
    P(another source) is below ``DECLARE_BELOW_P``. Off: the action is the paper's direction alone."""

    def __post_init__(self) -> None:
        check_fields(self)
        check_slide_rays(self.slide, self.observation.n_ranges, self.observation.range_max_m)


# ---------------------------------------------------------------------------------------------- env
class RadSearchEnv(gym.Env):
    """A differential-drive robot with a gamma detector searches a walled arena for a point source.

    **Action** ``Box(-1, 1, (2,), float32)``: a direction in the arena frame (x, y). It is normalised
    to a unit vector; a vector shorter than 1e-6 means "hold still for this period". The speed is not
    the agent's: it follows the speed rule on the current reading (1.0 / 0.8 / 0.6 m/s below 1000 /
    up to 5000 / above 5000 CPM). With ``slide`` on, a direction into an obstacle that a range ray sees
    within ``slide.clearance_m`` is turned along it (``saccl.task.motion.slide``). A heading controller
    turns direction + speed into wheel speeds and MuJoCo simulates the whole control period (1 s); the
    displacement is MuJoCo's.

    **Observation** ``Box(float32)``, ``n = 5 + n_ranges + 3 * history_steps`` (+ 10 with ``belief``,
    off in the env's defaults, on in the default training variant):

    | index | meaning | range | unit / scaling |
    |---|---|---|---|
    | 0 | current reading | [0, 1.5] | log10(1 + CPM) / log10(1 + reading_scale_cpm) |
    | 1, 2 | heading cos(yaw), sin(yaw) | [-1, 1] | yaw in the arena frame |
    | 3, 4 | position x, y | [-1, 1] | 2 * x / W - 1, 2 * y / H - 1 |
    | 5 .. 5+R-1 | range readings, ahead first, counter-clockwise | [0, 1] | distance / range_max_m |
    | next K | readings of the previous K steps, newest first | [0, 1.5] | as index 0; 0 before the start |
    | next 2K | directions driven in the previous K steps (the action's, after the slide), newest first, (x, y) each | [-1, 1] | unit direction; 0 before the start |
    | next 2 | unit vector robot -> posterior mean (``belief`` only) | [-1, 1] | arena frame; 0 when on it |
    | next 2 | first leg of the shortest path there around the known obstacles (``belief``) | [-1, 1] | unit vector |
    | next 1 | distance to the posterior mean (``belief``) | [0, 1.5] | m / max(W, H) |
    | next 1 | the same, near field (``belief``) | [0, 1] | min(d, 3 m) / 3 m |
    | next 2 | posterior standard deviation of x, y (``belief``) | [0, 1] | m / max(W, H) |
    | next 1 | log-intensity estimate (``belief``) | [0, 1] | position in the log-uniform prior range |
    | next 1 | posterior mass within 1 m of the mean (``belief``) | [0, 1] | probability |
    | next S | posterior mass by direction, within 6 m (``sectors``, S of them; 0 by default) | [0, 1] | p / (p + q) |
    | next 1 | sources found so far (``found``; off by default) | [0, 1] | n / ``MAX_SOURCES`` (8) |
    | last 1 | P(another source), with ``found`` and ``belief``; the belief is then of the next source | [0, 1] | probability |

    R = ``n_ranges`` (default 8), K = ``history_steps`` (default 3, the paper's selective history).

    In the ``metric`` frame (``ObservationConfig.frame``) indices 3, 4 (the position) are left out, so
    everything after them moves up by 2, and the belief's three distances (to the mean, and the two
    standard deviations) read ``log(1 + d / 1 m) / log(1 + 100)`` in [0, 1.5] instead of ``d / max(W, H)``.

    **Rewards** (weights in ``RewardConfig``; each term is in ``info["reward_terms"]``, and they sum to
    the reward): ``success`` R_s on reaching the source; ``rise`` R_d when the reading rises; ``new_max``
    R_i for a new episode maximum; ``obstacle`` R_o (<= 0) when a wall or obstacle lies within 1.2 m along
    the commanded direction; ``time`` R_t (< 0) every step.

    **Starting state**: a case (source, start pose, obstacles, intensity, background) is sampled from the
    scenario with ``self.np_random``, or given by ``reset(options={"case": ...})``.

    **Several sources**: a case may hold 0 to ``MAX_SOURCES`` of them; the detector reads the sum of
    their attenuated rates plus background. A source is found when the robot first comes within
    ``success_radius_m`` of it, and each find pays ``success``. ``info`` counts ``n_sources`` and
    ``sources_found``; ``distance_m`` is to the nearest source not yet found. With ``declare`` the action
    has a third component: above ``DECLARE_ABOVE`` (0.99) it declares the search complete and ends the
    episode, a success only when no source is left unfound (a case without a source), paid ``success``;
    each source left unfound costs ``success`` (the ``declare`` reward term). With the belief of the next
    source (``observation.belief`` and ``found``) a declaration counts only while the P(another source)
    that the agent observed is below ``DECLARE_BELOW_P`` (0.05). Without ``declare`` a case without a
    source runs to its step limit.

    **Episode end**: terminated when every source is found (the robot within ``success_radius_m``,
    default 0.5 m); truncated after the case's ``max_steps`` (default 150) steps.

    **Arguments**: ``scenario`` (a built-in name, a file path, a ``Scenario`` or a ``SiteFamily``), ``config``
    (``EnvConfig`` or a dict of overrides), ``render_mode`` (``"rgb_array"`` or None).

    **Version history**: v0, the first release; ``frame="metric"`` added 2026-12-20 (the default
    ``arena`` frame is unchanged); ``sectors`` added 2026-12-20 (off by default); several sources per case
    added 2026-12-21 (one-source cases unchanged); ``found`` added 2026-12-21 (off by default).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        scenario: str | Site = "fixed",
        config: EnvConfig | dict | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.scenario = scenario if isinstance(scenario, (Scenario, SiteFamily)) else load_scenario(scenario)
        if config is None:
            config = EnvConfig()
        elif isinstance(config, dict):
            config = from_dict(EnvConfig, config, "env")
        self.config = config
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode

        self.observer = Observer(config.observation)
        """Builds the observation from the pose, ranges and readings (the same code as ``saccl.deploy``)."""
        low, high = self.observer.low, self.observer.high
        self.observation_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3 if config.declare else 2,), dtype=np.float32)

        self._field_builder = FieldBuilder(self.scenario.field)
        """Makes ``self.field`` per case from the scenario's ``field:`` section (analytic by default)."""
        self._source_region: Region | None = None
        self._max_sources: int | None = None
        self.estimator_seed: list[int] | None = None
        """The seed words of this episode's belief filter (``np.random.default_rng(words)``), which a deployed
        searcher replaying the episode needs (``saccl.deploy``); None without the belief."""
        self._ranges_m = np.zeros(0)
        self._direction = (0.0, 0.0)  # what the robot drove last step (the slid direction), unit, arena frame
        self.world: World | None = None
        self._renderer = None
        self.case: Case | None = None
        self._found: list[bool] = []
        self._declared = False

    # -------------------------------------------------------------------------------- public helpers
    def set_source_region(self, region: Region | tuple | None) -> None:
        """Sample sources from ``region`` in every following reset (None: the scenario's region)."""
        self._source_region = _as_region(region)

    def set_max_sources(self, max_sources: int | None) -> None:
        """Sample cases of at most ``max_sources`` sources in every following reset (None: the scenario's
        ``source.count``); a curriculum over the number of sources sets it."""
        self._max_sources = _as_cap(max_sources)

    @property
    def estimator(self):
        """The belief's particle filter in this episode (``observation.belief`` only; else None)."""
        return self.observer.estimator

    @property
    def source_region(self) -> Region:
        return self._source_region or self.scenario.source_region

    def expected_cpm_at(self, xy_m: tuple[float, float]) -> float:
        """Noise-free rate (CPM) that the detector would see at arena point ``xy_m`` in this episode."""
        self._require_reset()
        return self.field.expected_cpm(np.array([xy_m[0], xy_m[1], self._detector_z_m]))

    def chords_at(self, xy_m: tuple[float, float], source: int = 0) -> dict[int, float]:
        """Chord lengths (m) per obstacle geom id of the segment from source ``source`` (an index into
        ``case.sources``) to ``xy_m`` in this episode."""
        self._require_reset()
        if not 0 <= source < len(self.case.sources):
            raise ValueError(f"source {source}: the case holds {len(self.case.sources)} source(s)")
        start = np.array([*self.case.sources[source].xy, self._detector_z_m])
        return self.tracer.chords(self.world.data, start, np.array([xy_m[0], xy_m[1], self._detector_z_m]))

    # -------------------------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"case", "source_region", "max_sources"}
        if unknown:
            raise ValueError(
                f"reset options: unknown keys {sorted(unknown)}; valid: 'case', 'source_region', 'max_sources'"
            )
        # The belief's filter draws from its own generator, seeded from the env's generator state without
        # advancing it: switching the belief on leaves cases and readings unchanged, and a checkpoint that
        # restores np_random restores the filter's draws too.
        estimator_seed = _state_seed(self.np_random) if self.config.observation.belief else None
        self.estimator_seed = estimator_seed
        if options.get("case") is not None:
            case = options["case"]
            case = case if isinstance(case, Case) else Case.from_dict(case)
            allowed = self.scenario.source.count[1]
            if len(case.sources) > allowed:
                raise ValueError(
                    f"the case holds {len(case.sources)} sources, but scenario {self.scenario.name!r} allows at "
                    f"most {allowed} (source.count)"
                )
        else:
            region = _as_region(options.get("source_region")) or self.source_region
            cap = _as_cap(options["max_sources"]) if "max_sources" in options else self._max_sources
            case = self.scenario.sample_case(self.np_random, source_region=region, max_sources=cap)
        self._load_case(case)
        if estimator_seed is not None:
            self.observer.reset(SiteMap.from_case(case), np.random.default_rng(estimator_seed))
        else:
            self.observer.reset()

        reading = self._measure()
        self.observer.absorb(self._detector_xy, reading.counts, case.dwell_s)
        self._reading_cpm = reading.cpm
        self._readings_cpm = [reading.cpm]
        self._max_reading_cpm = reading.cpm
        self._steps = 0
        self._path_length_m = 0.0
        self._collisions = 0
        self._direction = (0.0, 0.0)
        obs = self._observation()
        info = self._info(
            reading, self._last_expected, collision=False, terms=self._zero_terms(), speed=0.0, tier=0
        )
        return obs, info

    def step(self, action):
        self._require_reset()
        if np.iscomplexobj(action):  # float64 would drop the imaginary part, with only a warning
            raise ValueError(f"action must be real, got {np.asarray(action).tolist()}")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {np.shape(action)}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {a.tolist()} (NaN/inf from the policy?)")
        declared = bool(self.config.declare and a[2] > DECLARE_ABOVE and self._belief_allows_declaring())
        intended, heading = direction_of(a[:2])

        cfg = self.config
        w = self.world
        direction = intended
        if cfg.slide.clearance_m > 0 and heading is not None:
            yaw = w.robot_pose()[2]
            direction = slide(intended, self._ranges_m, self.observer.range_angles_rad + yaw, yaw, cfg.slide)
            heading = math.atan2(direction[1], direction[0])
        self._direction = (float(direction[0]), float(direction[1]))
        background = cfg.speed.reference_cpm(self._readings_cpm, self.case.dwell_s, self.case.background_cpm)
        speed = cfg.speed.speed(self._reading_cpm, background)
        tier = cfg.speed.tier(self._reading_cpm, background)
        # R_o looks along the policy's intended path (not the slid one) from where the robot is now.
        x0, y0, _ = w.robot_pose()
        obstacle_term = 0.0
        if heading is not None and cfg.reward.obstacle > 0:
            origin = w.data.site_xpos[w.lidar_site_id]
            d = w.ray_distance(origin, np.array([intended[0], intended[1], 0.0]), OBSTACLE_RANGE_M)
            if d < OBSTACLE_RANGE_M:
                obstacle_term = -cfg.reward.obstacle * (1.0 - d / OBSTACLE_RANGE_M)

        collision = False
        ctrl = self._controller
        for _ in range(self._ticks_per_period):
            _, _, yaw = w.robot_pose()
            w.set_wheel_speeds(*ctrl.wheel_speeds(yaw, heading, speed))
            w.step(self._substeps_per_tick)
            collision = collision or w.robot_touches_barrier()
        w.sync()
        x1, y1, _ = w.robot_pose()
        self._path_length_m += math.hypot(x1 - x0, y1 - y0)
        self._collisions += int(collision)
        self._steps += 1

        reading = self._measure()
        previous, self._reading_cpm = self._reading_cpm, reading.cpm
        self._readings_cpm.append(reading.cpm)
        new_finds = 0
        for i, d in enumerate(self._distances(x1, y1)):
            if not self._found[i] and d <= self.case.success_radius_m:
                self._found[i] = True
                new_finds += 1
        self.observer.absorb(self._detector_xy, reading.counts, self.case.dwell_s, sum(self._found))
        success = bool(self._found) and all(self._found)
        rw = cfg.reward
        terms = {
            "success": rw.success * new_finds,
            "rise": rw.rise if reading.cpm > previous else 0.0,
            "new_max": rw.new_max if reading.cpm > self._max_reading_cpm else 0.0,
            "obstacle": obstacle_term,
            "time": -rw.time,
        }
        if self.config.declare:
            # Right only when nothing is left to find; each source still unfound then costs a find.
            unfound = self._found.count(False)
            wrong = -rw.success * unfound
            terms["declare"] = (rw.success if unfound == 0 else wrong) if declared and not success else 0.0
            self._declared = declared
        self._max_reading_cpm = max(self._max_reading_cpm, reading.cpm)
        reward = float(sum(terms.values()))

        self.observer.advance(previous, direction)
        terminated = bool(success or declared)
        truncated = bool(not terminated and self._steps >= self.case.max_steps)
        obs = self._observation()
        info = self._info(
            reading, self._last_expected, collision=collision, terms=terms, speed=speed, tier=tier
        )
        return obs, reward, terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        self._require_reset()
        if self._renderer is None:
            from saccl.sim.rendering import make_renderer

            h, w = self.config.render_size
            self._renderer = make_renderer(self.world.model, height=h, width=w)
        return self._renderer.render_topdown(self.world.data)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -------------------------------------------------------------------------------- internals
    def _belief_allows_declaring(self) -> bool:
        """``DECLARE_BELOW_P`` on the P(another) of the last observation (before this step's reading)."""
        p = self.observer.search.p_source() if self.observer.search is not None else None
        return p is None or p < DECLARE_BELOW_P

    def _require_reset(self) -> None:
        if self.case is None:
            raise RuntimeError("call reset() before step()/render()/field queries")

    def _load_case(self, case: Case) -> None:
        n = len(case.obstacles)
        if (
            self.world is None
            or self.world.arena_size_m != tuple(case.arena)
            or n > self.world.obstacle_slots
            or len(case.sources) > self.world.source_slots
        ):
            slots = max(n, self.scenario.max_obstacles)
            markers = max(1, len(case.sources), self.scenario.source.count[1])
            self.world = World(arena_size_m=tuple(case.arena), obstacle_slots=slots, source_slots=markers)
            self._build_sensors()
        self.case = case
        self._found = [False] * len(case.sources)
        self._declared = False
        w = self.world
        w.set_obstacles(case.obstacles)
        w.set_source_markers([s.xy for s in case.sources])
        w.set_robot_pose(case.start_xy[0], case.start_xy[1], case.start_yaw)
        self._controller.reset()
        self._detector_z_m = float(w.detector_position()[2])
        self.field = self._field_builder.build(
            case, self._detector_z_m, self.tracer, w.data, w.geom_mu_per_m, self.config.r_min_m
        )

    def _build_sensors(self) -> None:
        w = self.world
        cfg = self.config
        self.tracer = ChordTracer(w.model, geom_group=GROUP_OBSTACLES)
        self._controller = DiffDriveController(cfg.drive, w.wheel_radius_m, w.track_width_m)
        dt = w.model.opt.timestep
        self._substeps_per_tick = max(1, round(1.0 / (cfg.drive.control_hz * dt)))
        self._ticks_per_period = max(1, round(cfg.control_period_s / (self._substeps_per_tick * dt)))
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def _measure(self):
        detector = self.world.detector_position()
        expected = self.field.expected_cpm(detector)
        self._last_expected = expected
        reading = measure(expected, self.case.dwell_s, self.np_random)
        self._detector_xy = detector[:2]
        return reading

    def _observation(self) -> np.ndarray:
        w = self.world
        pose = w.robot_pose()
        cfg = self.config.observation
        ranges = None
        if cfg.n_ranges:
            ang = self.observer.range_angles_rad + pose[2]
            dirs = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=1)
            ranges = w.ranges(dirs, cfg.range_max_m)
            self._ranges_m = ranges
        return self.observer.observe(self._reading_cpm, pose, ranges, w.arena_size_m, sum(self._found))

    def _zero_terms(self) -> dict[str, float]:
        terms = _zero_terms()
        if self.config.declare:
            terms["declare"] = 0.0
        return terms

    def _distances(self, x: float, y: float) -> list[float]:
        """The robot's distance to each source of the case, m."""
        return [math.hypot(x - sx, y - sy) for sx, sy in (s.xy for s in self.case.sources)]

    def _info(self, reading, expected: float, collision: bool, terms: dict, speed: float, tier: int) -> dict:
        x, y, yaw = self.world.robot_pose()
        distances = self._distances(x, y)
        r = self.case.success_radius_m
        within = [f or d <= r for f, d in zip(self._found, distances, strict=True)]
        unfound = [d for f, d in zip(self._found, distances, strict=True) if not f]
        region = self.source_region
        info = {
            "distance_m": min(unfound or distances, default=0.0),  # 0 on a case without a source
            # every source found; with none, a declaration is the success
            "is_success": all(within) if within else self._declared,
            "n_sources": len(distances),
            "sources_found": sum(within),
            "reading_cpm": reading.cpm,
            "counts": reading.counts,
            "expected_cpm": expected,
            "pose": (x, y, yaw),
            "speed_m_s": speed,
            "speed_tier": tier,
            "collision": collision,
            "collisions": self._collisions,
            "path_length_m": self._path_length_m,
            "steps": self._steps,
            "region": (tuple(region.x), tuple(region.y)),
            "reward_terms": terms,
            "detector_xy": tuple(float(v) for v in self.world.detector_position()[:2]),
            "ranges_m": self._ranges_m.copy(),
            "direction": self._direction,
        }
        if self.estimator is not None:
            info["estimate"] = self.observer.estimate
        return info


def _state_seed(rng: np.random.Generator) -> list[int]:
    """Seed words that are a function of ``rng``'s state (which is not advanced)."""
    state = rng.bit_generator.state
    inner = state.get("state", {})
    if isinstance(inner, dict) and isinstance(inner.get("state"), int):  # PCG64 and its kin
        words = [inner["state"], int(inner.get("inc", 0))]
    else:
        import hashlib

        words = [int.from_bytes(hashlib.sha256(repr(state).encode()).digest()[:16], "little")]
    out = []
    for w in words:
        out += [w & (2**64 - 1), (w >> 64) & (2**64 - 1)]
    return [*out, 0xBE1]


def _zero_terms() -> dict[str, float]:
    return {
        "success": 0.0,
        "rise": 0.0,
        "new_max": 0.0,
        "obstacle": 0.0,
        "time": 0.0,
    }


def _as_cap(max_sources) -> int | None:
    if max_sources is None:
        return None
    if isinstance(max_sources, bool) or not isinstance(max_sources, (int, np.integer)) or max_sources < 0:
        raise ValueError(f"max_sources must be an int >= 0 or None, got {max_sources!r}")
    return int(max_sources)


def _as_region(region) -> Region | None:
    if region is None or isinstance(region, Region):
        return region
    try:
        (x0, x1), (y0, y1) = region
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"source_region must be a Region or ((x0, x1), (y0, y1)) in m, got {region!r}"
        ) from exc
    return Region(x=(float(x0), float(x1)), y=(float(y0), float(y1)))
