"""Recording overhead: ms per env step with and without rerun recording, camera frames and videos.

    MUJOCO_GL=egl python bench/bench_recording.py [--episodes 3] [--scenario unknown] [--split]

Each variant runs the same seeded episodes with the same random actions, whole (reset, every step, and
the end, where a recording is flushed and its file closed). "off" is a RerunRecorder that
records no episode (``record_every`` larger than the run): what a training run pays when recording is
on but this episode is not recorded. The bare env is the baseline; an env that is not wrapped pays
nothing at all. Timings are wall clock in one process, episodes interleaved across variants; the
overhead column is the median over episodes of (variant - baseline) per step.

``--split`` times the parts of a frame and of a row instead: a top-down render at 480 x 480 and at
240 x 240 and its JPEG encoding (``rr.Image.compress``), each the median of 50 calls; one ``rr.log`` of a
scalar into an in-memory stream, as the recorder's does without wall-clock time (median of 1000), and one
``rr.send_columns`` of 50 such rows, the recorder's way (median of 50).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from saccl.review.recording import RecordingConfig, RerunRecorder  # noqa: E402
from saccl.review.video import VideoRecorder  # noqa: E402
from saccl.safeio import CliParser, float_in, int_in, run_cli  # noqa: E402,F401
from saccl.task.env import RadSearchEnv  # noqa: E402


def not_recording(env, out: Path):
    env = RerunRecorder(env, out, record_every=10**9)
    env.reset(seed=0)  # episode 0 is recorded (0, N, 2N, ...); the timed ones are not
    return env


def variants() -> dict:
    def rec(**kw):
        return lambda env, out: RerunRecorder(env, out, config=RecordingConfig(**kw))

    return {
        "bare env": lambda env, out: env,
        "recorder, episode not recorded": not_recording,
        "recorded, no frames": rec(frames_every=0),
        "recorded, top-down every 5th step": rec(frames_every=5),
        "recorded, top-down every step": rec(frames_every=1),
        "recorded, top-down + chase every step": rec(frames_every=1, chase_camera=True),
        "GIF video (VideoRecorder)": lambda env, out: VideoRecorder(env, out, fmt="gif"),
    }


def time_episode(env, actions: np.ndarray, seed: int) -> tuple[float, int]:
    """Wall time (s) and steps of one whole episode: reset, steps until it ends, and its end."""
    t = time.perf_counter()
    env.reset(seed=seed)
    n = 0
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        n += 1
        if term or trunc:
            break
    return time.perf_counter() - t, n


def _median_ms(call, n: int = 50) -> float:
    times = []
    for _ in range(n):
        t = time.perf_counter()
        call()
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1e3


def split(scenario: str) -> None:
    import rerun as rr

    from saccl.sim.rendering import make_renderer

    env = RadSearchEnv(scenario)
    env.reset(seed=0)
    model, data = env.unwrapped.world.model, env.unwrapped.world.data
    for size in (480, 240):
        r = make_renderer(model, size, size)
        frame = r.render_topdown(data)
        render = _median_ms(lambda r=r: r.render_topdown(data))
        jpeg = _median_ms(lambda f=frame: rr.Image(f).compress(75))
        print(f"top-down {size}x{size}: render {render:.2f} ms, JPEG 75 {jpeg:.2f} ms")
        r.close()
    rec = rr.RecordingStream("bench", send_properties=False)
    rec.set_log_time_enabled(False)
    rec.memory_recording()
    rec.set_time("step", sequence=0)
    log = _median_ms(lambda: rr.log("x", rr.Scalars(1.0), recording=rec), n=1000)
    steps, values = np.arange(50), np.zeros(50)

    def block():
        rec.send_columns(
            "y", indexes=[rr.TimeColumn("step", sequence=steps)], columns=rr.Scalars.columns(scalars=values)
        )

    print(
        f"one rr.log of a scalar: {log * 1e3:.0f} us; one send_columns of 50 rows: {_median_ms(block) * 1e3:.0f} us"
    )
    env.close()


def main() -> None:
    ap = CliParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int_in(1), default=3)
    ap.add_argument("--scenario", default="unknown")
    ap.add_argument("--split", action="store_true", help="time a frame's render and JPEG, and one rr.log")
    args = ap.parse_args()
    print(f"{platform.processor() or platform.machine()}, MUJOCO_GL={os.environ.get('MUJOCO_GL')}")
    if args.split:
        split(args.scenario)
        return
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        dirs = {name: Path(tmp) / f"v{i}" for i, name in enumerate(variants())}
        envs = {name: make(RadSearchEnv(args.scenario), dirs[name]) for name, make in variants().items()}
        per_step: dict[str, list[float]] = {name: [] for name in envs}
        steps = 0
        for ep in range(args.episodes):
            actions = rng.uniform(-1, 1, size=(1000, 2)).astype(np.float32)
            for name, env in envs.items():  # interleaved, so that noise hits every variant alike
                t, n = time_episode(env, actions, seed=100 + ep)
                per_step[name].append(t / n)
            steps += n
        for env in envs.values():
            env.close()
        sizes = {n: sum(f.stat().st_size for f in d.iterdir()) for n, d in dirs.items() if d.is_dir()}
        sizes.pop("recorder, episode not recorded", None)  # only its untimed episode 0

    print(f"{args.scenario}, {args.episodes} episodes, {steps} steps, 480x480 frames, JPEG 75")
    base = per_step["bare env"]
    print(f"{'variant':40s} {'ms/step':>8s} {'overhead ms/step':>17s} {'file kB/step':>13s}")
    for name, ts in per_step.items():
        over = statistics.median(t - b for t, b in zip(ts, base, strict=True)) * 1e3
        size = f"{sizes[name] / steps / 1e3:13.1f}" if name in sizes else ""
        print(
            f"{name:40s} {statistics.median(ts) * 1e3:8.2f} {'' if name == 'bare env' else f'{over:17.2f}'} {size}"
        )


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
