"""Where rip-train's scalars go: `logs/scalars/<group>/<name>.csv` always, and one tracker beside them.

The CSV files are the run directory's own record: rip-eval's training curve, rip-export's manifest and a
resume (which cuts them back to its checkpoint) read them, whichever tracker also logged the run. The
trackers are TorchRL's loggers (`torchrl.record.loggers`), chosen by `logger=<backend>`:
- `tensorboard`: event files under `<run dir>/logs`;
- `wandb`: offline by default, under `<run dir>/wandb` (`wandb sync <run dir>/wandb/offline-run-*` uploads
  it); `logger.offline=false` logs online;
- `mlflow`: a SQLite store `<run dir>/mlflow.db` (`mlflow ui --backend-store-uri sqlite:///<run dir>/mlflow.db`)
  unless `logger.tracking_uri` names a server or another store.
The tracker also gets the run's config as hyperparameters. A resumed run is a new tracker run (the CSV
files are the one continuous record).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from torchrl.record.loggers import Logger, MLFlowLogger, get_logger

from rip_torchrl.rl.settings import LoggerConfig

LOG_DIR_NAME = "logs"
# <run dir>/logs/scalars/<group>/<name>.csv, rows "frames,value": CSVLogger's layout, which rip-eval's training
# curve (evaluation/plots.py), rip-export's manifest (export/cli.py) and a resume (train.py) read
SCALARS_DIR = Path(LOG_DIR_NAME) / "scalars"


class RunLogger:
    """Logs each scalar to the CSV files and to the tracker, if any; `close()` ends the tracker's run."""

    def __init__(self, csv: Logger, tracker: Logger | None) -> None:
        self.loggers = [csv] if tracker is None else [csv, tracker]
        self.tracker = tracker

    def log_scalar(self, name: str, value: float, step: int) -> None:
        for logger in self.loggers:
            logger.log_scalar(name, value, step=step)

    def close(self) -> None:
        if self.tracker is None:
            return
        experiment = self.tracker.experiment
        if hasattr(experiment, "finish"):  # wandb's run
            experiment.finish()
        elif isinstance(self.tracker, MLFlowLogger):
            import mlflow

            mlflow.end_run()
        elif hasattr(experiment, "close"):  # tensorboard's SummaryWriter
            experiment.close()


def make_logger(config: LoggerConfig, run_dir: Path, hyperparameters: Mapping[str, Any]) -> RunLogger:
    """The run's logger: CSV under `<run dir>/logs`, and `config.backend`'s tracker if it is not `csv`."""
    csv = get_logger("csv", logger_name=str(run_dir), experiment_name=LOG_DIR_NAME)
    if config.backend == "csv":
        return RunLogger(csv, None)
    tracker = _tracker(config, run_dir)
    tracker.log_hparams(dict(hyperparameters) if config.backend == "wandb" else _flattened(hyperparameters))
    return RunLogger(csv, tracker)


def _tracker(config: LoggerConfig, run_dir: Path) -> Logger:
    name = "/".join(run_dir.resolve().parts[-2:])  # outputs/<date>/<time> -> <date>/<time>
    if config.backend == "tensorboard":
        return get_logger("tensorboard", logger_name=str(run_dir), experiment_name=LOG_DIR_NAME)
    if config.backend == "wandb":
        return get_logger("wandb", logger_name=str(run_dir), experiment_name=name,
                          wandb_kwargs={"offline": config.offline, "project": config.project})  # fmt: skip
    # TorchRL's factory gives mlflow a file store, which mlflow 3 refuses: the logger itself, on SQLite.
    uri = config.tracking_uri or f"sqlite:///{(run_dir / 'mlflow.db').resolve()}"
    return MLFlowLogger(exp_name=config.project, tracking_uri=uri)


def _flattened(mapping: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """{"algo": {"gamma": 0.99, "hidden_sizes": [64, 64]}} -> {"algo.gamma": 0.99, "algo.hidden_sizes":
    "[64, 64]"}: the flat scalar parameters that tensorboard and mlflow take."""
    flat: dict[str, Any] = {}
    for key, value in mapping.items():
        if isinstance(value, Mapping):
            flat.update(_flattened(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value if isinstance(value, int | float | str | bool) else str(value)
    return flat
