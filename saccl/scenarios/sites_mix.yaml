# Built-in scenario "sites_mix": the training mixture of the generalist run (train/configs/sites.yaml):
# the layouts of "sites" (0-7 boxes, half of them full blocks), with the source's physics drawn per case
# from two components: the paper's (5520 CPM at 1 m over 20 CPM, weight 1) and the bright sites'
# (6,000-60,000 over 600-3,000 CPM, weight 3). The start distance is left free (the curriculum places
# the source by region). Format: docs/scenarios.md.
name: sites_mix
description: >-
  Training mixture: the layouts of "sites" with the paper's physics (5520 / 20 CPM) in 1 case of 4 and
  the bright sites' (6,000-60,000 / 600-3,000 CPM) in 3 of 4; no least start distance.
source:
  mix:
    - {weight: 1.0, intensity_cpm: 5520.0, background_cpm: 20.0}
    - {weight: 3.0, intensity_cpm: [6000.0, 60000.0], background_cpm: [600.0, 3000.0]}
unknown_obstacles:
  count: [0, 7]
  size: [1.5, 3.5]
  mu_per_m: [10.0, 50.0]
  full_block_fraction: 0.5
  yaw: [0.0, 1.5708]
  region: {x: [0.0, 20.0], y: [5.5, 20.0]}
  min_gap_m: 1.0
