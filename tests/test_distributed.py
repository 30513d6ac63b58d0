"""Distributed evaluation on a small local Ray cluster: the same episodes, rows, summary and recordings as a
serial run, and no case lost or counted twice when a worker is killed in the middle."""

from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from saccl.evaluation.distributed import RayEvalPool, evaluate_distributed, init_ray  # noqa: E402
from saccl.evaluation.protocol import EvalConfig, evaluate, load_policy  # noqa: E402
from saccl.task.testset import load_testset  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def cluster():
    started = init_ray(None, num_cpus=2)  # two workers: this machine's cores
    yield
    if started:
        ray.shutdown()


def rows(result_or_episodes):
    """The CSV rows as text (NaN != NaN, so rows are compared by their repr)."""
    episodes = getattr(result_or_episodes, "episodes", result_or_episodes)
    return [repr(e.row()) for e in episodes]


def test_same_episodes_as_serial_with_replicas(cluster):
    testset = load_testset("fixed").subset(range(3))
    config = EvalConfig(noise_seeds=2, progress=False)
    serial = evaluate(load_policy("random", seed=3), testset, config)
    seen = []
    ray_result = evaluate_distributed(
        "random", testset, config, num_workers=2, seed=3, on_case=lambda i, _eps: seen.append(i)
    )
    assert sorted(seen) == list(range(3))
    assert rows(ray_result) == rows(serial)  # same rows, same order (replicas inside their case)
    assert repr(ray_result.summary()) == repr(serial.summary())
    assert ray_result.policy == serial.policy == "random"


def test_killed_workers_are_replaced_and_no_case_is_lost_or_doubled(cluster):
    """A worker SIGKILLed in the middle of a case, then one ``ray.kill``-ed in the middle of a case."""
    testset = load_testset("fixed").subset(range(6))
    config = EvalConfig(progress=False, observer=False)
    pool = RayEvalPool("gradient", testset, config, num_workers=2)
    old_pids = ray.get([a.pid.remote() for a in pool.actors])
    kills = []

    def on_case(index, episodes):
        busy = pool.busy()  # workers in the middle of a case
        if busy and not kills:
            os.kill(old_pids[busy[0]], signal.SIGKILL)  # Ray restarts the actor and reruns its case
            kills.append((busy[0], "SIGKILL"))
        elif busy and len(kills) == 1:
            ray.kill(pool.actors[busy[-1]], no_restart=False)  # maybe the restarted one, again
            kills.append((busy[-1], "ray.kill"))

    try:
        episodes = pool.run(on_case)
        new_pids = ray.get([a.pid.remote() for a in pool.actors])
    finally:
        pool.close()
    assert [how for _, how in kills] == ["SIGKILL", "ray.kill"]
    for k, _ in kills:
        assert new_pids[k] != old_pids[k]  # replaced
    assert [e.case_id for e in episodes] == [c.id for c in testset]  # each case once, in order
    serial = evaluate(load_policy("gradient"), testset, config)
    assert rows(episodes) == rows(serial)


def test_cli_ray_writes_the_serial_files(cluster, tmp_path):
    """``eval/evaluate.py --ray`` (on the running cluster) against the serial command: CSV, summaries and
    recordings identical (only the wall time differs)."""
    sys.path.insert(0, str(ROOT / "eval"))
    import evaluate as cli

    from saccl.review.recording import read_recording

    common = [
        "gradient",
        "fixed",
        "--cases",
        "4,1",
        "--no-progress",
        "--no-plots",
        "--record-frames-every",
        "0",
    ]
    outs = {}
    for mode, extra in (("serial", []), ("ray", ["--ray", "--ray-workers", "2"])):
        out = tmp_path / mode
        argv = [*common, "--out", str(out / "report"), "--record", str(out / "rrd"), *extra]
        assert cli.main(argv) == 0
        outs[mode] = out
    a, b = outs["serial"], outs["ray"]
    for name in ("episodes.csv", "summary.md"):
        assert (a / "report" / name).read_text() == (b / "report" / name).read_text(), name
    ja, jb = (json.loads((o / "report" / "summary.json").read_text()) for o in (a, b))
    ja.pop("wall_time_s"), jb.pop("wall_time_s")
    assert ja == jb
    files = sorted(p.name for p in (a / "rrd").iterdir())
    assert files == sorted(p.name for p in (b / "rrd").iterdir()) and len(files) == 2
    for name in files:
        assert read_recording(a / "rrd" / name) == read_recording(b / "rrd" / name), name
