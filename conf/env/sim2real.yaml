# The realistic model of a user's rig: what rip-train trains on by default (train as deployed) and what
# `rip-eval env=sim2real` checks. Every range r scales its parameter by 1 + U(-r, r), drawn per episode.
defaults:
  - default
  - _self_

# The firmware's own encoders and velocity filter: firmware/build/*/rip_constants.h is generated from
# these keys (rip_torchrl/hil/constants.py), so training and firmware measure the same way.
sensors:
  counts_per_revolution: 2048
  angle_noise_std: 0.0       # an incremental encoder is exact to its count
  velocity_cutoff_hz: 50.0
  # A rig zeroes its encoders wherever they rest at power-up, so where the count edges sit is anyone's: each
  # episode draws both phases from U[0, 1) (a fixed phase of 0, the worst case, parked the QUBE's arm 0.057 rad
  # off centre where a drawn phase gives 0.034 rad on average; BENCHMARKS.md 2026-12-25)
  random_count_phase: true
# Measurement to voltage at the motor (s), per episode in whole RK4 substeps (1.25 ms). The firmware
# itself takes ~0.3 ms (a <25k-instruction step at 84 MHz plus the PWM compare preload); the amplifier,
# the encoder sampling instant and a host in the loop add an unknown part, so anything up to one period.
latency: [0.0, 0.005]
action_delay: 0
randomization:
  relative_range: 0.0        # g and motor.max_voltage (a regulated supply) are known
  per_parameter:
    arm.length: 0.03         # measured with a ruler
    arm.inertia: 0.2         # computed from part masses and an assumed shape, never measured
    arm.damping: 0.8         # bearing friction: temperature, wear, and viscous is only a model of it
    pendulum.mass: 0.03      # weighed
    pendulum.com: 0.05       # from the geometry, with the encoder coupling's mass ignored
    pendulum.inertia: 0.1    # from the geometry
    pendulum.damping: 0.8    # as the arm's
    motor.resistance: 0.15   # datasheet tolerance, and copper heats up in use (+0.4 %/K)
    motor.inductance: 0.3    # datasheet, or an LCR meter at kHz, far from the operating point
    motor.torque_constant: 0.1    # datasheet tolerance, magnet temperature
    motor.back_emf_constant: 0.1  # the same magnet: the same tolerance
    motor.rotor_inertia: 0.15     # datasheet, gearbox and coupling not included
  # Table I's inductance, 0.2509 H (L/R 37 ms), may be a slip for mH: a few mH is usual for a motor this
  # size, and a policy trained on 0.25 H +-30 % alone relies on that lag (about 55 % of realistic episodes at
  # a few mH, BENCHMARKS.md 2026-12-24). So half of the episodes keep the 30 % above, the other half draw it
  # log-uniformly from 2.5 mH to 0.33 H (each env row runs the motor model its own L/R needs).
  log_uniform_factor:
    motor.inductance: [0.01, 1.3]
  log_uniform_share: 0.5
