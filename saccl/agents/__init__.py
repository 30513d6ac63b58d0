"""Agents: SAC built from TorchRL parts (``saccl.agents.sac``)."""

from saccl.agents.sac import (
    AgentConfig,
    Optimizers,
    SACConfig,
    embed_batch,
    find_lstm,
    make_actor,
    make_critic,
    make_loss,
    make_optimizers,
)

__all__ = [
    "AgentConfig",
    "Optimizers",
    "SACConfig",
    "embed_batch",
    "find_lstm",
    "make_actor",
    "make_critic",
    "make_loss",
    "make_optimizers",
]
