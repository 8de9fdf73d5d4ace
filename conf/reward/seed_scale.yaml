# Weights of eq. 20 on the seed's return scale: with these the seed's stopping
# rule (mean return >= 860 over a window of 10 episodes, train.stop_return=860)
# means reliable swing-up and balance (docs/reward.md has the arithmetic and the
# measured returns). TD3 did not learn to swing up with them (BENCHMARKS.md,
# the paper ablation): hanging still earns 70 % of upright, so the critic's action
# differences drown in its value. Use with train.stop_return=860.
# - upright, centred and still earns the baseline, 1 per step (max return 1000);
# - hanging costs 0.03 pi^2 = 0.30 per step: an episode that never swings up
#   scores at most ~720;
# - the classical baseline's 2.1 s swing-up (the paper's TD3: 2.24 s) scores a
#   median 892, so a window of ten reaches 860 when at most one episode fails.
# Every per-step reward stays positive while the arm is inside its travel, so
# ending an episode early at the arm limit is never a way out of costs.
arm_angle: 0.1             # alpha1 (1/rad^2): keeps the arm centred while balancing
pendulum_angle: 0.03       # alpha2 (1/rad^2), phi wrapped to [-pi, pi)
arm_velocity: 0.001        # alpha3 (s^2/rad^2)
pendulum_velocity: 0.001   # alpha4 (s^2/rad^2)
action: 0.01               # alpha5
action_change: 0.01        # alpha6
baseline: 1.0              # P_k of eq. 19
baseline_arm_angle: 1.0471976   # theta_max: the seed's arm travel pi/3 (rad)
baseline_arm_velocity: 30.0     # dtheta_max (rad/s)
termination: 0.0
