"""Episode recordings for review in the rerun viewer (``rerun file.rrd``).

``RerunRecorder`` wraps a ``RadSearchEnv`` (any Gymnasium wrapper stack around one) and writes one ``.rrd``
per recorded episode, or all recorded episodes into one file with a subtree per episode. It reads the
state it logs from ``env.unwrapped`` (``world``, ``case``, ``config``) and from the step's ``info``; the env
is not changed, and an unwrapped env pays nothing. ``EpisodeLogger`` is the part that logs one episode to
a given ``rr.RecordingStream``, for callers that manage streams themselves.

Timelines: ``step`` (the env step; 0 is the state after reset) and ``sim_time`` (MuJoCo's clock, a
duration). With ``log_wall_time=False`` (the default) nothing depends on the wall clock, so recording the
same episode twice gives the same content (``read_recording`` compares it; row and chunk ids still differ).

Entity layout (under ``/<episode name>`` in single-file mode); the table is in ``docs/recording.md``:

* static: ``world/arena/floor``, ``world/arena/walls``, ``world/obstacles/known``,
  ``world/obstacles/unknown`` (``Boxes3D`` coloured by mu), ``world/source`` (+ ``success_radius``),
  ``world/start``, ``world/robot/body/*`` (robot shape in its own frame), ``case`` (the case as JSON).
* state, one row per step and one at reset: ``world/robot`` (``Transform3D``), ``world/path``,
  ``world/ranges``, ``ranges/range_m``, ``detector/counts``, ``detector/reading_cpm``,
  ``detector/expected_cpm``, ``episode/distance_m``, ``episode/collisions``.
* transition, one row per step: ``world/action`` (``Arrows3D`` from where the action was taken),
  ``drive/speed_m_s``, ``drive/speed_tier``, ``reward/<term>``, ``reward/total``, ``episode/return``.
* when it changes: ``world/region`` (the source region); as configured: ``camera/topdown``,
  ``camera/chase`` (JPEG); on events: ``events`` (``TextLog``: start, each new contact, success, truncation).
"""

from __future__ import annotations

import json
import math
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import gymnasium as gym
import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from saccl.config import Ge, Le, NonEmpty, check_fields
from saccl.estimation.filter import ParticleFilter, SiteMap
from saccl.estimation.sequential import NextSource
from saccl.review.recorder import EpisodeRecorder, check_name
from saccl.safeio import atomic_path
from saccl.sim.rendering import WorldRenderer
from saccl.sim.world import GROUP_WALLS, obstacle_rgba
from saccl.task.motion import direction_of

__all__ = [
    "EpisodeLogger",
    "close_recording",
    "episode_blueprint",
    "RecordingConfig",
    "RerunRecorder",
    "entity_row_counts",
    "open_recording",
    "read_recording",
]

_PATH_Z_M = 0.02  # path and region outlines lie just above the floor
_ACTION_Z_M = 0.35  # action arrows float above the robot so they are not hidden by it
_TIERS = ("low", "medium", "high")
_ID_NAMESPACE = uuid.UUID("5a0c1e2d-7d3b-4c1e-9a59-5acc1000d0e5")  # fixed: same episode -> same recording id
_ROW_ID = "rerun.controls.RowId"
_FLUSH_EVERY_STEPS = 200  # per-step rows are sent at the episode end, or in blocks this long

_RGB_ROBOT = (38, 89, 191)
_RGB_SOURCE = (230, 20, 20)
_RGB_START = (40, 170, 60)
_RGB_ACTION = (255, 140, 0)
_RGB_RAY_HIT = (220, 40, 160)
_RGB_RAY_FREE = (150, 150, 150)
_RGB_REGION = (20, 160, 160)
_RGB_PARTICLES = (120, 60, 200)
_RGB_ESTIMATE = (255, 215, 0)
_ESTIMATE_Z_M = 0.04  # particles, the estimate and its region lie just above the path
_PARTICLES_SHOWN = 300  # per step, drawn by weight: enough to see the cloud, small files


# ---------------------------------------------------------------------------------------------- config
@dataclass(frozen=True)
class RecordingConfig:
    """What a recording holds besides the always-logged state, and how frames are encoded."""

    frames_every: Annotated[int, Ge(0)] = 1
    """Log camera frames at reset and every this many steps; 0 logs none (about 30-40 ms per frame on a CPU)."""
    chase_camera: bool = False
    """Also log the chase camera (``robot/chase``) beside the top-down view (doubles the frame cost)."""
    jpeg_quality: Annotated[int, Ge(1), Le(100)] = 75
    """JPEG quality of logged frames, 1..100."""
    frame_size: Annotated[tuple[int, int], Ge(16), Le(4096)] = (480, 480)
    """(height, width) of logged frames, px; at most the model's offscreen buffer (640 x 640)."""
    trail: bool = True
    """Draw the path so far into the camera frames."""
    log_wall_time: bool = False
    """Add rerun's wall-clock ``log_time`` timeline and recording start time. Off (the default) makes the
    content deterministic, so tests can compare recordings."""
    application_id: Annotated[str, NonEmpty] = "saccl"
    """rerun application id; the viewer groups recordings by it."""

    __post_init__ = check_fields


# ---------------------------------------------------------------------------------------------- streams
def open_recording(
    path: str | Path,
    name: str,
    config: RecordingConfig | None = None,
    *,
    recording_id: str | None = None,
    blueprint: rrb.Blueprint | None = None,
) -> rr.RecordingStream:
    """A recording stream that writes to ``path`` (an ``.rrd``). Finish it with ``close_recording``.

    ``recording_id`` defaults to one derived from the file's absolute path (deterministic). The viewer
    merges recordings that share an id, so two files must not (``RerunRecorder`` adds the case).
    """
    cfg = config or RecordingConfig()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rid = recording_id or str(uuid.uuid5(_ID_NAMESPACE, str(path.resolve())))
    # The default properties hold the wall-clock start time; send only the name when that is off.
    rec = rr.RecordingStream(cfg.application_id, recording_id=rid, send_properties=cfg.log_wall_time)
    rec.set_log_time_enabled(cfg.log_wall_time)
    # In memory, written by close_recording: rerun's own file sink logs a failed write (a full disk) and
    # goes on, leaving a truncated file; Python's write raises, and atomic_path leaves nothing partial.
    _PENDING[id(rec)] = (rec.memory_recording(), path)
    if blueprint is not None:
        rec.send_blueprint(blueprint, make_active=True, make_default=True)
    rec.send_recording_name(name)
    return rec


_PENDING: dict[int, tuple[rr.MemoryRecording, Path]] = {}
"""Open streams' in-memory sinks and file paths (by ``id`` of the stream)."""


def close_recording(rec: rr.RecordingStream) -> None:
    """Flush and close a stream and write its file (through a temporary sibling and a rename), footer
    included (``RrdReader.store()`` needs it)."""
    memory, path = _PENDING.pop(id(rec))
    rec.flush()
    data = memory.drain_as_bytes()
    rec.disconnect()
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def episode_blueprint(
    roots: list[str], chase_camera: bool = False, arena_size_m: tuple[float, float] = (20.0, 20.0)
) -> rrb.Blueprint:
    """The default viewer layout: 3D arena, camera(s), detector and reward plots, events; a tab per root.

    The time cursor follows the newest step, so a finished file opens on its last step with the whole path.
    """
    w, h = arena_size_m
    eye = rrb.EyeControls3D(
        position=(w / 2, -0.55 * h, 0.85 * max(w, h)), look_target=(w / 2, 0.45 * h, 0.0), eye_up=(0, 0, 1)
    )

    def one(root: str, title: str | None) -> rrb.Container:
        cams = [rrb.Spatial2DView(origin=f"{root}/camera/topdown", name="top-down camera")]
        if chase_camera:
            cams.append(rrb.Spatial2DView(origin=f"{root}/camera/chase", name="chase camera"))
        right = rrb.Vertical(
            rrb.Horizontal(*cams),
            rrb.TimeSeriesView(origin=f"{root}/detector", name="detector"),
            rrb.TimeSeriesView(origin=f"{root}/reward", name="reward terms"),
            rrb.TextLogView(origin=f"{root}/events", name="events"),
            row_shares=[3, 2, 2, 2],
        )
        arena = rrb.Spatial3DView(origin=f"{root}/world", name="arena", eye_controls=eye)
        return rrb.Horizontal(arena, right, column_shares=[3, 2], name=title)

    body = one(roots[0], None) if len(roots) == 1 else rrb.Tabs(*(one(r, r.strip("/")) for r in roots))
    return rrb.Blueprint(
        body, rrb.TimePanel(timeline="step", play_state="following", state="collapsed"), collapse_panels=True
    )


# ---------------------------------------------------------------------------------------------- logger
class _Rows:
    """Rows of one entity kept for ``send_columns``: one ``rr.log`` of a scalar costs about 26 us, one
    ``send_columns`` of 50 rows about 77 us (docs/recording.md, "Cost")."""

    def __init__(self, archetype: type) -> None:
        self.archetype = archetype
        self.steps: list[int] = []
        self.times_s: list[float] = []
        self.wall_ns: list[int] = []
        self.lengths: list[int] = []
        self.fields: dict[str, list] = {}

    def add(self, step: int, time_s: float, wall_ns: int | None, fields: dict[str, Sequence]) -> None:
        self.steps.append(step)
        self.times_s.append(time_s)
        if wall_ns is not None:
            self.wall_ns.append(wall_ns)
        n = None
        for k, items in fields.items():
            self.fields.setdefault(k, []).extend(items)
            n = len(items) if n is None else n
        self.lengths.append(n or 0)

    def send(self, rec: rr.RecordingStream, entity: str) -> None:
        if not self.steps:
            return
        indexes = [
            rr.TimeColumn("step", sequence=self.steps),
            rr.TimeColumn("sim_time", duration=self.times_s),
        ]
        if self.wall_ns:  # what rr.log adds by itself when wall-clock time is on
            indexes.append(
                rr.TimeColumn("log_time", timestamp=np.array(self.wall_ns, dtype="datetime64[ns]"))
            )
        fields = {k: _stack_if_uniform(v) for k, v in self.fields.items()}
        cols = self.archetype.columns(**fields)
        if any(n != 1 for n in self.lengths):  # several instances per row (the range rays)
            cols = cols.partition(lengths=self.lengths)
        rec.send_columns(entity, indexes=indexes, columns=cols)
        self.__init__(self.archetype)


class EpisodeLogger:
    """Logs one episode of a ``RadSearchEnv`` to ``rec`` under entity ``root`` ("" for the top level).

    Call ``log_reset(info)`` right after ``env.reset`` and ``log_step(...)`` after every ``env.step``; an
    episode that ends flushes itself, one cut short needs ``flush()``. ``renderer`` is needed only when
    ``config.frames_every > 0``.
    """

    def __init__(
        self,
        rec: rr.RecordingStream,
        env: gym.Env,
        *,
        root: str = "",
        config: RecordingConfig | None = None,
        renderer: WorldRenderer | None = None,
    ) -> None:
        self.rec = rec
        self.env = env.unwrapped
        if not all(hasattr(self.env, a) for a in ("world", "case", "config")):
            raise TypeError(f"EpisodeLogger needs a RadSearchEnv underneath, got {type(self.env).__name__}")
        self.config = config or RecordingConfig()
        if self.config.frames_every and renderer is None:
            raise ValueError("frames_every > 0 needs a renderer (saccl.sim.rendering.make_renderer)")
        self.renderer = renderer
        self.root = root.rstrip("/")
        obs_cfg = self.env.config.observation
        self._n_ranges, self._range_max_m = obs_cfg.n_ranges, obs_cfg.range_max_m
        self._range_angles_rad = obs_cfg.range_angles_rad()
        self._path: list[tuple[float, float, float]] = []
        self._pose: tuple[float, float, float] | None = None
        self._region = None
        self._return = 0.0
        self._in_contact = False
        self._step = 0
        self._sim_time_s = 0.0
        self._rows: dict[str, _Rows] = {}
        self._observer: ParticleFilter | None = None
        self._own_observer = False
        self._search: NextSource | None = None  # a case of other than one source: found ones and the next
        self.ended = False

    def _p(self, sub: str) -> str:
        return f"{self.root}/{sub}" if self.root else sub

    # -------------------------------------------------------------------------------- public
    def log_reset(self, info: dict[str, Any]) -> None:
        """Log the static scene and the state at step 0."""
        # The source estimate: the env's own filter when it has one (``observation.belief``), else an
        # observer over the same readings, as the evaluation runs one.
        # With other than one source: the found sources and a filter over the next one
        # (saccl.estimation.sequential), the env's own (``observation.found`` with the belief) or one here.
        case = self.env.case
        env_search = getattr(getattr(self.env, "observer", None), "search", None)
        self._observer = getattr(self.env, "estimator", None)
        self._own_observer = self._observer is None or (len(case.sources) != 1 and env_search is None)
        self._search = env_search
        if self._own_observer:
            rng = np.random.default_rng(0x0B5E)
            site = SiteMap.from_case(case)
            if len(case.sources) == 1:
                self._observer = ParticleFilter(site, rng=rng)
            else:
                self._search = NextSource(site, rng=rng)
                self._observer = self._search.filter
        self._log_static()
        self._set_time(0)
        self._log_state(info)
        where = ", ".join(
            f"({s.xy[0]:.2f}, {s.xy[1]:.2f}) m, {s.intensity_cpm:.0f} CPM at 1 m" for s in case.sources
        )
        n = len(case.sources)
        self.event(
            f"start: {'source' if n == 1 else f'{n} sources'} at {where or 'none'}, "
            f"{len(case.obstacles)} obstacles, max {case.max_steps} steps",
            rr.TextLogLevel.INFO,
        )

    def log_step(
        self, action, reward: float, terminated: bool, truncated: bool, info: dict[str, Any]
    ) -> None:
        """Log one transition (the action from the previous pose, speed, rewards) and the new state."""
        step = int(info.get("steps", self._step + 1))
        self._set_time(step)
        # What the robot drove: the env's slid direction where it gives one, else the action's own.
        direction = np.asarray(info["direction"]) if "direction" in info else direction_of(action)[0]
        x0, y0, _ = self._pose
        speed = float(info["speed_m_s"])
        tier = int(info["speed_tier"])
        tier_name = _TIERS[tier] if 0 <= tier < len(_TIERS) else str(tier)
        self._row(
            "world/action",
            rr.Arrows3D,
            origins=[np.array((x0, y0, _ACTION_Z_M))],
            vectors=[np.array((direction[0], direction[1], 0.0))],
            labels=[f"{speed:.1f} m/s ({tier_name})"],
        )
        self._scalar("drive/speed_m_s", speed)
        self._scalar("drive/speed_tier", float(tier))
        for term, value in info["reward_terms"].items():
            self._scalar(f"reward/{term}", float(value))
        self._return += float(reward)
        self._scalar("reward/total", float(reward))
        self._scalar("episode/return", self._return)
        self._log_state(info)

        collision = bool(info.get("collision"))
        if collision and not self._in_contact:  # one event per contact, not one per step spent in it
            self.event(f"collision at ({info['pose'][0]:.2f}, {info['pose'][1]:.2f}) m", rr.TextLogLevel.WARN)
        self._in_contact = collision
        if terminated and len(self.env.case.sources) != 1:
            found, n = info["sources_found"], info["n_sources"]
            how = "all found" if found == n and n else "declared complete"
            self.event(
                f"{how} after {step} steps: {found} of {n} sources found, {'a success' if info['is_success'] else 'a failure'}, "
                f"path {info['path_length_m']:.1f} m, return {self._return:.2f}",
                rr.TextLogLevel.INFO if info["is_success"] else rr.TextLogLevel.WARN,
            )
            self.ended = True
        elif terminated:
            self.event(
                f"success after {step} steps: {info['distance_m']:.2f} m from the source, "
                f"path {info['path_length_m']:.1f} m, return {self._return:.2f}",
                rr.TextLogLevel.INFO,
            )
            self.ended = True
        elif truncated:
            self.event(
                f"truncated after {step} steps: {info['distance_m']:.2f} m from the source, "
                f"path {info['path_length_m']:.1f} m, return {self._return:.2f}",
                rr.TextLogLevel.WARN,
            )
            self.ended = True
        if self.ended or step % _FLUSH_EVERY_STEPS == 0:
            self.flush()

    def flush(self) -> None:
        """Send the buffered per-step rows (done every few steps and when the episode ends)."""
        for sub, rows in self._rows.items():
            rows.send(self.rec, self._p(sub))

    def event(self, text: str, level: str = rr.TextLogLevel.INFO) -> None:
        """A text event at the current step."""
        self.rec.log(self._p("events"), rr.TextLog(text, level=level))

    # -------------------------------------------------------------------------------- internals
    def _set_time(self, step: int) -> None:
        self._step = step
        self._sim_time_s = float(self.env.world.data.time)
        self.rec.set_time("step", sequence=step)
        self.rec.set_time("sim_time", duration=self._sim_time_s)

    def _row(self, sub: str, archetype: type, **fields: Sequence) -> None:
        """Buffer one row of ``sub`` at the current time; each field lists that row's instances."""
        rows = self._rows.get(sub)
        if rows is None:
            rows = self._rows[sub] = _Rows(archetype)
        rows.add(self._step, self._sim_time_s, time.time_ns() if self.config.log_wall_time else None, fields)

    def _scalar(self, sub: str, value: float) -> None:
        self._row(sub, rr.Scalars, scalars=[value])

    def _log_static(self) -> None:
        rec, env = self.rec, self.env
        world, case = env.world, env.case
        m, d = world.model, world.data
        log = lambda sub, arch: rec.log(self._p(sub), arch, static=True)  # noqa: E731

        log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP)
        width, height = world.arena_size_m
        log(
            "world/arena/floor",
            rr.Boxes3D(
                centers=[[width / 2, height / 2, -0.005]],
                half_sizes=[[width / 2, height / 2, 0.005]],
                colors=[(205, 205, 200)],
                fill_mode="solid",
            ),
        )
        walls = np.flatnonzero(m.geom_group == GROUP_WALLS)
        if len(walls):
            log(
                "world/arena/walls",
                rr.Boxes3D(
                    centers=d.geom_xpos[walls],
                    half_sizes=m.geom_size[walls],
                    colors=[_rgb(_geom_rgba(m, g)) for g in walls],
                    fill_mode="solid",
                ),
            )
        for known in (True, False):
            obs = [ob for ob in case.obstacles if bool(ob.known) == known]
            if not obs:
                continue
            log(
                "world/obstacles/" + ("known" if known else "unknown"),
                rr.Boxes3D(
                    centers=[[ob.center[0], ob.center[1], ob.height / 2] for ob in obs],
                    half_sizes=[[ob.size[0] / 2, ob.size[1] / 2, ob.height / 2] for ob in obs],
                    rotation_axis_angles=[
                        rr.RotationAxisAngle(axis=(0.0, 0.0, 1.0), radians=ob.yaw) for ob in obs
                    ],
                    colors=[_rgb(obstacle_rgba(ob.mu_per_m, ob.known), alpha=True) for ob in obs],
                    labels=[
                        f"{getattr(ob, 'name', None) or 'obstacle'}: mu {ob.mu_per_m:.3g} m^-1" for ob in obs
                    ],
                    show_labels=False,  # on hover: several overlapping labels hide the scene
                    fill_mode="solid",
                ),
            )
        xy = [s.xy for s in case.sources]
        log(
            "world/source",
            rr.Points3D(
                [[x, y, 0.15] for x, y in xy],
                radii=[0.2] * len(xy),
                colors=[_RGB_SOURCE] * len(xy),
                labels=["source" if len(xy) == 1 else f"source {i}" for i in range(len(xy))],
            ),
        )
        ang = np.linspace(0.0, 2.0 * np.pi, 49)
        r = case.success_radius_m
        circles = [
            np.stack([x + r * np.cos(ang), y + r * np.sin(ang), np.full_like(ang, _PATH_Z_M)], axis=1)
            for x, y in xy
        ]
        log("world/source/success_radius", rr.LineStrips3D(circles, colors=[_RGB_SOURCE], radii=[0.02]))
        log(
            "world/start",
            rr.Points3D(
                [[case.start_xy[0], case.start_xy[1], _PATH_Z_M]],
                radii=[0.12],
                colors=[_RGB_START],
                labels=["start"],
            ),
        )
        # Styles that do not change per step are static: they apply at every time and cost nothing per step.
        log("world/path", rr.LineStrips3D.from_fields(colors=[_RGB_ROBOT], radii=[0.03]))
        log("world/ranges", rr.LineStrips3D.from_fields(radii=[0.01]))
        log("world/action", rr.Arrows3D.from_fields(colors=[_RGB_ACTION], radii=[0.04], show_labels=False))
        self._log_robot_shape()
        log("case", rr.TextDocument(json.dumps(case.to_dict(), indent=2), media_type="text/plain"))
        if self._n_ranges:
            log(
                "ranges/range_m",
                rr.SeriesLines(
                    names=[
                        f"ray {i} ({math.degrees(a):.0f} deg)" for i, a in enumerate(self._range_angles_rad)
                    ]
                ),
            )

    def _log_robot_shape(self) -> None:
        """The robot's geoms in its base frame, so that one ``Transform3D`` per step moves them all."""
        world = self.env.world
        m, d = world.model, world.data
        base = world.robot_body_id
        rot = d.xmat[base].reshape(3, 3)
        geoms = np.flatnonzero(world.is_robot_geom)
        boxes, cylinders, spheres = [], [], []
        for g in geoms:
            local = rot.T @ (d.geom_xpos[g] - d.xpos[base])
            rgb = _rgb(_geom_rgba(m, g))
            size = m.geom_size[g]
            kind = m.geom_type[g]
            if kind == mujoco.mjtGeom.mjGEOM_BOX:
                boxes.append((local, size, rgb))
            elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
                cylinders.append((local, size, rgb))
            elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
                spheres.append((local, np.repeat(size[0], 3), rgb))
            elif kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
                spheres.append((local, size, rgb))
        path = self._p("world/robot/body")
        if boxes:
            self.rec.log(
                f"{path}/boxes",
                rr.Boxes3D(
                    centers=[b[0] for b in boxes],
                    half_sizes=[b[1] for b in boxes],
                    colors=[b[2] for b in boxes],
                    fill_mode="solid",
                ),
                static=True,
            )
        if cylinders:
            self.rec.log(
                f"{path}/cylinders",
                rr.Cylinders3D(
                    centers=[c[0] for c in cylinders],
                    radii=[c[1][0] for c in cylinders],
                    lengths=[2 * c[1][1] for c in cylinders],
                    colors=[c[2] for c in cylinders],
                    fill_mode="solid",
                ),
                static=True,
            )
        if spheres:
            self.rec.log(
                f"{path}/spheres",
                rr.Ellipsoids3D(
                    centers=[s[0] for s in spheres],
                    half_sizes=[s[1] for s in spheres],
                    colors=[s[2] for s in spheres],
                    fill_mode="solid",
                ),
                static=True,
            )

    def _log_state(self, info: dict[str, Any]) -> None:
        rec = self.rec
        world = self.env.world
        d = world.data
        base = world.robot_body_id
        x, y, yaw = (float(v) for v in info["pose"])
        self._pose = (x, y, yaw)
        q = d.xquat[base]  # MuJoCo (w, x, y, z); the full 3D pose shows tilts and bumps too
        self._row(
            "world/robot",
            rr.Transform3D,
            translation=[d.xpos[base].copy()],
            quaternion=[q[[1, 2, 3, 0]]],
        )
        self._path.append((x, y, _PATH_Z_M))
        self._row("world/path", rr.LineStrips3D, strips=[np.array(self._path)])

        if self._n_ranges:
            ang = self._range_angles_rad + yaw
            dirs = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=1)
            dist = world.ranges(dirs, self._range_max_m)
            origin = d.site_xpos[world.lidar_site_id]
            ends = origin + dirs * dist[:, None]
            hit = dist < self._range_max_m
            self._row(
                "world/ranges",
                rr.LineStrips3D,
                strips=list(np.stack([np.broadcast_to(origin, ends.shape), ends], axis=1)),
                colors=list(np.where(hit[:, None], _RGB_RAY_HIT, _RGB_RAY_FREE).astype(np.uint8)),
            )
            self._row("ranges/range_m", rr.Scalars, scalars=dist.tolist())

        self._scalar("detector/counts", float(info["counts"]))
        self._scalar("detector/reading_cpm", float(info["reading_cpm"]))
        self._scalar("detector/expected_cpm", float(info["expected_cpm"]))
        self._scalar("episode/distance_m", float(info["distance_m"]))
        self._scalar("episode/collisions", float(info["collisions"]))
        self._log_estimate(info)

        region = info.get("region")
        if region is not None and region != self._region:
            self._region = region
            (x0, x1), (y0, y1) = region
            rec.log(
                self._p("world/region"),
                rr.Boxes3D(
                    mins=[[x0, y0, 0.0]],
                    sizes=[[x1 - x0, y1 - y0, 0.05]],
                    colors=[_RGB_REGION],
                    fill_mode="majorwireframe",
                ),
            )

        cfg = self.config
        if cfg.frames_every and self._step % cfg.frames_every == 0:
            trail = np.asarray(self._path)[:, :2] if cfg.trail else None
            r = self.renderer
            rec.log(
                self._p("camera/topdown"),
                rr.Image(r.render_topdown(d, trail_m=trail)).compress(cfg.jpeg_quality),
            )
            if cfg.chase_camera:
                rec.log(
                    self._p("camera/chase"),
                    rr.Image(r.render_chase(d, trail_m=trail)).compress(cfg.jpeg_quality),
                )

    def _log_estimate(self, info: dict[str, Any]) -> None:
        pf = self._observer
        if pf is None:
            return
        if self._own_observer and self._search is not None:
            dwell = self.env.case.dwell_s
            self._search.absorb(info["detector_xy"], info["counts"] * 60.0 / dwell, info["sources_found"])
        elif self._own_observer:
            pf.update(info["detector_xy"], info["counts"])
        if self._search is not None:
            pf = self._observer = self._search.filter  # a new filter after each find
            self._log_found(self._search)
        est = pf.estimate()
        xy, _, _ = pf.sample(_PARTICLES_SHOWN, np.random.default_rng(self._step))
        z = np.full((len(xy), 1), _ESTIMATE_Z_M)
        self._row(
            "world/estimate/particles",
            rr.Points3D,
            positions=list(np.hstack([xy, z])),
            colors=[_RGB_PARTICLES] * len(xy),  # one per instance: rows are sent as columns
        )
        self._row(
            "world/estimate/mean",
            rr.Points3D,
            positions=[np.array((*est.mean_xy, _ESTIMATE_Z_M))],
            colors=[_RGB_ESTIMATE],
            radii=[0.12],
            labels=[f"estimate, {est.intensity_cpm:.0f} CPM at 1 m"],
        )
        major, minor, angle = est.region_axes()
        t = np.linspace(0.0, 2.0 * math.pi, 65)
        ca, sa = math.cos(angle), math.sin(angle)
        ex, ey = major * np.cos(t), minor * np.sin(t)
        ring = np.column_stack(
            [
                est.mean_xy[0] + ca * ex - sa * ey,
                est.mean_xy[1] + sa * ex + ca * ey,
                np.full(t.shape, _ESTIMATE_Z_M),
            ]
        )
        self._row("world/estimate/region95", rr.LineStrips3D, strips=[ring], colors=[_RGB_ESTIMATE])
        if len(self.env.case.sources) == 1:  # the single-source filter's error means one source
            self._scalar("estimate/error_m", est.error_m(self.env.case.source_xy))
        self._scalar("estimate/intensity_cpm", est.intensity_cpm)
        self._scalar("estimate/ess", est.ess)
        self._scalar("estimate/region95_major_m", major)

    def _log_found(self, search: NextSource) -> None:
        """The found sources' fits and their 95% regions, how many, P(another source) and the posterior over
        the number of sources (several sources)."""
        fits = search.found.sources
        self._row(
            "world/estimate/found",
            rr.Points3D,
            positions=[np.array((*xy, _ESTIMATE_Z_M)) for xy, _ in fits],
            colors=[_RGB_ESTIMATE] * len(fits),
            radii=[0.08] * len(fits),
            labels=[
                f"found, fitted {i:.0f} CPM at 1 m, 95% within {r:.2f} m"
                for (_, i), r in zip(fits, search.found.regions95_m, strict=True)
            ],
        )
        t = np.linspace(0.0, 2.0 * math.pi, 33)
        rings = [
            np.column_stack([x + r * np.cos(t), y + r * np.sin(t), np.full(t.shape, _ESTIMATE_Z_M)])
            for ((x, y), _), r in zip(fits, search.found.regions95_m, strict=True)
        ]
        colors = [_RGB_ESTIMATE] * len(rings)
        self._row("world/estimate/found/region95", rr.LineStrips3D, strips=rings, colors=colors)
        self._scalar("estimate/sources_found", float(len(fits)))
        p = search.p_source()
        if p is not None:
            self._scalar("estimate/p_another_source", p)
            # (one tensor a row: logged, not buffered into columns)
            self.rec.log(self._p("estimate/p_count"), rr.BarChart(search.count_posterior()))


# ---------------------------------------------------------------------------------------------- wrapper
class RerunRecorder(EpisodeRecorder):
    """Records every ``record_every``-th episode of a ``RadSearchEnv`` to ``out_dir / f"{name}.rrd"``
    (which episodes, names and when they finish: ``EpisodeRecorder``; one cut short gets an event saying so).

    With ``single_file="eval"`` all recorded episodes go into ``out_dir / "eval.rrd"``, each under the entity
    subtree ``/<name>`` (that file is complete after ``close()``). ``last_recording_path`` is the file of the
    last finished episode.
    """

    def __init__(
        self,
        env: gym.Env,
        out_dir: str | Path,
        config: RecordingConfig | None = None,
        record_every: int = 1,
        name_fn: Callable[[int, gym.Env], str] | None = None,
        single_file: str | None = None,
    ) -> None:
        super().__init__(env, out_dir, record_every, name_fn)
        self.config = config or RecordingConfig()
        self.single_file = check_name(single_file) if single_file is not None else None
        self._logger: EpisodeLogger | None = None
        self._stream: rr.RecordingStream | None = None  # per-episode, or the shared one in single-file mode
        self._roots: list[str] = []
        self._current_path: Path | None = None

    @property
    def last_recording_path(self) -> Path | None:
        return self.last_path

    # -------------------------------------------------------------------------------- internals
    def _begin(self, name: str, info: dict[str, Any]) -> None:
        base = self.env.unwrapped
        cfg = self.config
        renderer = self._renderer_for(cfg.frame_size) if cfg.frames_every else None
        if self.single_file is None:
            path = self.out_dir / f"{name}.rrd"
            rid = _recording_id(path, base.case)
            self._stream = open_recording(
                path,
                name,
                cfg,
                recording_id=rid,
                blueprint=episode_blueprint([""], cfg.chase_camera, base.world.arena_size_m),
            )
            root = ""
        else:
            path = self.out_dir / f"{self.single_file}.rrd"
            if self._stream is None:
                self._stream = open_recording(
                    path, self.single_file, cfg, recording_id=_recording_id(path, base.case)
                )
            root = "/" + rr.escape_entity_path_part(name)
            self._roots.append(root)
            self._stream.send_blueprint(
                episode_blueprint(self._roots, cfg.chase_camera, base.world.arena_size_m)
            )
        self._current_path = path
        self._logger = EpisodeLogger(self._stream, self.env, root=root, config=cfg, renderer=renderer)
        self._logger.log_reset(info)

    def _record(self, action: Any, step_result: tuple) -> None:
        _, reward, terminated, truncated, info = step_result
        self._logger.log_step(action, reward, terminated, truncated, info)

    def _cut_short(self, why: str) -> None:
        self._logger.event(why, rr.TextLogLevel.WARN)

    def _end(self) -> Path:
        self._logger.flush()
        self._logger = None
        if self.single_file is None:
            close_recording(self._stream)
            self._stream = None
        else:
            self._stream.flush()
        return self._current_path

    def _close_files(self) -> None:
        if self._stream is not None:  # the shared single-file stream
            close_recording(self._stream)
            self._stream = None


# ---------------------------------------------------------------------------------------------- reading
def entity_row_counts(path: str | Path, *, static: bool | None = None) -> dict[str, int]:
    """Rows per entity path in an ``.rrd``, summed over chunks: all rows, or only the static
    (``static=True``) or only the temporal ones (``static=False``)."""
    counts: dict[str, int] = {}
    for chunk in rr.chunk.RrdReader(str(path)).stream().to_chunks():
        if static is None or chunk.is_static == static:
            counts[chunk.entity_path] = counts.get(chunk.entity_path, 0) + chunk.num_rows
    return counts


def read_recording(path: str | Path) -> dict[str, list[dict[str, Any]]]:
    """The content of an ``.rrd`` as ``{entity_path: [row, ...]}`` in log order, without row and chunk ids.

    A row maps column names (``"step"``, ``"sim_time"``, ``"Scalars:scalars"``, ...) to values; components
    are lists (one item per instance) and times are int nanoseconds. ``row["static"]`` marks static rows.

    Two recordings of the same episode with ``log_wall_time=False`` compare equal. Chunking (which rows
    the batcher groups together) is timing-dependent, so rows are regrouped per entity here.
    """
    import pyarrow as pa  # rerun's own dependency

    rows: dict[str, list[tuple[bytes, dict[str, Any]]]] = {}
    for chunk in rr.chunk.RrdReader(str(path)).stream().to_chunks():
        batch = chunk.to_record_batch()
        data = {}
        for name, col in zip(batch.schema.names, batch.columns, strict=True):
            if pa.types.is_timestamp(col.type) or pa.types.is_duration(col.type):
                col = col.cast(pa.int64())  # exact ns; Python's datetime/timedelta stop at microseconds
            data[name] = col.to_pylist()
        ids = data.pop(_ROW_ID)
        static = chunk.is_static
        for i, rid in enumerate(ids):
            row = {k: v[i] for k, v in data.items() if v[i] is not None}
            row["static"] = static
            rows.setdefault(chunk.entity_path, []).append((rid, row))
    # Row ids are time-ordered within a process, so sorting by them restores the log order.
    return {e: [r for _, r in sorted(rs, key=lambda t: t[0])] for e, rs in sorted(rows.items())}


# ---------------------------------------------------------------------------------------------- helpers
def _stack_if_uniform(items: list) -> Any:
    # One array converts in one call; a list of small arrays costs one pyarrow conversion each.
    if (
        items
        and isinstance(items[0], np.ndarray)
        and all(isinstance(i, np.ndarray) and i.shape == items[0].shape for i in items)
    ):
        return np.stack(items)
    return items


def _recording_id(path: Path, case) -> str:
    # The viewer merges recordings with one id, so two runs' "episode_00000" must differ: the id is fixed
    # by the file and the case (deterministic), not by the name alone.
    key = str(Path(path).resolve()) + json.dumps(case.to_dict(), sort_keys=True)
    return str(uuid.uuid5(_ID_NAMESPACE, key))


def _geom_rgba(m, g: int) -> np.ndarray:
    mat = m.geom_matid[g]
    return m.mat_rgba[mat] if mat >= 0 else m.geom_rgba[g]


def _rgb(rgba, alpha: bool = False) -> tuple[int, ...]:
    c = tuple(int(round(255 * float(np.clip(v, 0.0, 1.0)))) for v in rgba)
    return c if alpha else c[:3]
