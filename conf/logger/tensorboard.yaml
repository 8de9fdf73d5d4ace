backend: tensorboard
log_every_frames: 5000
