import os

# Offscreen GL must be chosen before mujoco is imported anywhere (the README test command sets it too).
os.environ.setdefault("MUJOCO_GL", "egl")

# No per-example deadline: CI and this machine are shared, and a slow example is not a failure.
from hypothesis import settings  # noqa: E402

settings.register_profile("saccl", deadline=None)
settings.load_profile("saccl")
