# The weights of the MathWorks QUBE-Servo 2 swing-up example that the seed's
# eq. 20 follows (the seed itself leaves alpha1..alpha6 unstated).
# With these the seed's stopping rule (window mean >= 860) cannot be reached:
# swinging up costs far more than the baseline pays (docs/reward.md).
arm_angle: 0.1             # alpha1
pendulum_angle: 0.1        # alpha2
arm_velocity: 0.1          # alpha3
pendulum_velocity: 0.1     # alpha4
action: 0.1                # alpha5
action_change: 0.03        # alpha6
baseline: 1.0              # P_k
baseline_arm_angle: 1.9634954   # 5 pi / 8
baseline_arm_velocity: 30.0
termination: 0.0
