# The stress test (harsher than any rig should be): +-20 % on every physical parameter per episode,
# the firmware's 2048-count encoders and 50 Hz velocity filter, and one whole step of action delay.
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
