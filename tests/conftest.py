import os
from pathlib import Path

import pytest

# Offscreen GL must be chosen before mujoco is imported anywhere (the README test command sets it too).
os.environ.setdefault("MUJOCO_GL", "egl")

# No per-example deadline: CI and this machine are shared, and a slow example is not a failure.
from hypothesis import settings  # noqa: E402

settings.register_profile("saccl", deadline=None)
settings.load_profile("saccl")


@pytest.fixture(scope="session")
def tiny(tmp_path_factory) -> Path:
    """6 m x 6 m free arena; start near the entrance, the source in a 2 m x 1.5 m patch; radius 1 m, 20 steps
    (the training tests' scenario file)."""
    from saccl.task.catalog import save_scenario
    from saccl.task.scenario import Region, Scenario

    scenario = Scenario(
        name="tiny",
        arena=(6.0, 6.0),
        success_radius_m=1.0,
        max_steps=20,
        start_region=Region((0.0, 6.0), (0.0, 1.5)),
        source_region=Region((2.0, 4.0), (3.5, 5.0)),
    )
    return save_scenario(scenario, tmp_path_factory.mktemp("scenario") / "tiny.yaml")
