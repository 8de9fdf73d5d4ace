"""A training run's directory kept whole: one process at a time, resumes that continue the checkpoint
exactly (logs cut back to it, no override that changes what it holds)."""

from __future__ import annotations

import errno
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType

from omegaconf import DictConfig, OmegaConf

from rip_torchrl.errors import RipError
from rip_torchrl.plant.params import plant_from_mapping
from rip_torchrl.rl.settings import migrate_run_config

LOCK_NAME = ".lock"
# Overrides a resume refuses: they change the networks, the buffer's contents or their meaning (rewards,
# observations, the plant), which the checkpoint was made with. Training length, evaluation, logging,
# learning rates and exploration may change.
GROUPS_FIXED_BY_A_CHECKPOINT = ("plant", "env", "reward", "algo", "collector", "replay_buffer")
KEYS_FIXED_BY_A_CHECKPOINT = (
    "seed",
    "plant.",
    "env.",
    "reward.",
    "algo.name",
    "algo.hidden_sizes",
    "algo.critic_hidden_sizes",
    "algo.critic_layer_norm",
    "algo.critic_privileged",
    "algo.anchor_weight",
    "replay_buffer.",
    "collector.num_envs",
    "collector.frames_per_batch",
    "train.vectorized_seeds",
)


class RunDirectoryError(RipError, RuntimeError):
    """The run directory cannot be used as asked: one line naming the directory and why."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except OSError as error:
        return error.errno == errno.EPERM
    return True


class RunLock:
    """`<run_dir>/.lock` holding the owner's pid while a run uses the directory (context manager).

    A second run in the same directory is refused while the owner lives; a lock left by a killed process
    (its pid gone) is taken over."""

    def __init__(self, run_dir: Path) -> None:
        self.path = Path(run_dir) / LOCK_NAME

    def __enter__(self) -> RunLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(2):
            try:
                descriptor = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    owner = int(self.path.read_text().strip() or 0)
                except (OSError, ValueError):
                    owner = 0
                if owner and owner != os.getpid() and _pid_alive(owner):
                    raise RunDirectoryError(
                        f"{self.path.parent}: in use by another run (pid {owner}); wait for it, or use another "
                        "directory"
                    ) from None
                self.path.unlink(missing_ok=True)  # stale: its owner is gone
                continue
            with os.fdopen(descriptor, "w") as handle:
                handle.write(f"{os.getpid()}\n")
            return self
        raise RunDirectoryError(f"{self.path}: cannot take the run directory's lock")

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        self.path.unlink(missing_ok=True)


def check_resume_overrides(run_dir: Path, overrides: Sequence[str], saved: DictConfig,
                           saved_choices: Mapping[str, str]) -> None:  # fmt: skip
    """RunDirectoryError for the first override that changes what `run_dir`'s checkpoint holds: a different
    config group option than `saved_choices` (the run's Hydra choices), or a different value of a fixed key
    than `saved` (the run's config). Repeating the run's own values is allowed."""
    for override in overrides:
        assignment = override.lstrip("+~")
        key, _, value = assignment.partition("=")
        if key in GROUPS_FIXED_BY_A_CHECKPOINT:
            changes = saved_choices.get(key) != value
        elif key.startswith(KEYS_FIXED_BY_A_CHECKPOINT):
            new = OmegaConf.select(OmegaConf.from_dotlist([assignment]), key)
            changes = OmegaConf.select(saved, key, default=None) != new
        else:
            changes = False
        if changes:
            raise RunDirectoryError(
                f"resume = {run_dir}: '{override}' changes what its checkpoint was trained with (networks, replay "
                "buffer, plant, env or reward); resume without it, or start a new run"
            )


def truncate_csv_logs(log_dir: Path, frames: int) -> int:
    """Cut every CSV scalar log under `log_dir` back to the rows at or before `frames` (the checkpoint's),
    so a resumed run writes each later step once. Returns the number of rows removed."""
    removed = 0
    for path in sorted(Path(log_dir).rglob("*.csv")):
        lines = path.read_text().splitlines(keepends=True)
        kept = [line for line in lines if not line.strip() or _step(line) <= frames]
        if len(kept) != len(lines):
            removed += len(lines) - len(kept)
            temporary = path.with_name(f".{path.name}.tmp")
            temporary.write_text("".join(kept))
            os.replace(temporary, path)
    return removed


def _step(line: str) -> float:
    try:
        return float(line.split(",", 1)[0])
    except ValueError:
        return -1.0  # a header row stays


def saved_run_config(path: Path) -> tuple[DictConfig, Path] | None:
    """The `.hydra/config.yaml` of the run a checkpoint file or run directory belongs to (migrated to today's
    options: `migrate_run_config`), and its path."""
    run_dir = path if path.is_dir() else path.parent
    saved = run_dir / ".hydra" / "config.yaml"
    return (migrate_run_config(OmegaConf.load(saved)), saved) if saved.is_file() else None  # type: ignore[arg-type]


def adopt_the_trained_plant(cfg: DictConfig, checkpoint: Path, overrides: Sequence[str]) -> str | None:
    """Set `cfg.plant` to the plant the run at `checkpoint` was trained on, with the command line's
    `plant.<key>=` values on top, unless `overrides` (the command line's) choose a plant (`plant=<name>`); a
    note for the user when it changed, else None. A run records its plant's values, so a run on
    `plant=qube_servo2` is evaluated and exported on it without repeating it, and `plant.motor.inductance=0.005`
    changes that plant's motor, not the default plant's."""
    if any(override.lstrip("+~").startswith("plant=") for override in overrides):
        return None
    saved = saved_run_config(checkpoint)
    if saved is None or "plant" not in saved[0]:
        return None
    run_config, saved_path = saved
    adopted = OmegaConf.create({"plant": OmegaConf.to_container(run_config.plant)})
    changed = [override.split("=", 1)[0] for override in overrides if override.lstrip("+~").startswith("plant.")]
    for override in changed:
        key = override.lstrip("+~")
        if override.startswith("~"):
            parent, _, leaf = key.rpartition(".")
            OmegaConf.select(adopted, parent).pop(leaf, None)
        else:  # cfg was composed with the override: its value there is the command line's, parsed by Hydra
            OmegaConf.update(adopted, key, OmegaConf.select(cfg, key), force_add=True)
    if OmegaConf.to_container(adopted.plant) == OmegaConf.to_container(cfg.plant, resolve=True):
        return None
    on_top = ", with the command line's " + ", ".join(key.lstrip("+~") for key in changed) if changed else ""
    # Checked here, where its source is known: later checks would name the default plant's file.
    plant_from_mapping(OmegaConf.to_container(adopted.plant, resolve=True), source=f"{saved_path}{on_top}")
    cfg.plant = adopted.plant
    return f"plant {run_config.plant.get('name', '?')!r}: the one the run trained on ({saved_path}){on_top}"
