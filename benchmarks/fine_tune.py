"""Fine-tuning the shipped reference on hidden plants it fails on (issue 18's goal): `rip-train init_from=`.

    python benchmarks/fine_tune.py [--candidates 20] [--plants 3] [--frames 20000]

Hidden plants as in benchmarks/sysid.py (the unmeasured parameters within +-30 % of seed_rip). On each,
`rip-eval` of the reference on `env=identified` (the realistic model after rip-sysid: a few percent left)
over 100 seeded resets; the first `--plants` on which it succeeds on fewer than half are fine-tuned with

    rip-train init_from=export/reference/training_run/best.pt env=identified plant.<key>=<value> ...
              train.max_frames=<frames> train.eval_every_frames=5000 train.actor_hold_frames=5000

(the reference ships its actor, not its critics: they start fresh and learn while the actor is held), and
`--scratch` also trains one plant from scratch for comparison. Goal: >= 99 % within 20k frames and 3 min.
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import time
from pathlib import Path

import torch
from sysid import UNMEASURED, hidden_plant

from rip_torchrl.envs.factory import make_env
from rip_torchrl.evaluation.cli import compose_eval_config
from rip_torchrl.evaluation.policies import load_policy
from rip_torchrl.evaluation.rollout import run_episodes
from rip_torchrl.plant.params import load_plant

REFERENCE = Path("export/reference")


def plant_overrides(plant) -> list[str]:
    return [f"plant.{key}={plant.value(key):.6g}" for key in (*UNMEASURED, "motor.back_emf_constant")]


def reference_success(overrides: list[str], episodes: int = 100) -> float:
    cfg = compose_eval_config(["env=identified", *overrides])
    env = make_env(cfg, batch_size=(episodes,), seed=0)
    trajectories = run_episodes(env, load_policy("onnx", str(REFERENCE / "actor.onnx"), env), 0)
    return float(trajectories.metrics()["success"].float().mean())


def train(run: Path, overrides: list[str], frames: int, init: bool) -> tuple[list[tuple[int, float]], float]:
    command = [str(Path(sys.executable).with_name("rip-train")), "env=identified", *overrides,
               f"train.max_frames={frames}", "train.eval_every_frames=5000", f"hydra.run.dir={run}"]  # fmt: skip
    if init:
        command += [f"init_from={REFERENCE / 'training_run' / 'best.pt'}", "train.actor_hold_frames=5000"]
    started = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    seconds = time.perf_counter() - started
    with (run / "logs" / "scalars" / "eval" / "success_rate.csv").open() as handle:
        curve = [(int(row[0]), float(row[1])) for row in csv.reader(handle) if row]
    return curve, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--candidates", type=int, default=60)
    parser.add_argument("--plants", type=int, default=3)
    parser.add_argument("--frames", type=int, default=20000)
    parser.add_argument("--scratch", type=int, default=0, help="frames of one from-scratch run (0: none)")
    parser.add_argument("--out", type=Path, default=Path("outputs/bench_fine_tune"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    prior = load_plant("seed_rip")
    candidates = []
    for seed in range(args.candidates):
        overrides = plant_overrides(hidden_plant(prior, seed, 0.3))
        candidates.append((seed, overrides, reference_success(overrides)))
        print(f"hidden plant {seed}: the reference succeeds on {candidates[-1][2]:.0%}", flush=True)
        if sum(success < 0.5 for *_, success in candidates) == args.plants:
            break
    # The plants it fails on most (below half where there are enough of them).
    chosen = sorted(candidates, key=lambda candidate: candidate[2])[: args.plants]
    for seed, overrides, success in chosen:
        curve, seconds = train(args.out / f"plant_{seed}", overrides, args.frames, init=True)
        first = next((frames for frames, rate in curve if rate >= 0.99), None)
        rates = [f"{rate:.0%}" for _, rate in curve]
        print(f"plant {seed} (reference {success:.0%}): fine-tuned evaluation {rates} at {[f for f, _ in curve]} "
              f"frames; first >= 99 % at {first}; {seconds / 60:.1f} min", flush=True)  # fmt: skip
    if args.scratch and chosen:
        seed, overrides, _ = chosen[0]
        curve, seconds = train(args.out / f"scratch_{seed}", overrides, args.scratch, init=False)
        first = next((frames for frames, rate in curve if rate >= 0.99), None)
        print(f"plant {seed} from scratch: first >= 99 % at {first} frames; best {max(r for _, r in curve):.0%}; "
              f"{seconds / 60:.1f} min", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
