"""The lean Learner against TorchRL's SACLoss: same weights, same batch, same noise -> same losses, gradients
and steps."""

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Unbounded
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from saccl.agents import AgentConfig, SACConfig, make_actor, make_critic, make_loss, make_optimizers
from saccl.agents.learner import LEARNER_FORMAT, Learner, RecurrentLearner, make_learner

OBS, ACT = Unbounded((7,)), Bounded(-1.0, 1.0, (2,))
SMALL = AgentConfig(hidden_sizes=(32, 32))


def batch(n=48, weights=True, seed=3):
    g = torch.Generator().manual_seed(seed)
    td = TensorDict(
        {
            "observation": torch.randn(n, 7, generator=g),
            "action": torch.rand(n, 2, generator=g) * 2 - 1,
            "next": {
                "observation": torch.randn(n, 7, generator=g),
                "reward": torch.randn(n, 1, generator=g),
                "done": torch.zeros(n, 1, dtype=torch.bool),
                "terminated": torch.rand(n, 1, generator=g) < 0.25,
            },
        },
        [n],
    )
    if weights:
        td["priority_weight"] = torch.rand(n, generator=g) + 0.1
    return td


def sacloss_to_learner_state(state: dict) -> dict:
    """``{"loss": SACLoss.state_dict(), "optimizers": Optimizers.state_dict()}`` in ``Learner.state_dict()``'s
    layout (the parameter orders of actor, critics and Adams are the same): the same network in both."""
    loss = state["loss"]

    def twin(prefix: str) -> dict:
        layers = sorted({int(k[len(prefix) :].split(".")[0]) for k in loss if k.startswith(prefix)})
        out = {}
        for i, layer in enumerate(layers):
            out[f"weights.{i}"] = loss[f"{prefix}{layer}.weight"]
            out[f"biases.{i}"] = loss[f"{prefix}{layer}.bias"]
        return out

    actor_prefix = "actor_network_params."
    return {
        "format": LEARNER_FORMAT,
        "actor": {k[len(actor_prefix) :]: v for k, v in loss.items() if k.startswith(actor_prefix)},
        "critic": twin("qvalue_network_params.module."),
        "target_critic": twin("target_qvalue_network_params.module."),
        "log_alpha": loss["log_alpha"],
        "optimizers": state["optimizers"],
    }


def pair(cfg: SACConfig, seed=0):
    """A SACLoss (+ optimisers, updater) and a Learner on the same actor, with the critics copied over."""
    torch.manual_seed(seed)
    actor = make_actor(SMALL, OBS, ACT)
    loss, updater = make_loss(cfg, actor, make_critic(SMALL, OBS, ACT), ACT)
    optim = make_optimizers(cfg, loss)
    learner = Learner(SMALL, cfg, actor, OBS, ACT)
    learner.load_state_dict(
        sacloss_to_learner_state({"loss": loss.state_dict(), "optimizers": optim.state_dict()})
    )
    return actor, loss, updater, optim, learner


def reference(loss, td, seed):
    torch.manual_seed(seed)
    out = loss(td)
    return out, td["td_error"].clone()


def lean(learner, td, seed):
    torch.manual_seed(seed)
    return learner._losses(*learner._inputs(td))


def grads(params):
    return [p.grad.clone() if p.grad is not None else torch.zeros_like(p) for p in params]


CASES = {
    "default": (SACConfig(), {}),
    "uniform": (SACConfig(), {"weights": False}),
    "gamma_smooth_l1": (SACConfig(gamma=0.95, alpha_init=0.3, loss_function="smooth_l1"), {}),
    "l1_target_entropy": (SACConfig(loss_function="l1", target_entropy=-1.0, alpha_init=0.2), {}),
}


@pytest.mark.parametrize("case", CASES)
def test_losses_td_errors_and_gradients_match_sacloss(case):
    cfg, kw = CASES[case]
    actor, loss, _, _, learner = pair(cfg)
    td = batch(**kw)
    out, td_ref = reference(loss, td.clone(), seed=11)
    losses, entropy, alpha, td_error = lean(learner, td.clone(), seed=11)
    names = ("loss_qvalue", "loss_actor", "loss_alpha")
    for name, mine in zip(names, losses, strict=True):
        torch.testing.assert_close(mine, out[name], rtol=1e-5, atol=1e-6, msg=name)
    torch.testing.assert_close(td_error, td_ref, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(entropy, out["entropy"], rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(alpha, out["alpha"])
    # gradients of each loss separately (each network gets exactly its own losses' gradients)
    ref_params = [*actor.parameters(), *loss.qvalue_network_params.flatten_keys().values(), loss.log_alpha]
    my_params = [*actor.parameters(), *learner.critic.params(), learner.log_alpha]
    for i, name in enumerate(names):
        for p in {*ref_params, *my_params}:
            p.grad = None
        reference(loss, td.clone(), seed=11)[0][name].backward()
        ref = grads(ref_params)
        for p in actor.parameters():  # shared by both
            p.grad = None
        lean(learner, td.clone(), seed=11)[0][i].backward()
        for j, (a, b) in enumerate(zip(grads(my_params), ref, strict=True)):
            torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6, msg=f"{name}: grad {j}")
        assert any(float(g.abs().sum()) > 0 for g in ref)


def test_three_updates_match_sacloss_with_adam_and_soft_targets():
    cfg = SACConfig(tau=0.1, actor_lr=1e-2, critic_lr=1e-2, alpha_lr=1e-2, grad_clip_norm=1.0)
    actor, loss, updater, optim, learner = pair(cfg)
    ref_actor = make_actor(SMALL, OBS, ACT)
    ref_actor.load_state_dict(actor.state_dict())  # SACLoss trains the shared actor: give it its own copy
    loss2, updater2 = make_loss(cfg, ref_actor, make_critic(SMALL, OBS, ACT), ACT)
    loss2.load_state_dict(loss.state_dict())
    optim2 = make_optimizers(cfg, loss2)
    for step in range(3):
        td = batch(seed=step)
        torch.manual_seed(100 + step)
        out = loss2(td.clone())
        optim2.zero_grad()
        (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
        optim2.step()
        updater2.step()
        torch.manual_seed(100 + step)
        metrics = learner.update(td.clone())
        assert metrics["skipped"] == 0.0
        assert metrics["loss_qvalue"] == pytest.approx(float(out["loss_qvalue"].detach()), rel=1e-4)
    mine = learner.state_dict()
    ref = Learner(SMALL, cfg, ref_actor, OBS, ACT)
    ref.load_state_dict(
        sacloss_to_learner_state({"loss": loss2.state_dict(), "optimizers": optim2.state_dict()})
    )
    ref = ref.state_dict()
    for part in ("actor", "critic", "target_critic"):
        for k in mine[part]:
            torch.testing.assert_close(mine[part][k], ref[part][k], rtol=1e-4, atol=1e-5, msg=f"{part}.{k}")
    torch.testing.assert_close(mine["log_alpha"], ref["log_alpha"], rtol=1e-5, atol=1e-6)


def test_a_different_gamma_is_caught():
    """The comparison can fail: the same check with another discount does not match."""
    _, loss, _, _, _ = pair(SACConfig(gamma=0.99))
    _, _, _, _, other = pair(SACConfig(gamma=0.9))
    td = batch()
    out, _ = reference(loss, td.clone(), seed=11)
    losses = lean(other, td.clone(), seed=11)[0]
    assert not torch.allclose(losses[0], out["loss_qvalue"], rtol=1e-3)


def test_other_noise_is_caught():
    _, loss, _, _, learner = pair(SACConfig())
    td = batch()
    out, _ = reference(loss, td.clone(), seed=11)
    losses = lean(learner, td.clone(), seed=12)[0]
    assert not torch.allclose(losses[1], out["loss_actor"], rtol=1e-3)


def test_update_writes_td_error_and_steps_targets_softly():
    cfg = SACConfig(tau=0.25)
    torch.manual_seed(0)
    learner = Learner(SMALL, cfg, make_actor(SMALL, OBS, ACT), OBS, ACT)
    before = [p.detach().clone() for p in learner.target_critic.params()]
    td = batch(32)
    metrics = learner.update(td)
    assert td["td_error"].shape == (32,) and bool((td["td_error"] >= 0).all())
    assert set(metrics) == {
        "loss_qvalue",
        "loss_actor",
        "loss_alpha",
        "alpha",
        "entropy",
        "td_error",
        "skipped",
    }
    for b, t, o in zip(before, learner.target_critic.params(), learner.critic.params(), strict=True):
        torch.testing.assert_close(t, 0.75 * b + 0.25 * o.detach())
        assert not t.requires_grad and t.grad_fn is None  # no autograd history carried across updates
    assert learner.critic.weights[0].shape[0] == 2  # twin critics
    assert not torch.equal(learner.critic.weights[0][0], learner.critic.weights[0][1])  # initialised apart


def test_non_finite_loss_skips_the_step():
    torch.manual_seed(0)
    learner = Learner(SMALL, SACConfig(), make_actor(SMALL, OBS, ACT), OBS, ACT)
    before = {k: v.clone() for k, v in learner.critic.state_dict().items()}
    td = batch(16)
    td["next", "reward"][0] = math.nan
    metrics = learner.update(td)
    assert metrics["skipped"] == 1.0
    for k, v in learner.critic.state_dict().items():
        assert torch.equal(v, before[k])


def test_state_dict_round_trip_and_refusal():
    torch.manual_seed(0)
    a = Learner(SMALL, SACConfig(), make_actor(SMALL, OBS, ACT), OBS, ACT)
    a.update(batch())
    b = Learner(SMALL, SACConfig(), make_actor(SMALL, OBS, ACT), OBS, ACT)
    b.load_state_dict(a.state_dict())
    for part in ("actor", "critic", "target_critic"):
        for k, v in a.state_dict()[part].items():
            assert torch.equal(v, b.state_dict()[part][k])
    assert b.optimizers["critic"].state_dict()["state"]  # the Adam moments came along
    with pytest.raises(ValueError, match="not a Learner state"):
        b.load_state_dict({"actor": {}})


def test_make_learner_picks_the_recurrent_learner_for_the_lstm_variant():
    lstm = AgentConfig(hidden_sizes=(16,), lstm=True, lstm_hidden_size=8)
    assert isinstance(make_learner(lstm, SACConfig(), make_actor(lstm, OBS, ACT), OBS, ACT), RecurrentLearner)
    assert type(make_learner(SMALL, SACConfig(), make_actor(SMALL, OBS, ACT), OBS, ACT)) is Learner
    with pytest.raises(ValueError, match="RecurrentLearner"):
        Learner(lstm, SACConfig(), make_actor(lstm, OBS, ACT), OBS, ACT)
    learner = RecurrentLearner(lstm, SACConfig(), make_actor(lstm, OBS, ACT), OBS, ACT)
    with pytest.raises(ValueError, match="commit 5897d83"):
        learner.load_state_dict({"loss": {}, "optimizers": {}})
    with torch.no_grad():
        for p in learner.target_encoder.parameters():
            p.add_(1.0)  # a target that has moved away from the online encoder
    again = RecurrentLearner(lstm, SACConfig(), make_actor(lstm, OBS, ACT), OBS, ACT)
    again.load_state_dict(learner.state_dict())
    for a, b in zip(learner.target_encoder.parameters(), again.target_encoder.parameters(), strict=True):
        assert torch.equal(a, b)
    for a, b in zip(learner.encoder.parameters(), again.encoder.parameters(), strict=True):
        assert torch.equal(a, b)


# ---------------------------------------------------------------------------------------------- memory
# A cue seen once: obs_0 = [cue, 0] with cue = +-1, then [0, 0] ... and [0, 1] at the last of 4 steps, where
# the reward is cue * action[0]. Only a memory of step 0 can earn it; a memoryless policy gets half right.
CUE_OBS, CUE_STEPS = Unbounded((2,)), 4


def _cue_episodes(actor, n, g, *, explore=True):
    """``n`` episodes [n, CUE_STEPS] collected with ``actor`` as the trainer does (stored recurrent state)."""
    from saccl.agents import find_lstm

    cue = torch.randint(0, 2, (n,), generator=g).float() * 2 - 1
    obs = torch.zeros(n, CUE_STEPS + 1, 2)
    obs[:, 0, 0] = cue
    obs[:, CUE_STEPS - 1, 1] = 1.0
    lstm = find_lstm(actor)
    td = TensorDict({"observation": obs[:, 0], "is_init": torch.ones(n, 1, dtype=torch.bool)}, [n])
    if lstm is not None:
        for k, spec in lstm.make_tensordict_primer().primers.items(True, True):
            td[k] = torch.zeros(n, *spec.shape)
    keep = [
        "observation",
        "action",
        "is_init",
        *[("next", k) for k in ("observation", "reward", "terminated")],
    ]
    if lstm is not None:
        keep += ["recurrent_state_h", "recurrent_state_c"]
    steps = []
    mode = ExplorationType.RANDOM if explore else ExplorationType.DETERMINISTIC
    with torch.no_grad(), set_exploration_type(mode):
        for t in range(CUE_STEPS):
            td = actor(td)
            last = t == CUE_STEPS - 1
            td["next"] = td.get("next", TensorDict({}, [n])).update(
                {
                    "observation": obs[:, t + 1],
                    "reward": (cue * td["action"][:, 0] if last else torch.zeros(n)).unsqueeze(-1),
                    "terminated": torch.full((n, 1), last),
                    "done": torch.full((n, 1), last),
                    "is_init": torch.zeros(n, 1, dtype=torch.bool),
                }
            )
            steps.append(td.select(*keep).clone())
            td = step_mdp(td)
    return torch.stack(steps, 1)


def _train_on_cues(cfg: AgentConfig, seed: int = 0) -> float:
    """Success (the sign of the last action equals the cue) of the deterministic actor after training."""
    torch.manual_seed(seed)
    g = torch.Generator().manual_seed(seed)
    sac = SACConfig(actor_lr=1e-3, critic_lr=1e-3, alpha_lr=1e-3, alpha_init=0.1)
    actor = make_actor(cfg, CUE_OBS, ACT)
    learner = make_learner(cfg, sac, actor, CUE_OBS, ACT)
    data = []
    for _ in range(6):
        data.append(_cue_episodes(actor, 32, g))
        pool = torch.cat(data, 0)
        for _ in range(40):
            pick = pool[torch.randint(0, pool.shape[0], (16,), generator=g)]
            learner.update(pick if cfg.lstm else pick.reshape(-1))
    test = _cue_episodes(actor, 400, g, explore=False)
    return float((test["next", "reward"][:, -1] > 0).float().mean())


def test_the_recurrent_learner_remembers_a_cue_that_a_memoryless_sac_cannot():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny networks: a second thread only costs
    recurrent = AgentConfig(
        hidden_sizes=(32, 32), lstm=True, lstm_hidden_size=16, lstm_slice_len=4, lstm_burn_in=0
    )
    memoryless = AgentConfig(hidden_sizes=(32, 32))
    try:
        assert _train_on_cues(recurrent) >= 0.95
        assert _train_on_cues(memoryless) <= 0.6
    finally:
        torch.set_num_threads(threads)
