# logs/scalars/*.csv as always, and TensorBoard event files under <run dir>/logs (rip_torchrl/rl/tracking.py)
backend: tensorboard
log_every_frames: 5000
