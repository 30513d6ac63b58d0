"""Training: the config tree, the TorchRL env wrapper, validation, checkpoints, metrics and ``train``.

Entry point: ``python train/sac.py`` (see ``docs/training.md``).
"""

from saccl.training.checkpoint import CheckpointError
from saccl.training.config import VARIANTS, CheckpointConfig, EvalConfig, LogConfig, TrainConfig, make_config
from saccl.training.envs import make_env, raw_env
from saccl.training.loop import load_policy, train
from saccl.training.rundir import RESUMABLE_FIELDS, load_run_config

__all__ = [
    "RESUMABLE_FIELDS",
    "VARIANTS",
    "CheckpointConfig",
    "CheckpointError",
    "EvalConfig",
    "LogConfig",
    "TrainConfig",
    "load_policy",
    "load_run_config",
    "make_config",
    "make_env",
    "raw_env",
    "train",
]
