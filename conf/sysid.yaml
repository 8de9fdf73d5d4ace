# rip-sysid: fit a plant file to a rig's recordings through the project's own simulator (docs/sim2real.md).
#   rip-monitor /dev/ttyACM0 --excite prbs --amplitude 3 --record excitation.npz     # on the rig
#   rip-sysid recordings=[excitation.npz]                                             # plant=<your prior>
# Writes <run dir>/identified/: <name>.yaml (INTERFACES.md schema), report.md, report.json, prediction.png.
defaults:
  - plant: seed_rip        # the prior: what you measured (masses, lengths, com, resistance) and datasheet values
  - _self_

recordings: []             # one or more recordings (.npz of rip-monitor --record / rip-hil --record)
name: null                 # the identified plant's name (default: <prior name>_identified)
# Fitted, each as a scale on its prior value. From angles and voltages alone a fit cannot tell a common
# scale of every torque (inertias, damping, gravity torque, motor torque) nor the armature current's
# scale (R, L, k_t together): the measured pendulum com and the resistance fix them, so they are not free
# by default, and k_t = k_e (SI units) ties the motor's two constants to one scale.
free:
  - arm.inertia
  - arm.damping
  - pendulum.inertia
  - pendulum.damping
  - motor.inductance
  - motor.torque_constant+motor.back_emf_constant
# When the data leave several parameters undetermined, these keep their prior value first (in order);
# after them, the least determined one.
fix_order: [motor.resistance, pendulum.com, motor.inductance, arm.damping]
window_steps: 100          # steps per fit window (0.5 s at 200 Hz), each from its own fitted initial state
holdout_fraction: 0.2      # the last fifth of every run is held out for the prediction check
prediction_steps: 200      # held-out open-loop prediction horizon (1 s at 200 Hz)
estimate_steps: 10         # of which the first steps estimate the prediction's initial state
prior_std: 1.0             # std of each log-scale's prior (a factor e): weak, it only settles what data cannot
max_relative_std: 0.03     # a parameter is identified when its relative std is at most this
max_iterations: 50         # Levenberg-Marquardt iterations per fit
jacobian: finite_difference  # or autograd (forward mode: the same Jacobian, slower here; BENCHMARKS.md)
substeps: 4                # RK4 steps per period, as the env (conf/env)
motor_model: auto          # as the env: dynamic when the substep resolves L/R
threads: 1                 # torch intra-op threads

hydra:
  help:
    app_name: rip-sysid
    header: |
      rip-sysid: fit a plant file to excitation recordings of a rig (docs/sim2real.md).
      rip-sysid recordings=[id.npz] name=my_rig
      Options are key=value overrides of the config below; groups choose a preset (group=option).
  run:
    dir: outputs/sysid/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/sysid/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
