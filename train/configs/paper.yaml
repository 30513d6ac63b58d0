# The paper's method (variant saccl: no belief) with the training setup as far as the paper states one
# (section IV): the partition curriculum with 500 episodes per region, then the whole area, and 8000
# episodes. Its Table 4 is not in the text, so the 256x256 networks, batch 256 and one update per env step
# are the usual SAC values (the first session's defaults); the early advance at 90% over 50 episodes is
# our choice (the paper names no threshold).
#   python train/sac.py --config train/configs/paper.yaml --scenario fixed
variant: saccl
agent:
  hidden_sizes: [256, 256]
sac:
  batch_size: 256
  utd_ratio: 1.0
curriculum:
  mode: partition
  episodes_per_region: 500
  success_threshold: 0.9
  window: 50
episodes: 8000
