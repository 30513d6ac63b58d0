# The generalist (issue #16): one saccl_belief run over the bright, cluttered sites mixed with the
# paper's physics. Domain randomisation per episode: the source's physics from source.mix of the
# sites_mix scenario (the paper's 5520 / 20 CPM in 1 episode of 4, 6,000-60,000 CPM over 600-3,000 CPM in
# 3 of 4), the layout (0-7 unknown boxes, half full blocks, random sizes and yaw) and the source position.
# The regional curriculum orders the source positions by difficulty (distance from the entrance). The
# speed rule keys its tiers on the reading less an on-line background estimate, so it still means
# "near the source" over 1000 CPM of background.
#   python train/sac.py --config train/configs/sites.yaml --threads 1 --out runs/sites --run-name generalist_s0
scenario: sites_mix
variant: saccl_belief
episodes: 6000             # 38.9 min on an idle 2-core machine (2026-12-20, docs/performance.md); ~2 h before
env:
  speed:
    reference: estimate    # the tiers on (reading - background estimate), docs/env.md
eval:
  every_episodes: 200      # validation on 100 sites_mix cases costs more (longer episodes)
  target_success: 1.0      # stop on a perfect validation only: at 0.95 it stopped at episode 2000 with 92% on the new groups
checkpoint:
  every_episodes: 200
