# SAC from the same pipeline (stochastic tanh-Gaussian actor, learned temperature).
defaults:
  - td3
  - _self_
name: sac
policy_delay: 1
