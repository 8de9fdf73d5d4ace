# reward=default with five times the arm-angle and action costs and ten times the action-change cost:
# the balance is a near-zero-cost state in reward=default, so a limit cycle on the arm and the motor
# voltage costs there less than a critic resolves; here ten times more (docs/reward.md, BENCHMARKS.md).
# rip-train's default. The swing-up still pays: hanging costs 1.97 per step, a full-voltage swing 0.05.
arm_angle: 0.5             # alpha1 (1/rad^2): keeps the arm centred while balancing (default: 0.1)
pendulum_angle: 0.2        # alpha2 (1/rad^2), phi wrapped to [-pi, pi)
arm_velocity: 0.001        # alpha3 (s^2/rad^2)
pendulum_velocity: 0.001   # alpha4 (s^2/rad^2)
action: 0.05               # alpha5: voltage costs (default: 0.01)
action_change: 0.1         # alpha6: a chattering voltage costs (default: 0.01)
baseline: 1.0              # P_k of eq. 19
baseline_arm_angle: 1.0471976   # theta_max: the seed's arm travel pi/3 (rad)
baseline_arm_velocity: 30.0     # dtheta_max (rad/s)
termination: -150.0        # added once on the step that leaves the arm's travel
energy_shaping: 0.0        # c of the pendulum-energy potential (rip_torchrl/task/reward.py); 0 = eq. 20 alone
