# @package _global_
# Fine-tuning a trained agent on an identified plant (docs/sim2real.md):
#   rip-train +experiment=fine_tune init_from=export/reference/training_run plant=<identified> env=identified
# From a whole agent (critics included), the default learning rates and exploration first pull the actor
# away from a policy that worked and then let it fall (a fresh buffer of near-deterministic transitions);
# slower steps, less exploration and the anchor toward the starting actor keep it up while it adapts
# (BENCHMARKS.md, fine-tuning).
optim:
  actor_lr: 1.0e-4
  critic_lr: 3.0e-4
algo:
  exploration_sigma: 0.1
  anchor_weight: 1.0
train:
  max_frames: 20000
  eval_every_frames: 5000
