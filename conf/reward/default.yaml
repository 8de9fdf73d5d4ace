# placeholder, calibrated below
arm_angle: 0.01
pendulum_angle: 0.05
arm_velocity: 0.0005
pendulum_velocity: 0.0005
action: 0.01
action_change: 0.01
baseline: 1.0
baseline_arm_angle: 1.0471976
baseline_arm_velocity: 30.0
termination: 0.0
