"""Can the actor absorb the swing-ups a search finds for it? Distil search-rescued episodes into the actor.

    python benchmarks/distil_rescues.py --path <run>/selected.pt          (writes <run>/distilled.pt)
    python benchmarks/conditions.py --policy checkpoint --path <run>/distilled.pt

1. Draws `--episodes` resets of each `--env` (the realistic model and the stress test) with a `--seed` (neither
   rip-eval's seed 0 nor the reference selection's seed 1, so both measure it on resets it never saw) and
   flies the actor on them.
2. On its failures, feasibility.py's residual search; each rescued failure keeps its best successful
   residual.
3. Replays the rescued episodes. Until the pendulum is held for good, the target of each observation is the
   action the rescued episode applied (actor + residual, clipped); from then on, and on every episode the
   actor succeeded in, its own action (an anchor that keeps its balance).
4. Fine-tunes a copy of the actor by squared error, half of each batch from the rescued swing-ups and half
   from the anchor.
5. Repeats 1-4 for every `--seed` (3, 4 and 5) and writes the students' weight average as an actor file (the
   source's with new weights and a `distilled_from` record) that rip-eval, conditions.py, rip-export and the
   reference selection (`distilled.pt`) read.

`--rounds N` repeats 1-4 DAgger-style: each later round flies the last round's student on fresh resets and fits
a new copy of the source to every round's data (BENCHMARKS.md: two rounds read as one, so the default is 1).

The search knows each episode's plant; the actor sees only its seven observations, so it cannot copy every
rescue (the rescued actions stay ~0.25 RMS away from its fit): what it keeps is the part its observation can
tell. A source that is itself a distillation is replaced by its own source, so a rerun rewrites the same file.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import sys
from pathlib import Path

import torch
from feasibility import ResidualPolicy, failures_of, replica_env, search_residuals
from omegaconf import DictConfig
from tensordict import TensorDict

from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.errors import RipError
from rip_torchrl.evaluation.policies import ActorPolicy, checkpoint_file, load_checkpoint_actor
from rip_torchrl.evaluation.rollout import Trajectories, run_episodes
from rip_torchrl.evaluation.selection import AVERAGE_FILE, AVERAGED_FILES, DISTILLED_FILE, SELECTED_FILE
from rip_torchrl.rl import checkpoint
from rip_torchrl.rl.run_directory import adopt_the_trained_plant
from rip_torchrl.task.success import balanced_from


def env_config(env_name: str, source: Path) -> DictConfig:
    """conf/env/<env_name>.yaml on the plant actor file `source` trained on (as rip-eval flies it)."""
    cfg = compose_config([f"env={env_name}"])
    adopt_the_trained_plant(cfg, source, ())
    return cfg


def distillation_data(env_name: str, source: Path, actor_policy, seed: int, args) -> tuple[torch.Tensor, ...]:
    """(rescued observations [R, 7], their target actions [R], anchor observations [A, 7]) from one env's
    resets drawn with `seed`, on the plant actor file `source` trained on."""
    cfg = env_config(env_name, source)
    env = make_env(cfg, batch_size=(args.episodes,), seed=seed)
    own = run_episodes(env, actor_policy, seed)
    success = own.metrics()["success"]
    failures = failures_of(env, success, seed)
    print(f"{env_name}: the actor holds {int(success.sum())} of {args.episodes}", flush=True)
    result = search_residuals(cfg, env, actor_policy, failures, args.population, args.iterations,
                              args.knot_steps, args.std, args.keep)  # fmt: skip
    kept = result.rescued.nonzero().flatten()
    anchor = [own.observations[success][own.valid[success, :-1]]]
    rescued_observations, rescued_actions = [], []
    if len(kept):
        subset = failures.subset(kept)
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


def distil(source: Path, envs: list[str], seed: int, args) -> dict[str, torch.Tensor]:
    """The weights of a copy of actor file `source`'s actor fitted to the rescues of `envs`' resets drawn with
    `seed` and anchored to itself elsewhere (this module's docstring, steps 1-4), over `args.rounds` rounds:
    each later round flies the last round's student on fresh resets, searches its failures, adds what it finds
    to everything gathered before and fits a new copy of the source to the whole (DAgger's aggregation: the
    student meets its own failures, and forgets no earlier rescue)."""
    # Every student starts from the same generator state (the search's and the batches' draws), so each is
    # what a process of its own seed alone would write, whatever the other seeds.
    torch.manual_seed(0)
    teacher = load_checkpoint_actor(source, make_env(env_config(envs[0], source), batch_size=(1,), seed=0))
    flown = teacher
    rescued_obs, rescued_act, anchor_obs, anchor_act = [], [], [], []
    for round_index in range(args.rounds):
        # Round k's resets: seed + 100 k, away from rip-eval's seed 0, the selection's 1 and 2 and training's 10,000.
        pieces = [distillation_data(name, source, flown, seed + 100 * round_index, args) for name in envs]
        rescued_obs += [piece[0] for piece in pieces]
        rescued_act += [piece[1] for piece in pieces]
        anchor_obs += [piece[2] for piece in pieces]
        with torch.no_grad():  # the anchor keeps the balance of the policy that flew it
            anchor_act += [flown.actor(_as_td(piece[2]))["action"] for piece in pieces]
        student = fit_student(teacher.actor, torch.cat(rescued_obs), torch.cat(rescued_act).unsqueeze(-1),
                              torch.cat(anchor_obs), torch.cat(anchor_act), seed, args)  # fmt: skip
        flown = ActorPolicy(student, name=f"student of round {round_index + 1}")
    return {key: value.detach().clone() for key, value in student.state_dict().items()}


def fit_student(source_actor: torch.nn.Module, rescued_obs: torch.Tensor, rescued_act: torch.Tensor,
                anchor_obs: torch.Tensor, anchor_act: torch.Tensor, seed: int, args) -> torch.nn.Module:  # fmt: skip
    """A copy of `source_actor` fitted by squared error to the rescued targets, half of each batch, and to the
    anchor's targets, the other half (step 4)."""
    if not len(rescued_obs):
        raise SystemExit(f"distil_rescues: seed {seed}: the search rescued no failure; nothing to distil")
    student = copy.deepcopy(source_actor)
    optimizer = torch.optim.Adam(student.parameters(), lr=args.lr)
    print(f"seed {seed}: distilling {len(rescued_obs)} rescued swing-up steps against {len(anchor_obs)} anchor "
          "steps", flush=True)  # fmt: skip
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
    return student


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--path", required=True, help="a rip-train actor file (best.pt, actor.pt, selected.pt)")
    parser.add_argument("--out", type=Path, default=None, help="the file to write (default: distilled.pt beside it)")
    parser.add_argument("--env", action="append", default=None,
                        help="conf/env/<name>.yaml, repeatable (default: sim2real and stress)")  # fmt: skip
    parser.add_argument("--episodes", type=int, default=200, help="resets per env and seed")
    parser.add_argument("--seed", type=int, nargs="+", default=[3, 4, 5],
                        help="one student per seed of resets; the written actor is their weight average")  # fmt: skip
    parser.add_argument("--population", type=int, default=64)
    parser.add_argument("--iterations", type=int, default=12)
    parser.add_argument("--knot-steps", type=int, default=10)
    parser.add_argument("--std", type=float, default=0.5)
    parser.add_argument("--keep", choices=("best", "smallest"), default="best",
                        help="each rescue's residual: the best-scoring successful one or the smallest")  # fmt: skip
    parser.add_argument("--updates", type=int, default=3000)
    parser.add_argument("--batch", type=int, default=512, help="samples per half batch")
    parser.add_argument("--lr", type=float, default=1e-4)
    parser.add_argument("--rounds", type=int, default=1,
                        help="rounds of search and fit, each flying the last round's student")  # fmt: skip
    args = parser.parse_args()
    if args.rounds < 1:
        parser.error(f"--rounds = {args.rounds}: must be >= 1")
    torch.set_num_threads(1)
    try:
        write_distilled(args)
    except RipError as error:
        sys.exit(f"distil_rescues: {error}")


def write_distilled(args: argparse.Namespace) -> None:
    """Steps 1-5 of this module's docstring with the command line's settings."""
    source = original_file(checkpoint_file(Path(args.path)))
    recorded = checkpoint.load(source).get("distilled_from")
    if recorded is not None:
        print(f"{source} is a distillation of {recorded['source']}: distilling that instead", flush=True)
        source = Path(recorded["source"])
    out = args.out or source.with_name(DISTILLED_FILE)
    envs = args.env or ["sim2real", "stress"]
    # Each student fits one draw of rescues; their average keeps what the draws share (one student's lift
    # varies with its draw by several points, BENCHMARKS.md).
    students = [distil(source, envs, seed, args) for seed in args.seed]
    payload = checkpoint.load(source)
    payload["actor"] = {key: torch.stack([student[key] for student in students]).mean(0) for key in students[0]}
    settings = {name: getattr(args, name) for name in vars(args) if name not in ("path", "out", "env")}
    payload["distilled_from"] = {"source": str(source), "env": envs} | settings
    out.parent.mkdir(parents=True, exist_ok=True)
    checkpoint.atomic_save(payload, out)
    print(f"wrote {out}")


def original_file(path: Path) -> Path:
    """The run's own file that `path` copies where it is the selection's `selected.pt` (so the record names a
    file no later selection overwrites), else `path`."""
    if path.name != SELECTED_FILE:
        return path
    weights = checkpoint.load(path).get("actor")
    if weights is None:
        return path  # not an actor file: load_checkpoint_actor names the problem
    for name in (*AVERAGED_FILES, AVERAGE_FILE, DISTILLED_FILE):
        other = path.with_name(name)
        if other.is_file():
            theirs = checkpoint.load(other)["actor"]
            if theirs.keys() == weights.keys() and all(torch.equal(weights[k], theirs[k]) for k in weights):
                return other
    return path


def _every_fourth(trajectories: Trajectories) -> Trajectories:
    """Rows 0, 4, 8, ... of `trajectories` (one of each four copies)."""
    rows = {field.name: getattr(trajectories, field.name) for field in dataclasses.fields(trajectories)}
    return Trajectories(**{name: value[::4] if isinstance(value, torch.Tensor) else value
                           for name, value in rows.items()})  # fmt: skip


def _as_td(observation: torch.Tensor) -> TensorDict:
    """The actor's input tensordict for a batch of observations [B, 7]."""
    return TensorDict({"observation": observation}, batch_size=observation.shape[:1])


if __name__ == "__main__":
    main()
