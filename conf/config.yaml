# Root config: one option per group, e.g.
#   rip-train plant=qube_servo2 algo=ddpg optim.actor_lr=3e-4 seed=3
defaults:
  - plant: seed_rip
  - reward: default
  - env: default
  - algo: td3
  - collector: default
  - replay_buffer: default
  - optim: default
  - logger: csv
  - override hydra/launcher: joblib   # `rip-train -m seed=0,1,2` runs the seeds in parallel processes
  - _self_

seed: 0
resume: null               # a run directory to continue from its last checkpoint

train:                     # Table II: max 1000 episodes, window 10, stop at mean return 860
  max_episodes: 1000
  window: 10
  stop_return: 860.0
  max_frames: 1000000      # a hard cap on environment steps
  eval_every_frames: 10000
  eval_episodes: 20        # deterministic evaluation episodes (seeded resets)
  checkpoint_every_frames: 10000
  threads: 1               # torch intra-op threads
  compile_update: true     # torch.compile the gradient step (~2.5x faster; ~30 s compile at start)

hydra:
  launcher:
    n_jobs: 2              # this machine's cores; one torch thread per job
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
