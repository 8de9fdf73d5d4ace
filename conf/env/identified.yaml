# The realistic model after system identification (rip-sysid): the firmware's sensors and latency as in
# env=sim2real, but the plant known to what rip-sysid's report leaves (a few percent on the fitted
# parameters). For fine-tuning a policy on an identified plant: rip-train init_from=... env=identified
defaults:
  - sim2real
  - _self_

randomization:
  relative_range: 0.0
  per_parameter:
    arm.length: 0.03
    arm.inertia: 0.03
    arm.damping: 0.1           # the least determined of the fit (report.md: ~2 % std)
    pendulum.mass: 0.03
    pendulum.com: 0.05
    pendulum.inertia: 0.03
    pendulum.damping: 0.05
    motor.resistance: 0.15     # measured, but copper heats up in use
    motor.inductance: 0.05       # measured by the fit
    motor.torque_constant: 0.03
    motor.back_emf_constant: 0.03
    motor.rotor_inertia: 0.03
  log_uniform_factor:           # sim2real's decade-wide draw, narrowed to the fit's 5 %
    motor.inductance: [0.95, 1.05]
