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

from saccl.review.recorder import EpisodeRecorder
from saccl.safeio import atomic_path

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
    with atomic_path(path) as tmp:  # a failed write (a full disk) leaves no partial video
        if fmt == "gif":
            # Pillow takes the frame time in ms (rounded to 10 ms by the format); loop=0 repeats forever.
            # Encoded in memory: a failed write to a file of Pillow's also fails again at exit, as a traceback.
            data = iio.imwrite("<bytes>", np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
            tmp.write_bytes(data)
        else:
            with _Mp4Writer(tmp, fps) as w:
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


class VideoRecorder(EpisodeRecorder):
    """Writes ``out_dir / f"{name}.{fmt}"`` for every ``record_every``-th episode (``EpisodeRecorder``).

    Args:
        env: a ``RadSearchEnv`` or a wrapper around one.
        out_dir: where videos go (created).
        fps: frames per second of the video; one frame is one env step (1 s of sim time by default).
        fmt: ``"gif"`` or ``"mp4"`` (MP4 needs ``imageio-ffmpeg``; checked here, not at the episode's end).
        record_every, name_fn: as in ``EpisodeRecorder``.
        size: (height, width) of the frames, px (at most the model's 640 x 640 offscreen buffer).
        trail: draw the path so far.
        camera: ``"topdown"`` or ``"chase"``.
        keep_frames: keep the last episode's frames in ``last_frames`` (for montages and tests).

    ``last_video_path`` is the file of the last finished episode. An episode cut short by ``reset()`` or
    ``close()`` is written too (``saccl.review.recorder.EpisodeRecorder``). GIF frames are held in memory
    until the episode ends (about 0.7 MB per 480 x 480 frame); MP4 frames are streamed to ffmpeg.
    """

    kind = "video"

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
        self.fmt = _check_format(fmt)
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        super().__init__(env, out_dir, record_every, name_fn)
        if camera not in ("topdown", "chase"):
            raise ValueError(f"camera must be 'topdown' or 'chase', got {camera!r}")
        h, w = (int(v) for v in size)
        self.fps = float(fps)
        self.size = (h, w)
        self.trail = trail
        self.camera = camera
        self.keep_frames = keep_frames
        self.last_frames: list[np.ndarray] = []
        self._frames: list[np.ndarray] = []
        self._mp4: _Mp4Writer | None = None
        self._path_xy: list[tuple[float, float]] = []
        self._out: Path | None = None

    @property
    def last_video_path(self) -> Path | None:
        return self.last_path

    # -------------------------------------------------------------------------------- internals
    def _begin(self, name: str, info: dict[str, Any]) -> None:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._out = self.out_dir / f"{name}.{self.fmt}"
        self._renderer_for(self.size)
        self._frames = []
        self._path_xy = []
        self._mp4 = _Mp4Writer(self._out, self.fps) if self.fmt == "mp4" else None
        self._add_frame(info)

    def _record(self, action: Any, step_result: tuple) -> None:
        self._add_frame(step_result[4])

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

    def _end(self) -> Path:
        if self._mp4 is not None:
            self._mp4.close()
            self._mp4 = None
        else:
            write_video(self._out, self._frames, self.fps)
        self.last_frames = self._frames if self.keep_frames else []
        self._frames = []
        return self._out
