# The paper's training setup, as far as it states one (section IV and Table 2): 256x256 networks,
# batch 256, one update per env step, the partition curriculum with 500 episodes per region (early
# advance at 90% over 50 episodes, our choice: the paper names no threshold), 8000 episodes, no guide.
#   python train/sac.py --config train/configs/paper.yaml --scenario fixed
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
guide:
  policy: none
  bc_weight: 0.0
episodes: 8000
