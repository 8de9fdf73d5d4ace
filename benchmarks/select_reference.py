"""Pick the actor `make reference` ships among a run's candidates, on resets the training never evaluated.

    python benchmarks/select_reference.py export/reference/training_run            # judge, write selected.pt
    python benchmarks/select_reference.py export/reference/training_run --selected # print the selected file

`rip_torchrl.evaluation.selection` says how: every seed's best.pt, final actor.pt, their weight average and,
where distil_rescues.py wrote one, distilled.pt, judged on `--episodes` resets per condition drawn with
`--seed` (not 0, the seed of the README's table).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from rip_torchrl.errors import RipError
from rip_torchrl.evaluation.selection import select_actor, selected_actor


def print_now(line: str) -> None:
    print(line, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a rip-train run directory, or a vectorized run's top directory")
    parser.add_argument("--episodes", type=int, default=200, help="resets per condition")
    parser.add_argument("--seed", type=int, default=1, help="the resets' seed (the README's table uses 0)")
    parser.add_argument("--plant", help="conf/plant/<name>.yaml (default: the plant the run trained on)")
    parser.add_argument("--selected", action="store_true", help="print the file an earlier selection chose")
    args = parser.parse_args()
    torch.set_num_threads(1)
    try:
        if args.selected:
            print(selected_actor(args.run))
            return
        selected = select_actor(args.run, args.episodes, args.seed, args.plant, progress=print_now)
    except RipError as error:
        sys.exit(f"select_reference: {error}")
    print(f"selected {selected}")


if __name__ == "__main__":
    main()
