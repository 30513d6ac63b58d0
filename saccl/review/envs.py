"""The ``env_for_case`` of an evaluation that records: ``.rrd`` recordings and videos of chosen cases."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from saccl.config import ConfigError
from saccl.review.recording import RecordingConfig, RerunRecorder
from saccl.review.video import VideoRecorder
from saccl.task.catalog import replay_scenario
from saccl.task.env import EnvConfig, RadSearchEnv
from saccl.task.testset import TestCase, TestSet

__all__ = ["RecordingEnvs"]


class RecordingEnvs:
    """An ``env_for_case`` that writes one Rerun ``.rrd`` per case into ``record_dir`` (named by the case
    id; replicas beyond the first get ``_r<k>``) and videos of the chosen case indices into ``video_dir``.

    Call ``close()`` at the end (it finishes the files).

    Raises:
        ConfigError: a video case index outside the test set, or video cases without a video directory.
    """

    def __init__(
        self,
        env_config: EnvConfig | None,
        testset: TestSet,
        *,
        record_dir: str | Path | None = None,
        record_frames_every: int = 1,
        video_dir: str | Path | None = None,
        video_cases: Iterable[int] = (),
        video_fps: int = 4,
        video_format: str = "gif",
    ) -> None:
        self.video_cases = {int(i) for i in video_cases}
        bad = sorted(i for i in self.video_cases if not 0 <= i < len(testset))
        if bad:
            raise ConfigError(f"video case indices {bad} outside [0, {len(testset)})", "video_cases")
        if self.video_cases and video_dir is None:
            raise ConfigError("video cases given but no video directory", "video_cases")
        if video_dir is not None and not self.video_cases:
            raise ConfigError("a video directory needs --video-cases (e.g. 0,3,7)", "video_cases")
        self._record_dir = record_dir
        self._frames_every = record_frames_every
        self._current = ""
        # the cases bring everything but how many sources one may hold
        site = replay_scenario(testset.several_sources)
        self.plain = self._wrap_record(RadSearchEnv(site, config=env_config or EnvConfig()))
        self.video: Any = None
        if self.video_cases:
            self.video = VideoRecorder(
                self._wrap_record(
                    RadSearchEnv(site, config=env_config or EnvConfig(), render_mode="rgb_array")
                ),
                str(video_dir),
                fps=video_fps,
                fmt=video_format,
                record_every=1,
                name_fn=self._name,
            )

    def _name(self, _i: int, _env: Any) -> str:
        return self._current

    def _wrap_record(self, env: Any) -> Any:
        if self._record_dir is None:
            return env
        return RerunRecorder(
            env,
            str(self._record_dir),
            config=RecordingConfig(frames_every=self._frames_every),
            record_every=1,
            name_fn=self._name,
        )

    def __call__(self, i: int, entry: TestCase, replica: int) -> Any:
        self._current = entry.id if replica == 0 else f"{entry.id}_r{replica}"
        return self.video if i in self.video_cases else self.plain

    def close(self) -> None:
        for env in (self.plain, self.video):
            if env is not None:
                env.close()
