"""`make bench-sim`: env-steps/s of the raw batched dynamics and of the full TransformedEnv.

Prints median (min-max) over several runs and, with --update, rewrites the
simulator rows of BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch
from report import commit, machine, replace_block, today

from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.plant.dynamics import coefficients
from rip_torchrl.plant.params import load_plant
from rip_torchrl.plant.simulator import Simulator


def _median_rate(run, steps: int, batch: int, repeats: int) -> tuple[float, float, float]:
    run(10)  # warm-up: compilation and allocator
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        run(steps)
        rates.append(steps * batch / (time.perf_counter() - start))
    return statistics.median(rates), min(rates), max(rates)


def bench_dynamics(batch: int, steps: int, repeats: int) -> tuple[float, float, float]:
    plant = load_plant("seed_rip")
    simulator = Simulator(plant, compile=True)
    k = coefficients(plant)
    terms = simulator.terms(k)  # as the env hands each step: the nominal plant's one motor model, no Coulomb
    state = torch.zeros(batch, 5)
    state[:, 1] = 3.0
    voltage = torch.full((batch,), 6.0)

    def run(n: int) -> None:
        nonlocal state
        for _ in range(n):
            state = simulator.step(state, voltage, k, terms=terms)

    return _median_rate(run, steps, batch, repeats)


def bench_env(batch: int, steps: int, repeats: int) -> tuple[float, float, float]:
    env = make_env(
        compose_config(["env=default", "env.compile_dynamics=true"]), batch_size=(batch,) if batch > 1 else ()
    )
    td = env.reset()
    action = torch.full(env.action_spec.shape, 0.2)

    def run(n: int) -> None:
        nonlocal td
        for _ in range(n):
            td["action"] = action
            _, td = env.step_and_maybe_reset(td)

    return _median_rate(run, steps, batch, repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--update", type=Path, help="BENCHMARKS.md to rewrite")
    args = parser.parse_args()
    rows = []
    cases = [
        ("raw dynamics (Simulator, compiled)", bench_dynamics, {1: 2000, 16: 2000, 4096: 400}),
        ("TransformedEnv (make_env, env.compile_dynamics=true)", bench_env, {1: 1000, 16: 1000, 4096: 200}),
    ]
    for what, bench, batches in cases:
        for batch, steps in batches.items():
            median, low, high = bench(batch, steps, args.repeats)
            row = (
                f"| {what}, batch {batch} | `make bench-sim` | {median:,.0f} env-steps/s "
                f"({low:,.0f}-{high:,.0f}), N={args.repeats} | {machine()} | {today()} | {commit()} |"
            )
            print(row, flush=True)
            rows.append(row)
    if args.update:
        replace_block(args.update, "bench-sim", rows)


if __name__ == "__main__":
    main()
