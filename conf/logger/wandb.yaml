# logs/scalars/*.csv as always, and a Weights & Biases run (rip_torchrl/rl/tracking.py); needs `pip install wandb`
backend: wandb
log_every_frames: 5000
project: rip_torchrl
offline: true              # the run is written under <run dir>/wandb; `wandb sync` uploads it. false: online
