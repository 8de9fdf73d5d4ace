# reward=default with reward=balance's balance costs near upright only: a1, a5, a6 grow by upright_* times
# the gate ((1 + cos phi) / 2)^4 (rip_torchrl/task/reward.py), from reward=default's 0.1, 0.01, 0.01 during
# the swing-up to reward=balance's 0.5, 0.05, 0.1 at the top (docs/reward.md).
defaults:
  - default
  - _self_

upright_arm_angle: 0.4       # + alpha1 at upright (1/rad^2)
upright_action: 0.04         # + alpha5 at upright
upright_action_change: 0.09  # + alpha6 at upright
