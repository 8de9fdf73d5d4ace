"""`rip-eval sweep=robustness`: success and swing-up time under model error, sensors and delay.

Every setting is one batched run of `episodes` seeded episodes (the same
resets in every setting) through the env's own options, with the policy
built once on the nominal plant (a controller designed on the perturbed
plant would not be tested for robustness):
- one parameter at a time: the plant file's value scaled by 1 + p (`plant.<key>`);
- all at once at random: `env.randomization.relative_range` = r (each parameter of each
  episode scaled by 1 + U(-r, r), `task.randomization`);
- sensors x delay: `env.sensors.counts_per_revolution`, `env.sensors.angle_noise_std`
  (`plant.sensors`, with the firmware-style velocity estimate) and `env.action_delay`.
"""

from __future__ import annotations

import copy
import csv
import io
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure
from omegaconf import DictConfig, OmegaConf

from rip_torchrl.envs.factory import make_env
from rip_torchrl.evaluation.files import atomic_path, write_text
from rip_torchrl.evaluation.metrics import aggregate
from rip_torchrl.evaluation.policies import Policy
from rip_torchrl.evaluation.rollout import run_episodes
from rip_torchrl.plant.dynamics import PHYSICAL_KEYS


@dataclass(frozen=True)
class SweepConfig:
    """`conf/sweep/robustness.yaml`. parameters: dotted keys of `PHYSICAL_KEYS` (empty = all);
    perturbations: relative changes p (e.g. -0.3 = -30 %); random_ranges: r of the all-at-once rows;
    counts_per_revolution (0 = ideal), angle_noise_std (rad), action_delays (steps): the sensor x delay grid."""

    episodes: int
    parameters: tuple[str, ...]
    perturbations: tuple[float, ...]
    random_ranges: tuple[float, ...]
    counts_per_revolution: tuple[int, ...]
    angle_noise_std: tuple[float, ...]
    action_delays: tuple[int, ...]

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError(f"episodes = {self.episodes}: must be >= 1")
        unknown = sorted(set(self.parameters) - set(PHYSICAL_KEYS))
        if unknown:
            raise ValueError(f"parameters: unknown key(s) {', '.join(unknown)} (known: {', '.join(PHYSICAL_KEYS)})")
        for p in self.perturbations:
            if p <= -1.0:
                raise ValueError(f"perturbations: {p} would make a parameter <= 0 (must be > -1)")

    @property
    def swept_parameters(self) -> tuple[str, ...]:
        return self.parameters or PHYSICAL_KEYS


@dataclass(frozen=True)
class Setting:
    """One row of the sweep: its group, what it changes (env overrides on the eval config) and labels."""

    group: str  # "parameter" | "random" | "sensors"
    overrides: dict[str, Any]
    parameter: str = ""
    perturbation: float = 0.0
    random_range: float = 0.0
    counts_per_revolution: int = 0
    angle_noise_std: float = 0.0
    action_delay: int = 0


COLUMNS = (
    "group", "parameter", "perturbation", "random_range", "counts_per_revolution", "angle_noise_std",
    "action_delay", "episodes", "success_rate", "swing_up_time_median", "swing_up_time_worst",
    "arm_rmse_median", "pendulum_rmse_median", "max_abs_arm_angle_worst", "rms_voltage_median",
)  # fmt: skip


def settings(sweep: SweepConfig, cfg: DictConfig) -> list[Setting]:
    """All settings of the sweep; parameter values are relative to the plant file in `cfg.plant`."""
    rows = []
    for key in sweep.swept_parameters:
        nominal = float(OmegaConf.select(cfg.plant, key))
        for p in sweep.perturbations:
            rows.append(Setting("parameter", {f"plant.{key}": nominal * (1.0 + p)}, parameter=key, perturbation=p))
    for r in sweep.random_ranges:
        rows.append(Setting("random", {"env.randomization.relative_range": r}, random_range=r))
    for counts in sweep.counts_per_revolution:
        for noise in sweep.angle_noise_std:
            for delay in sweep.action_delays:
                overrides = {
                    "env.sensors.counts_per_revolution": counts,
                    "env.sensors.angle_noise_std": noise,
                    "env.action_delay": delay,
                }
                rows.append(Setting("sensors", overrides, counts_per_revolution=counts, angle_noise_std=noise,
                                    action_delay=delay))  # fmt: skip
    return rows


def run_sweep(sweep: SweepConfig, cfg: DictConfig, policy: Policy, seed: int, arm_travel: float,
              progress: Callable[[str], None] = print) -> list[dict[str, Any]]:  # fmt: skip
    """One CSV row per setting (see `COLUMNS`)."""
    rows = []
    all_settings = settings(sweep, cfg)
    for number, setting in enumerate(all_settings, start=1):
        setting_cfg = copy.deepcopy(cfg)
        for key, value in setting.overrides.items():
            OmegaConf.update(setting_cfg, key, value)
        env = make_env(setting_cfg, batch_size=[sweep.episodes], seed=seed)
        trajectories = run_episodes(env, policy, seed)
        summary = aggregate(trajectories.metrics(arm_travel))
        row = {
            "group": setting.group,
            "parameter": setting.parameter,
            "perturbation": setting.perturbation,
            "random_range": setting.random_range,
            "counts_per_revolution": setting.counts_per_revolution,
            "angle_noise_std": setting.angle_noise_std,
            "action_delay": setting.action_delay,
            "episodes": sweep.episodes,
            "success_rate": summary["success"]["rate"],
            "swing_up_time_median": summary["swing_up_time"]["median"],
            "swing_up_time_worst": summary["swing_up_time"]["worst"],
            "arm_rmse_median": summary["arm_rmse"]["median"],
            "pendulum_rmse_median": summary["pendulum_rmse"]["median"],
            "max_abs_arm_angle_worst": summary["max_abs_arm_angle"]["worst"],
            "rms_voltage_median": summary["rms_voltage"]["median"],
        }
        rows.append(row)
        progress(
            f"[{number}/{len(all_settings)}] {setting.group:<9} {_describe(setting):<44} "
            f"success {100 * row['success_rate']:5.1f} %  swing-up median {row['swing_up_time_median']:.2f} s"
        )
    return rows


def _describe(setting: Setting) -> str:
    if setting.group == "parameter":
        return f"{setting.parameter} {100 * setting.perturbation:+.0f} %"
    if setting.group == "random":
        return f"all parameters +-{100 * setting.random_range:.0f} % at random"
    return f"{_sensor_label(vars(setting))}, delay {setting.action_delay}"


def write_csv(rows: Sequence[dict[str, Any]], path: Path) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_text(path, buffer.getvalue())


def plot_heatmap(rows: Sequence[dict[str, Any]], path: Path, title: str) -> None:
    """Success rate (colour, %) and median swing-up time (s) per setting: parameters x perturbation,
    all-at-once random ranges, and sensors x action delay."""
    groups = {
        "parameter": _grid(rows, "parameter", lambda r: r["parameter"], lambda r: f"{100 * r['perturbation']:+.0f} %"),
        "random": _grid(rows, "random", lambda r: "all parameters", lambda r: f"+-{100 * r['random_range']:.0f} %"),
        "sensors": _grid(rows, "sensors", _sensor_label, lambda r: f"delay {r['action_delay']}"),
    }
    groups = {name: grid for name, grid in groups.items() if grid[0]}
    heights = [max(len(grid[0]), 1) + 1.5 for grid in groups.values()]
    figure = Figure(figsize=(10, 0.45 * sum(heights) + 1.0), layout="constrained")
    axes = figure.subplots(len(groups), 1, gridspec_kw={"height_ratios": heights}, squeeze=False)[:, 0]
    image = None
    for axis, (name, (row_labels, column_labels, cells)) in zip(axes, groups.items(), strict=True):
        success = [[math.nan if cell is None else 100 * cell["success_rate"] for cell in line] for line in cells]
        image = axis.imshow(success, cmap="RdYlGn", vmin=0, vmax=100, aspect="auto")
        axis.set_yticks(range(len(row_labels)), row_labels, fontsize=8)
        axis.set_xticks(range(len(column_labels)), column_labels, fontsize=8)
        axis.set_title({"parameter": "one parameter at a time", "random": "all at once, at random",
                        "sensors": "encoder, noise and action delay"}[name], fontsize=9)  # fmt: skip
        for i, line in enumerate(cells):
            for j, cell in enumerate(line):
                if cell is not None:
                    time = cell["swing_up_time_median"]
                    text = f"{100 * cell['success_rate']:.0f}%\n" + ("-" if math.isnan(time) else f"{time:.2f}s")
                    axis.text(j, i, text, ha="center", va="center", fontsize=6)
    figure.colorbar(image, ax=list(axes), label="success rate (%)", shrink=0.5)
    figure.suptitle(title, fontsize=10)
    with atomic_path(path) as temporary:
        figure.savefig(temporary, dpi=110)


def _sensor_label(row: dict[str, Any]) -> str:
    counts = row["counts_per_revolution"]
    return f"{f'{counts} counts/rev' if counts else 'ideal angles'}, noise {row['angle_noise_std']:g} rad"


def _grid(
    rows: Sequence[dict[str, Any]], group: str, row_of: Callable[[dict], str], column_key: Callable[[dict], str]
) -> tuple[list[str], list[str], list[list[dict[str, Any] | None]]]:
    """(row labels, column labels, cells[row][column] = CSV row or None) for one group of the sweep."""
    selected = [r for r in rows if r["group"] == group]
    row_labels = list(dict.fromkeys(row_of(r) for r in selected))
    column_labels = list(dict.fromkeys(column_key(r) for r in selected))
    cells: list[list[dict[str, Any] | None]] = [[None] * len(column_labels) for _ in row_labels]
    for r in selected:
        cells[row_labels.index(row_of(r))][column_labels.index(column_key(r))] = r
    return row_labels, column_labels, cells
