# DDPG from the same pipeline, to check the seed's claim that TD3 trains faster.
defaults:
  - td3
  - _self_
name: ddpg
policy_delay: 1
# Asymmetric actor-critic (ours): the critics also read the env's `privileged` key (true state with the motor
# current, the episode's parameters and latency); the exported actor sees only the observation.
critic_privileged: false
