"""Episode videos (GIF or MP4) of the top-down camera, written with imageio.

``VideoRecorder`` wraps a ``RadSearchEnv`` (any wrapper stack around one) and writes one video per recorded
episode: a frame after reset and one after every step, with the path so far drawn in. GIF needs only
Pillow (an imageio dependency); MP4 needs the ``imageio-ffmpeg`` package, which brings its own ffmpeg.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import imageio.v2 as iio2
import imageio.v3 as iio
import numpy as np

from saccl.sim.rendering import WorldRenderer, make_renderer

__all__ = ["VIDEO_FORMATS", "VideoRecorder", "mp4_available", "write_video"]

VIDEO_FORMATS = ("gif", "mp4")
_MP4_HELP = "MP4 needs the imageio-ffmpeg package ('pip install imageio-ffmpeg'); GIF works without it"


def mp4_available() -> bool:
    """Whether MP4 can be written here (``imageio-ffmpeg`` is installed)."""
    return importlib.util.find_spec("imageio_ffmpeg") is not None


def _check_format(fmt: str) -> str:
    fmt = str(fmt).lower().lstrip(".")
    if fmt not in VIDEO_FORMATS:
        raise ValueError(f"video format must be one of {VIDEO_FORMATS}, got {fmt!r}")
    if fmt == "mp4" and not mp4_available():
        raise ImportError(_MP4_HELP)
    return fmt


def write_video(path: str | Path, frames: Sequence[np.ndarray], fps: float = 4.0) -> Path:
    """Write RGB uint8 frames (H, W, 3) to ``path``; the suffix (``.gif`` or ``.mp4``) picks the format."""
    path = Path(path)
    fmt = _check_format(path.suffix)
    if not len(frames):
        raise ValueError("no frames to write")
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "gif":
        # Pillow takes the frame time in ms (rounded to 10 ms by the format); loop=0 repeats forever.
        iio.imwrite(path, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
    else:
        with _Mp4Writer(path, fps) as w:
            for f in frames:
                w.append(f)
    return path


class _Mp4Writer:
    """Streams frames to ffmpeg (H.264, yuv420p so that browsers and players open it)."""

    def __init__(self, path: Path, fps: float) -> None:
        # macro_block_size=2: keep the size unless it is odd (H.264 needs even sides).
        self._w = iio2.get_writer(
            path,
            format="FFMPEG",
            mode="I",
            fps=fps,
            codec="libx264",
            pixelformat="yuv420p",
            macro_block_size=2,
        )

    def append(self, frame: np.ndarray) -> None:
        self._w.append_data(frame)

    def close(self) -> None:
        self._w.close()

    def __enter__(self) -> _Mp4Writer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class VideoRecorder(gym.Wrapper):
    """Writes ``out_dir / f"{name}.{fmt}"`` for every ``record_every``-th episode (the 0th, the Nth, ...).

    Args:
        env: a ``RadSearchEnv`` or a wrapper around one.
        out_dir: where videos go (created).
        fps: frames per second of the video; one frame is one env step (1 s of sim time by default).
        fmt: ``"gif"`` or ``"mp4"`` (MP4 needs ``imageio-ffmpeg``; checked here, not at the episode's end).
        record_every: record episodes 0, N, 2N, ... (counted in resets).
        name_fn: ``name_fn(episode_index, env) -> str``, called after the reset; default ``episode_{i:05d}``.
        size: (height, width) of the frames, px (at most the model's 640 x 640 offscreen buffer).
        trail: draw the path so far.
        camera: ``"topdown"`` or ``"chase"``.
        keep_frames: keep the last episode's frames in ``last_frames`` (for montages and tests).

    ``last_video_path`` is the file of the last finished episode. An episode cut short by ``reset()`` or
    ``close()`` is written too. GIF frames are held in memory until the episode ends (about 0.7 MB per
    480 x 480 frame); MP4 frames are streamed to ffmpeg.
    """

    def __init__(
        self,
        env: gym.Env,
        out_dir: str | Path,
        fps: float = 4,
        fmt: str = "gif",
        record_every: int = 1,
        name_fn: Callable[[int, gym.Env], str] | None = None,
        size: tuple[int, int] = (480, 480),
        trail: bool = True,
        camera: str = "topdown",
        keep_frames: bool = False,
    ) -> None:
        super().__init__(env)
        self.fmt = _check_format(fmt)
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
            raise ValueError(f"record_every must be an int >= 1, got {record_every!r}")
        if camera not in ("topdown", "chase"):
            raise ValueError(f"camera must be 'topdown' or 'chase', got {camera!r}")
        h, w = (int(v) for v in size)
        self.out_dir = Path(out_dir)
        self.fps = float(fps)
        self.record_every = record_every
        self.name_fn = name_fn
        self.size = (h, w)
        self.trail = trail
        self.camera = camera
        self.keep_frames = keep_frames
        self.episode_index = -1
        self.last_video_path: Path | None = None
        self.last_frames: list[np.ndarray] = []
        self.video_paths: list[Path] = []
        self._renderer: WorldRenderer | None = None
        self._recording = False
        self._frames: list[np.ndarray] = []
        self._mp4: _Mp4Writer | None = None
        self._path_xy: list[tuple[float, float]] = []
        self._out: Path | None = None

    @property
    def recording(self) -> bool:
        return self._recording

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if self._recording:
            self._finish()
        obs, info = self.env.reset(seed=seed, options=options)
        self.episode_index += 1
        if self.episode_index % self.record_every == 0:
            self._start(info)
        return obs, info

    def step(self, action):
        out = self.env.step(action)
        if self._recording:
            info = out[4]
            self._add_frame(info)
            if out[2] or out[3]:
                self._finish()
        return out

    def close(self) -> None:
        if self._recording:
            self._finish()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()

    # -------------------------------------------------------------------------------- internals
    def _start(self, info: dict[str, Any]) -> None:
        name = (
            self.name_fn(self.episode_index, self.env)
            if self.name_fn
            else f"episode_{self.episode_index:05d}"
        )
        if not isinstance(name, str) or not name or "/" in name or "\\" in name or name in (".", ".."):
            raise ValueError(
                f"a video name must be a non-empty file name without path separators, got {name!r}"
            )
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._out = self.out_dir / f"{name}.{self.fmt}"
        model = self.env.unwrapped.world.model
        if self._renderer is not None and self._renderer.model is not model:  # the env rebuilt its world
            self._renderer.close()
            self._renderer = None
        if self._renderer is None:
            self._renderer = make_renderer(model, height=self.size[0], width=self.size[1])
        self._frames = []
        self._path_xy = []
        self._mp4 = _Mp4Writer(self._out, self.fps) if self.fmt == "mp4" else None
        self._recording = True
        self._add_frame(info)

    def _add_frame(self, info: dict[str, Any]) -> None:
        x, y, _ = info["pose"]
        self._path_xy.append((float(x), float(y)))
        data = self.env.unwrapped.world.data
        trail = self._path_xy if self.trail else None
        r = self._renderer
        frame = (
            r.render_topdown(data, trail_m=trail)
            if self.camera == "topdown"
            else r.render_chase(data, trail_m=trail)
        )
        if self._mp4 is not None:
            self._mp4.append(frame)
        if self._mp4 is None or self.keep_frames:
            self._frames.append(frame)

    def _finish(self) -> None:
        self._recording = False
        if self._mp4 is not None:
            self._mp4.close()
            self._mp4 = None
        else:
            write_video(self._out, self._frames, self.fps)
        self.last_video_path = self._out
        self.video_paths.append(self._out)
        self.last_frames = self._frames if self.keep_frames else []
        self._frames = []
