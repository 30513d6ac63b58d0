"""The task: scenarios and cases, test-set files, and the Gymnasium env ``RadSearchEnv``.

The env's names load on first use, so that ``saccl.task.observation`` (numpy only) imports without MuJoCo.
"""

from __future__ import annotations

__all__ = ["EnvConfig", "ObservationConfig", "RadSearchEnv", "RewardConfig", "SpeedConfig"]


def __getattr__(name: str):
    if name in __all__:
        from saccl.task import env

        return getattr(env, name)
    raise AttributeError(f"module 'saccl.task' has no attribute {name!r}")
