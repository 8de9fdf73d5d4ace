"""A policy under each perturbation of the independent simulator's list (issue 16), one at a time, then all at
once, with the plant's own motor (seed_rip: Table I's) and with a 5 mH one: one Markdown table of success rates.

    python benchmarks/one_at_a_time.py --path export/reference/actor.onnx
    python benchmarks/one_at_a_time.py --path export/reference/actor.onnx --update export/reference/README.md

Each cell is `rip-eval policy=<policy> path=<path> episodes=<N> env=default <perturbation> <motor>`: ideal
sensors, the nominal plant and no latency unless the perturbation adds one. Table I's 0.2509 H (L/R 37 ms) may
be a slip for mH, and another simulator may model the motor either way, so every row is flown with both.
"""

from __future__ import annotations

from conditions import condition_summary, table_cli

from rip_torchrl.plant.params import load_plant

PERTURBATIONS: dict[str, list[str]] = {
    "none (ideal sensors, nominal plant)": [],
    "one step of action delay": ["env.action_delay=1"],
    "every parameter +-10 %": ["env.randomization.relative_range=0.1"],
    "every parameter +-20 %": ["env.randomization.relative_range=0.2"],
    "2048-count encoders, 50 Hz velocity filter": ["env.sensors.counts_per_revolution=2048"],
    "all three: +-20 %, 2048 counts, one step of delay (the stress test)": [
        "env.randomization.relative_range=0.2",
        "env.sensors.counts_per_revolution=2048",
        "env.action_delay=1",
    ],
}


def motors(plant: str | None) -> dict[str, list[str]]:
    """The table's columns: the plant's own motor (seed_rip's is Table I's), then a 5 mH one."""
    own = "Table I's motor (L = 0.25 H)"
    if plant not in (None, "seed_rip"):
        own = f"{plant}'s motor (L = {1000 * load_plant(plant).motor.inductance:g} mH)"
    return {own: [], "a 5 mH motor": ["plant.motor.inductance=0.005"]}


def table(policy: str, path: str, episodes: int, plant: str | None = None) -> list[str]:
    columns = motors(plant)
    rows = ["| perturbation | " + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
    for name, overrides in PERTURBATIONS.items():
        rates = [
            condition_summary(policy, path, episodes, ["env=default", *overrides, *motor], plant)["success"]["rate"]
            for motor in columns.values()
        ]
        rows.append(f"| {name} | " + " | ".join(f"{100 * rate:.0f} %" for rate in rates) + " |")
        print(rows[-1], flush=True)
    return rows


if __name__ == "__main__":
    table_cli(__doc__.splitlines()[0], table, "one-at-a-time")
