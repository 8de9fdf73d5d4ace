# The seed's environment: its Ts, Tf and reset, ideal sensors, the nominal plant, no latency (Table III's
# conditions). rip-train trains on env=sim2real (the realistic model of a rig) built on top of this.
period: 0.005              # Ts (s), 200 Hz
episode_time: 5.0          # Tf (s): 1000 steps, then truncation
substeps: 4                # RK4 steps per period (1.25 ms); docs/model.md has the error study
motor_model: auto          # auto | dynamic | quasi_static (rip_torchrl/plant/simulator.py)
compile_dynamics: false    # torch.compile the RK4 period (fast after a ~15 s warm-up per shape)
dtype: float32
action_delay: 0            # whole steps between the policy's action and the amplifier
latency: [0.0, 0.0]        # s, per episode, whole substeps up to one period (see sim2real.yaml)
reset:                     # seed's localResetFcn: uniform ranges (rad, rad/s)
  arm_angle: [-0.7853981634, 0.7853981634]
  pendulum_angle: [2.3561944902, 3.9269908170]
  arm_velocity: [0.0, 0.0]
  pendulum_velocity: [0.0, 0.0]
sensors:
  counts_per_revolution: 0 # 0 = ideal angles
  angle_noise_std: 0.0     # rad
  velocity_cutoff_hz: 50.0 # velocity estimator low-pass (used with non-ideal sensors)
  count_phase: 0.0         # where the count edges sit, in [0, 1) count: 0 floor, 0.5 the nearest count
  random_count_phase: false # true: each episode draws both phases from U[0, 1), as a rig zeroed at power-up
randomization:
  relative_range: 0.0      # every physical parameter scaled by 1 + U(-r, r) per episode
  per_parameter: {}        # e.g. {pendulum.mass: 0.3}
  log_uniform_factor: {}   # {key: [low, high]}: that parameter times a log-uniform factor instead
  log_uniform_share: 1.0   # the share of episodes whose log_uniform_factor keys draw that way
  coulomb_friction:         # U(low, high) per episode; the plant YAML has none (Table I: viscous only)
    arm: [0.0, 0.0]         # of the motor's stall torque k_t V_max / R
    pendulum: [0.0, 0.0]    # of the pendulum's gravity torque m g l
