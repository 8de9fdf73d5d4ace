# DDPG from the same pipeline, to check the seed's claim that TD3 trains faster.
defaults:
  - td3
  - _self_
name: ddpg
policy_delay: 1
