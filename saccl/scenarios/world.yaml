# Built-in family "world" (issue #35): every walled site the scenario format can describe, drawn anew
# for each case, for one policy that needs no retraining per site. Arenas 5-50 m on the long side
# (log-uniform) with aspect ratios up to 1:4 (corridors); 0-2 known interior walls with a doorway each;
# 0-7 unknown boxes of 1-5 m (half of them full blocks), 0-2 known boxes, 0-2 known and 0-2 unknown thin
# plates; the paper's physics in 1 case of 4 and the bright sites' in 3 of 4; source and start anywhere.
# Format and the step-limit rule: docs/scenarios.md, "Site families".
name: world
kind: family
description: >-
  Any walled site: 5-50 m, aspect up to 1:4, 0-2 interior walls with doorways, 0-7 unknown boxes of 1-5 m
  (half full blocks), known boxes and thin plates, the paper's or the bright sites' physics; source and
  start anywhere.
side_m: [5.0, 50.0]                 # m, the long side, log-uniform
aspect: [1.0, 4.0]                  # long / short
source:
  mix:
    - {weight: 1.0, intensity_cpm: 5520.0, background_cpm: 20.0}
    - {weight: 3.0, intensity_cpm: [6000.0, 60000.0], background_cpm: [600.0, 3000.0]}
walls:
  count: [0, 2]
  thickness_m: 0.2
  mu_per_m: [10.0, 30.0]            # m^-1: 0.2 m lets through e^-2 to e^-6
  doorway_m: [1.0, 2.0]
  min_room_m: 3.0
obstacles:
  - {name: box, count: [0, 7], length_m: [1.0, 5.0], width_m: [1.0, 5.0], mu_per_m: [10.0, 50.0], full_block_fraction: 0.5}
  - {name: known_box, count: [0, 2], length_m: [1.0, 3.0], width_m: [1.0, 3.0], mu_per_m: [10.0, 20.0], known: true}
  - {name: plate, count: [0, 2], length_m: [0.8, 2.0], width_m: 0.05, mu_per_m: [3.0, 100.0], known: true}
  - {name: unknown_plate, count: [0, 2], length_m: [0.8, 2.0], width_m: 0.05, mu_per_m: [3.0, 100.0]}
min_gap_m: 1.0
min_start_source_distance_m: 10.0   # m, or 0.3 of the diagonal in smaller sites
