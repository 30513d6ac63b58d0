# The any-site generalist (issue #35): one saccl_belief run over the built-in family "world" (5-50 m
# sites, corridors, rooms with doorways, boxes and thin plates, the paper's and the bright sites'
# physics; docs/scenarios.md, "Site families"), with the metric observation frame, so that a situation
# around the robot reads the same in every site (docs/env.md, "Frames"), and the belief's sectors, so
# that the policy sees which directions around it are still unexplored; since 2026-12-25 the first leg keeps
# its distance from a known box and the robot slides along obstacles (results/world/world_slide_s*; the
# earlier runs there were trained without both). The curriculum's regions are, for a
# family, regions of its difficulty square (x the site size, y the clutter): the four stages below grow
# both together, 5-9 m and the least clutter first, up to 5-50 m and all of it.
#   python train/sac.py --config train/configs/world.yaml --out runs/world --run-name world_s0
scenario: world
variant: saccl_belief
episodes: 6000
env:
  observation:
    frame: metric
    sectors: 8             # where the belief's mass lies around the robot: the unexplored directions (docs/env.md)
    leg: distance          # the first leg keeps the distance the robot has from a known box (docs/env.md)
  slide:
    clearance_m: 0.4       # slide along what a range ray sees within 0.4 m, not stay pinned (docs/env.md)
  speed:
    reference: estimate    # the tiers on (reading - background estimate), docs/env.md
curriculum:
  regions:
    - [[0.0, 0.25], [0.0, 0.25]]
    - [[0.25, 0.5], [0.25, 0.5]]
    - [[0.5, 0.75], [0.5, 0.75]]
    - [[0.75, 1.0], [0.75, 1.0]]
eval:
  every_episodes: 200
  target_success: 1.0
checkpoint:
  every_episodes: 200
