"""saccl: radiation-source search with a MuJoCo differential-drive robot, and SACCL agents.

Importing the package registers the Gymnasium environments:

- ``saccl/RadSearch-v0`` (pass ``scenario=`` a built-in name, a file path or a Scenario),
- ``saccl/RadSearch-free-v0``, ``saccl/RadSearch-fixed-v0``, ``saccl/RadSearch-unknown-v0``, ``saccl/RadSearch-sites-v0``,
  ``saccl/RadSearch-world-v0`` (a site family: the site is drawn per episode).

The episode length comes from the scenario (or the replayed case), so no TimeLimit wrapper is added.
"""

from __future__ import annotations

from saccl.safeio import pop_invalid_gl_backend

pop_invalid_gl_backend()  # a MUJOCO_GL that mujoco rejects at import would stop even --help; rendering reports it

__version__ = "0.1.0"

BUILTIN_SCENARIOS = ("free", "fixed", "unknown", "sites", "world")
_ENTRY = "saccl.task.env:RadSearchEnv"


def _register() -> None:
    try:
        import gymnasium as gym
    except ImportError:  # the light deploy install (saccl.deploy) has no env
        return
    if "saccl/RadSearch-v0" in gym.registry:
        return
    gym.register(id="saccl/RadSearch-v0", entry_point=_ENTRY)
    for name in BUILTIN_SCENARIOS:
        gym.register(id=f"saccl/RadSearch-{name}-v0", entry_point=_ENTRY, kwargs={"scenario": name})


_register()
