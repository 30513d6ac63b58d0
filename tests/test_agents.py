"""SAC from TorchRL parts: actor, critics, loss, target updates, optimisers, and the LSTM variant."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Unbounded
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from saccl.agents import (
    AgentConfig,
    RecurrentLearner,
    SACConfig,
    find_lstm,
    make_actor,
    make_critic,
    make_loss,
    make_optimizers,
)
from saccl.config import ConfigError, from_dict

OBS, ACT = Unbounded((7,)), Bounded(-1.0, 1.0, (2,))
SMALL = AgentConfig(hidden_sizes=(32, 32))


def batch(n=16, obs_dim=7, weights=None):
    td = TensorDict(
        {
            "observation": torch.randn(n, obs_dim),
            "action": torch.rand(n, 2) * 2 - 1,
            "next": {
                "observation": torch.randn(n, obs_dim),
                "reward": torch.randn(n, 1),
                "done": torch.zeros(n, 1, dtype=torch.bool),
                "terminated": torch.zeros(n, 1, dtype=torch.bool),
            },
        },
        [n],
    )
    if weights is not None:
        td["priority_weight"] = weights
    return td


def test_actor_samples_bounded_directions_and_is_deterministic_in_eval_mode():
    torch.manual_seed(0)
    actor = make_actor(SMALL, OBS, ACT)
    td = TensorDict({"observation": torch.randn(64, 7)}, [64])
    with set_exploration_type(ExplorationType.RANDOM):
        a1 = actor(td.clone())["action"]
        a2 = actor(td.clone())["action"]
    assert a1.shape == (64, 2) and a1.abs().max() <= 1.0
    assert not torch.equal(a1, a2)  # stochastic
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        d1 = actor(td.clone())["action"]
        d2 = actor(td.clone())["action"]
    torch.testing.assert_close(d1, d2)
    torch.testing.assert_close(d1, torch.tanh(actor(td.clone())["loc"]))


def test_critic_maps_observation_and_action_to_one_value():
    critic = make_critic(SMALL, OBS, ACT)
    out = critic(batch(5))
    assert out["state_action_value"].shape == (5, 1)


def test_loss_has_twin_critics_auto_entropy_and_soft_target_updates():
    torch.manual_seed(0)
    cfg = SACConfig(tau=0.25, actor_lr=1e-2, critic_lr=1e-2)
    actor, critic = make_actor(SMALL, OBS, ACT), make_critic(SMALL, OBS, ACT)
    loss, updater = make_loss(cfg, actor, critic, ACT)
    optim = make_optimizers(cfg, loss)
    assert float(loss.target_entropy) == -2.0  # "auto" = -dim(A)
    q = loss.qvalue_network_params.flatten_keys()
    assert all(v.shape[0] == 2 for v in q.values())  # twin critics
    target_before = loss.target_qvalue_network_params.clone()
    actor_before = [p.detach().clone() for p in actor.parameters()]
    td = batch(32)
    out = loss(td)
    assert td["td_error"].shape == (32,)  # written for PER
    optim.zero_grad()
    (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
    optim.step()
    updater.step()
    # the actor module itself is trained (its params are the loss's)
    assert any(not torch.equal(a, b.detach()) for a, b in zip(actor_before, actor.parameters(), strict=True))
    # soft update: target <- (1 - tau) target + tau online
    online = loss.qvalue_network_params.flatten_keys()
    for key, before in target_before.flatten_keys().items():
        after = loss.target_qvalue_network_params.flatten_keys()[key]
        torch.testing.assert_close(after, 0.75 * before + 0.25 * online[key].detach())
    assert loss.log_alpha.grad is not None  # the temperature is learned


def test_priority_weights_reach_the_losses():
    """SACLoss reads ``priority_weight``: zero weight removes a transition from every loss."""
    torch.manual_seed(0)
    actor, critic = make_actor(SMALL, OBS, ACT), make_critic(SMALL, OBS, ACT)
    loss, _ = make_loss(SACConfig(), actor, critic, ACT)
    td = batch(64)
    td["next", "reward"][:32] = 1000.0  # the first half would dominate the critic loss
    w_second = torch.cat([torch.zeros(32), torch.ones(32)])
    w_first = 1 - w_second
    torch.manual_seed(1)
    q_second = float(loss(td.clone().set("priority_weight", w_second))["loss_qvalue"].detach())
    torch.manual_seed(1)
    q_first = float(loss(td.clone().set("priority_weight", w_first))["loss_qvalue"].detach())
    torch.manual_seed(1)
    q_scaled = float(loss(td.clone().set("priority_weight", 3 * w_second))["loss_qvalue"].detach())
    assert q_first > 1e4 and q_second < 100
    assert q_scaled == pytest.approx(q_second, rel=1e-5)  # sum(w l) / sum(w): scale-free


def test_agent_config_rejects_bad_values():
    with pytest.raises(ConfigError, match="hidden_sizes"):
        from_dict(AgentConfig, {"hidden_sizes": []})
    with pytest.raises(ConfigError, match="tau"):
        from_dict(SACConfig, {"tau": 0.0})
    with pytest.raises(ConfigError, match="activation"):
        from_dict(AgentConfig, {"activation": "gelu"})


# ---------------------------------------------------------------------------------------------- LSTM
def _lstm_rollout(actor, steps=12, episode_len=5):
    """Sequential collection as in the trainer: the actor writes ("next", recurrent_state_*), step_mdp moves it."""
    lstm = find_lstm(actor)
    primer = lstm.make_tensordict_primer()
    keys = [k for k in primer.primers.keys(True, True)]
    td = TensorDict({"observation": torch.randn(7), "is_init": torch.ones(1, dtype=torch.bool)}, [])
    for k in keys:
        td[k] = torch.zeros(primer.primers[k].shape)
    stored, t_in_ep = [], 0
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        for _ in range(steps):
            td = actor(td)
            seq_embed = td["embed"].clone()
            td["next"] = td.get("next").update(
                {"observation": torch.randn(7), "is_init": torch.zeros(1, dtype=torch.bool)}
            )
            stored.append(td.clone().set("seq_embed", seq_embed))
            t_in_ep += 1
            if t_in_ep == episode_len:  # new episode: fresh state, is_init
                t_in_ep = 0
                td = TensorDict(
                    {"observation": torch.randn(7), "is_init": torch.ones(1, dtype=torch.bool)}, []
                )
                for k in keys:
                    td[k] = torch.zeros(primer.primers[k].shape)
            else:
                td = step_mdp(td)
    return torch.stack(stored)


def _rewarded(data):
    data["next", "reward"] = torch.randn(*data.batch_size, 1)
    data["next", "done"] = torch.zeros(*data.batch_size, 1, dtype=torch.bool)
    data["next", "terminated"] = torch.zeros(*data.batch_size, 1, dtype=torch.bool)
    return data


@pytest.mark.parametrize("burn_in", [0, 2])
def test_recurrent_learner_from_stored_state_reproduces_the_online_embedding(burn_in):
    torch.manual_seed(0)
    cfg = AgentConfig(hidden_sizes=(16,), lstm=True, lstm_hidden_size=8, lstm_burn_in=burn_in)
    actor = make_actor(cfg, OBS, ACT)
    learner = RecurrentLearner(cfg, SACConfig(), actor, OBS, ACT)
    data = _rewarded(_lstm_rollout(actor, steps=12, episode_len=12))
    # a slice starting mid-episode (t = 2..7) starts from its stored state; its last step is padding
    window = data[2:8].unsqueeze(0).clone()
    window["is_init"][:, 0] = True  # as the SliceSampler marks slice starts
    window["collector", "mask"] = torch.tensor([[True] * 5 + [False]])
    pi_in, q_in, _, next_pi_in, next_q_in, *_ = learner._inputs(window)
    assert q_in.shape == (5 - burn_in, 7 + 8)
    torch.testing.assert_close(q_in[:, 7:], data["seq_embed"][2 + burn_in : 7])
    torch.testing.assert_close(next_pi_in[:, 7:], data["seq_embed"][3 + burn_in : 8])
    torch.testing.assert_close(next_q_in, next_pi_in)  # the target encoder starts as a copy
    assert q_in.requires_grad and not pi_in.requires_grad  # the actor head reads the embedding detached
    learner.update(window)
    assert window["td_error"].shape == (1, 6) and float(window["td_error"][0, -1]) == 0.0


def test_recurrent_critic_loss_trains_the_lstm_and_the_actor_loss_does_not():
    torch.manual_seed(0)
    cfg = AgentConfig(hidden_sizes=(16,), lstm=True, lstm_hidden_size=8, lstm_burn_in=0)
    actor = make_actor(cfg, OBS, ACT)
    learner = RecurrentLearner(cfg, SACConfig(), actor, OBS, ACT)
    data = _rewarded(_lstm_rollout(actor, steps=10, episode_len=10)).unsqueeze(0)
    losses, *_ = learner._losses(*learner._inputs(data))
    lstm_params = list(find_lstm(actor).parameters())
    grads = torch.autograd.grad(losses[0], lstm_params, retain_graph=True, allow_unused=True)
    assert all(g is not None and float(g.abs().sum()) > 0 for g in grads)  # the critic loss trains it
    grads = torch.autograd.grad(losses[1], lstm_params, allow_unused=True)
    assert all(g is None or float(g.abs().sum()) == 0.0 for g in grads)  # the actor loss does not
    assert not any(p is q for p in learner.optimizers["actor"].param_groups[0]["params"] for q in lstm_params)
