"""Policy sources for a firmware build when no trained actor is shipped in `export/reference/`.

A randomly initialised actor (the default `algo` architecture, seeded) is saved in rip-train's `actor.pt`
format and exported by rip-export's own pipeline, so the firmware links exactly what `rip-export` writes
(`rip_policy.h`, `rip_policy_f32.c`, `rip_policy_q8.c`) and the parity tests have the matching `actor.onnx`
and int8 reference (`actor_int8.json`). A random actor does not swing anything up; it exercises the code.

    python -m rip_torchrl.hil.policy_sources --out firmware/build/random_policy
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import torch
from torchrl.data import Bounded

from rip_torchrl.config import build_dataclass, compose_config
from rip_torchrl.export.cli import ExportCheckError, run_export
from rip_torchrl.rl.agents import AlgoConfig, make_actor
from rip_torchrl.rl.checkpoint import actor_file_state, atomic_save

RANDOM_ACTOR_NAME = "random_actor.pt"


def save_random_actor(path: Path, seed: int) -> None:
    """An untrained actor of the default architecture, in the format `rip_torchrl.train` writes."""
    algo = build_dataclass(AlgoConfig, compose_config().algo, "algo")
    torch.manual_seed(seed)
    actor = make_actor(algo, Bounded(-1.0, 1.0, (1,)))
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_save(actor_file_state(actor.state_dict(), algo, frames=0), path)


def export_random_policy(out: Path, seed: int = 0, observations: int = 2000) -> None:
    """Random actor -> rip-export -> `out`. Quality checks meant for trained actors (the int8 error bound)
    may fail on random weights; they are reported, the files are written either way."""
    checkpoint = out / RANDOM_ACTOR_NAME
    save_random_actor(checkpoint, seed)
    overrides = [
        f"checkpoint={checkpoint.resolve()}",
        f"out={out.resolve()}",
        f"export.observations={observations}",
        "export.validation_episodes=0",
    ]
    try:
        run_export(compose_config(overrides, config_name="export"))
    except ExportCheckError as error:
        print(f"policy_sources: random actor exported; {error}")


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="directory for the exported sources")
    parser.add_argument("--seed", type=int, default=0, help="torch seed of the random weights")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    export_random_policy(args.out, args.seed)


if __name__ == "__main__":
    main()
