"""The installation works: TorchRL's C++ extension (rebuilt by scripts/build_torchrl_ext.py) and saccl."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import torch


def test_torchrl_extension_segment_trees():
    try:
        import torchrl._torchrl as ext
    except ImportError as e:  # pragma: no cover - only on a broken install
        pytest.fail(f"torchrl._torchrl does not load ({e}); run scripts/build_torchrl_ext.py")
    sum_tree = ext.SumSegmentTreeFp32(16)
    min_tree = ext.MinSegmentTreeFp32(16)
    for i, v in enumerate([1.0, 2.0, 3.0, 4.0]):
        sum_tree[i] = v
        min_tree[i] = v
    assert len(sum_tree) == 16
    assert sum_tree.query(0, 4) == pytest.approx(10.0)
    assert sum_tree.query(1, 3) == pytest.approx(5.0)
    assert min_tree.query(0, 4) == pytest.approx(1.0)
    # prefix-sum search: mass 0.5 -> item 0, 1.5 -> item 1, 3.5 -> item 2, 9.5 -> item 3
    idx = sum_tree.scan_lower_bound(np.array([0.5, 1.5, 3.5, 9.5], dtype=np.float32))
    assert list(np.asarray(idx)) == [0, 1, 2, 3]


def test_prioritized_replay_uses_segment_tree():
    from tensordict import TensorDict
    from torchrl._torchrl import SumSegmentTreeFp32
    from torchrl.data import LazyTensorStorage, TensorDictPrioritizedReplayBuffer

    # With no generator the sampler draws its masses from np.random, and elsewhere torch is used.
    torch.manual_seed(0)
    np.random.seed(0)

    n, hot, batch = 10, 3, 8
    rb = TensorDictPrioritizedReplayBuffer(
        alpha=0.6, beta=0.4, storage=LazyTensorStorage(100), batch_size=batch, priority_key="td_error"
    )
    data = TensorDict({"obs": torch.arange(n, dtype=torch.float32)[:, None], "td_error": torch.ones(n)}, [n])
    rb.extend(data)
    assert len(rb) == n

    s = rb.sample()
    assert "index" in s.keys() and "priority_weight" in s.keys()
    assert s.batch_size == torch.Size([batch])

    # Give one item a priority 1000x the others, through the same path SAC uses after its loss.
    upd = TensorDict({"index": torch.tensor([hot]), "td_error": torch.tensor([1000.0])}, [1])
    rb.update_tensordict_priority(upd)
    assert isinstance(rb.sampler._sum_tree, SumSegmentTreeFp32)

    idx, w = [], []
    for _ in range(250):
        s = rb.sample()
        # the stored data must match the sampled index
        assert torch.equal(s["obs"][:, 0].long(), s["index"])
        idx.append(s["index"])
        w.append(s["priority_weight"])
    idx, w = torch.cat(idx), torch.cat(w)

    # P(hot) = 1000^0.6 / (1000^0.6 + 9) = 0.875; uniform sampling would give 0.1. 2000 draws:
    # the standard deviation of the fraction is 0.007, so 0.75 is a 17-sigma margin.
    frac = (idx == hot).float().mean().item()
    assert frac > 0.75, f"hot item sampled {frac:.1%} of the time: priorities are not used"
    assert (idx != hot).any()
    # importance weights: the most likely item gets the smallest weight, (p_i / p_min)^-beta.
    assert w[idx == hot].max() < w[idx != hot].min()
    assert w[idx == hot].mean().item() == pytest.approx(1000.0 ** (-0.6 * 0.4), rel=1e-3)
    assert w[idx != hot].max().item() == pytest.approx(1.0, rel=1e-4)


def test_saccl_imports_and_assets_resolve():
    import saccl  # noqa: F401

    if importlib.util.find_spec("saccl.paths") is None:
        pytest.skip("saccl.paths not written yet")
    from saccl import paths

    if not hasattr(paths, "assets_dir"):
        pytest.skip("saccl.paths has no assets_dir()")
    assets = paths.assets_dir()
    assert assets.is_dir()
    assert (assets / "mjcf").is_dir()
    for name in ("robot_xml", "arena_xml"):
        fn = getattr(paths, name, None)
        if fn is not None:
            assert fn().is_file(), f"saccl.paths.{name}() -> {fn()} does not exist"
