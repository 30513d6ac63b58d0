# The paper's real-scene experiment (section IV.3, Fig. 9), rebuilt for saccl. See docs/survey.md:
# the obstacle sizes, positions and attenuations are guesses (the paper gives none), and the survey
# beside this file is SYNTHETIC (the paper's raw data is not public).
name: real_scene
description: >-
  The paper's 6 m x 6 m real scene: a Co-60 source (6.6e7 Bq) at (1.5, 5.0) m, two wooden boards and
  one iron plate, the robot entering from the wall y = 0. The detector reads the map measured by the
  SYNTHETIC survey real_scene_survey.csv (field.model measured).
arena: [6.0, 6.0]
source:
  intensity_cpm: 5496.0    # K / 4 pi of the survey's fit (docs/survey.md), rounded; used by the filters' priors
  background_cpm: 20.6     # H_b of the survey's fit, rounded: the background the pf_* baselines are told
obstacles:
  # Modelled 5 cm thick (the robot must collide with them); mu is chosen so that mu * 0.05 m equals the
  # real plate's mu * thickness for a ray crossing it square on.
  - {name: iron_plate, center: [1.5, 3.9], size: [1.0, 0.05], mu_per_m: 8.7}   # 1 cm iron: 0.437 cm^-1 x 1 cm
  - {name: board_1, center: [3.2, 2.6], size: [1.2, 0.05], mu_per_m: 3.8}      # 5 cm wood, 0.6 g/cm^3: 0.038 cm^-1
  - {name: board_2, center: [2.9, 4.6], size: [0.05, 1.2], mu_per_m: 3.8}
start_region: {x: [0.0, 6.0], y: [0.0, 1.0]}
source_region: {x: [1.5, 1.5], y: [5.0, 5.0]}
min_start_source_distance_m: 1.0
field:
  model: measured
  survey: real_scene_survey.csv
  exclude_within_m: 1.0
