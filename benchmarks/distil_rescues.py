"""Can the actor absorb the swing-ups a search finds for it? Distil search-rescued episodes into the actor.

    python benchmarks/distil_rescues.py --path export/reference/training_run/selected.pt --out <dir>/distilled.pt
    python benchmarks/conditions.py --policy checkpoint --path <dir>/distilled.pt

1. Draws `--episodes` resets of each `--env` with `--seed` (neither rip-eval's seed 0 nor the reference
   selection's seed 1, so the table conditions.py prints is measured on resets the distillation never saw)
   and flies the actor on them.
2. On its failures, feasibility.py's residual search; each rescued failure keeps its best successful
   residual.
3. Replays the rescued episodes. Until the pendulum is held for good, the target of each observation is the
   action the rescued episode applied (actor + residual, clipped); from then on, and on every episode the
   actor succeeded in, its own action (an anchor that keeps its balance).
4. Fine-tunes a copy of the actor by squared error, half of each batch from the rescued swing-ups and half
   from the anchor, and writes it as an actor file (the source's with new weights) that rip-eval,
   conditions.py and rip-export read.

The search knows each episode's plant; the actor sees only its seven observations. Whether it can map the
rescues onto its observation is the question: a lift on held-out resets says the learner, not the
observation, leaves those points (a planner-guided refinement of the TD3 actor, not a model in the agent).
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path

import torch
from feasibility import ResidualPolicy, failures_of, replica_env, search_residuals
from tensordict import TensorDict

from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.evaluation.policies import checkpoint_file, load_checkpoint_actor
from rip_torchrl.evaluation.rollout import Trajectories, run_episodes
from rip_torchrl.rl import checkpoint
from rip_torchrl.task.success import balanced_from


def distillation_data(env_name: str, actor_policy, args) -> tuple[torch.Tensor, ...]:
    """(rescued observations [R, 7], their target actions [R], anchor observations [A, 7]) from one env."""
    cfg = compose_config([f"env={env_name}"])
    env = make_env(cfg, batch_size=(args.episodes,), seed=args.seed)
    own = run_episodes(env, actor_policy, args.seed)
    success = own.metrics()["success"]
    failures = failures_of(env, success, args.seed)
    print(f"{env_name}: the actor holds {int(success.sum())} of {args.episodes}", flush=True)
    result = search_residuals(cfg, env, actor_policy, failures, args.population, args.iterations,
                              args.knot_steps, args.std)  # fmt: skip
    kept = result.rescued.nonzero().flatten()
    anchor = [own.observations[success][own.valid[success, :-1]]]
    rescued_observations, rescued_actions = [], []
    if len(kept):
        subset = type(failures)(failures.rows[kept], failures.initial[kept],
                                type(failures.coefficients)(*(v[kept] for v in failures.coefficients)),
                                failures.latency[kept], failures.offsets[kept])  # fmt: skip
        # Four copies of each, keeping the first: a row in the tail of a batch that is no multiple of the SIMD
        # width (4 doubles) is rounded otherwise, and a marginal swing-up is chaotic enough to turn on that.
        replay_env = replica_env(cfg, env, subset, 4)
        residual = result.residual[kept].repeat_interleave(4, 0)
        replay = run_episodes(replay_env, ResidualPolicy(actor_policy, residual, args.knot_steps), 0)
        replay = _every_fourth(replay)
        held = replay.metrics()["success"]
        print(f"{env_name}: {int(held.sum())} of {len(kept)} rescues replay as successes", flush=True)
        steps = torch.arange(replay.actions.shape[1])
        caught = balanced_from(replay.states[:, :-1])  # the step from which the pendulum is held
        swing_up = (steps < caught[:, None]) & replay.valid[:, :-1] & held[:, None]
        after = (steps >= caught[:, None]) & replay.valid[:, :-1] & held[:, None]
        rescued_observations.append(replay.observations[swing_up])
        rescued_actions.append(replay.actions[swing_up])
        anchor.append(replay.observations[after])
    empty = torch.empty(0, own.observations.shape[-1])
    return (torch.cat(rescued_observations) if rescued_observations else empty,
            torch.cat(rescued_actions) if rescued_actions else torch.empty(0),
            torch.cat(anchor))  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--path", required=True, help="a rip-train actor file (best.pt, actor.pt, selected.pt)")
    parser.add_argument("--out", type=Path, required=True, help="the distilled actor file to write")
    parser.add_argument("--env", action="append", default=None, help="conf/env/<name>.yaml, repeatable")
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--population", type=int, default=64)
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--knot-steps", type=int, default=10)
    parser.add_argument("--std", type=float, default=0.5)
    parser.add_argument("--updates", type=int, default=3000)
    parser.add_argument("--batch", type=int, default=512, help="samples per half batch")
    parser.add_argument("--lr", type=float, default=1e-4)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    source = checkpoint_file(Path(args.path))
    envs = args.env or ["sim2real"]
    probe = make_env(compose_config([f"env={envs[0]}"]), batch_size=(1,), seed=0)
    reference = load_checkpoint_actor(source, probe)
    pieces = [distillation_data(name, reference, args) for name in envs]
    rescued_obs = torch.cat([piece[0] for piece in pieces])
    rescued_act = torch.cat([piece[1] for piece in pieces]).unsqueeze(-1)
    anchor_obs = torch.cat([piece[2] for piece in pieces])
    if not len(rescued_obs):
        raise SystemExit("distil_rescues: the search rescued no failure; nothing to distil")
    with torch.no_grad():
        anchor_act = reference.actor(_as_td(anchor_obs))["action"]
    student = copy.deepcopy(reference.actor)
    optimizer = torch.optim.Adam(student.parameters(), lr=args.lr)
    print(f"distilling {len(rescued_obs)} rescued swing-up steps against {len(anchor_obs)} anchor steps", flush=True)
    for update in range(args.updates):
        r = torch.randint(len(rescued_obs), (args.batch,))
        a = torch.randint(len(anchor_obs), (args.batch,))
        rescue_loss = (student(_as_td(rescued_obs[r]))["action"] - rescued_act[r]).pow(2).mean()
        anchor_loss = (student(_as_td(anchor_obs[a]))["action"] - anchor_act[a]).pow(2).mean()
        optimizer.zero_grad()
        (rescue_loss + anchor_loss).backward()
        optimizer.step()
        if (update + 1) % 500 == 0:
            print(f"update {update + 1}: rescue mse {rescue_loss.item():.4f}, anchor mse {anchor_loss.item():.4f}",
                  flush=True)  # fmt: skip
    payload = checkpoint.load(source)
    payload["actor"] = {key: value.detach().clone() for key, value in student.state_dict().items()}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    checkpoint.atomic_save(payload, args.out)
    print(f"wrote {args.out}")


def _every_fourth(trajectories: Trajectories) -> Trajectories:
    """Rows 0, 4, 8, ... of `trajectories` (one of each four copies)."""
    fields = {name: getattr(trajectories, name) for name in ("states", "observations", "actions", "voltages",
                                                            "valid", "terminated", "rewards")}  # fmt: skip
    return Trajectories(trajectories.period, **{name: value[::4] for name, value in fields.items()})


def _as_td(observation: torch.Tensor) -> TensorDict:
    """The actor's input tensordict for a batch of observations [B, 7]."""
    return TensorDict({"observation": observation}, batch_size=observation.shape[:1])


if __name__ == "__main__":
    main()
