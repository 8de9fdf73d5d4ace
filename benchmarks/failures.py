"""Where a policy fails on a randomized model: rip-eval's seeded resets, the failed episodes (how close the
pendulum came to upright), and the success rate by the episode's offset of each physical parameter.

    python benchmarks/failures.py --policy onnx --path export/reference/actor.onnx [--env sim2real] [--bins 4]
    python benchmarks/failures.py --policy baseline
    python benchmarks/failures.py --path export/reference/actor.onnx --env default env.randomization.relative_range=0.2

A parameter whose bins differ widely is one the policy does not cope with across its range.
"""

from __future__ import annotations

import argparse
import itertools

import torch

from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.evaluation.policies import load_policy
from rip_torchrl.evaluation.rollout import run_episodes
from rip_torchrl.plant.dynamics import PHYSICAL_KEYS

UPRIGHT_COS = 0.98  # cos(phi) of "reached the top" (11 degrees)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="onnx",
                        help="rip-eval's policy kind: checkpoint | onnx | int8 | c | baseline")  # fmt: skip
    parser.add_argument("--path", default=None, help="the policy's file (none for baseline)")
    parser.add_argument("--env", default="sim2real")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--bins", type=int, default=4)
    parser.add_argument("overrides", nargs="*", help="Hydra overrides after the env preset, as rip-eval takes them")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = compose_config([f"env={args.env}", *args.overrides])
    env = make_env(cfg, batch_size=(args.episodes,), seed=0)
    trajectories = run_episodes(env, load_policy(args.policy, args.path, env), 0)
    success = trajectories.metrics()["success"]
    upright = torch.cos(trajectories.states[..., 1]).max(dim=1).values
    failed = (~success).nonzero().flatten()
    reached = int((upright[failed] > UPRIGHT_COS).sum())
    print(f"{args.env}: success {success.float().mean():.0%}; of {len(failed)} failures, {reached} reached the top "
          f"(cos phi > {UPRIGHT_COS}) without holding it, {len(failed) - reached} never did")  # fmt: skip
    # The same seeded resets drawn again: the privileged key holds each episode's parameter offsets.
    offsets = make_env(cfg, batch_size=(args.episodes,), seed=0).base_env.reset()["privileged"][:, 7:-1]
    for index, name in enumerate(PHYSICAL_KEYS):
        column = offsets[:, index]
        low, high = float(column.min()), float(column.max())
        if high - low < 1e-9:
            continue
        edges = torch.linspace(low, high + 1e-9, args.bins + 1)
        cells = []
        for left, right in itertools.pairwise(edges.tolist()):
            inside = (column >= left) & (column < right)
            rate = f"{success[inside].float().mean():.0%}" if inside.any() else "-"
            cells.append(f"[{left:+.2f},{right:+.2f}) {rate} of {int(inside.sum())}")
        print(f"{name:24s} " + "  ".join(cells))


if __name__ == "__main__":
    main()
