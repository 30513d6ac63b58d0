"""Evaluation: metrics on hand-made cases with known answers, determinism, outputs, policies, recording."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from saccl.config import ConfigError
from saccl.evaluation.protocol import (
    EpisodeResult,
    EvalConfig,
    LoadedPolicy,
    Policy,
    evaluate,
    load_policy,
    run_episode,
    summarize,
)
from saccl.evaluation.reports import read_episodes_csv, write_report
from saccl.task.env import RadSearchEnv
from saccl.task.scenario import Case, CaseSource, Obstacle
from saccl.task.testset import GroupSpec, TestCase, TestSet, generate_testset, save_testset

ROOT = Path(__file__).resolve().parents[1]


def hand_case(source=(10.0, 9.0), start=(10.0, 2.0), max_steps=40, obstacles=()):
    return Case(
        arena=(20.0, 20.0),
        sources=(CaseSource(source, 5520.0),),
        background_cpm=20.0,
        start_xy=start,
        start_yaw=math.pi / 2,
        success_radius_m=0.5,
        max_steps=max_steps,
        dwell_s=1.0,
        obstacles=obstacles,
    )


class Constant:
    """Always the same direction (or standing still)."""

    def __init__(self, action):
        self.action = np.asarray(action, dtype=float)
        self.seeds = []

    def reset(self, seed):
        self.seeds.append(seed)

    def act(self, obs):
        return self.action


def hand_set():
    return TestSet(
        "hand",
        (
            TestCase("hand-still", "still", 11, hand_case(max_steps=12)),
            TestCase("hand-up", "up", 12, hand_case()),
            TestCase(
                "hand-wall",
                "up",
                13,
                hand_case(
                    source=(3.0, 12.0),
                    start=(3.0, 2.0),
                    max_steps=8,
                    obstacles=(Obstacle(center=(3.0, 4.0), size=(4.0, 1.0)),),
                ),
            ),
        ),
    )


# ---------------------------------------------------------------------------------------------- known answers
def test_standing_still_gives_the_exact_start_distance():
    ts = hand_set().subset([0])
    res = evaluate(Constant([0.0, 0.0]), ts, EvalConfig(progress=False))
    (ep,) = res.episodes
    assert not ep.success
    assert ep.steps == 12
    assert ep.path_length_m == pytest.approx(0.0, abs=1e-3)
    assert ep.final_error_m == pytest.approx(7.0, abs=1e-3)  # (10, 2) -> (10, 9)
    assert ep.min_error_m == pytest.approx(7.0, abs=1e-3)
    assert ep.collisions == 0
    assert ep.path_xy.shape == (13, 2)
    m = res.summary()[0]
    assert (m.success_rate, m.mean_error_m, m.median_error_m, m.mean_steps) == pytest.approx(
        (0.0, 7.0, 7.0, 12.0), abs=1e-3
    )
    assert math.isnan(m.mean_steps_success)


def test_driving_straight_at_the_source_succeeds_with_the_expected_path():
    ts = hand_set().subset([1])
    (ep,) = evaluate(Constant([0.0, 1.0]), ts, EvalConfig(progress=False)).episodes
    assert ep.success and ep.final_error_m <= 0.5
    # 7 m to go, stop within 0.5 m: about 6.5-7 m driven at up to 1 m/s, no contact.
    assert 6.4 <= ep.path_length_m <= 7.1
    assert ep.path_length_m == pytest.approx(7.0 - ep.final_error_m, abs=0.2)
    assert 7 <= ep.steps <= 10
    assert ep.collisions == 0
    assert ep.end_xy == pytest.approx(tuple(ep.path_xy[-1]))
    assert ep.episode_return > 0


def test_pushing_into_a_block_counts_collisions_every_step():
    ts = hand_set().subset([2])
    (ep,) = evaluate(Constant([0.0, 1.0]), ts, EvalConfig(progress=False)).episodes
    assert not ep.success and ep.steps == 8
    assert ep.collisions >= 6  # in contact from the second step on (the box's face is 1.5 m ahead)
    assert ep.end_xy[1] < 3.5 + 1e-6  # never through the box (its face is at y = 3.5)


def test_summarize_by_hand():
    def ep(case_id, ok, err, steps, group="g"):
        return EpisodeResult(
            case_id, group, 0, 0, ok, err, err, steps, 2.0 * steps, steps % 2, 1.0, (0, 0), (0, 0), (0, 0)
        )

    eps = [ep("a", True, 0.2, 10), ep("b", True, 0.4, 20), ep("c", False, 5.0, 150), ep("d", False, 9.4, 150)]
    m = summarize(eps, "g")
    assert m.n_cases == 4 and m.n_episodes == 4
    assert m.success_rate == 0.5
    assert m.mean_error_m == pytest.approx(15.0 / 4)
    assert m.median_error_m == pytest.approx(2.7)
    assert m.mean_steps == pytest.approx(82.5)
    assert m.mean_steps_success == pytest.approx(15.0)
    assert m.mean_path_length_m == pytest.approx(165.0)
    assert m.mean_collisions == pytest.approx(0.0)
    with pytest.raises(ValueError):
        summarize([], "g")


def test_summary_rows_per_group():
    res = evaluate(Constant([0.0, 1.0]), hand_set(), EvalConfig(progress=False))
    rows = res.summary()
    assert [r.group for r in rows] == ["all", "still", "up"]
    assert [r.n_cases for r in rows] == [3, 1, 2]
    # Driven straight up, "hand-still" (7 m, 12 steps) and "hand-up" succeed; "hand-wall" hits the box.
    assert [r.success_rate for r in rows] == pytest.approx([2 / 3, 1.0, 0.5])


# ---------------------------------------------------------------------------------------------- determinism
@pytest.fixture(scope="module")
def small():
    return generate_testset(
        "small",
        [GroupSpec("lo", 2, "unknown", {"max_steps": 40}), GroupSpec("hi", 1, "fixed", {"max_steps": 40})],
        3,
    )


@pytest.mark.parametrize("name", ["gradient", "random"])
def test_same_policy_and_test_set_give_identical_numbers(small, name):
    a = evaluate(load_policy(name), small, EvalConfig(progress=False))
    b = evaluate(load_policy(name), small, EvalConfig(progress=False))
    assert [e.row() for e in a.episodes] == [e.row() for e in b.episodes]
    # Order and subset do not matter: the last case alone gives the same episode.
    alone = evaluate(load_policy(name), small.subset([2]), EvalConfig(progress=False))
    assert alone.episodes[0].row() == a.episodes[2].row()


def test_noise_seeds_replicate_each_case(small):
    one = evaluate(load_policy("gradient"), small, EvalConfig(progress=False))
    three = evaluate(load_policy("gradient"), small, EvalConfig(noise_seeds=3, progress=False))
    assert len(three.episodes) == 9
    assert [e.replica for e in three.episodes[:3]] == [0, 1, 2]
    assert len({e.seed for e in three.episodes}) == 9
    for i in range(3):
        assert three.episodes[3 * i].row() == one.episodes[i].row()  # replica 0 = the plain run
    assert three.summary()[0].n_cases == 3 and three.summary()[0].n_episodes == 9
    with pytest.raises(ConfigError, match="noise_seeds"):
        EvalConfig(noise_seeds=0)


def test_policy_reset_gets_the_episode_seed(small):
    pol = Constant([1.0, 0.0])
    evaluate(pol, small.subset([0]), EvalConfig(noise_seeds=2, progress=False))
    assert pol.seeds[0] == small[0].seed and len(pol.seeds) == 2


def test_bad_actions_are_reported_with_the_case():
    with pytest.raises(ValueError, match="hand-up.*finite"):
        run_episode(RadSearchEnv("free"), Constant([np.nan, 0.0]), hand_set()[1])
    with pytest.raises(ValueError, match="hand-up"):
        run_episode(RadSearchEnv("free"), Constant([1.0, 0.0, 0.0]), hand_set()[1])


# ---------------------------------------------------------------------------------------------- outputs
def test_report_files(tmp_path, small):
    res = evaluate(load_policy("gradient"), small, EvalConfig(progress=False))
    files = write_report(res, tmp_path, plot_cases=[0, 2])
    for key in ("episodes", "summary_md", "summary_json", "paths", "sources"):
        assert files[key].is_file() and files[key].stat().st_size > 0
    rows = read_episodes_csv(files["episodes"])
    assert [r["case_id"] for r in rows] == [c.id for c in small]
    assert rows[0]["final_error_m"] == res.episodes[0].final_error_m  # full precision
    md = files["summary_md"].read_text()
    assert "| gradient | small | lo |" in md and "| gradient | small | all |" in md


def test_load_policy_errors():
    with pytest.raises(ConfigError, match="neither a baseline"):
        load_policy("no_such_thing")
    assert isinstance(load_policy("gradient").policy, Policy)


def test_evaluate_cli(tmp_path, small):
    ts_path = save_testset(small, tmp_path / "small.json")
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        str(ROOT / "eval" / "evaluate.py"),
        "gradient",
        str(ts_path),
        "--out",
        str(out),
        "--no-progress",
        "--plot-cases",
        "0,1",
    ]
    run = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, check=True)
    assert "episodes/s" in run.stdout
    assert {p.name for p in out.iterdir()} >= {
        "episodes.csv",
        "summary.md",
        "summary.json",
        "paths.png",
        "sources.png",
    }
    first = (out / "episodes.csv").read_text()
    subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, check=True)
    assert (out / "episodes.csv").read_text() == first  # deterministic across processes
    bad = subprocess.run(
        [sys.executable, str(ROOT / "eval" / "evaluate.py"), "gradient", str(tmp_path / "none.json")],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert bad.returncode == 2 and "no such file" in bad.stderr


# ---------------------------------------------------------------------------------------------- trained policies
def _save_policy(tmp_path, lstm):
    pytest.importorskip("saccl.training")
    import torch
    from torchrl.data import Bounded, Unbounded

    from saccl.agents.sac import make_actor
    from saccl.config import to_dict
    from saccl.evaluation.policy_file import POLICY_FORMAT
    from saccl.training import make_config
    from saccl.training.checkpoint import write_policy_file

    cfg = make_config(None, {"scenario": "free"}, variant="sac_lstm" if lstm else "saccl")
    obs_dim = 5 + cfg.env.observation.n_ranges + 3 * cfg.env.observation.history_steps
    torch.manual_seed(0)
    actor = make_actor(cfg.agent, Unbounded((obs_dim,)), Bounded(-1.0, 1.0, (2,)))
    run = tmp_path / ("lstm" if lstm else "mlp")
    run.mkdir()
    write_policy_file(
        {
            "format": POLICY_FORMAT,
            "actor": actor.state_dict(),
            "config": to_dict(cfg),
            "observation_dim": obs_dim,
            "action_dim": 2,
        },
        run / "policy.pt",
    )
    return run, cfg


@pytest.mark.parametrize("lstm", [False, True])
def test_trained_policy_adapter_is_deterministic_and_uses_the_saved_env_config(tmp_path, lstm):
    run, cfg = _save_policy(tmp_path, lstm)
    loaded = load_policy(run)
    assert isinstance(loaded, LoadedPolicy) and loaded.env_config == cfg.env
    assert loaded.name.startswith(cfg.variant)
    ts = hand_set().subset([1, 2])
    a = evaluate(loaded, ts, EvalConfig(progress=False))
    b = evaluate(load_policy(run), ts, EvalConfig(progress=False))
    assert [e.row() for e in a.episodes] == [e.row() for e in b.episodes]
    if lstm:  # the hidden state is carried: the same observation twice gives different actions
        pol = loaded.policy
        pol.reset(0)
        obs = RadSearchEnv("free", config=cfg.env).reset(seed=0, options={"case": ts[0].case})[0]
        first, second = pol.act(obs), pol.act(obs)
        assert not np.allclose(first, second)
        pol.reset(0)
        np.testing.assert_array_equal(pol.act(obs), first)


# ---------------------------------------------------------------------------------------------- recording
def test_record_writes_one_rrd_per_case_named_by_id(tmp_path):
    pytest.importorskip("saccl.review.recording")
    from saccl.review.envs import RecordingEnvs

    ts = hand_set().subset([0, 1])
    envs = RecordingEnvs(None, ts, record_dir=tmp_path / "rrd", record_frames_every=0)
    try:
        res = evaluate(Constant([0.0, 1.0]), ts, EvalConfig(noise_seeds=2, progress=False), env_for_case=envs)
    finally:
        envs.close()
    names = sorted(p.name for p in (tmp_path / "rrd").glob("*.rrd"))
    assert names == ["hand-still.rrd", "hand-still_r1.rrd", "hand-up.rrd", "hand-up_r1.rrd"]
    plain = evaluate(Constant([0.0, 1.0]), ts, EvalConfig(noise_seeds=2, progress=False))
    assert [e.row() for e in res.episodes] == [e.row() for e in plain.episodes]  # recording changes nothing


def test_video_flags_are_checked(tmp_path):
    from saccl.review.envs import RecordingEnvs

    ts = hand_set()
    with pytest.raises(ConfigError, match="outside"):
        RecordingEnvs(None, ts, video_dir=tmp_path, video_cases=[7])
    with pytest.raises(ConfigError, match="no video directory"):
        RecordingEnvs(None, ts, video_cases=[0])


def test_video_of_chosen_cases(tmp_path):
    pytest.importorskip("saccl.review.video")
    from saccl.review.envs import RecordingEnvs

    ts = hand_set().subset([0, 1])
    envs = RecordingEnvs(None, ts, video_dir=tmp_path / "vid", video_cases=[1], video_fps=4)
    try:
        evaluate(Constant([0.0, 1.0]), ts, EvalConfig(progress=False), env_for_case=envs)
    finally:
        envs.close()
    files = list((tmp_path / "vid").iterdir())
    assert len(files) == 1 and files[0].name.startswith("hand-up")
