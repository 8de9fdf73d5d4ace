"""A policy under each condition of the deployable-policy goals, as one Markdown table of rip-eval's metrics.

    python benchmarks/conditions.py --policy onnx --path export/reference/actor.onnx
    python benchmarks/conditions.py --policy checkpoint --path <run dir> --update export/reference/README.md

Each row is `rip-eval policy=<policy> path=<path> episodes=<N> <the condition's overrides>` (the same seeded
resets, parameters and latencies), medians over the episodes where a metric is defined.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path

from report import replace_block

from rip_torchrl.evaluation.cli import summarize

CONDITIONS: dict[str, list[str]] = {
    "ideal sensors, nominal plant": ["env=default"],
    "the firmware's sensors (2048 counts, 50 Hz filter), nominal plant": [
        "env=default",
        "env.sensors.counts_per_revolution=2048",
    ],
    "realistic model (`env=sim2real`)": ["env=sim2real"],
    # sim2real's inductance split in two: Table I's 0.25 H +-30 % (what sim2real drew before 2026-12-24),
    # and a motor of a few mH (what Table I's figure may be a slip for).
    "realistic model, Table I's inductance (0.25 H +-30 %)": ["env=sim2real", "~env.randomization.log_uniform_factor"],
    "realistic model, a 5 mH motor": [
        "env=sim2real",
        "~env.randomization.log_uniform_factor",
        "plant.motor.inductance=0.005",
    ],
    "stress test (`env=stress`: +-20 %, 2048 counts, 1 step delay)": ["env=stress"],
    "stress test, a 5 mH motor": ["env=stress", "plant.motor.inductance=0.005"],
    # The paper's 5 s episode puts the catch's settling inside the steady window (t = 3-5 s); in 10 s episodes
    # the window is t = 8-10 s, so these rows tell a slowly settling balance from a limit cycle.
    "ideal sensors, nominal plant, 10 s episodes": ["env=default", "env.episode_time=10"],
    "the firmware's sensors, nominal plant, 10 s episodes": [
        "env=default",
        "env.sensors.counts_per_revolution=2048",
        "env.episode_time=10",
    ],
    "realistic model, 10 s episodes": ["env=sim2real", "env.episode_time=10"],
}
COLUMNS = (
    ("swing-up median (s)", "swing_up_time", "{:.3f}"),
    ("steady pendulum RMSE (rad)", "steady_pendulum_rmse", "{:.2g}"),
    ("steady arm RMSE (rad)", "steady_arm_rmse", "{:.3f}"),
    ("steady voltage std (V)", "steady_voltage_std", "{:.2f}"),
    ("arm / pendulum overshoot (%)", ("arm_overshoot", "pendulum_overshoot"), "{:.1f}"),
)


def condition_summary(policy: str, path: str, episodes: int, overrides: list[str], plant: str | None = None) -> dict:
    """rip-eval's aggregates for one condition (no plots, nothing written); `plant` None flies a checkpoint on the
    plant its run trained on, with the condition's `plant.<key>=` on top (anything else on rip-eval's default
    plant), as rip-eval does."""
    chosen = [] if plant is None else [f"plant={plant}"]
    return summarize([f"policy={policy}", f"path={path}", f"episodes={episodes}", *chosen, *overrides])


def _cell(summary: dict, key, template: str) -> str:
    keys = key if isinstance(key, tuple) else (key,)
    values = [summary[name]["median"] for name in keys]
    return " / ".join("-" if math.isnan(value) else template.format(value) for value in values)


def table(policy: str, path: str, episodes: int, plant: str | None = None) -> list[str]:
    header = ["condition", "success", *(label for label, _, _ in COLUMNS), "arm left its travel"]
    rows = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for name, overrides in CONDITIONS.items():
        summary = condition_summary(policy, path, episodes, overrides, plant)
        cells = [f"{100 * summary['success']['rate']:.0f} %", *(_cell(summary, key, fmt) for _, key, fmt in COLUMNS)]
        rows.append("| " + " | ".join([name, *cells, f"{100 * summary['terminated']['rate']:.0f} %"]) + " |")
        print(rows[-1], flush=True)
    return rows


def table_cli(description: str, make_table: Callable[[str, str, int, str | None], list[str]], block: str) -> None:
    """The command line of a benchmark that tables one policy: print the rows, `--update` a Markdown block."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--policy", default="onnx", help="rip-eval's policy kind: checkpoint | onnx | int8 | c")
    parser.add_argument("--path", required=True)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--plant", default=None,
                        help="conf/plant/<name>.yaml (default: a checkpoint's own plant, else rip-eval's)")  # fmt: skip
    parser.add_argument("--update", type=Path, default=None, help="rewrite the table block in this Markdown file")
    args = parser.parse_args()
    rows = make_table(args.policy, args.path, args.episodes, args.plant)
    if args.update is not None:
        replace_block(args.update, block, rows)


if __name__ == "__main__":
    table_cli(__doc__.splitlines()[0], table, "conditions")
