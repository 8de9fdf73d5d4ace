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
  baseline_arm_angle: 1.0471976
  baseline_arm_velocity: 30.0
  termination: -150.0
env:
  period: 0.005
  episode_time: 5.0
  substeps: 4
  motor_model: auto
  compile_dynamics: false
  dtype: float32
  action_delay: 0
  latency:
  - 0.0
  - 0.0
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
    counts_per_revolution: 0
    angle_noise_std: 0.0
    velocity_cutoff_hz: 50.0
    count_phase: 0.0
    random_count_phase: false
  randomization:
    relative_range: 0.0
    per_parameter: {}
    log_uniform_factor: {}
    log_uniform_share: 1.0
    coulomb_friction:
      arm:
      - 0.0
      - 0.0
      pendulum:
      - 0.0
      - 0.0
policy: onnx
path: export/reference_qube_servo2/actor.onnx
episodes: 100
seed: 0
threads: 1
arm_travel: null
recording: null
plots:
  trajectories: true
  max_episodes: 20
  animation: true
  training_run: null
