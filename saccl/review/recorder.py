"""The skeleton of an episode recorder: a gymnasium wrapper that counts episodes, picks which to record,
names their files and finishes them. ``RerunRecorder`` (``.rrd``) and ``VideoRecorder`` (GIF/MP4) build on it;
``saccl.review.envs.RecordingEnvs`` routes an evaluation's cases through them.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym

from saccl.sim.rendering import WorldRenderer, make_renderer

__all__ = ["EpisodeRecorder"]


class EpisodeRecorder(gym.Wrapper):
    """Records every ``record_every``-th episode (the 0th, the Nth, ..., counted in resets).

    A recorded episode is named ``name_fn(episode_index, env)`` (called after the env's reset, so
    ``env.unwrapped.case`` is the new case) or ``episode_{i:05d}``; a name must be a plain file name. Its
    recording is finished when the episode terminates or truncates, at the next ``reset()`` or at
    ``close()`` (both "cut short"). ``last_path`` is the file of the last finished recording, ``paths`` all
    of them in order. Episodes that are not recorded cost one test per step.

    A subclass writes ``_begin(name, info)``, ``_record(action, step_result)`` and ``_end() -> Path``, and
    may override ``_cut_short(why)`` (before an unfinished recording ends) and ``_close_files()``.
    """

    kind = "recording"
    """What the recorder writes, for error messages."""

    def __init__(
        self,
        env: gym.Env,
        out_dir: str | Path,
        record_every: int = 1,
        name_fn: Callable[[int, gym.Env], str] | None = None,
    ) -> None:
        super().__init__(env)
        if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
            raise ValueError(f"record_every must be an int >= 1, got {record_every!r}")
        self.out_dir = Path(out_dir)
        self.record_every = record_every
        self.name_fn = name_fn
        self.episode_index = -1  # of the current episode; the first reset makes it 0
        self.last_path: Path | None = None
        self.paths: list[Path] = []
        self._active = False
        self._renderer: WorldRenderer | None = None

    @property
    def recording(self) -> bool:
        """Whether the current episode is being recorded."""
        return self._active

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if self._active:
            self._cut_short("episode cut short: reset() before it ended")
            self._finish()
        obs, info = self.env.reset(seed=seed, options=options)
        self.episode_index += 1
        if self.episode_index % self.record_every == 0:
            self._begin(self._episode_name(), info)
            self._active = True
        return obs, info

    def step(self, action):
        out = self.env.step(action)
        if self._active:
            self._record(action, out)
            if out[2] or out[3]:
                self._finish()
        return out

    def close(self) -> None:
        if self._active:
            self._cut_short("recording closed before the episode ended")
            self._finish()
        self._close_files()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()

    # -------------------------------------------------------------------------------- for subclasses
    def _cut_short(self, why: str) -> None:
        """Called before a recording whose episode has not ended is finished."""

    def _close_files(self) -> None:
        """Called by ``close()`` after the last recording is finished."""

    def _renderer_for(self, size: tuple[int, int]) -> WorldRenderer:
        """A renderer of the env's current model (the env builds a new model when the arena or the obstacle
        count outgrows the old one), kept between episodes; ``size`` = (height, width), px."""
        model = self.env.unwrapped.world.model
        if self._renderer is not None and self._renderer.model is not model:
            self._renderer.close()
            self._renderer = None
        if self._renderer is None:
            self._renderer = make_renderer(model, height=size[0], width=size[1])
        return self._renderer

    # -------------------------------------------------------------------------------- internals
    def _episode_name(self) -> str:
        i = self.episode_index
        return check_name(self.name_fn(i, self.env) if self.name_fn else f"episode_{i:05d}", self.kind)

    def _finish(self) -> None:
        self._active = False
        path = self._end()
        self.last_path = path
        if path not in self.paths:
            self.paths.append(path)


def check_name(name: Any, kind: str = "recording") -> str:
    """``name`` if it is a non-empty file name without path separators (and not ``.`` or ``..``)."""
    if not isinstance(name, str) or not name or name in (".", "..") or "/" in name or "\\" in name:
        raise ValueError(f"a {kind} name must be a non-empty file name without path separators, got {name!r}")
    return name


# ---------------------------------------------------------------------------------------------- per case
