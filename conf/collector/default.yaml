num_envs: 16               # envs stepped as one batch (vectorized collection)
frames_per_batch: 64       # env steps per collector batch (all envs together)
# torch.compile the training envs' RK4 period (the evaluation env keeps env.compile_dynamics). With 16
# envs collection costs 0.07 ms per frame against 0.33 with 8 eager envs (BENCHMARKS.md).
compile_dynamics: true
init_random_frames: 5000   # uniformly random actions before the policy acts
# Table II's "learning frequency 1" (learn at every env step) with two mini-batch steps each time (ours):
# with the averaged actor the first 100 % evaluation came at 60k-90k frames on seeds 0-4 against 3 of 5
# seeds within 100k with one step; over seeds 0-9, 8 of 10 within 100k and all by 110k
# (BENCHMARKS.md). The throughput bench compares at 1.0, as SB3 runs.
updates_per_frame: 2.0
# Curriculum (ours; the seed resets every episode hanging): this share of the training episodes starts
# with the pendulum in upright_start_pendulum_angle (rad), so the catch and the balance
# are learned before the first swing-up needs them; the first evaluation success came 2-4x sooner
# (BENCHMARKS.md). The evaluation (rip-train's and rip-eval's) and the stopping window use only the
# seed's reset. 0.0 trains on the seed's reset alone.
upright_start_fraction: 0.5
upright_start_pendulum_angle: [-0.3, 0.3]
# The upright starts are catches (rad/s, uniform): a swing-up reaches upright still moving, and starts
# at rest never showed the critic that. With them the first 100 % evaluation came at 90k/90k/95k
# frames on seeds 0/1/2 (at rest: 95k/80k/125k; BENCHMARKS.md). [0.0, 0.0] starts them at rest.
upright_start_arm_velocity: [-4.0, 4.0]
upright_start_pendulum_velocity: [-4.0, 4.0]
# The training envs draw the realistic model's parameter offsets from the arcsine law on the same ranges
# (more of the range's ends, where the failures are); the evaluation keeps env.randomization's uniform law.
edge_weighted_randomization: false
