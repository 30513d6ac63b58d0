"""Gymnasium environments. Importing ``saccl`` registers them."""

from saccl.envs.rad_search import EnvConfig, ObservationConfig, RadSearchEnv, RewardConfig, SpeedConfig

__all__ = ["EnvConfig", "ObservationConfig", "RadSearchEnv", "RewardConfig", "SpeedConfig"]
