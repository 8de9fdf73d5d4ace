"""Stable-Baselines3's TD3 on the gymnasium adapter: the swing-up as any gymnasium user would train it.

    pip install 'stable-baselines3>=2.3'
    python examples/sb3_td3.py --total-timesteps 200000 --seed 1

`gymnasium.make("rip_torchrl/SwingUp-v0")` is the same task as rip-train's (eq. 16's observation, eq. 20's
reward, 5 s episodes, the arm's travel ending an episode) on the seed's conditions; `--env sim2real` trains
on the realistic model. The networks and Table II's batch, buffer and learning rates are the seed's;
rip-train's own recipe (curriculum, LayerNorm and privileged critics, the averaged actor, smoothness) is not
here. The trained model is SB3's zip; its actor's weights are also written as a plain state_dict.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium
import numpy as np
import torch
from stable_baselines3 import TD3
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.noise import NormalActionNoise

import rip_torchrl  # noqa: F401  (registers rip_torchrl/SwingUp-v0)


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--env", default="default", help="rip_torchrl env preset: default | sim2real | stress")
    parser.add_argument("--total-timesteps", type=int, default=200_000)
    parser.add_argument("--learning-starts", type=int, default=5_000)
    parser.add_argument("--exploration-noise", type=float, default=0.3, help="Gaussian, on the normalized action")
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("outputs/sb3_td3") / time.strftime("%Y-%m-%d/%H-%M-%S"),
                        help="where the model goes (a new directory per run)")  # fmt: skip
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    env = gymnasium.make("rip_torchrl/SwingUp-v0", overrides=[f"env={args.env}"])
    noise = NormalActionNoise(mean=np.zeros(1), sigma=np.full(1, args.exploration_noise))
    model = TD3(
        "MlpPolicy", env, learning_rate=1e-3, buffer_size=1_000_000, batch_size=128,
        learning_starts=args.learning_starts, action_noise=noise, policy_kwargs={"net_arch": [64, 64]},
        seed=args.seed, device="cpu",
    )  # fmt: skip
    started = time.perf_counter()
    model.learn(total_timesteps=args.total_timesteps)
    print(f"{args.total_timesteps} steps in {time.perf_counter() - started:.0f} s", flush=True)
    mean_return, std_return = evaluate_policy(model, env, n_eval_episodes=args.eval_episodes, deterministic=True)
    print(f"deterministic return over {args.eval_episodes} episodes: {mean_return:.1f} +- {std_return:.1f}")
    args.out.mkdir(parents=True, exist_ok=True)
    model.save(args.out / "td3")
    torch.save(model.actor.mu.state_dict(), args.out / "actor.pt")
    print(f"wrote {args.out / 'td3.zip'} and {args.out / 'actor.pt'}")


if __name__ == "__main__":
    main()
