# SAC from the same pipeline (stochastic tanh-Gaussian actor, learned temperature).
defaults:
  - td3
  - _self_
name: sac
policy_delay: 1
# The smoothness penalties act on a deterministic actor's output; SAC's stochastic actor goes without.
smoothness_spatial_weight: 0.0
smoothness_temporal_weight: 0.0
actor_zero_at_upright: false  # the goal's shift is for a deterministic actor too
# Asymmetric actor-critic (ours): the critics also read the env's `privileged` key (true state with the motor
# current, the episode's parameters and latency); the exported actor sees only the observation.
critic_privileged: false
