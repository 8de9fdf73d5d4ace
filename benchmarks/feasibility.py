"""Could a better swing-up rescue the resets a policy fails? A search for a residual on top of the policy.

    python benchmarks/feasibility.py --path export/reference/actor.onnx [--env sim2real] [--episodes 100]

For every seeded reset of rip-eval where the policy fails (the same plants, latencies and initial states),
a cross-entropy search over an open-loop correction u(t) = clip(policy(observation) + delta(t)), delta
piecewise constant: the policy stays in the loop (it catches and balances from its own sensors), the search
changes how the swing-up pumps. A reset the search rescues is feasible for a policy with this observation
(and shows by how much the policy misses); one it cannot rescue may still be feasible (a search proves only
what it finds).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.evaluation.policies import load_policy
from rip_torchrl.evaluation.rollout import Trajectories, run_episodes
from rip_torchrl.plant.dynamics import PHYSICAL_KEYS, Coefficients
from rip_torchrl.task.success import balanced_from


class FixedResets:
    """The reset distribution of a search: the given initial states [N, 5] on a full reset, the hanging
    rest state on a partial one (an episode that left the travel is failed already)."""

    def __init__(self, states: torch.Tensor) -> None:
        self.states = states

    def sample(self, shape: torch.Size, generator: torch.Generator, dtype: torch.dtype):
        """(initial states, none from a curriculum), as `task.reset.ResetDistribution.sample`."""
        from_curriculum = torch.zeros(shape, dtype=torch.bool)
        if shape.numel() == self.states.shape[0]:
            return self.states.to(dtype).reshape(*shape, 5), from_curriculum
        hanging = torch.zeros(*shape, 5, dtype=dtype)
        hanging[..., 1] = torch.pi
        return hanging, from_curriculum


class ResidualPolicy:
    """rip-eval's policy interface around `policy`: clip(policy + residual[row, step // knot_steps])."""

    def __init__(self, policy, residual: torch.Tensor, knot_steps: int) -> None:
        self.policy, self.residual, self.knot_steps = policy, residual, knot_steps
        self.name = f"{policy.name} + residual"

    def __call__(self, tensordict: TensorDictBase) -> torch.Tensor:
        step = tensordict["step_count"].squeeze(-1).clamp(max=self.residual.shape[1] * self.knot_steps - 1)
        delta = self.residual.gather(1, (step // self.knot_steps).unsqueeze(-1))
        return (self.policy(tensordict) + delta).clamp(-1.0, 1.0)


def score(trajectories: Trajectories) -> torch.Tensor:
    """Steps held upright to the end, plus a pull toward upright; an episode that left the travel scores
    below every one that did not."""
    states = trajectories.states.clone()
    states[..., 1] = torch.where(trajectories.valid, states[..., 1], torch.pi)  # after the end: hanging
    held = (states.shape[-2] - balanced_from(states)).to(states.dtype)
    upright = torch.cos(states[..., 1]).amax(-1)
    return held + 50.0 * upright - 300.0 * trajectories.terminated.to(states.dtype)


@dataclass
class Failures:
    """The seeded resets of `env` that a policy failed: their rows, initial states,
    coefficients and latencies, enough to replay each one exactly in another batch."""

    rows: torch.Tensor
    initial: torch.Tensor
    coefficients: Coefficients
    latency: torch.Tensor
    offsets: torch.Tensor  # [F, len(PHYSICAL_KEYS)]: each parameter's relative offset from nominal

    def subset(self, index: torch.Tensor) -> Failures:
        """The failures at `index` (into these rows)."""
        return Failures(self.rows[index], self.initial[index], Coefficients(*(v[index] for v in self.coefficients)),
                        self.latency[index], self.offsets[index])  # fmt: skip


def failures_of(env, success: torch.Tensor, seed: int) -> Failures:
    """The resets of `env` drawn with `seed` where `success` is False."""
    rows = (~success).nonzero().flatten()
    env.set_seed(seed)
    reset = env.reset()
    base = env.base_env
    return Failures(
        rows=rows,
        initial=reset["state"][rows],
        coefficients=Coefficients(*(value[rows] for value in base.coefficients)),
        latency=base.latency_per_episode[rows],
        offsets=reset["privileged"][rows, 7:-1],
    )


def replica_env(cfg, env, failures: Failures, copies: int):
    """A batch of len(failures.rows) * copies envs, each failed reset repeated `copies` times: its initial
    state, its plant and its latency, whatever seed the rollout draws."""
    base = env.base_env
    replica = make_env(cfg, batch_size=(len(failures.rows) * copies,), seed=0)
    replica.base_env.reset_distribution = FixedResets(failures.initial.repeat_interleave(copies, 0))
    replica.base_env.randomization = type(base.randomization)()  # the coefficients are set below
    original_reset = replica.base_env._reset
    coefficients = Coefficients(*(value.repeat_interleave(copies, 0) for value in failures.coefficients))
    latency = failures.latency.repeat_interleave(copies, 0)

    def reset_to_failed(tensordict, **kwargs):
        out = original_reset(tensordict, **kwargs)
        replica.base_env.replay_plants(coefficients, latency)
        return out

    replica.base_env._reset = reset_to_failed
    replica.base_env.latency_substeps = base.latency_substeps  # keeps the latency path on
    return replica


@dataclass
class SearchResult:
    """Per failure: whether a candidate succeeded, the best successful residual (the best-scoring one where
    none did) [F, knots] and the best score."""

    rescued: torch.Tensor
    residual: torch.Tensor
    best_score: torch.Tensor


def search_residuals(cfg, env, policy, failures: Failures, population: int, iterations: int,
                     knot_steps: int, std: float, keep: str = "best") -> SearchResult:  # fmt: skip
    """The cross-entropy search of this module's docstring on every failure at once. `keep`: which successful
    residual each rescued failure keeps, the best-scoring ("best") or the smallest RMS ("smallest")."""
    e, p = len(failures.rows), population
    search = replica_env(cfg, env, failures, p)
    knots = -(-env.base_env.max_steps // knot_steps)
    mean = torch.zeros(e, knots)
    spread = torch.full((e, knots), std)
    best_score = torch.full((e,), -float("inf"))
    best_rescue = torch.full((e,), -float("inf"))
    best_residual = torch.zeros(e, knots)
    rescued = torch.zeros(e, dtype=torch.bool)
    elite = max(2, p // 8)
    start = time.monotonic()
    for iteration in range(iterations):
        noise = torch.randn(e, p, knots)
        noise[:, 0] = 0.0
        residual = mean.unsqueeze(1) + spread.unsqueeze(1) * noise
        trajectories = run_episodes(search, ResidualPolicy(policy, residual.reshape(e * p, knots), knot_steps), 0)
        scores = score(trajectories).reshape(e, p)
        success = trajectories.metrics()["success"].reshape(e, p)
        rescued |= success.any(1)
        # The residual to keep: the best (or smallest) successful candidate so far, else the best-scoring one.
        merit = -residual.pow(2).mean(-1) if keep == "smallest" else scores
        ranked = torch.where(success, 1e6 + merit, scores - 1e6)
        candidate_best, candidate = ranked.max(1)
        better = candidate_best > best_rescue
        best_rescue = torch.where(better, candidate_best, best_rescue)
        best_residual[better] = residual[better, candidate[better]]
        top = scores.topk(elite, dim=1).indices
        chosen = residual.gather(1, top.unsqueeze(-1).expand(-1, -1, knots))
        mean, spread = chosen.mean(1), chosen.std(1).clamp(min=0.05)
        best_score = torch.maximum(best_score, scores.max(1).values)
        print(f"iteration {iteration + 1}: rescued {int(rescued.sum())} of {e} failures "
              f"({time.monotonic() - start:.0f} s)", flush=True)  # fmt: skip
    return SearchResult(rescued=rescued, residual=best_residual, best_score=best_score)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="onnx", help="rip-eval's policy kind: checkpoint | onnx | int8 | c")
    parser.add_argument("--path", required=True)
    parser.add_argument("--env", default="sim2real")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--population", type=int, default=64)
    parser.add_argument("--iterations", type=int, default=25)
    parser.add_argument("--knot-steps", type=int, default=10, help="steps per piecewise-constant correction")
    parser.add_argument("--std", type=float, default=0.5, help="initial std of the correction (normalized)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = compose_config([f"env={args.env}"])
    env = make_env(cfg, batch_size=(args.episodes,), seed=0)
    policy = load_policy(args.policy, args.path, env)
    success = run_episodes(env, policy, 0).metrics()["success"]
    failures = failures_of(env, success, 0)  # rip-eval's seeded resets again
    result = search_residuals(cfg, env, policy, failures, args.population, args.iterations, args.knot_steps, args.std)
    rescued = result.rescued
    e = len(failures.rows)
    print(f"{args.env}: policy {int(success.sum())} of {args.episodes}; a residual search rescues "
          f"{int(rescued.sum())} of its {e} failures: {int(success.sum() + rescued.sum())} of {args.episodes} "
          "shown feasible")  # fmt: skip
    for index in (~rescued).nonzero().flatten().tolist():
        named = ", ".join(f"{key} {float(failures.offsets[index, j]):+.2f}" for j, key in enumerate(PHYSICAL_KEYS)
                          if abs(float(failures.offsets[index, j])) > 0.1)  # fmt: skip
        print(f"  reset {int(failures.rows[index])} (latency {int(failures.latency[index])} substeps): best score "
              f"{float(result.best_score[index]):.0f}; {named}")  # fmt: skip


if __name__ == "__main__":
    main()
