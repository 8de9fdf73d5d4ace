"""Figures like the paper's (Agg backend, PNG): the training reward curve (Fig. 8), angles and control
input over time (Figs. 9-11), and a GIF of one swing-up."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.figure import Figure
from torch import Tensor

from rip_torchrl.envs.rendering import PendulumDrawing
from rip_torchrl.errors import RipError
from rip_torchrl.evaluation.files import atomic_path
from rip_torchrl.evaluation.metrics import ARM_TRAVEL
from rip_torchrl.evaluation.rollout import Trajectories
from rip_torchrl.rl.tracking import SCALARS_DIR
from rip_torchrl.task.reward import wrap_angle
from rip_torchrl.task.success import UPRIGHT_THRESHOLD

TRAIN_SCALARS = SCALARS_DIR / "train"
# rip-train logs this placeholder window mean before the window holds `train.window` episodes.
_NO_WINDOW_YET = -1e8


class PlotError(RipError, ValueError):
    """A plot's input (a run directory's logs) is missing or malformed."""


def _read_scalar(path: Path) -> list[tuple[int, float]]:
    try:
        with path.open() as handle:
            return [(int(row[0]), float(row[1])) for row in csv.reader(handle) if row]
    except (OSError, ValueError, IndexError) as error:
        raise PlotError(f"{path}: cannot read the logged scalar ({type(error).__name__}: {error})") from None


def _save(figure: Figure, path: Path) -> None:
    # A bare Figure (no pyplot) renders through Agg: headless, and nothing global to close.
    with atomic_path(path) as temporary:
        figure.savefig(temporary, dpi=110)


def plot_training_curve(run_dir: Path, path: Path) -> None:
    """Episode return and its window mean against episodes (Fig. 8) from a rip-train run's CSV logs."""
    scalars = Path(run_dir) / TRAIN_SCALARS
    returns_file = scalars / "episode_return.csv"
    if not returns_file.is_file():
        raise PlotError(f"{run_dir}: no training returns logged ({returns_file} is missing; a csv-logger run?)")
    returns = _read_scalar(returns_file)
    window = [(f, v) for f, v in _read_scalar(scalars / "window_mean_return.csv") if v > _NO_WINDOW_YET]
    episodes = dict(_read_scalar(scalars / "episodes.csv")) if (scalars / "episodes.csv").is_file() else {}
    use_episodes = all(frames in episodes for frames, _ in returns + window)
    x_label = "episode" if use_episodes else "environment steps"

    def x(points: list[tuple[int, float]]) -> list[float]:
        return [episodes[frames] if use_episodes else frames for frames, _ in points]

    figure = Figure(figsize=(7, 4))
    axes = figure.subplots()
    axes.plot(x(returns), [v for _, v in returns], lw=0.8, alpha=0.6, label="episode return")
    if window:
        axes.plot(x(window), [v for _, v in window], lw=2.0, label="window mean return")
    axes.set_xlabel(x_label)
    axes.set_ylabel("return")
    axes.set_title(f"training reward: {Path(run_dir).name}")
    axes.grid(alpha=0.3)
    axes.legend()
    _save(figure, path)


def plot_trajectories(trajectories: Trajectories, path: Path, highlight: int, max_episodes: int = 20) -> None:
    """Pendulum angle, arm angle and voltage over time (Figs. 9-11), up to `max_episodes` thin lines
    and the episode `highlight` in bold."""
    time = trajectories.time.numpy()
    count = trajectories.states.shape[0]
    shown = sorted({*range(min(count, max_episodes)), highlight})
    figure = Figure(figsize=(8, 8))
    axes = figure.subplots(3, 1, sharex=True)
    for episode in shown:
        valid = trajectories.valid[episode].numpy()
        bold = episode == highlight
        style = {"lw": 1.6 if bold else 0.6, "alpha": 1.0 if bold else 0.35, "color": "C3" if bold else "C0",
                 "zorder": 3 if bold else 2}  # fmt: skip
        states = trajectories.states[episode]
        pendulum = wrap_angle(states[:, 1]).numpy().copy()
        # Break the line where the wrapped angle jumps between +pi and -pi instead of drawing the jump.
        pendulum[1:][abs(pendulum[1:] - pendulum[:-1]) > math.pi] = math.nan
        axes[0].plot(time[valid], pendulum[valid], **style)
        axes[1].plot(time[valid], states[:, 0].numpy()[valid], **style)
        axes[2].step(time[:-1][valid[1:]], trajectories.voltages[episode].numpy()[valid[1:]], where="post", **style)
    for bound in (UPRIGHT_THRESHOLD, -UPRIGHT_THRESHOLD):
        axes[0].axhline(bound, color="k", lw=0.6, ls="--")
    for bound in (ARM_TRAVEL, -ARM_TRAVEL):
        axes[1].axhline(bound, color="k", lw=0.6, ls="--")
    axes[0].set_ylabel("pendulum angle phi (rad)")
    axes[1].set_ylabel("arm angle theta (rad)")
    axes[2].set_ylabel("control input (V)")
    axes[2].set_xlabel("time (s)")
    axes[0].set_title(f"{len(shown)} of {count} episodes; bold: episode {highlight}")
    for axis in axes:
        axis.grid(alpha=0.3)
    figure.tight_layout()
    _save(figure, path)


def animate_swing_up(
    states: Tensor, period: float, arm_length: float, pendulum_length: float, path: Path, frame_step: int = 10
) -> None:
    """GIF of one episode (states [T+1, 5]): the arm seen from above and the pendulum seen along the arm,
    one frame every `frame_step` periods, played in real time."""
    frames = states[::frame_step].to("cpu").double()
    drawing = PendulumDrawing(arm_length, pendulum_length, ARM_TRAVEL)
    figure = drawing.figure

    def draw(index: int):
        theta, phi = float(frames[index, 0]), float(frames[index, 1])
        wrapped = float(wrap_angle(frames[index, 1]))
        text = f"t = {index * frame_step * period:.2f} s   theta = {theta:+.2f} rad   phi = {wrapped:+.2f} rad"
        return drawing.draw(theta, phi, text)

    animation = FuncAnimation(figure, draw, frames=frames.shape[0], blit=False)
    with atomic_path(path) as temporary:
        animation.save(temporary, writer=PillowWriter(fps=round(1.0 / (frame_step * period))))
