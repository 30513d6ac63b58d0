"""The task: scenarios and cases, test-set files, and the Gymnasium env ``RadSearchEnv``."""

from saccl.task.env import EnvConfig, ObservationConfig, RadSearchEnv, RewardConfig, SpeedConfig

__all__ = ["EnvConfig", "ObservationConfig", "RadSearchEnv", "RewardConfig", "SpeedConfig"]
