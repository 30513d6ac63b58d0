"""The SAC update: a ``Learner`` owns the losses, the three Adams, the target critics and the PER errors.

``make_learner(agent_cfg, sac_cfg, actor, observation_spec, action_spec)`` returns one of two learners with
the same interface, ``update(batch) -> metrics``, ``alpha``, ``state_dict()`` and ``load_state_dict()``.
``update`` writes the batch's TD errors into ``batch["td_error"]``; the training loop writes them back to the
replay as PER priorities (``saccl.agents.replay.update_priorities``) and steps the beta schedule itself:

- ``Learner`` (feed-forward actors): one fused SAC step written on torch primitives. The twin critics are
  one ensemble MLP (``TwinQ``: weights stacked ``[2, out, in]``, evaluated with ``baddbmm``), the batch
  is read once from the sampled tensordict, Adam runs ``foreach`` and the target update is one
  ``_foreach_lerp_``. Its mathematics is that of TorchRL's ``SACLoss`` as ``make_loss`` configures it
  (``tests/test_learner.py`` checks losses and gradients against it):

  * target ``y = r + gamma (1 - terminated) (min_i Q'_i(s', a') - alpha log pi(a'|s'))`` with
    ``a' ~ pi(.|s')``;
  * critic loss ``sum_i d(Q_i(s, a), y)`` (``d`` = ``sac.loss_function``), actor loss
    ``alpha log pi(a~|s) - min_i Q_i(s, a~)`` with the critics' weights detached, temperature loss
    ``-log alpha (log pi(a~|s) + target_entropy)``; each reduced as ``sum(w l) / sum(w)`` with the PER
    weights ``priority_weight`` (a plain mean without them);
  * ``alpha = exp(log alpha)``;
  * ``td_error = max_i |Q_i(s, a) - y|`` (detached) is written into the batch for the priorities;
  * target critics: ``target <- target + tau (online - target)`` after each optimiser step.

  The noise is drawn in ``SACLoss``'s order (next state first, then the current state), so with the same
  torch seed both give the same numbers.
- ``SACLossLearner`` (the LSTM variant ``sac_lstm``): TorchRL's ``SACLoss`` over the recurrent actor, as
  before (``make_loss``, ``make_optimizers``, ``embed_batch``). A lean recurrent update would have to
  re-implement the LSTM's sequence handling (``is_init`` resets, stored states); it stays on TorchRL.

Checkpoints: ``state_dict()`` is a ``weights_only``-loadable dict.
"""

from __future__ import annotations

import math
from contextlib import nullcontext
from typing import Any

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from torch import nn
from torchrl.data import TensorSpec
from torchrl.modules import ProbabilisticActor, set_recurrent_mode
from torchrl.modules.distributions.utils import safetanh_noeps

from saccl.agents.sac import (
    ACTIVATIONS,
    AgentConfig,
    SACConfig,
    _dim,
    _GaussianHead,
    embed_batch,
    find_lstm,
    make_critic,
    make_loss,
    make_optimizers,
)

__all__ = ["LEARNER_FORMAT", "Learner", "SACLossLearner", "TwinQ", "make_learner"]

LEARNER_FORMAT = "saccl-learner-v1"
_LOG_2 = math.log(2.0)
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)
_DISTANCES = {"l2": F.mse_loss, "l1": F.l1_loss, "smooth_l1": F.smooth_l1_loss}


class TwinQ(nn.Module):
    """``n`` Q(s, a) MLPs as one ensemble: layer ``l`` holds ``weight_l [n, out, in]`` and ``bias_l [n, out]``
    (the layout of ``SACLoss``'s stacked critic params), and a forward pass is one ``baddbmm`` per layer.

    Each member is initialised as an independent ``nn.Linear`` stack (PyTorch's default init).
    """

    def __init__(self, in_features: int, hidden_sizes: tuple[int, ...], activation: str, n: int = 2) -> None:
        super().__init__()
        sizes = [in_features, *hidden_sizes, 1]
        self.n = n
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
            layers = [nn.Linear(fan_in, fan_out) for _ in range(n)]
            self.weights.append(nn.Parameter(torch.stack([m.weight.detach() for m in layers])))
            self.biases.append(nn.Parameter(torch.stack([m.bias.detach() for m in layers])))
        self.act = ACTIVATIONS[activation]()

    def params(self) -> list[nn.Parameter]:
        """The parameters in ``SACLoss``'s order (w0, b0, w1, b1, ...): the Adam state maps one to one."""
        return [p for wb in zip(self.weights, self.biases, strict=True) for p in wb]

    def forward(self, obs: torch.Tensor, action: torch.Tensor, detach: bool = False) -> torch.Tensor:
        """Q values ``[n, B]`` of a shared batch ``obs [B, O]``, ``action [B, A]``; ``detach``: constant weights
        (gradients reach the action only)."""
        x = torch.cat([obs, action], -1)
        h = x.unsqueeze(0).expand(self.n, *x.shape)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            if detach:
                w, b = w.detach(), b.detach()
            h = torch.baddbmm(b.unsqueeze(1), h, w.transpose(1, 2))
            if i < last:
                h = self.act(h)
        return h.squeeze(-1)


class _UpdateStep:
    """``update(batch)``: the learner's gradient step."""

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """One gradient step on ``batch`` (writes ``batch["td_error"]``, which PER's priorities take).

        Args:
            batch: a sampled batch with ``observation``, ``action``, ``("next", "observation" | "reward" |
                "terminated")`` and, from PER, ``priority_weight`` and ``index``.

        Returns:
            ``loss_qvalue``, ``loss_actor``, ``loss_alpha``, ``alpha``, ``entropy``, ``td_error`` (mean of the
            finite errors) and ``skipped`` (1.0 when the total loss was not finite and no step was taken).
        """
        return self._step(batch)

    def _step(self, batch: TensorDictBase) -> dict[str, float]:
        raise NotImplementedError


class Learner(_UpdateStep):
    """Lean SAC for feed-forward actors (see the module docstring for the mathematics).

    Args:
        agent_cfg: the architecture (hidden sizes and activation of the critics).
        sac_cfg: gamma, tau, learning rates, temperature, loss function, gradient clipping.
        actor: the ``ProbabilisticActor`` of ``make_actor`` (trained in place; the loop acts with it).
        observation_spec: the flat observation spec.
        action_spec: the flat, bounded action spec ([-1, 1]^A: the TanhNormal has no affine part).
    """

    def __init__(
        self,
        agent_cfg: AgentConfig,
        sac_cfg: SACConfig,
        actor: ProbabilisticActor,
        observation_spec: TensorSpec,
        action_spec: TensorSpec,
    ) -> None:
        if find_lstm(actor) is not None:
            raise ValueError("Learner is for feed-forward actors; use SACLossLearner for the LSTM variant")
        low, high = action_spec.space.low, action_spec.space.high
        if not (bool((low == -1).all()) and bool((high == 1).all())):
            raise ValueError(f"Learner expects actions in [-1, 1], got [{low}, {high}]")
        heads = [m for m in actor.modules() if isinstance(m, _GaussianHead)]
        if len(heads) != 1:
            raise ValueError("expected an actor from make_actor (one _GaussianHead)")
        device = next(actor.parameters()).device
        obs_dim, act_dim = _dim(observation_spec), _dim(action_spec)
        self.cfg = sac_cfg
        self.actor = actor
        self._head = heads[0]
        self.critic = TwinQ(obs_dim + act_dim, agent_cfg.hidden_sizes, agent_cfg.activation).to(device)
        self.target_critic = TwinQ(obs_dim + act_dim, agent_cfg.hidden_sizes, agent_cfg.activation).to(device)
        self.target_critic.load_state_dict(self.critic.state_dict())
        self.target_critic.requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.tensor(math.log(sac_cfg.alpha_init), device=device))
        self.target_entropy = float(-act_dim if sac_cfg.target_entropy == "auto" else sac_cfg.target_entropy)
        self.gamma = torch.tensor(sac_cfg.gamma, device=device)  # float32, as SACLoss's value estimator
        self._distance = _DISTANCES[sac_cfg.loss_function]
        self._actor_params = list(actor.parameters())
        self._critic_params = self.critic.params()
        self._target_params = self.target_critic.params()
        self.optimizers = {
            "actor": torch.optim.Adam(self._actor_params, lr=sac_cfg.actor_lr, fused=True),
            "critic": torch.optim.Adam(self._critic_params, lr=sac_cfg.critic_lr, fused=True),
            "alpha": torch.optim.Adam([self.log_alpha], lr=sac_cfg.alpha_lr, fused=True),
        }
        self._all_params = [*self._actor_params, *self._critic_params, self.log_alpha]

    # ------------------------------------------------------------------------------------------ the maths
    @property
    def alpha(self) -> float:
        """The temperature, ``exp(log alpha)``."""
        return float(self.log_alpha.detach().exp())

    def _pi(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """A reparameterised TanhNormal draw: action, its log-probability (exact pre-tanh value, as
        ``TanhNormal.rsample_and_log_prob``) and the Gaussian's mean."""
        loc, scale = self._head(obs)
        eps = torch.empty_like(loc).normal_()
        x = loc + eps * scale
        action = safetanh_noeps(x)
        log_prob = (-0.5 * eps.square() - scale.log() - _HALF_LOG_2PI).sum(-1) - (
            2.0 * (_LOG_2 - x - F.softplus(-2.0 * x))
        ).sum(-1)
        return action, log_prob, loc

    def _losses(
        self,
        obs: torch.Tensor,
        action: torch.Tensor,
        next_obs: torch.Tensor,
        reward: torch.Tensor,
        terminated: torch.Tensor,
        weight: torch.Tensor | None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """``[loss_q, loss_actor, loss_alpha]`` (reduced), the entropy, alpha and the TD errors ``[B]``."""
        alpha = self.log_alpha.detach().exp()
        with torch.no_grad():
            next_action, next_log_prob, _ = self._pi(next_obs)
            next_value = self.target_critic(next_obs, next_action).min(0).values - alpha * next_log_prob
            target = reward + self.gamma * (~terminated) * next_value
        q = self.critic(obs, action)
        td_error = (q.detach() - target).abs().max(0).values
        loss_q = self._distance(q, target.expand_as(q), reduction="none").sum(0)
        new_action, log_prob, _ = self._pi(obs)
        min_q = self.critic(obs, new_action, detach=True).min(0).values
        loss_actor = alpha * log_prob - min_q
        loss_alpha = -self.log_alpha * (log_prob.detach() + self.target_entropy)
        if weight is None:
            losses = torch.stack([loss_q, loss_actor, loss_alpha]).mean(-1)
        else:
            losses = (torch.stack([loss_q, loss_actor, loss_alpha]) * weight).sum(-1) / weight.sum()
        return losses, -log_prob.detach().mean(), alpha, td_error

    # ------------------------------------------------------------------------------------------ one step
    def _inputs(self, batch: TensorDictBase) -> tuple[torch.Tensor | None, ...]:
        """The arguments of ``_losses``, read from ``batch``."""
        nxt = batch.get("next")
        return (
            batch.get("observation"),
            batch.get("action"),
            nxt.get("observation"),
            nxt.get("reward").squeeze(-1),
            nxt.get("terminated").squeeze(-1),
            batch.get("priority_weight", None),
        )

    def _step(self, batch: TensorDictBase) -> dict[str, float]:
        """One gradient step on ``batch``; writes ``batch["td_error"]``."""
        losses, entropy, alpha, td_error = self._losses(*self._inputs(batch))
        batch.set("td_error", td_error)
        total = losses.sum()
        skipped = not bool(torch.isfinite(total))
        if not skipped:
            for p in self._all_params:
                p.grad = None
            total.backward()
            clip = self.cfg.grad_clip_norm
            if clip is not None:
                torch.nn.utils.clip_grad_norm_(self._actor_params, clip, foreach=True)
                torch.nn.utils.clip_grad_norm_(self._critic_params, clip, foreach=True)
            for opt in self.optimizers.values():
                opt.step()
            with torch.no_grad():  # (else the targets would join the autograd graph, update after update)
                torch._foreach_lerp_(self._target_params, self._critic_params, self.cfg.tau)
        finite = torch.isfinite(td_error)
        stats = torch.cat([losses.detach(), alpha.view(1), entropy.view(1), td_error[finite].mean().view(1)])
        keys = ("loss_qvalue", "loss_actor", "loss_alpha", "alpha", "entropy", "td_error")
        return {**dict(zip(keys, stats.tolist(), strict=True)), "skipped": float(skipped)}

    # ------------------------------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        return {
            "format": LEARNER_FORMAT,
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "target_critic": self.target_critic.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "optimizers": {k: opt.state_dict() for k, opt in self.optimizers.items()},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Load ``state_dict()``'s output.

        Raises:
            ValueError: another layout (a checkpoint from before the Learner: commit 14b4eb3 reads those),
                or mismatching shapes.
        """
        if state.get("format") != LEARNER_FORMAT:
            raise ValueError(
                f"not a Learner state ({LEARNER_FORMAT}); a checkpoint from before the Learner is read by "
                "commit 14b4eb3 (git checkout 14b4eb3)"
            )
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.target_critic.load_state_dict(state["target_critic"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        for k, opt in self.optimizers.items():
            opt.load_state_dict(state["optimizers"][k])


class SACLossLearner(_UpdateStep):
    """TorchRL's ``SACLoss`` behind the Learner interface (the recurrent variant; see the module docstring).

    Its state is the pre-Learner checkpoint layout, ``{"loss": ..., "optimizers": ...}``.
    """

    def __init__(
        self,
        agent_cfg: AgentConfig,
        sac_cfg: SACConfig,
        actor: ProbabilisticActor,
        observation_spec: TensorSpec,
        action_spec: TensorSpec,
    ) -> None:
        device = next(actor.parameters()).device
        self.actor = actor
        critic = make_critic(agent_cfg, observation_spec, action_spec).to(device)
        self.loss, self.target_updater = make_loss(sac_cfg, actor, critic, action_spec)
        self.loss.to(device)
        self.optim = make_optimizers(sac_cfg, self.loss)
        self._recurrent = find_lstm(actor) is not None

    @property
    def alpha(self) -> float:
        return float(self.loss.log_alpha.detach().exp())

    def _step(self, batch: TensorDictBase) -> dict[str, float]:
        """One gradient step with TorchRL's ``SACLoss`` (it writes ``batch["td_error"]``)."""
        with set_recurrent_mode(True) if self._recurrent else nullcontext():
            embed_batch(self.actor, batch)
            out = self.loss(batch)
        total = out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]
        skipped = not bool(torch.isfinite(total))
        if not skipped:
            self.optim.zero_grad()
            total.backward()
            self.optim.step()
            self.target_updater.step()
        td_error = batch.get("td_error")
        return {
            "loss_qvalue": float(out["loss_qvalue"].detach()),
            "loss_actor": float(out["loss_actor"].detach()),
            "loss_alpha": float(out["loss_alpha"].detach()),
            "alpha": float(out["alpha"]),
            "entropy": float(out["entropy"]),
            "td_error": float(td_error[torch.isfinite(td_error)].mean()),
            "skipped": float(skipped),
        }

    def state_dict(self) -> dict[str, Any]:
        return {"loss": self.loss.state_dict(), "optimizers": self.optim.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optim.load_state_dict(state["optimizers"])


def make_learner(
    agent_cfg: AgentConfig,
    sac_cfg: SACConfig,
    actor: ProbabilisticActor,
    observation_spec: TensorSpec,
    action_spec: TensorSpec,
) -> Learner | SACLossLearner:
    """The lean ``Learner`` for feed-forward actors, ``SACLossLearner`` for the LSTM variant."""
    cls = SACLossLearner if agent_cfg.lstm else Learner
    return cls(agent_cfg, sac_cfg, actor, observation_spec, action_spec)
