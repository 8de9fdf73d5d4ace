"""Fine-tuning the shipped reference on hidden plants it fails on (issue 18's goal): `rip-train init_from=`.

    python benchmarks/fine_tune.py [--candidates 32] [--plants 3] [--frames 20000] [--scratch 100000]

Hidden plants as in benchmarks/sysid.py (the unmeasured parameters within +-30 % of seed_rip). On each,
`rip-eval` of the reference on `env=identified` (the realistic model after rip-sysid: a few percent left)
over 100 seeded resets; the `--plants` on which it succeeds least (below half where there are enough)
are fine-tuned from its whole agent with the fine-tuning preset:

    rip-train +experiment=fine_tune init_from=export/reference/training_run env=identified plant.<key>=<value> ...
              train.max_frames=<frames> train.eval_every_frames=5000

`--source <run dir | .pt>` starts from another agent (an actor file: fresh critics, `--hold` frames of
`train.actor_hold_frames`), `--extra` replaces the preset's overrides (`--extra` alone: the defaults), and
`--scratch N` also trains the weakest plant from scratch for N frames (the default config) for comparison.
Goal: >= 99 % within 20k frames and 3 min.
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
from rip_torchrl.evaluation.selection import selected_seed_run
from rip_torchrl.plant.params import load_plant
from rip_torchrl.rl.fine_tune import load_initial_agent

REFERENCE = Path("export/reference")


def plant_overrides(plant) -> list[str]:
    return [f"plant.{key}={plant.value(key):.6g}" for key in (*UNMEASURED, "motor.back_emf_constant")]


def source_success(source: Path, overrides: list[str], episodes: int = 100) -> float:
    """rip-eval's success of the actor `source` starts from, on env=identified with `overrides`."""
    cfg = compose_eval_config(["env=identified", *overrides])
    env = make_env(cfg, batch_size=(episodes,), seed=0)
    agent = load_initial_agent(str(source))
    policy = load_policy("checkpoint", str(agent.path), env)
    trajectories = run_episodes(env, policy, 0)
    return float(trajectories.metrics()["success"].float().mean())


def train(run: Path, overrides: list[str], frames: int, source: Path | None,
          hold: int) -> tuple[list[tuple[int, float]], float]:  # fmt: skip
    command = [str(Path(sys.executable).with_name("rip-train")), "env=identified", *overrides,
               f"train.max_frames={frames}", "train.eval_every_frames=5000", f"hydra.run.dir={run}"]  # fmt: skip
    if source is not None:
        command += [f"init_from={source}", f"train.actor_hold_frames={hold}"]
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
    # the shipped run's seed whose actor the selection chose (its agent.pt)
    parser.add_argument("--source", type=Path, default=selected_seed_run(REFERENCE / "training_run"))
    parser.add_argument("--hold", type=int, default=0, help="train.actor_hold_frames of the fine-tuning runs")
    parser.add_argument(
        "--extra",
        nargs="*",
        default=["+experiment=fine_tune"],
        help="overrides for every fine-tuning run (default: the fine-tuning preset)",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    prior = load_plant("seed_rip")
    candidates = []
    for seed in range(args.candidates):
        overrides = plant_overrides(hidden_plant(prior, seed, 0.3))
        candidates.append((seed, overrides, source_success(args.source, overrides)))
        print(f"hidden plant {seed}: {args.source} succeeds on {candidates[-1][2]:.0%}", flush=True)
        if sum(success < 0.5 for *_, success in candidates) == args.plants:
            break
    # The plants it fails on most (below half where there are enough of them).
    chosen = sorted(candidates, key=lambda candidate: candidate[2])[: args.plants]
    for seed, overrides, success in chosen:
        curve, seconds = train(args.out / f"plant_{seed}", [*args.extra, *overrides], args.frames, args.source,
                               args.hold)  # fmt: skip
        first = next((frames for frames, rate in curve if rate >= 0.99), None)
        rates = [f"{rate:.0%}" for _, rate in curve]
        print(f"plant {seed} (source {success:.0%}): fine-tuned evaluation {rates} at {[f for f, _ in curve]} "
              f"frames; first >= 99 % at {first}; {seconds / 60:.1f} min", flush=True)  # fmt: skip
    if args.scratch and chosen:
        seed, overrides, _ = chosen[0]
        curve, seconds = train(args.out / f"scratch_{seed}", overrides, args.scratch, None, 0)
        first = next((frames for frames, rate in curve if rate >= 0.99), None)
        print(f"plant {seed} from scratch: first >= 99 % at {first} frames; best {max(r for _, r in curve):.0%}; "
              f"{seconds / 60:.1f} min", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
