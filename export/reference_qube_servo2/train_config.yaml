plant:
  name: qube_servo2
  g: 9.81
  arm:
    length: 0.085
    inertia: 5.7799e-05
    damping: 0.001
    limit: 1.9634954
  pendulum:
    mass: 0.024
    length: 0.129
    com: 0.0645
    inertia: 3.3282e-05
    damping: 5.0e-05
  motor:
    resistance: 8.4
    inductance: 0.00116
    torque_constant: 0.042
    back_emf_constant: 0.042
    rotor_inertia: 4.0e-06
    max_voltage: 12.0
reward:
  arm_angle: 0.1
  pendulum_angle: 0.2
  arm_velocity: 0.001
  pendulum_velocity: 0.001
  action: 0.01
  action_change: 0.01
  baseline: 1.0
  baseline_arm_angle: 0.95
  baseline_arm_velocity: 30.0
  termination: -150.0
  upright_arm_angle: 0.4
  upright_action: 0.04
  upright_action_change: 0.09
env:
  period: 0.005
  episode_time: 5.0
  substeps: 4
  motor_model: auto
  compile_dynamics: true
  dtype: float32
  action_delay: 0
  latency:
  - 0.0
  - 0.005
  reset:
    arm_angle:
    - -0.7853981634
    - 0.7853981634
    pendulum_angle:
    - 2.3561944902
    - 3.926990817
    arm_velocity:
    - 0.0
    - 0.0
    pendulum_velocity:
    - 0.0
    - 0.0
  sensors:
    counts_per_revolution: 2048
    angle_noise_std: 0.0
    velocity_cutoff_hz: 50.0
    count_phase: 0.0
    random_count_phase: true
  randomization:
    relative_range: 0.0
    per_parameter:
      arm.length: 0.03
      arm.inertia: 0.2
      arm.damping: 0.8
      pendulum.mass: 0.03
      pendulum.com: 0.05
      pendulum.inertia: 0.1
      pendulum.damping: 0.8
      motor.resistance: 0.15
      motor.inductance: 0.3
      motor.torque_constant: 0.1
      motor.back_emf_constant: 0.1
      motor.rotor_inertia: 0.15
    log_uniform_factor:
      motor.inductance:
      - 0.01
      - 1.3
    log_uniform_share: 0.5
    coulomb_friction:
      arm:
      - 0.0
      - 0.0
      pendulum:
      - 0.0
      - 0.0
algo:
  name: td3
  gamma: 0.99
  tau: 0.01
  policy_noise: 0.2
  noise_clip: 0.5
  policy_delay: 2
  exploration: ou
  exploration_sigma: 0.3
  exploration_correlation_steps: 30
  loss_function: l2
  hidden_sizes:
  - 64
  - 64
  critic_hidden_sizes: []
  critic_layer_norm: true
  actor_average_tau: 0.00025
  smoothness_spatial_weight: 2.0
  smoothness_temporal_weight: 0.1
  smoothness_observation_std:
  - 0.01
  - 0.01
  - 0.3
  - 0.01
  - 0.01
  - 0.3
  - 0.0
  critic_privileged: true
  anchor_weight: 0.0
  actor_zero_at_upright: true
collector:
  num_envs: 16
  frames_per_batch: 64
  compile_dynamics: true
  init_random_frames: 5056
  updates_per_frame: 2.0
  upright_start_fraction: 0.5
  upright_start_pendulum_angle:
  - -0.3
  - 0.3
  upright_start_arm_velocity:
  - -4.0
  - 4.0
  upright_start_pendulum_velocity:
  - -4.0
  - 4.0
  edge_weighted_randomization: false
replay_buffer:
  capacity: 1000000
  batch_size: 128
  n_steps: 1
  mirror_fraction: 0.5
optim:
  actor_lr: 0.001
  critic_lr: 0.001
  grad_clip: 1.0
logger:
  backend: csv
  log_every_frames: 5000
seed: 3
resume: null
init_from: null
init_from_replay_buffer: false
train:
  max_episodes: 1000
  window: 10
  stop_return: .inf
  stop_success_rate: 1.0
  max_frames: 250000
  eval_every_frames: 10000
  eval_episodes: 100
  checkpoint_every_frames: 10000
  threads: 1
  compile_update: true
  actor_hold_frames: 0
  vectorized_seeds: 1
