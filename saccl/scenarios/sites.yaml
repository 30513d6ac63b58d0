# Built-in scenario "sites": the family of bright, cluttered sites of RAD-A2C's benchmark (Proctor et
# al. 2021): sources of 6,000-60,000 CPM at 1 m over backgrounds of 600-3,000 CPM, and 0-7 boxes of a
# few metres with corridors between them, from 10 m^-1 (the paper's 0.1 cm^-1) to a full block. The
# robot starts in the entrance zone at least 10 m from the source. Box sizes, gaps, the full-block share
# and the mu range are this project's reading of "a few metres"; see docs/scenarios.md. Format:
# docs/scenarios.md.
name: sites
description: >-
  Bright, cluttered sites (RAD-A2C-like): source 6,000-60,000 CPM at 1 m, background 600-3,000 CPM,
  0-7 unknown boxes with sides 1.5-3.5 m, random yaw, half of them full blocks and the others
  mu 10-50 m^-1, at least 1 m apart; start in y 0-5 m, at least 10 m from the source.
source:
  intensity_cpm: [6000.0, 60000.0]   # CPM at 1 m
  background_cpm: [600.0, 3000.0]    # CPM
unknown_obstacles:
  count: [0, 7]                       # per case, uniform
  size: [1.5, 3.5]                    # m, each side drawn independently
  mu_per_m: [10.0, 50.0]              # m^-1, when not a full block
  full_block_fraction: 0.5            # each box a full block (mu = inf) with this chance
  yaw: [0.0, 1.5708]                  # rad
  region: {x: [0.0, 20.0], y: [5.5, 20.0]}
  min_gap_m: 1.0                      # m: corridors about twice the robot's width (0.56 m)
min_start_source_distance_m: 10.0
