"""Soft Actor-Critic from TorchRL parts: the actor, the twin critics, the loss and its optimisers.

Builders, each a small function of a typed config (no hyperparameter is hard-coded here):

- ``make_actor(cfg, observation_spec, action_spec)``: a ``ProbabilisticActor`` with a ``TanhNormal``
  over the 2-D direction, optionally behind an ``LSTMModule`` (``cfg.lstm``, the ``sac_lstm`` variant).
- ``make_critic(cfg, observation_spec, action_spec)``: one ``ValueOperator`` Q(s, a); ``SACLoss`` makes
  the twin copies (``num_qvalue_nets=2``) and their target copies.
- ``make_loss(cfg, actor, critic, action_spec)``: ``SACLoss`` (v2, no V net) with automatic
  temperature (``target_entropy="auto"`` = -dim(A)), plus the ``SoftUpdate`` of the target critics.
- ``make_optimizers(cfg, loss)``: three Adams (actor, critics, log-alpha).

Training updates through ``saccl.agents.learner`` (``make_learner``): the lean ``Learner``, and for the LSTM
variant its ``RecurrentLearner``, whose critics train the LSTM. ``make_loss``/``make_optimizers`` are
TorchRL's ``SACLoss`` as configured here: the reference that ``tests/test_learner.py`` checks the Learner
against.

Tensordict keys: ``"observation"`` in, ``"action"`` out; the recurrent variant adds ``"embed"`` (the LSTM
output) and the LSTM's ``"recurrent_state_h"``/``"recurrent_state_c"`` (carried by the env's primer
transform and stored in the replay buffer; see ``saccl.agents.replay``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import TensorSpec
from torchrl.envs.utils import ExplorationType
from torchrl.modules import MLP, LSTMModule, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import SACLoss, SoftUpdate

from saccl.config import ConfigError, Ge, Gt, Le, PositiveFloat, check_fields

__all__ = [
    "ACTIVATIONS",
    "AgentConfig",
    "Optimizers",
    "SACConfig",
    "deterministic_module",
    "make_actor",
    "make_critic",
    "make_loss",
    "make_optimizers",
]

ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU, "silu": nn.SiLU}
EMBED_KEY = "embed"
RECURRENT_KEYS = ("recurrent_state_h", "recurrent_state_c")


# ---------------------------------------------------------------------------------------------- configs
@dataclass(frozen=True)
class AgentConfig:
    """Network architecture (identical across variants, except the LSTM switch)."""

    hidden_sizes: Annotated[tuple[int, ...], Ge(1)] = (128, 128)
    """Hidden layer widths of the actor and of each critic MLP. 128x128 (the paper: 256x256, see
    ``train/configs/paper.yaml``): with batch 128 an update costs a third of the paper's 256x256 / 256,
    and 64x64 learns no sooner (docs/performance.md, "Training: cost per update", "Width and UTD")."""
    activation: Literal["relu", "tanh", "elu", "silu"] = "relu"
    """Hidden activation of all MLPs."""
    scale_lb: Annotated[float, Gt(0)] = 1e-4
    """Lower bound of the TanhNormal's pre-tanh standard deviation."""
    lstm: bool = False
    """Put an LSTM over the observation stream in front of the actor and the critics (the ``sac_lstm``
    variant; the critic loss trains it, ``RecurrentLearner``); the replay buffer then samples contiguous
    slices (``lstm_slice_len``) so the LSTM sees history."""
    lstm_hidden_size: Annotated[int, Ge(1)] = 128
    """LSTM hidden units (the embedding width)."""
    lstm_slice_len: Annotated[int, Ge(1)] = 16
    """Steps per sampled sequence when ``lstm`` is on; ``sac.batch_size`` transitions = batch_size //
    lstm_slice_len slices."""
    lstm_burn_in: Annotated[int, Ge(0)] = 4
    """The first steps of each sampled sequence only refresh the stored recurrent state (no loss, no
    gradient; R2D2's burn-in); < ``lstm_slice_len``."""

    def __post_init__(self) -> None:
        check_fields(self)
        if not self.hidden_sizes:
            raise ConfigError("must be a non-empty tuple of widths >= 1", "hidden_sizes")
        if self.lstm_burn_in >= self.lstm_slice_len:
            raise ConfigError(
                f"must be < lstm_slice_len ({self.lstm_slice_len}), got {self.lstm_burn_in}", "lstm_burn_in"
            )


@dataclass(frozen=True)
class SACConfig:
    """SAC hyperparameters (identical across variants)."""

    batch_size: Annotated[int, Ge(1)] = 128
    """Transitions per gradient step (the paper: 256; with 128x128 nets an update at 128 costs 1/1.2 of one
    at 256: docs/performance.md, "Training: cost per update")."""
    utd_ratio: PositiveFloat = 1.0
    """Gradient steps per environment step (update-to-data ratio); fractions allowed (0.5 = every 2nd step)."""
    random_steps: Annotated[int, Ge(0)] = 2000
    """Environment steps with uniformly random actions at the start of training."""
    learning_starts: Annotated[int, Ge(0)] = 2000
    """Environment steps before the first gradient step (the buffer must hold >= batch_size)."""
    gamma: Annotated[float, Ge(0), Le(1)] = 0.99
    """Discount factor per step."""
    tau: Annotated[float, Gt(0), Le(1)] = 0.005
    """Polyak factor of the target critics: target <- (1 - tau) target + tau online, every step."""
    actor_lr: PositiveFloat = 3e-4
    """Adam learning rate of the actor's MLP (an LSTM encoder trains with the critics, at ``critic_lr``)."""
    critic_lr: PositiveFloat = 3e-4
    """Adam learning rate of the critics and, in ``sac_lstm``, of the LSTM encoder their loss trains."""
    alpha_lr: PositiveFloat = 3e-4
    """Adam learning rate of log(alpha)."""
    alpha_init: PositiveFloat = 1.0
    """Initial temperature alpha."""
    target_entropy: float | Literal["auto"] = "auto"
    """Target entropy of the temperature loss; "auto" = -dim(action) = -2."""
    loss_function: Literal["l2", "smooth_l1", "l1"] = "l2"
    """Critic regression loss."""
    grad_clip_norm: Annotated[float, Gt(0)] | None = None
    """Clip each network's gradient to this global norm (None: no clipping)."""

    def __post_init__(self) -> None:
        check_fields(self)
        if isinstance(self.target_entropy, float) and not math.isfinite(self.target_entropy):
            raise ConfigError(f"must be finite or 'auto', got {self.target_entropy}", "target_entropy")


# ---------------------------------------------------------------------------------------------- networks
class _GaussianHead(nn.Module):
    """MLP over the concatenated inputs -> (loc, scale) of the pre-tanh Gaussian."""

    def __init__(self, mlp: MLP, scale_lb: float) -> None:
        super().__init__()
        self.mlp = mlp
        self.extractor = NormalParamExtractor(scale_lb=scale_lb)

    def forward(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.extractor(self.mlp(*inputs))


def _dim(spec: TensorSpec) -> int:
    if len(spec.shape) != 1:
        raise ValueError(f"expected a flat (1-D) spec, got shape {tuple(spec.shape)}")
    return int(spec.shape[-1])


def _mlp(cfg: AgentConfig, in_features: int, out_features: int) -> MLP:
    return MLP(
        in_features=in_features,
        out_features=out_features,
        num_cells=list(cfg.hidden_sizes),
        activation_class=ACTIVATIONS[cfg.activation],
    )


def make_lstm(cfg: AgentConfig, obs_dim: int) -> LSTMModule:
    """The recurrent encoder: ``observation`` (+ stored state, ``is_init``) -> ``embed``."""
    return LSTMModule(
        input_size=obs_dim,
        hidden_size=cfg.lstm_hidden_size,
        in_key="observation",
        out_key=EMBED_KEY,
    )


def make_actor(cfg: AgentConfig, observation_spec: TensorSpec, action_spec: TensorSpec) -> ProbabilisticActor:
    """pi(a | s): MLP -> (loc, scale) -> TanhNormal on the action box (default [-1, 1]^2).

    Args:
        cfg: the architecture.
        observation_spec: the env's ``observation_spec["observation"]`` (flat).
        action_spec: the env's action spec (flat, bounded).
    """
    obs_dim, act_dim = _dim(observation_spec), _dim(action_spec)
    head_in = ["observation"]
    in_features = obs_dim
    modules: list[TensorDictModule] = []
    if cfg.lstm:
        modules.append(make_lstm(cfg, obs_dim))
        head_in = ["observation", EMBED_KEY]
        in_features = obs_dim + cfg.lstm_hidden_size
    head = _GaussianHead(_mlp(cfg, in_features, 2 * act_dim), cfg.scale_lb)
    modules.append(TensorDictModule(head, in_keys=head_in, out_keys=["loc", "scale"]))
    module = modules[0] if len(modules) == 1 else TensorDictSequential(*modules)
    low = action_spec.space.low
    high = action_spec.space.high
    return ProbabilisticActor(
        module,
        in_keys=["loc", "scale"],
        spec=action_spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": low, "high": high, "tanh_loc": False},
        default_interaction_type=ExplorationType.RANDOM,
        return_log_prob=False,
    )


def make_critic(cfg: AgentConfig, observation_spec: TensorSpec, action_spec: TensorSpec) -> ValueOperator:
    """Q(s, a) -> ``state_action_value`` of a feed-forward actor (``SACLoss``'s critic, the reference)."""
    if cfg.lstm:
        raise ValueError("the recurrent variant's critics live in RecurrentLearner")
    obs_dim, act_dim = _dim(observation_spec), _dim(action_spec)
    return ValueOperator(_mlp(cfg, obs_dim + act_dim, 1), in_keys=["observation", "action"])


def find_lstm(actor: ProbabilisticActor) -> LSTMModule | None:
    """The actor's ``LSTMModule`` (None for the feed-forward variants)."""
    return next((m for m in actor.modules() if isinstance(m, LSTMModule)), None)


class _DeterministicAction(nn.Module):
    """observation -> tanh(loc): the TanhNormal's deterministic action on [-1, 1]^d, as one plain module."""

    def __init__(self, mlp: nn.Module, act_dim: int) -> None:
        super().__init__()
        self.mlp = mlp
        self.act_dim = act_dim

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.mlp(observation)[..., : self.act_dim])


def deterministic_module(actor: ProbabilisticActor) -> nn.Module:
    """The feed-forward actor's deterministic action (evaluation's) as a plain ``nn.Module`` of the
    observation, sharing the actor's weights: what ``saccl.deploy.export`` writes as ONNX.

    Raises:
        ValueError: a recurrent actor (its state would have to travel with every call), or an action box
            other than [-1, 1]^d (``saccl.deploy.export`` reports it as an ``error:`` line).
    """
    if find_lstm(actor) is not None:
        raise ValueError("recurrent (LSTM) actors cannot be exported yet: only the feed-forward variants")
    head = next(m for m in actor.modules() if isinstance(m, _GaussianHead))
    prob = next(m for m in actor.modules() if hasattr(m, "distribution_kwargs"))
    low, high = prob.distribution_kwargs["low"], prob.distribution_kwargs["high"]
    if not (torch.all(low == -1) and torch.all(high == 1)):
        raise ValueError(f"the action box must be [-1, 1]^d, got [{low.tolist()}, {high.tolist()}]")
    return _DeterministicAction(head.mlp, int(low.numel())).eval()


# ---------------------------------------------------------------------------------------------- loss
def make_loss(
    cfg: SACConfig, actor: ProbabilisticActor, critic: nn.Module, action_spec: TensorSpec
) -> tuple[SACLoss, SoftUpdate]:
    """``SACLoss`` with twin critics, auto temperature and TD(0) targets; and its ``SoftUpdate``.

    The loss writes ``td_error`` (max over the twin critics, detached) into its input, and reads
    ``priority_weight`` (set by the prioritized sampler) as importance weights for all three losses:
    ``sum(w * l) / sum(w)``. It masks the bootstrap on ``("next", "terminated")`` only, so truncation
    at ``max_steps`` still bootstraps.
    """
    loss = SACLoss(
        actor_network=actor,
        qvalue_network=critic,
        num_qvalue_nets=2,
        loss_function=cfg.loss_function,
        alpha_init=cfg.alpha_init,
        action_spec=action_spec,
        target_entropy=cfg.target_entropy,
        delay_actor=False,
        delay_qvalue=True,
        use_prioritized_weights="auto",
    )
    loss.make_value_estimator(gamma=cfg.gamma)
    updater = SoftUpdate(loss, tau=cfg.tau)
    return loss, updater


@dataclass
class Optimizers:
    """One Adam per part; ``step`` runs one backward over the summed losses (their gradients do not
    mix: the actor loss sees detached critic params, the alpha loss a detached log-prob)."""

    actor: torch.optim.Adam
    critic: torch.optim.Adam
    alpha: torch.optim.Adam
    grad_clip_norm: float | None = None

    def zero_grad(self) -> None:
        for opt in (self.actor, self.critic, self.alpha):
            opt.zero_grad(set_to_none=True)

    def step(self) -> dict[str, float]:
        """Clip (if configured) and step all three; returns the pre-clip gradient norms."""
        norms: dict[str, float] = {}
        if self.grad_clip_norm is not None:
            for name, opt in (("actor", self.actor), ("critic", self.critic)):
                params = [p for g in opt.param_groups for p in g["params"]]
                norms[name] = float(torch.nn.utils.clip_grad_norm_(params, self.grad_clip_norm))
        for opt in (self.actor, self.critic, self.alpha):
            opt.step()
        return norms

    def state_dict(self) -> dict:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "alpha": self.alpha.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.alpha.load_state_dict(state["alpha"])


def make_optimizers(cfg: SACConfig, loss: SACLoss) -> Optimizers:
    """Adam over the actor params (incl. its LSTM), the twin critic params, and ``log_alpha``: the
    reference path of TorchRL's ``SACLoss``; training's ``Learner`` puts an LSTM encoder with the critics."""
    actor_params = list(loss.actor_network_params.flatten_keys().values())
    critic_params = list(loss.qvalue_network_params.flatten_keys().values())
    return Optimizers(
        actor=torch.optim.Adam(actor_params, lr=cfg.actor_lr),
        critic=torch.optim.Adam(critic_params, lr=cfg.critic_lr),
        alpha=torch.optim.Adam([loss.log_alpha], lr=cfg.alpha_lr),
        grad_clip_norm=cfg.grad_clip_norm,
    )
