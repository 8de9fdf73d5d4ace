# @package _global_
# The seed paper's Table II and reward scale, with every deviation of ours switched off:
#   rip-train +experiment=paper
# Table II leaves gamma, tau and the exploration noise unstated: these are MATLAB's rlTD3AgentOptions
# defaults (gamma 0.99, tau 0.005, white Gaussian exploration 0.1, target smoothing 0.2 clipped at 0.5).
# Not the seed's: 16 envs are stepped as one batch, at one gradient step per env step as Table II's
# learning frequency 1 (the update-to-data ratio is the seed's; only the order of collection differs).
defaults:
  - override /reward: seed_scale
  - override /env: default          # ideal sensors, the nominal plant, no latency
  - _self_

algo:
  name: td3
  gamma: 0.99
  tau: 0.005
  exploration: gaussian
  exploration_sigma: 0.1
  policy_noise: 0.2
  noise_clip: 0.5
  loss_function: l2
  critic_layer_norm: false
  critic_privileged: false
  actor_average_tau: 1.0           # the trained actor itself
  smoothness_spatial_weight: 0.0
  smoothness_temporal_weight: 0.0
optim:
  actor_lr: 1.0e-4
  critic_lr: 1.0e-3
reward:
  baseline_arm_angle: 1.0471976     # the seed's theta_max, pi/3, whatever the plant's own settings
replay_buffer:
  capacity: 1000000
  batch_size: 128
  n_steps: 1
  mirror_fraction: 0.0              # plain sampling, whatever the plant's own settings
collector:
  updates_per_frame: 1.0
  init_random_frames: 0
  upright_start_fraction: 0.0       # every episode from the seed's reset
train:
  stop_return: 860.0                # the seed's criterion on its reward scale
  stop_success_rate: 2.0            # never: the seed stops on the return window only
  max_episodes: 1000
