backend: csv               # csv | tensorboard (needs the tensorboard package)
log_every_frames: 5000
