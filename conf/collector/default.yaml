num_envs: 16               # envs stepped as one batch (vectorized collection)
frames_per_batch: 64       # env steps per collector batch (all envs together)
# torch.compile the training envs' RK4 period (the evaluation env keeps env.compile_dynamics): with 16
# envs it is most of collection's speed-up (BENCHMARKS.md, Training).
compile_dynamics: true
init_random_frames: 5056   # uniformly random actions before the policy acts (79 batches of 64: the collector
                           # rounds up to whole batches, and warns on every run when this is not one)
# Table II's "learning frequency 1" (learn at every env step) with two mini-batch steps each time (ours):
# with the averaged actor more seeds reach 100 % sooner than with one step (BENCHMARKS.md, Training).
# The throughput bench compares at 1.0, as SB3 runs.
updates_per_frame: 2.0
# Curriculum (ours; the seed resets every episode hanging): this share of the training episodes starts
# with the pendulum in upright_start_pendulum_angle (rad), so the catch and the balance
# are learned before the first swing-up needs them, which brings the first evaluation success
# forward (BENCHMARKS.md, Training). The evaluation (rip-train's and rip-eval's) and the stopping window use only the
# seed's reset. 0.0 trains on the seed's reset alone.
upright_start_fraction: 0.5
upright_start_pendulum_angle: [-0.3, 0.3]
# The upright starts are catches (rad/s, uniform): a swing-up reaches upright still moving, and starts
# at rest never showed the critic that (BENCHMARKS.md, Training, has both). [0.0, 0.0] starts them at rest.
upright_start_arm_velocity: [-4.0, 4.0]
upright_start_pendulum_velocity: [-4.0, 4.0]
# The training envs draw the realistic model's parameter offsets from the arcsine law on the same ranges
# (more of the range's ends, where the failures are); the evaluation keeps env.randomization's uniform law.
edge_weighted_randomization: false
