# Built-in scenario "several": the layout of "unknown" (the two fixed, known obstacles and one unknown per
# episode) with 0 to 3 sources of 2,000-20,000 CPM at 1 m, at least 2 m apart and 1 m from the start,
# 300 steps: the family of the shipped multi_* sets (docs/multisource.md), for training a searcher of
# several sources. Format: docs/scenarios.md.
name: several
description: >-
  The layout of "unknown" with 0-3 sources of 2,000-20,000 CPM at 1 m, at least 2 m apart and 1 m from
  the start; 300 steps.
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
  count: 1
  size: [1.0, 3.0]
  mu_per_cm: [0.1, 0.2]
  region: {x: [0.0, 20.0], y: [6.0, 20.0]}
  min_gap_m: 0.6
source:
  count: [0, 3]
  intensity_cpm: [2000.0, 20000.0]
  min_separation_m: 2.0
max_steps: 300
min_start_source_distance_m: 1.0
