# Built-in scenario "fixed": the paper's two fixed, known square obstacles, mu = 0.1 cm^-1
# (section IV.1). The paper gives no positions or sizes; these (2 m squares centred at (6, 10) and
# (14, 12) m) are this project's choice. Format: docs/scenarios.md.
name: fixed
description: >-
  Two fixed, known 2 m x 2 m square obstacles (mu = 0.1 cm^-1) in the 20 m x 20 m field.
  Positions are this project's choice; the paper gives none.
obstacles:
  - name: fixed_west
    center: [6.0, 10.0]   # m
    size: [2.0, 2.0]      # m, full side lengths
    mu_per_cm: 0.1        # = mu_per_m 10.0
  - name: fixed_east
    center: [14.0, 12.0]
    size: [2.0, 2.0]
    mu_per_cm: 0.1
