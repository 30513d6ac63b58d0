"""The physical model: radiation physics, the MuJoCo world, the drive, rendering. Knows nothing of the task."""
