"""The paper preset and each of rip-train's deviations from it added one at a time (issue 16 item 6).

    python benchmarks/paper_ablation.py [--seed 0] [--max-frames 100000] [--update BENCHMARKS.md]

Step k trains `rip-train +experiment=paper <the overrides of steps 1..k>` (the last step is rip-train's
defaults), stops at the first evaluation with 100 % success (not at the seed's return window, so every row
reads the same way), and judges that run's best.pt on 100 seeded resets of the ideal, realistic and stress
conditions (benchmarks/conditions.py). Runs are kept under --scratch: a killed bench resumes its current run
and skips the finished ones.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

import torch
from conditions import CONDITIONS, condition_summary
from report import commit, machine, replace_block, today

SMOOTHNESS = ("algo.smoothness_spatial_weight=1.0", "algo.smoothness_temporal_weight=0.1")
AS_DEPLOYED = ("env=sim2real", "reward=gated", "algo.critic_privileged=true")
# (what the step adds, its overrides); cumulative. Each of these is a default of rip-train's config.
STEPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("the paper preset (Table II, the seed's reward scale, ideal sensors)", ()),
    ("+ reward=default (pendulum weight 0.2, termination -150)", ("reward=default",)),
    ("+ OU exploration, sigma 0.3", ("algo.exploration=ou", "algo.exploration_sigma=0.3")),
    ("+ actor lr 1e-3, tau 0.01", ("optim.actor_lr=1e-3", "algo.tau=0.01")),
    ("+ 5,000 random frames first", ("collector.init_random_frames=5000",)),
    ("+ the upright curriculum (half the episodes start near upright)", ("collector.upright_start_fraction=0.5",)),
    ("+ LayerNorm in the critics", ("algo.critic_layer_norm=true",)),
    ("+ 2 gradient steps per env step", ("collector.updates_per_frame=2",)),
    ("+ the averaged actor (tau 2.5e-4)", ("algo.actor_average_tau=2.5e-4",)),
    ("+ the smoothness penalties (spatial 1.0, temporal 0.1)", SMOOTHNESS),
    ("+ trained as deployed: env=sim2real, reward=gated, privileged critics (rip-train's defaults)", AS_DEPLOYED),
)
JUDGED = ("ideal sensors, nominal plant", "realistic model (`env=sim2real`)",
          "stress test (`env=stress`: +-20 %, 2048 counts, 1 step delay)")  # fmt: skip


def overrides_of(step: int, seed: int, max_frames: int) -> list[str]:
    chosen = [override for _, overrides in STEPS[: step + 1] for override in overrides]
    stop = ["train.stop_return=1e9", "train.stop_success_rate=1.0", f"train.max_frames={max_frames}"]
    return ["+experiment=paper", *chosen, f"seed={seed}", *stop]


def train(run_dir: Path, overrides: list[str]) -> None:
    """rip-train into `run_dir`, resuming it if a killed bench left a checkpoint there."""
    command = [sys.executable, "-m", "rip_torchrl.train"]
    if (run_dir / "last.pt").is_file():
        command += [f"resume={run_dir}", f"hydra.run.dir={run_dir}"]
    else:
        command += [f"hydra.run.dir={run_dir}", *overrides]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode:
        raise SystemExit(f"{' '.join(command)} failed:\n{result.stderr[-3000:]}")


def judged(checkpoint: Path, condition: str) -> float:
    return condition_summary("checkpoint", str(checkpoint), 100, CONDITIONS[condition])["success"]["rate"]


def step_result(run_dir: Path) -> dict:
    """Frames and minutes to the first 100 % evaluation, and best.pt's success per judged condition."""
    cached = run_dir / "ablation.json"
    if cached.is_file():
        return json.loads(cached.read_text())
    scalars = run_dir / "logs" / "scalars" / "eval"
    success = [(int(frames), float(rate)) for frames, rate in csv.reader((scalars / "success_rate.csv").open())]
    elapsed = {int(frames): float(seconds) for frames, seconds in csv.reader((scalars / "elapsed_s.csv").open())}
    first = next((frames for frames, rate in success if rate >= 1.0), None)
    result = {
        "first_100_frames": first,
        "first_100_minutes": None if first is None else elapsed[first] / 60,
        "best_eval": max(rate for _, rate in success),
        "frames": max(frames for frames, _ in success),
        "success": {name: judged(run_dir / "best.pt", name) for name in JUDGED},
    }
    result |= {"machine": machine(), "date": today(), "commit": commit()}
    cached.write_text(json.dumps(result, indent=1))
    return result


def row(what: str, command: str, result: dict, max_frames: int) -> str:
    if result["first_100_frames"] is None:
        learned = f"no 100 % within {max_frames:,} frames (best {result['best_eval']:.0%})"
    else:
        learned = f"first 100 % at {result['first_100_frames']:,} frames, {result['first_100_minutes']:.1f} min"
    ideal, realistic, stress = (f"{100 * result['success'][name]:.0f} %" for name in JUDGED)
    judged = f"best.pt: ideal {ideal}, realistic {realistic}, stress {stress}"
    where = f"{result['machine']} | {result['date']} | {result['commit']}"
    return f"| {what} | `{command}` | {learned}; {judged} | {where} |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-frames", type=int, default=100_000)
    parser.add_argument("--scratch", type=Path, default=Path("outputs/paper_ablation"))
    parser.add_argument("--update", type=Path, default=None, help="rewrite the paper-ablation block of this file")
    parser.add_argument("--finished-only", action="store_true", help="report the finished steps, train none")
    args = parser.parse_args()
    torch.set_num_threads(1)  # one core per process; the rows' machine column says so
    rows = []
    for step, (what, _) in enumerate(STEPS):
        run_dir = args.scratch / f"seed{args.seed}" / f"step{step:02d}"
        overrides = overrides_of(step, args.seed, args.max_frames)
        if not (run_dir / "summary.json").is_file():
            if args.finished_only:
                break
            train(run_dir, overrides)
        rows.append(row(what, "rip-train " + " ".join(overrides), step_result(run_dir), args.max_frames))
        print(rows[-1], flush=True)
        if args.update is not None:
            replace_block(args.update, "paper-ablation", rows)


if __name__ == "__main__":
    main()
