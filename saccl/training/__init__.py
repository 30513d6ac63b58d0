"""Training: the config tree, the TorchRL env wrapper, evaluation, checkpoints, metrics and ``train``.

Entry point: ``python train/sac.py`` (see ``docs/training.md``).
"""

from saccl.training.checkpoint import CheckpointError
from saccl.training.config import VARIANTS, CheckpointConfig, EvalConfig, LogConfig, TrainConfig, make_config
from saccl.training.envs import make_env, make_validation_cases, raw_env
from saccl.training.evaluate import EvalResult, evaluate
from saccl.training.loop import RESUMABLE_FIELDS, load_policy, load_run_config, train

__all__ = [
    "RESUMABLE_FIELDS",
    "VARIANTS",
    "CheckpointConfig",
    "CheckpointError",
    "EvalConfig",
    "EvalResult",
    "LogConfig",
    "TrainConfig",
    "evaluate",
    "load_policy",
    "load_run_config",
    "make_config",
    "make_env",
    "make_validation_cases",
    "raw_env",
    "train",
]
