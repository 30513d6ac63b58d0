import os

# Offscreen GL must be chosen before mujoco is imported anywhere (the README test command sets it too).
os.environ.setdefault("MUJOCO_GL", "egl")
