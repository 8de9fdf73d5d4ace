# @package _global_
# qube_servo2's own training settings: `rip-train plant=qube_servo2` composes this file after the groups'
# defaults and before the command line (conf/config.yaml: `optional plant_training: ${plant}`), so any
# option here is still the user's to override. A plant without a file here trains on the defaults.
replay_buffer:
  mirror_fraction: 0.5     # half of each mini-batch mirrored: this plant's seeds learn a centred balance
                           # with it and park the arm without it (BENCHMARKS.md, qube_servo2 mirrored)
reward:
  baseline_arm_angle: 0.95 # theta_max (rad), 0.1 rad inside the +-pi/3 a success keeps: this arm may travel
                           # 1.96 rad, and at pi/3 its seeds kept losing episodes to the arm passing pi/3
                           # after a swing-up (BENCHMARKS.md, qube_servo2 baseline margin)
algo:
  actor_zero_at_upright: true  # 0 V at the goal: without it this plant's seeds park the arm 0.06-0.08 rad off
                               # centre (BENCHMARKS.md, qube_servo2 zero at upright)
  smoothness_spatial_weight: 2.0  # twice the default gain bound: on 2048-count encoders this plant's balance
                                  # chattered at a 2 V std (1.1 V with it), and stress 97 -> 100 % (BENCHMARKS.md)
