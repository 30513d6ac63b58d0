"""The SAC update: a ``Learner`` owns the losses, the three Adams, the target critics and the PER errors.

``make_learner(agent_cfg, sac_cfg, actor, observation_spec, action_spec)`` returns one of two learners with
the same interface, ``update(batch) -> metrics``, ``alpha``, ``state_dict()`` and ``load_state_dict()``.
``update`` writes the batch's TD errors into ``batch["td_error"]``; the training loop writes them back to the
replay as PER priorities (``saccl.agents.replay.update_priorities``) and steps the beta schedule itself:

- ``Learner`` (feed-forward actors): one fused SAC step written on torch primitives. The twin critics are
  one ensemble MLP (``TwinQ``: weights stacked ``[2, out, in]``, evaluated with ``baddbmm``), the batch
  is read once from the sampled tensordict, Adam is ``fused`` and the target update is one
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
- ``RecurrentLearner`` (the LSTM variant ``sac_lstm``): the same step, with a memory that the critic loss
  trains. The actor's LSTM is the shared encoder: the critics read ``[observation, embed]`` with the
  gradient, the actor head reads the embedding detached (the convention of SAC-AE and DrQ: the actor loss
  would otherwise move the memory to flatter the critics). A batch is ``[slices, time]`` of within-episode
  sequences (``saccl.agents.replay``). Each slice starts from the recurrent state the actor had when it
  collected the slice's first step (the stored state of R2D2, Kapturowski et al. 2019), runs
  ``agent.lstm_burn_in`` steps without gradient to refresh it, and contributes losses on the remaining
  valid steps (``("collector", "mask")``). The target critics read a target encoder (a Polyak copy of the
  LSTM, updated with the critics), the next action is drawn on the online embedding, as when acting.

Checkpoints: ``state_dict()`` is a ``weights_only``-loadable dict.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from torch import nn
from torchrl.data import TensorSpec
from torchrl.modules import ProbabilisticActor
from torchrl.modules.distributions.utils import safetanh_noeps

from saccl.agents.sac import (
    ACTIVATIONS,
    RECURRENT_KEYS,
    AgentConfig,
    SACConfig,
    _dim,
    _GaussianHead,
    find_lstm,
)

__all__ = ["LEARNER_FORMAT", "Learner", "RecurrentLearner", "TwinQ", "make_learner"]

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

    recurrent = False
    """Whether this learner takes ``[slices, time]`` batches of an actor with an LSTM."""

    def __init__(
        self,
        agent_cfg: AgentConfig,
        sac_cfg: SACConfig,
        actor: ProbabilisticActor,
        observation_spec: TensorSpec,
        action_spec: TensorSpec,
    ) -> None:
        lstm = find_lstm(actor)
        if (lstm is not None) != self.recurrent:
            raise ValueError("Learner is for feed-forward actors, RecurrentLearner for the LSTM variant")
        low, high = action_spec.space.low, action_spec.space.high
        if not (bool((low == -1).all()) and bool((high == 1).all())):
            raise ValueError(f"Learner expects actions in [-1, 1], got [{low}, {high}]")
        heads = [m for m in actor.modules() if isinstance(m, _GaussianHead)]
        if len(heads) != 1:
            raise ValueError("expected an actor from make_actor (one _GaussianHead)")
        device = next(actor.parameters()).device
        obs_dim, act_dim = _dim(observation_spec), _dim(action_spec)
        q_in = obs_dim + (0 if lstm is None else lstm.lstm.hidden_size) + act_dim
        self.cfg = sac_cfg
        self.actor = actor
        self._head = heads[0]
        self.critic = TwinQ(q_in, agent_cfg.hidden_sizes, agent_cfg.activation).to(device)
        self.target_critic = TwinQ(q_in, agent_cfg.hidden_sizes, agent_cfg.activation).to(device)
        self.target_critic.load_state_dict(self.critic.state_dict())
        self.target_critic.requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.tensor(math.log(sac_cfg.alpha_init), device=device))
        self.target_entropy = float(-act_dim if sac_cfg.target_entropy == "auto" else sac_cfg.target_entropy)
        self.gamma = torch.tensor(sac_cfg.gamma, device=device)  # float32, as SACLoss's value estimator
        self._distance = _DISTANCES[sac_cfg.loss_function]
        # The encoder (the actor's LSTM, if any) trains with the critics: the actor's Adam takes the rest.
        encoder = [] if lstm is None else list(lstm.lstm.parameters())
        self._actor_params = [p for p in actor.parameters() if all(p is not q for q in encoder)]
        self._critic_params = [*self.critic.params(), *encoder]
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
        pi_in: torch.Tensor,
        q_in: torch.Tensor,
        action: torch.Tensor,
        next_pi_in: torch.Tensor,
        next_q_in: torch.Tensor,
        reward: torch.Tensor,
        terminated: torch.Tensor,
        weight: torch.Tensor | None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """``[loss_q, loss_actor, loss_alpha]`` (reduced), the entropy, alpha and the TD errors ``[B]``.

        ``pi_in`` is what the actor head reads (and the critics, for the actor loss), ``q_in`` what the
        critics read for their own loss, ``next_q_in`` what the target critics read: all the observation for a
        feed-forward actor; for a recurrent one the observation and the embedding (detached in ``pi_in``).
        """
        alpha = self.log_alpha.detach().exp()
        with torch.no_grad():
            next_action, next_log_prob, _ = self._pi(next_pi_in)
            next_value = self.target_critic(next_q_in, next_action).min(0).values - alpha * next_log_prob
            target = reward + self.gamma * (~terminated) * next_value
        q = self.critic(q_in, action)
        td_error = (q.detach() - target).abs().max(0).values
        loss_q = self._distance(q, target.expand_as(q), reduction="none").sum(0)
        new_action, log_prob, _ = self._pi(pi_in)
        min_q = self.critic(pi_in, new_action, detach=True).min(0).values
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
        obs, next_obs = batch.get("observation"), nxt.get("observation")
        return (
            obs,
            obs,
            batch.get("action"),
            next_obs,
            next_obs,
            nxt.get("reward").squeeze(-1),
            nxt.get("terminated").squeeze(-1),
            batch.get("priority_weight", None),
        )

    def _write_td_error(self, batch: TensorDictBase, td_error: torch.Tensor) -> None:
        batch.set("td_error", td_error)

    def _step(self, batch: TensorDictBase) -> dict[str, float]:
        """One gradient step on ``batch``; writes ``batch["td_error"]``."""
        losses, entropy, alpha, td_error = self._losses(*self._inputs(batch))
        self._write_td_error(batch, td_error)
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


class RecurrentLearner(Learner):
    """The Learner's step for an actor with an LSTM (``sac_lstm``), on ``[slices, time]`` batches; see the
    module docstring. Same arguments as ``Learner``; ``agent_cfg.lstm_burn_in`` steps of each slice only
    refresh the stored state."""

    recurrent = True

    def __init__(
        self,
        agent_cfg: AgentConfig,
        sac_cfg: SACConfig,
        actor: ProbabilisticActor,
        observation_spec: TensorSpec,
        action_spec: TensorSpec,
    ) -> None:
        super().__init__(agent_cfg, sac_cfg, actor, observation_spec, action_spec)
        self.encoder = find_lstm(actor).lstm
        self.target_encoder = copy.deepcopy(self.encoder).requires_grad_(False)
        self._target_params = [*self._target_params, *self.target_encoder.parameters()]
        self.burn_in = agent_cfg.lstm_burn_in
        self._valid: torch.Tensor | None = None

    def _inputs(self, batch: TensorDictBase) -> tuple[torch.Tensor | None, ...]:
        """The arguments of ``_losses`` over the valid steps after the burn-in, flattened."""
        nxt = batch.get("next")
        obs, next_obs = batch.get("observation"), nxt.get("observation")
        # s_0 then each step's next observation: within an episode next_obs[t] is s_{t+1}
        seq = torch.cat([obs[:, :1], next_obs], 1)
        state = tuple(batch.get(k)[:, 0].transpose(0, 1).contiguous() for k in RECURRENT_KEYS)
        b = self.burn_in
        with torch.no_grad():
            online_state = self.encoder(seq[:, :b], state)[1] if b else state
            target_state = self.target_encoder(seq[:, :b], state)[1] if b else state
            target_embed = self.target_encoder(seq[:, b:], target_state)[0][:, 1:]
        embed = self.encoder(seq[:, b:], online_state)[0]  # the embeddings of s_b .. s_T
        mask = batch.get(("collector", "mask"), None)
        if mask is None:
            valid = torch.ones(obs.shape[:2], dtype=torch.bool, device=obs.device)
        else:
            valid = mask.reshape(obs.shape[:2])
        valid = valid[:, b:]
        self._valid = valid
        o, o_next = obs[:, b:][valid], next_obs[:, b:][valid]
        e, e_next = embed[:, :-1][valid], embed[:, 1:][valid].detach()
        return (
            torch.cat([o, e.detach()], -1),
            torch.cat([o, e], -1),
            batch.get("action")[:, b:][valid],
            torch.cat([o_next, e_next], -1),
            torch.cat([o_next, target_embed[valid]], -1),
            nxt.get("reward")[:, b:][valid].squeeze(-1),
            nxt.get("terminated")[:, b:][valid].squeeze(-1),
            None,
        )

    def _write_td_error(self, batch: TensorDictBase, td_error: torch.Tensor) -> None:
        """``td_error`` per step of the batch, zero on the burn-in and the padding."""
        full = torch.zeros(batch.batch_size, dtype=td_error.dtype, device=td_error.device)
        full[:, self.burn_in :][self._valid] = td_error
        batch.set("td_error", full)

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "target_encoder": self.target_encoder.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Load ``state_dict()``'s output; a checkpoint of the SACLoss recurrent learner (before 2026-12-21) is
        refused with the commit that reads it."""
        if "loss" in state:
            raise ValueError(
                "a recurrent checkpoint of TorchRL's SACLoss (sac_lstm before 2026-12-21) is read by commit "
                "5897d83 (git checkout 5897d83)"
            )
        super().load_state_dict(state)
        self.target_encoder.load_state_dict(state["target_encoder"])


def make_learner(
    agent_cfg: AgentConfig,
    sac_cfg: SACConfig,
    actor: ProbabilisticActor,
    observation_spec: TensorSpec,
    action_spec: TensorSpec,
) -> Learner:
    """``Learner`` for feed-forward actors, ``RecurrentLearner`` for the LSTM variant."""
    cls = RecurrentLearner if agent_cfg.lstm else Learner
    return cls(agent_cfg, sac_cfg, actor, observation_spec, action_spec)
