"""Agents: SAC networks from TorchRL parts (``saccl.agents.sac``) and the update (``saccl.agents.learner``)."""

from saccl.agents.learner import Learner, RecurrentLearner, TwinQ, make_learner
from saccl.agents.sac import (
    AgentConfig,
    Optimizers,
    SACConfig,
    find_lstm,
    make_actor,
    make_critic,
    make_loss,
    make_optimizers,
)

__all__ = [
    "AgentConfig",
    "Learner",
    "Optimizers",
    "SACConfig",
    "RecurrentLearner",
    "TwinQ",
    "find_lstm",
    "make_actor",
    "make_critic",
    "make_learner",
    "make_loss",
    "make_optimizers",
]
