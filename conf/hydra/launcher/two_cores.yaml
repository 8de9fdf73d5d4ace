# rip-train's default launcher for `-m` sweeps: joblib with one job per core of a 2-core machine (one torch
# thread each, train.threads). Its own option, so that `hydra/launcher=submitit_slurm` (or basic) replaces
# it whole instead of inheriting a key that launcher does not have.
defaults:
  - joblib

n_jobs: 2
