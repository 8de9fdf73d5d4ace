# The robustness target of the evaluation issue: +-20 % on every parameter,
# 2048-count encoders with firmware-style velocity estimates, one step of delay.
defaults:
  - default
  - _self_

action_delay: 1
sensors:
  counts_per_revolution: 2048
  angle_noise_std: 0.0
  velocity_cutoff_hz: 50.0
randomization:
  relative_range: 0.2
