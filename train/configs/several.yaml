# A searcher of several sources (issue #37): saccl_belief on the built-in "several" (the unknown layout
# with 0-3 sources; docs/multisource.md). It sees how many it has found and P(another source), its belief
# is of the next source with the found ones taken out (env.observation.found), and its action's third
# component declares the search complete (env.declare). Its curriculum is over the number of sources: cases of
# at most one source, then two, then the scenario's 0-3.
#   python train/sac.py --config train/configs/several.yaml --out runs/several --run-name several_s0
scenario: several
variant: saccl_belief
episodes: 3000
env:
  declare: true
  observation:
    found: true
eval:
  every_episodes: 200
  target_success: 1.0
checkpoint:
  every_episodes: 200
curriculum:
  source_counts: [1, 2]
