"""Regenerates the images in docs/img/ (run from the repository root, MUJOCO_GL=egl).

    MUJOCO_GL=egl python docs/img/make_images.py            # montage only
    MUJOCO_GL=egl python docs/img/make_images.py --viewer   # also the rerun viewer screenshot

The episode is a noisy homing policy (not an agent) in the "unknown" scenario, so the pictures show
obstacles of both kinds, a path with detours and a success. The screenshot runs the rerun viewer
headless (``rerun --headless``, Vulkan on Mesa llvmpipe) and asks it for a screenshot over its local
gRPC port once the start-up notices have faded.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import imageio.v3 as iio  # noqa: E402
import numpy as np  # noqa: E402

from saccl.review.recording import RecordingConfig, RerunRecorder  # noqa: E402
from saccl.review.video import VideoRecorder  # noqa: E402
from saccl.task.env import RadSearchEnv  # noqa: E402

HERE = Path(__file__).resolve().parent
SEED = 4


def run_episode(out_dir: Path) -> tuple[Path, list[np.ndarray]]:
    env = RadSearchEnv("unknown")
    env = VideoRecorder(env, out_dir, fps=4, fmt="gif", size=(320, 320), keep_frames=True)
    env = RerunRecorder(
        env, out_dir, config=RecordingConfig(chase_camera=True), name_fn=lambda i, e: "review_example"
    )
    rng = np.random.default_rng(SEED)
    _, info = env.reset(seed=SEED)
    case = env.unwrapped.case
    done = False
    while not done:
        x, y, _ = info["pose"]
        home = np.array(case.source_xy) - (x, y)
        action = home / (np.linalg.norm(home) + 1e-9) + rng.normal(0.0, 1.2, 2)
        _, _, terminated, truncated, info = env.step(np.clip(action, -1, 1))
        done = terminated or truncated
    frames = env.env.last_frames  # the VideoRecorder is one level down
    env.close()
    print(f"episode: {info['steps']} steps, success={info['is_success']}, {env.last_recording_path}")
    return env.last_recording_path, frames


def montage(frames: list[np.ndarray], n: int = 6) -> np.ndarray:
    picks = np.linspace(0, len(frames) - 1, n).round().astype(int)
    tiles = [frames[i] for i in picks]
    h, w, _ = tiles[0].shape
    cols = 3
    rows = (n + cols - 1) // cols
    pad = 6
    out = np.full((rows * h + (rows + 1) * pad, cols * w + (cols + 1) * pad, 3), 255, np.uint8)
    for k, t in enumerate(tiles):
        r, c = divmod(k, cols)
        out[pad + r * (h + pad) : pad + r * (h + pad) + h, pad + c * (w + pad) : pad + c * (w + pad) + w] = t
    return out


def viewer_screenshot(rrd: Path, png: Path, size: str = "1600x900", settle_s: float = 20.0) -> None:
    import rerun_cli  # the viewer binary that the `rerun` launcher script runs
    from rerun.experimental import ViewerClient

    rerun = Path(rerun_cli.__file__).with_name("rerun")
    env = dict(os.environ, XDG_RUNTIME_DIR=tempfile.mkdtemp(), RERUN_ANALYTICS="0")
    # Its own session, so that stopping it stops anything it started. A viewer already listening on the
    # gRPC port would take the file over instead: run this with no rerun viewer open.
    proc = subprocess.Popen(
        [str(rerun), "--headless", "--window-size", size, str(rrd)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        time.sleep(settle_s)  # load the file and let the start-up notices fade
        ViewerClient().save_screenshot(str(png))
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--viewer", action="store_true", help="also take the rerun viewer screenshot")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        rrd, frames = run_episode(Path(tmp))
        iio.imwrite(HERE / "topdown_montage.png", montage(frames))
        if args.viewer:
            viewer_screenshot(rrd, HERE / "rerun_viewer.png")
    print("wrote", *sorted(p.name for p in HERE.glob("*.png")))


if __name__ == "__main__":
    main()
