# Built-in scenario "unknown": "fixed" plus one obstacle per episode that the agent does not know
# (section IV.2): random position, shape and attenuation in [0.1, 0.2] cm^-1. The side-length range,
# the region (y >= 6 m, clear of the entrance zone y <= 5 m) and the 0.6 m gap are this project's
# choices. Format: docs/scenarios.md.
name: unknown
description: >-
  The two fixed, known obstacles of "fixed" plus one unknown obstacle per episode: sides 1-3 m,
  random yaw, mu 0.1-0.2 cm^-1, anywhere with y >= 6 m and at least 0.6 m from walls and obstacles.
obstacles:
  - name: fixed_west
    center: [6.0, 10.0]
    size: [2.0, 2.0]
    mu_per_cm: 0.1
  - name: fixed_east
    center: [14.0, 12.0]
    size: [2.0, 2.0]
    mu_per_cm: 0.1
unknown_obstacles:
  count: 1                          # exactly one per episode
  size: [1.0, 3.0]                  # m, each side drawn independently
  mu_per_cm: [0.1, 0.2]             # = mu_per_m [10, 20]
  region: {x: [0.0, 20.0], y: [6.0, 20.0]}
  min_gap_m: 0.6
