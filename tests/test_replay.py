"""Replay: PER really uses TorchRL's segment tree and changes what is sampled; NaN guard; beta; slices."""

import sys

import pytest
import torch
from tensordict import TensorDict

from saccl.agents.replay import (
    EPISODE_KEY,
    ReplayConfig,
    ReplayError,
    make_beta_scheduler,
    make_replay_buffer,
    require_segment_tree,
    update_priorities,
)
from saccl.config import ConfigError, from_dict


def transitions(n, episode_len=None):
    ep = torch.arange(n) // episode_len if episode_len else torch.zeros(n, dtype=torch.long)
    return TensorDict(
        {
            "observation": torch.arange(n, dtype=torch.float32).unsqueeze(-1),
            EPISODE_KEY: ep,
            "is_init": torch.zeros(n, 1, dtype=torch.bool),
            "next": {"reward": torch.zeros(n, 1), "done": torch.zeros(n, 1, dtype=torch.bool)},
        },
        [n],
    )


def test_per_uses_torchrls_segment_tree():
    from torchrl._torchrl import SumSegmentTreeFp32
    from torchrl.data.replay_buffers import PrioritizedSampler

    require_segment_tree()
    rb = make_replay_buffer(ReplayConfig(capacity=64), 8, generator=torch.Generator().manual_seed(0))
    assert isinstance(rb.sampler, PrioritizedSampler)
    assert isinstance(rb.sampler._sum_tree, SumSegmentTreeFp32)
    rb.extend(transitions(10))
    rb.update_priority(torch.tensor([3]), torch.tensor([5.0]))
    # the tree holds (|delta| + eps)^alpha and sums them
    cfg = ReplayConfig()
    expected = (
        9 * (1.0 + cfg.eps) ** cfg.alpha + (5.0 + cfg.eps) ** cfg.alpha
    )  # new ones enter at max priority 1
    assert rb.sampler._sum_tree.query(0, 10) == pytest.approx(expected, rel=1e-5)


def test_missing_extension_is_a_clear_error_not_a_silent_fallback(monkeypatch):
    monkeypatch.setitem(sys.modules, "torchrl._torchrl", None)  # import now fails
    with pytest.raises(ReplayError, match="build_torchrl_ext.py"):
        make_replay_buffer(ReplayConfig(capacity=64), 8)
    # uniform replay still works without it
    make_replay_buffer(ReplayConfig(capacity=64, prioritized=False), 8)


def test_per_changes_what_is_sampled_and_weights_compensate():
    g = torch.Generator().manual_seed(0)
    per = make_replay_buffer(ReplayConfig(capacity=1000, alpha=1.0, beta=1.0), 256, generator=g)
    uniform = make_replay_buffer(
        ReplayConfig(capacity=1000, prioritized=False), 256, generator=torch.Generator().manual_seed(0)
    )
    per.extend(transitions(100))
    uniform.extend(transitions(100))
    sample = per.sample()
    sample["td_error"] = torch.where(sample["index"] == 7, 99.0, 1.0)  # one transition with a large TD error
    update_priorities(per, sample)
    # every other sampled index got priority 1; untouched ones kept the initial max priority 1
    counts_per = torch.zeros(100)
    counts_uniform = torch.zeros(100)
    weights7 = []
    for _ in range(20):
        s = per.sample()
        counts_per += torch.bincount(s["index"], minlength=100)
        weights7 += s["priority_weight"][s["index"] == 7].tolist()
        counts_uniform += torch.bincount(uniform.sample()["index"], minlength=100)
    share7 = counts_per[7] / counts_per.sum()
    assert share7 == pytest.approx(99 / (99 + 99), abs=0.05)  # p ~ |delta|: half of all draws
    assert counts_uniform[7] / counts_uniform.sum() < 0.03
    # importance weights (N P(i))^-beta / max: the over-sampled transition is down-weighted
    assert max(weights7) == pytest.approx(1 / 99, rel=1e-3)


def test_non_finite_td_errors_are_guarded():
    rb = make_replay_buffer(ReplayConfig(capacity=100), 16, generator=torch.Generator().manual_seed(0))
    rb.extend(transitions(50))
    s = rb.sample()
    s["td_error"] = torch.full((16,), float("nan"))
    s["td_error"][0] = 2.0
    s["td_error"][1] = float("inf")
    assert update_priorities(rb, s) == 15
    for _ in range(5):  # the tree stays valid: no "Range exceeds valid bounds"
        assert torch.isfinite(rb.sample()["priority_weight"]).all()


def test_beta_anneals_linearly_to_one():
    rb = make_replay_buffer(ReplayConfig(capacity=100, beta=0.4, beta_anneal_updates=6), 4)
    sched = make_beta_scheduler(ReplayConfig(beta=0.4, beta_anneal_updates=6), rb)
    seen = []
    for _ in range(8):
        sched.step()
        seen.append(round(float(rb.sampler.beta), 6))
    assert seen[:5] == [0.5, 0.6, 0.7, 0.8, 0.9] and seen[5:] == [1.0, 1.0, 1.0]
    assert (
        make_beta_scheduler(
            ReplayConfig(prioritized=False), make_replay_buffer(ReplayConfig(prioritized=False), 4)
        )
        is None
    )


def test_same_generator_state_same_samples():
    def draws(seed):
        rb = make_replay_buffer(ReplayConfig(capacity=100), 16, generator=torch.Generator().manual_seed(seed))
        rb.extend(transitions(50))
        return torch.cat([rb.sample()["index"] for _ in range(3)])

    assert torch.equal(draws(1), draws(1)) and not torch.equal(draws(1), draws(2))


def test_slices_stay_inside_episodes_and_mask_padding():
    rb = make_replay_buffer(
        ReplayConfig(capacity=200, prioritized=False),
        32,
        slice_len=8,
        generator=torch.Generator().manual_seed(0),
    )
    data = transitions(60, episode_len=5)  # episodes of 5 < slice_len: padded and masked
    data = torch.cat([data, transitions(40, episode_len=40)], 0)
    data[EPISODE_KEY][60:] = 100
    rb.extend(data)
    for _ in range(10):
        s = rb.sample()
        assert s.batch_size == (4, 8)
        mask = s["collector", "mask"].reshape(4, 8)
        for row, m in zip(s[EPISODE_KEY], mask, strict=True):
            assert (row[m] == row[m][0]).all()  # one episode per slice
        obs = s["observation"].squeeze(-1)
        assert ((obs[:, 1:] - obs[:, :-1])[mask[:, 1:]] == 1).all()  # contiguous in time
        assert s["is_init"][:, 0].all()  # slice starts marked for the LSTM


def test_replay_config_rejects_bad_values():
    with pytest.raises(ConfigError, match="alpha"):
        from_dict(ReplayConfig, {"alpha": 1.5})
    with pytest.raises(ConfigError, match="eps"):
        from_dict(ReplayConfig, {"eps": 0})
    with pytest.raises(ConfigError, match="prioritized"):
        make_replay_buffer(ReplayConfig(), 32, slice_len=8)


@pytest.mark.parametrize("prioritized", [True, False])
@pytest.mark.parametrize("n_added", [7, 23])  # part-filled, and wrapped past the capacity of 10
def test_replay_state_round_trips_exactly_and_is_sized_to_its_content(prioritized, n_added):
    from saccl.agents.replay import load_replay_state, replay_state

    def build():
        return make_replay_buffer(
            ReplayConfig(capacity=10, prioritized=prioritized), 4, generator=torch.Generator().manual_seed(3)
        )

    a = build()
    for i in range(n_added):
        a.add(TensorDict({"observation": torch.full((3,), float(i)), ("next", "reward"): torch.ones(1)}, []))
        if len(a) >= 4:
            s = a.sample()
            s["td_error"] = torch.rand(4, generator=torch.Generator().manual_seed(i))
            update_priorities(a, s)
    saved = replay_state(a)
    assert saved["len"] == min(n_added, 10) and all(
        e["tensor"].shape[0] == saved["len"] for e in saved["entries"]
    )
    b = build()
    load_replay_state(b, saved)
    b._rng.set_state(a._rng.get_state())
    for _ in range(3):  # the same draws, weights and (after an add) the same cursor and priorities
        x, y = a.sample(), b.sample()
        assert torch.equal(x["index"], y["index"]) and torch.equal(x["observation"], y["observation"])
        if prioritized:
            assert torch.equal(x["priority_weight"], y["priority_weight"])
        td = TensorDict({"observation": torch.zeros(3), ("next", "reward"): torch.ones(1)}, [])
        a.add(td.clone())
        b.add(td.clone())
