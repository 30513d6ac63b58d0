"""Guided exploration: the schedule, the actions, and its place in the training loop."""

import csv
from pathlib import Path

import numpy as np
import pytest
import torch
from test_training import small  # the training tests' quick-run overrides

from saccl.config import ConfigError
from saccl.task.env import EnvConfig, RadSearchEnv
from saccl.training import load_run_config, make_config, train
from saccl.training.checkpoint import latest_checkpoint, load_state
from saccl.training.guide import Guide, GuideConfig


def test_probability_falls_linearly_and_off_means_never():
    cfg = GuideConfig(policy="gradient", start_prob=0.6, end_prob=0.1, decay_episodes=100)
    assert cfg.prob(0) == pytest.approx(0.6)
    assert cfg.prob(50) == pytest.approx(0.35)
    assert cfg.prob(100) == pytest.approx(0.1) and cfg.prob(10_000) == pytest.approx(0.1)
    assert GuideConfig().prob(0) == 0.0  # the default is off
    guide = Guide(GuideConfig(), EnvConfig(), (20.0, 20.0), seed=0)
    assert not any(guide.begin_episode(i) for i in range(50))


def test_share_of_guided_episodes_follows_the_schedule():
    guide = Guide(
        GuideConfig(policy="gradient", start_prob=0.5, end_prob=0.5), EnvConfig(), (20.0, 20.0), seed=3
    )
    share = np.mean([guide.begin_episode(i) for i in range(2000)])
    assert 0.45 < share < 0.55


@pytest.mark.parametrize(
    "field, value",
    [("start_prob", 1.5), ("end_prob", -0.1), ("decay_episodes", 0), ("action_noise", float("nan"))],
)
def test_bad_guide_config_names_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        make_config(overrides={f"guide.{field}": value})


def test_guide_acts_like_the_gradient_baseline_plus_noise():
    env = RadSearchEnv("fixed")
    obs, _ = env.reset(seed=5)
    quiet = Guide(
        GuideConfig(policy="gradient", start_prob=1.0, action_noise=0.0), env.config, (20.0, 20.0), seed=1
    )
    noisy = Guide(
        GuideConfig(policy="gradient", start_prob=1.0, action_noise=0.3), env.config, (20.0, 20.0), seed=1
    )
    assert quiet.begin_episode(0) and noisy.begin_episode(0)
    a = quiet.act(torch.as_tensor(obs))
    b = noisy.act(torch.as_tensor(obs))
    assert a.dtype == torch.float32 and a.shape == (2,)
    assert torch.all(b.abs() <= 1.0)
    assert not torch.allclose(a, b)  # the noise is there
    assert torch.linalg.vector_norm(a) == pytest.approx(1.0, abs=1e-5)  # a unit direction


def _overrides(tiny: Path, out: Path, **extra) -> dict:
    """``test_training.small`` with a guide driving half of the episodes."""
    return small(
        tiny, out, **{"guide.policy": "gradient", "guide.start_prob": 0.5, "guide.end_prob": 0.5, **extra}
    )


def test_guided_episodes_are_marked_and_left_out_of_the_curriculum(tiny, tmp_path):
    train(make_config(overrides={**_overrides(tiny, tmp_path), "episodes": 16, "run_name": "g"}))
    with open(tmp_path / "g" / "metrics" / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    guided = [r["guided"] == "True" for r in rows]
    assert 0 < sum(guided) < len(rows)
    state = load_state(latest_checkpoint(tmp_path / "g"))
    # the curriculum saw only the actor's episodes (3 per region here, so it moved once per 3 of them)
    n_actor = len(rows) - sum(guided)
    recorded = state["curriculum"]
    stage_of_last_actor_episode = [int(r["stage"]) for r, g in zip(rows, guided, strict=True) if not g][-1]
    assert recorded["stage"] >= stage_of_last_actor_episode
    assert recorded["stage"] == min(n_actor // 3, 4)


def test_resume_with_a_guide_is_exact(tiny, tmp_path):
    base = _overrides(tiny, tmp_path)
    train(make_config(overrides={**base, "episodes": 8, "run_name": "straight"}))
    train(make_config(overrides={**base, "episodes": 4, "run_name": "split"}))
    train(load_run_config(tmp_path / "split", {"episodes": 8}), resume=tmp_path / "split")
    read = lambda run: [
        r["guided"] for r in csv.DictReader(open(tmp_path / run / "metrics" / "episodes.csv"))
    ]  # noqa: E731
    assert read("straight") == read("split")
    a = load_state(latest_checkpoint(tmp_path / "straight"))
    b = load_state(latest_checkpoint(tmp_path / "split"))
    assert a["guide"] == b["guide"]
    counts = lambda s: {k: v for k, v in s["counters"].items() if k != "elapsed_s"}  # noqa: E731
    assert counts(a) == counts(b)


def test_bc_term_pulls_the_actor_towards_the_guide(tiny, tmp_path):
    """With a large BC weight the actor's direction agrees with the stored guide actions far better than
    without it (same seed, same data schedule)."""
    from tensordict import TensorDict

    from saccl.training.guide import bc_loss
    from saccl.training.loop import load_policy

    base = {**_overrides(tiny, tmp_path), "episodes": 16, "guide.start_prob": 0.8, "guide.end_prob": 0.8}
    train(make_config(overrides={**base, "run_name": "plain"}))
    train(make_config(overrides={**base, "run_name": "bc", "guide.bc_weight": 5.0}))
    # score both actors on the same guided transitions: those of a fresh guide on fresh observations
    env = RadSearchEnv(str(tiny), config=load_policy(tmp_path / "plain")[1].env)
    guide = Guide(
        GuideConfig(policy="gradient", start_prob=1.0, action_noise=0.0), env.config, (6.0, 6.0), seed=9
    )
    obs_list, act_list = [], []
    for ep in range(6):
        obs, _ = env.reset(seed=100 + ep)
        guide.begin_episode(0)
        for _ in range(20):
            a = guide.act(torch.as_tensor(obs))
            obs_list.append(torch.as_tensor(obs))
            act_list.append(a)
            obs, _, term, trunc, _ = env.step(a.numpy())
            if term or trunc:
                break
    batch = TensorDict(
        {
            "observation": torch.stack(obs_list),
            "action": torch.stack(act_list),
            "guided": torch.ones(len(obs_list), dtype=torch.bool),
        },
        [len(obs_list)],
    )
    with torch.no_grad():
        plain = float(bc_loss(load_policy(tmp_path / "plain")[0], batch))
        cloned = float(bc_loss(load_policy(tmp_path / "bc")[0], batch))
    assert cloned < 0.8 * plain, (cloned, plain)  # measured: 0.67 vs 1.04
    rows = list(csv.DictReader(open(tmp_path / "bc" / "metrics" / "updates.csv")))
    assert rows and "loss_bc" in rows[0]


def test_bc_weight_fades_with_the_guide():
    cfg = GuideConfig(policy="gradient", start_prob=0.5, end_prob=0.0, decay_episodes=100, bc_weight=2.0)
    assert cfg.bc_weight_at(0) == pytest.approx(2.0)
    assert cfg.bc_weight_at(50) == pytest.approx(1.0)
    assert cfg.bc_weight_at(100) == 0.0
    assert GuideConfig(bc_weight=2.0).bc_weight_at(0) == 0.0  # no guide, no cloning
