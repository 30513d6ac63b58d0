# Built-in scenario "free": the paper's obstacle-free 20 m x 20 m field (section IV, Appendix).
# Format: docs/scenarios.md. Every field left out takes its default there: source 5520 CPM at 1 m,
# background 20 CPM, start region x [0, 20] y [0, 5] m, source anywhere, success radius 0.5 m,
# 150 steps of 1 s, clearance 0.35 m.
name: free
description: >-
  Obstacle-free 20 m x 20 m radiation field; source anywhere, robot enters from the y = 0 wall
  (start x in [0, 20] m, y in [0, 5] m).
