# logs/scalars/*.csv as always, and an MLflow run (rip_torchrl/rl/tracking.py); needs `pip install mlflow-skinny`
backend: mlflow
log_every_frames: 5000
project: rip_torchrl       # the MLflow experiment
tracking_uri: null         # null: sqlite:///<run dir>/mlflow.db; or a server, e.g. http://localhost:5000
