# logs/scalars/<group>/<name>.csv, the run's own record (rip-eval's training curve and rip-export's
# manifest read it); logger=tensorboard, logger=wandb or logger=mlflow add a tracker beside it
backend: csv
log_every_frames: 5000
