"""Which drawn plants does a policy fail on? Its episodes' plant coefficients and latency, failures against successes.

    python benchmarks/failure_parameters.py --policy onnx --path export/reference/actor.onnx
    python benchmarks/failure_parameters.py --policy baseline --env sim2real

Flies `--episodes` resets of `--env` drawn with `--seed` (rip-eval's seed 0 by default: the README tables'
resets) and prints, per lumped coefficient of the equations of motion and the latency, the mean z-score of
the failed and of the successful episodes, then the success rate in four equal-width bins of the coefficient
that separates them most (the largest |failed mean z|).
"""

from __future__ import annotations

import argparse
import itertools

import torch

from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.evaluation.policies import load_policy
from rip_torchrl.evaluation.rollout import run_episodes

BINS = 4


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--policy", default="onnx", help="rip-eval's policy kind: checkpoint | onnx | int8 | c | baseline"
    )
    parser.add_argument("--path", default=None)
    parser.add_argument("--env", default="sim2real", help="conf/env/<name>.yaml")
    parser.add_argument("--plant", default="seed_rip", help="conf/plant/<name>.yaml")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    env = make_env(
        compose_config([f"env={args.env}", f"plant={args.plant}"]), batch_size=(args.episodes,), seed=args.seed
    )
    policy = load_policy(args.policy, args.path, env)
    # The plants run_episodes' first reset draws (it seeds the env the same way): read before the rollout,
    # whose episodes that end early (the arm leaving its travel) are reset and drawn again.
    env.set_seed(args.seed)
    env.reset()
    k = env.base_env.coefficients
    values = {name: getattr(k, name).flatten().double().clone() for name in k._fields}
    values["latency (s)"] = env.base_env.latency_per_episode.flatten().double().clone()
    success = run_episodes(env, policy, args.seed).metrics()["success"]
    print(f"{args.policy} {args.path or ''} on {args.plant}, env={args.env}: {int(success.sum())} of {args.episodes}")
    separation = {}
    for name, value in values.items():
        if value.numel() != args.episodes or value.std() == 0:
            continue  # not drawn per episode
        z = (value - value.mean()) / value.std()
        separation[name] = z[~success].mean().item() if (~success).any() else 0.0
        print(f"{name:28s} failed mean z {separation[name]:+.2f}   successful {z[success].mean().item():+.2f}")
    if not separation or success.all():
        return
    name = max(separation, key=lambda key: abs(separation[key]))
    value = values[name]
    edges = torch.linspace(value.min().item(), value.max().item(), BINS + 1, dtype=torch.float64).tolist()
    for low, high in itertools.pairwise(edges):
        chosen = (value >= low) & ((value < high) | (high == edges[-1]))
        rate = success[chosen].double().mean().item() if chosen.any() else float("nan")
        print(f"{name} in [{low:.4g}, {high:.4g}]: {int(chosen.sum())} episodes, success {100 * rate:.0f} %")


if __name__ == "__main__":
    main()
