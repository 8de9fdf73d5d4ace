"""What a trained actor outputs at the goal (upright, at rest, after 0 V), and the same actor trimmed to 0 V there.

    python benchmarks/upright_offset.py <actor .pt>                      # the voltage at the goal
    python benchmarks/upright_offset.py <actor .pt> --trimmed <out .pt>  # and write the trimmed actor

Upright at rest is an equilibrium of every rig at 0 V, so an actor that balances with the arm centred outputs
0 V there; an offset parks the arm where the arm's feedback balances it. The trimmed actor is the same network
with its last bias moved so that its pre-tanh output is 0 at the goal (`algo.actor_zero_at_upright`'s fold,
applied after training): fly both with `benchmarks/conditions.py` to see what the offset costs. Write the
trimmed file beside its source so that rip-eval reads the same run's `.hydra/config.yaml` for it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
from omegaconf import OmegaConf
from torchrl.data import Bounded

from rip_torchrl.config import build_dataclass
from rip_torchrl.errors import RipError
from rip_torchrl.rl import checkpoint
from rip_torchrl.rl.agents import UPRIGHT_AT_REST, AlgoConfig, ZeroAtUpright, make_actor
from rip_torchrl.rl.settings import migrate_run_config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("path", type=Path, help="an actor file rip-train wrote (best.pt, actor.pt, selected.pt)")
    parser.add_argument("--trimmed", type=Path, default=None, help="write the trimmed actor file here")
    args = parser.parse_args()
    try:
        payload = checkpoint.load(args.path)
        if "actor" not in payload or "algo" not in payload:
            raise RipError(f"{args.path}: not an actor file (expected 'actor' and 'algo' entries)")
        node = migrate_run_config(OmegaConf.create({"algo": payload["algo"]})).algo
        algo = build_dataclass(AlgoConfig, node, f"{args.path}: algo")
    except RipError as error:
        sys.exit(f"upright_offset: {error}")
    if algo.actor_zero_at_upright:
        sys.exit(f"upright_offset: {args.path}: trained with algo.actor_zero_at_upright, already 0 V at the goal")
    actor = make_actor(algo, Bounded(-1.0, 1.0, shape=(1,)))
    actor.load_state_dict(payload["actor"])
    trunk = actor.module[0]
    goal = torch.tensor([UPRIGHT_AT_REST])
    with torch.no_grad():
        pre_tanh = trunk(goal).item()
    action = torch.tanh(torch.tensor(pre_tanh)).item()
    print(f"{args.path}: pre-tanh output at the goal {pre_tanh:+.4f}, action {action:+.4f} of the supply voltage")
    if args.trimmed is None:
        return
    actor.module[0] = ZeroAtUpright(trunk).folded()
    trimmed = checkpoint.actor_file_state(actor.state_dict(), algo, payload.get("frames", 0))
    checkpoint.atomic_save(trimmed, args.trimmed)
    print(f"wrote {args.trimmed}")


if __name__ == "__main__":
    main()
