"""The background processes of a training run: errors as one line, death noticed, episodes a pure function
of their submission (the ground for the resume and determinism tests in test_training.py)."""

import functools
import os

import pytest
import torch

from saccl.agents.sac import make_actor
from saccl.training import make_config
from saccl.training.envs import make_env
from saccl.training.workers import CollectorProcess, WorkerError, _Worker


def test_a_failing_handler_is_one_line_naming_the_process():
    worker = _Worker("probe", dict, ())  # the handler is {}: calling it fails
    try:
        worker.send(1)
        with pytest.raises(WorkerError, match=r"^probe: TypeError: 'dict' object is not callable$"):
            worker.recv()
    finally:
        worker.close(wait_s=1.0)


def test_a_process_that_dies_is_noticed_with_its_exit_code():
    worker = _Worker("probe", functools.partial(functools.partial, os._exit), ())  # handler(n) = os._exit(n)
    try:
        worker.send(3)
        with pytest.raises(WorkerError, match=r"probe: the process died \(exit code 3\)"):
            worker.recv()
        with pytest.raises(WorkerError, match="probe"):
            worker.send(4)
    finally:
        worker.close(wait_s=1.0)


def test_an_episode_depends_only_on_its_submission(tiny, tmp_path):
    cfg = make_config(
        overrides={"scenario": str(tiny), "sac.random_steps": 0, "agent.hidden_sizes": [16, 16]}
    )
    env = make_env(cfg.scenario, cfg.env, seed=0)
    torch.manual_seed(0)
    actor = make_actor(cfg.agent, env.observation_spec["observation"], env.action_spec)
    keys = ["observation", "action", ("next", "observation"), ("next", "reward")]
    collectors = [CollectorProcess(cfg, keys, tmp_path, env_steps=0) for _ in range(2)]
    try:
        sub = [CollectorProcess.submission(k, actor, None) for k in (5, 6)]
        collectors[0].submit(sub[0])
        collectors[0].submit(sub[1])
        collectors[1].submit(sub[1])  # another process, another order
        a5, a6, b6 = collectors[0].next(), collectors[0].next(), collectors[1].next()
    finally:
        for c in collectors:
            c.close(episodes_done=0)
    assert a6.steps == b6.steps
    for key in ("observation", "action"):
        assert torch.equal(a6.transitions[key], b6.transitions[key])
    assert not torch.equal(a5.transitions["observation"][0], a6.transitions["observation"][0])


def _small(tiny, out, **extra):
    """test_training's quick-run overrides: validation every 3 of 9 episodes, no checkpoints."""
    from test_training import small

    over = {"eval.every_episodes": 3, "eval.min_train_success": 0.0, "log.tensorboard": False}
    return small(tiny, out, episodes=9, **{**over, "checkpoint.every_episodes": 0, **extra})


def _eval_rows(run_dir):
    import csv

    with open(run_dir / "metrics" / "eval.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k not in ("eval_s", "done_wall_s")} for r in csv.DictReader(f)]


def test_background_validation_gives_the_foreground_numbers(tiny, tmp_path):
    from saccl.training import train

    fg = train(make_config(overrides=_small(tiny, tmp_path, run_name="fg", **{"eval.background": False})))
    bg = train(make_config(overrides=_small(tiny, tmp_path, run_name="bg")))
    rows = _eval_rows(tmp_path / "bg")
    assert [int(r["episode"]) for r in rows] == [3, 6, 9]
    assert rows == _eval_rows(tmp_path / "fg")

    def plain(row):
        return {k: (None if v != v else v) for k, v in row.items() if k not in ("eval_s", "done_wall_s")}

    assert plain(fg["final_eval"]) == plain(bg["final_eval"])


def test_a_validation_is_skipped_while_training_success_is_below_the_floor(tiny, tmp_path, capsys):
    import csv

    from saccl.training import train

    train(make_config(overrides=_small(tiny, tmp_path, run_name="gate", **{"eval.min_train_success": 1.0})))
    with open(tmp_path / "gate" / "metrics" / "episodes.csv", newline="") as f:
        train_success = {int(r["episode"]): float(r["success_rate"]) for r in csv.DictReader(f)}
    validated = [int(r["episode"]) for r in _eval_rows(tmp_path / "gate")]
    skipped = [e for e in (3, 6) if e not in validated]
    assert validated[-1] == 9  # the final validation always runs
    assert all(train_success[e] >= 1.0 for e in validated[:-1])
    assert all(train_success[e] < 1.0 for e in skipped)
    out = capsys.readouterr().out
    assert all(f"eval @ episode {e}: skipped (training success" in out for e in skipped)
