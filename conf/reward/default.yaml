# Default weights of eq. 20: the pendulum angle dominates, so hanging costs
# more than upright pays and the swing-up is worth ~1000 per episode to the
# critic (docs/reward.md; train.stop_return = 500 is calibrated for these):
# - upright, centred and still earns the baseline, 1 per step (max return 1000);
# - hanging costs 0.2 pi^2 = 1.97 per step: an episode that never swings up
#   scores about -900;
# - the classical baseline (2.1 s median swing-up) scores a median 589 over its
#   successful episodes, its failures at most 415;
# - leaving the arm's travel costs 150 once, below the discounted value of
#   hanging for ever (-1.08 / (1 - 0.99) = -108), so crashing the arm is never
#   the way out of the hanging cost.
arm_angle: 0.1             # alpha1 (1/rad^2): keeps the arm centred while balancing
pendulum_angle: 0.2        # alpha2 (1/rad^2), phi wrapped to [-pi, pi)
arm_velocity: 0.001        # alpha3 (s^2/rad^2)
pendulum_velocity: 0.001   # alpha4 (s^2/rad^2)
action: 0.01               # alpha5
action_change: 0.01        # alpha6
baseline: 1.0              # P_k of eq. 19
baseline_arm_angle: 1.0471976   # theta_max: the seed's arm travel pi/3 (rad)
baseline_arm_velocity: 30.0     # dtheta_max (rad/s)
termination: -150.0        # added once on the step that leaves the arm's travel
