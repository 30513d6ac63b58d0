scenario: world
variant: saccl_belief
seed: 0
episodes: 6000
max_env_steps: null
max_wall_clock_s: inf
device: cpu
threads: 1
out_dir: /work/main/runs/world
run_name: world_slide_s0
agent:
  hidden_sizes: [128, 128]
  activation: relu
  scale_lb: 0.0001
  lstm: false
  lstm_hidden_size: 128
  lstm_slice_len: 16
  lstm_burn_in: 4
sac: {batch_size: 128, utd_ratio: 1.0, random_steps: 2000, learning_starts: 2000,
  gamma: 0.99, tau: 0.005, actor_lr: 0.0003, critic_lr: 0.0003, alpha_lr: 0.0003,
  alpha_init: 1.0, target_entropy: auto, loss_function: l2, grad_clip_norm: null}
replay: {capacity: 1000000, prioritized: true, alpha: 0.6, beta: 0.4, beta_final: 1.0,
  beta_anneal_updates: 200000, eps: 0.0001, save_in_checkpoint: true}
curriculum:
  enabled: true
  regions:
  - - [0.0, 0.25]
    - [0.0, 0.25]
  - - [0.25, 0.5]
    - [0.25, 0.5]
  - - [0.5, 0.75]
    - [0.5, 0.75]
  - - [0.75, 1.0]
    - [0.75, 1.0]
  order: null
  episodes_per_region: 200
  success_threshold: 0.8
  window: 50
  mode: expanding
  source_counts: []
eval: {every_episodes: 200, n_cases: 100, seed: 20251213, target_success: 1.0, background: true,
  min_train_success: 0.5}
log: {csv: true, tensorboard: true, progress: true, update_every: 100, window: 100,
  record_every: 0, record_frames_every: 0}
checkpoint: {every_episodes: 200, keep: 2}
collector: {kind: process, num_workers: 2, address: null}
env:
  observation:
    history_steps: 3
    n_ranges: 8
    range_max_m: 3.0
    reading_scale_cpm: 1000000.0
    belief: true
    estimator:
      n_particles: 2000
      intensity_bins: 32
      intensity_prior_cpm: [1000.0, 100000.0]
      background_prior_cpm: [1.0, 5000.0]
      resample_ess: 0.5
      jitter_floor_m: 0.02
      jitter_floor_log: 0.02
      r_min_m: 0.1
      r0_m: 1.0
    frame: metric
    sectors: 8
    leg: distance
    found: false
  reward: {success: 10.0, rise: 0.1, new_max: 0.2, obstacle: 0.5, time: 0.05}
  speed:
    adaptive: true
    thresholds_cpm: [1000.0, 5000.0]
    speeds_m_s: [1.0, 0.8, 0.6]
    constant_speed_m_s: 1.0
    reference: estimate
  drive: {heading_gain_per_s: 8.0, max_turn_rate_rad_s: 6.0, reverse_enter_rad: 1.9198621771937625,
    reverse_exit_rad: 1.2217304763960306, max_wheel_speed_rad_s: 20.0, control_hz: 20.0}
  slide: {clearance_m: 0.4, back_off: 1.0}
  r_min_m: 0.1
  control_period_s: 1.0
  render_size: [480, 480]
  declare: false
