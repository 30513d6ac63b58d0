"""Training with experience from Ray workers (``collector.kind = "ray"``): transitions from 2 workers arrive in
the replay buffer, the run completes, resumes and completes again; the default stays the local loop."""

from __future__ import annotations

import csv

import pytest
import torch

from saccl.config import ConfigError
from saccl.training import load_run_config, make_config, train
from saccl.training.checkpoint import latest_checkpoint


def small(tiny, out, **extra) -> dict:
    return {
        "scenario": str(tiny),
        "out_dir": str(out),
        "threads": 1,
        "variant": "sac",
        "agent.hidden_sizes": [16, 16],
        "sac.batch_size": 32,
        "sac.random_steps": 20,
        "sac.learning_starts": 20,
        "replay.capacity": 5000,
        "eval.n_cases": 2,
        "eval.every_episodes": 3,
        "eval.target_success": None,
        "log.progress": False,
        "log.tensorboard": False,
        "checkpoint.every_episodes": 2,
        "curriculum.episodes_per_region": 3,
        **extra,
    }


def test_collector_defaults_to_the_collector_process_and_checks_its_fields():
    cfg = make_config()
    assert cfg.collector.kind == "process" and cfg.collector.num_workers == 2
    with pytest.raises(ConfigError, match="collector.kind"):
        make_config(overrides={"collector.kind": "threads"})
    with pytest.raises(ConfigError, match="collector.num_workers"):
        make_config(overrides={"collector.num_workers": 0})


@pytest.mark.slow
def test_two_ray_workers_feed_the_buffer_and_the_run_resumes(tiny, tmp_path):
    ray = pytest.importorskip("ray")
    over = small(tiny, tmp_path, episodes=4, run_name="ray2", **{"collector.kind": "ray"})
    summary = train(make_config(overrides=over))
    assert not ray.is_initialized()  # the local Ray the run started is shut down
    run = tmp_path / "ray2"
    assert summary["episodes"] == 4 and summary["stop_reason"] == "budget"
    assert summary["updates"] > 0 and summary["env_steps"] >= 4
    replay = torch.load(latest_checkpoint(run) / "replay.pt", weights_only=True)
    assert replay["len"] == summary["env_steps"]  # every collected transition is in the buffer, once
    with open(run / "metrics" / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["episode"]) for r in rows] == list(range(1, 5))
    assert sum(int(r["steps"]) for r in rows) == summary["env_steps"]

    resumed = train(load_run_config(run, {"episodes": 6}), resume=run)
    assert resumed["episodes"] == 6 and resumed["stop_reason"] == "budget"
    assert resumed["env_steps"] > summary["env_steps"] and resumed["updates"] > summary["updates"]
    with open(run / "metrics" / "episodes.csv", newline="") as f:
        assert [int(r["episode"]) for r in csv.DictReader(f)] == list(range(1, 7))
    assert (run / "policy.pt").is_file()
