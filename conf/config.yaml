# Root config: one option per group, e.g.
#   rip-train plant=qube_servo2 algo=ddpg optim.actor_lr=3e-4 seed=3
defaults:
  - plant: seed_rip
  - reward: gated             # eq. 20 with balance costs near upright that a critic resolves (conf/reward/gated.yaml)
  - env: sim2real           # train as deployed: the firmware's sensors, latency, a realistic uncertainty
  - algo: td3
  - collector: default
  - replay_buffer: default
  - optim: default
  - logger: csv
  - optional plant_training: ${plant}  # a plant's own training settings (conf/plant_training/)
  - override hydra/launcher: two_cores   # joblib, 2 jobs: `rip-train -m seed=0,1,2` runs seeds in parallel
  - _self_

seed: 0
resume: null               # a run directory to continue from its last checkpoint
init_from: null            # a new run from a trained agent (fine-tuning): a run dir (its last.pt, else best.pt) or a .pt
init_from_replay_buffer: false  # also start from that run's replay buffer (last.pt only; transitions of its plant)

train:                     # Table II: max 1000 episodes, window 10, stop at a window mean return
  max_episodes: 1000
  window: 10
  stop_return: .inf        # the seed's window rule, off: on the realistic model the window reads 500 while the
                           # evaluation still rises (BENCHMARKS.md). Its value is 500 on reward=gated and
                           # reward=default, 450 on reward=balance, the seed's 860 on reward=seed_scale (docs/reward.md)
  stop_success_rate: 1.0   # also stop once the deterministic actor succeeds on every evaluation episode
  max_frames: 250000       # a hard cap on environment steps (BENCHMARKS.md: where the realistic model's runs stand)
  eval_every_frames: 10000
  eval_episodes: 100       # deterministic evaluation episodes (seeded resets), one batched env
  checkpoint_every_frames: 10000
  threads: 1               # torch intra-op threads
  compile_update: true     # torch.compile the gradient step (faster, BENCHMARKS.md; a compile at start)
  actor_hold_frames: 0     # only the critics learn this long (init_from=<an actor file>: its critics start fresh)
  vectorized_seeds: 1      # K > 1: seeds seed..seed+K-1 in this process, one stacked update, <run dir>/seed_<n>/ each

hydra:
  help:
    app_name: rip-train
    header: |
      rip-train: TD3 (or DDPG, SAC) swing-up and balance of a rotary inverted pendulum; a run writes outputs/<date>/<time>/ (README.md: Training).
      rip-train seed=1 plant=qube_servo2 train.max_frames=150000 | rip-train resume=<run dir> | rip-train -m seed=0,1,2
      Options are key=value overrides of the config below; groups choose a preset (group=option).
  # A resumed run writes no .hydra/: with hydra.run.dir set to the run it resumes, Hydra would overwrite
  # that run's saved config (which the resume and rip-eval read) with the resuming command's.
  output_subdir: ${hydra_subdir_unless_resume:${resume}}
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
