"""`make bench-train`: sample efficiency and wall-clock of `rip-train`, and its throughput against SB3.

learn:      `rip-train` per algorithm and seed (default: td3 on seeds 0 1 2 in one process, their minutes
            that process's, then ddpg and sac on seed 0), evaluated on 100 seeded resets every
            `--eval-every` frames; reports the frames and minutes to the first 100 % success (issue 3's
            goal: <= 100,000 frames and <= 10 min, 3 of 3 seeds).
throughput: env-steps/s of `rip-train` against Stable-Baselines3 TD3 on the gymnasium adapter, with the
            same networks (64-64 ReLU), batch 128 and one gradient step per env step, after the
            random warm-up frames; median (min-max) over --repeats runs.
update:     rip-train's gradient step (`Learner.update`, compiled) against the minimal plain-torch TD3
            update of `plain_td3.py` (the floor for these networks), alternated in one process.
stacked:    the update of --agents TD3 agents stacked into one vmapped graph (`rip_torchrl/rl/stacked.py`,
            checked against as many separate learners first) against one agent's `Learner.update`, alternated.
evaluation: the evaluation of --agents stacked agents as one rollout (`train.evaluate_stacked`, each agent on
            its own seed's resets) against the same agents' separate `train.evaluate`, alternated.
seeds:      `rip-train train.vectorized_seeds=--agents` (seeds 0.. in one process) beside the same seeds run
            one by one (`rip-train seed=N`), each process one thread on its own core: the wall time until
            every stacked seed had its first 100 % evaluation against a single seed's, and the per-seed
            frames to it in both.

Each run is a subprocess, one at a time (two for `seeds`, one per core), so the timings do not share a core.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch
from report import commit, machine, replace_block, today

from rip_torchrl.config import compose_config

_COLLECTOR = compose_config().collector
# rip-train's random warm-up frames; SB3's learning_starts is set to the same number.
RANDOM_FRAMES = _COLLECTOR.init_random_frames
NUM_ENVS = _COLLECTOR.num_envs
# Issue 3's goal: first 100 % success within these, on every seed.
GOAL_FRAMES, GOAL_MINUTES = 100_000, 10.0


def _row(what: str, result: str, command: str = "make bench-train") -> str:
    return f"| {what} | `{command}` | {result} | {machine()} | {today()} | {commit()} |"


def _scalars(run_dir: Path, name: str) -> list[tuple[int, float]]:
    path = run_dir / "logs" / "scalars" / f"{name}.csv"
    if not path.is_file():
        return []
    return [(int(row[0]), float(row[1])) for row in csv.reader(path.open())]


def train_run(run_dir: Path, overrides: list[str]) -> str:
    """Run `rip-train` and return its stop line."""
    command = [sys.executable, "-m", "rip_torchrl.train", f"hydra.run.dir={run_dir}", *overrides]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode:
        raise RuntimeError(f"{' '.join(command)} failed:\n{result.stderr[-3000:]}")
    return next((line.split("stopped: ", 1)[1] for line in result.stdout.splitlines() if "stopped: " in line), "")


def learn(args: argparse.Namespace, scratch: Path) -> list[str]:
    rows = []
    for algo, seeds in (("td3", args.seeds), *((name, args.seeds[:1]) for name in args.other_algos)):
        reached = []
        common = [f"algo={algo}", f"train.max_frames={args.max_frames}", "train.eval_episodes=100",
                  f"train.eval_every_frames={args.eval_every}"]  # fmt: skip
        # TD3's seeds 0, 1, ... in one process (train.vectorized_seeds), each in its own seed_<n>/
        together = algo == "td3" and len(seeds) > 1 and seeds == list(range(seeds[0], seeds[0] + len(seeds)))
        if together:
            train_run(scratch / algo, [f"seed={seeds[0]}", f"train.vectorized_seeds={len(seeds)}", *common])
        for seed in seeds:
            run_dir = scratch / algo / f"seed_{seed}" if together else scratch / f"{algo}-{seed}"
            if not together:
                train_run(run_dir, [f"seed={seed}", *common])
            stop = json.loads((run_dir / "summary.json").read_text())["stop_reason"]
            first = _first_full_success(run_dir)
            if first is None:
                best = max((rate for _, rate in _scalars(run_dir, "eval/success_rate")), default=0.0)
                result = f"no 100 % success within {args.max_frames:,} frames (best {best:.0%})"
            else:
                reached.append(first)
                result = f"100 % success at {first[0]:,} frames, {first[1]:.1f} min"
            total = max((seconds for _, seconds in _scalars(run_dir, "eval/elapsed_s")), default=0.0) / 60
            what = f"{algo} seed {seed}: first 100 % success on 100 seeded resets"
            row = _row(what, f"{result}; {total:.1f} min in all, {stop}")
            print(row, flush=True)
            rows.append(row)
        if len(seeds) > 1:
            summary = f"{len(reached)} of {len(seeds)} seeds reached 100 %"
            if reached:
                frames, minutes = zip(*reached, strict=True)
                summary += (
                    f"; frames {statistics.median(frames):,.0f} ({min(frames):,}-{max(frames):,}), "
                    f"minutes {statistics.median(minutes):.1f} ({min(minutes):.1f}-{max(minutes):.1f})"
                )
            in_goal = sum(f <= GOAL_FRAMES and m <= GOAL_MINUTES for f, m in reached)
            summary += f"; within {GOAL_FRAMES:,} frames and {GOAL_MINUTES:.0f} min: {in_goal} of {len(seeds)}"
            row = _row(f"{algo}, seeds {' '.join(map(str, seeds))}", f"{summary}, N={len(seeds)}")
            print(row, flush=True)
            rows.append(row)
    return rows


def _first_full_success(run_dir: Path) -> tuple[int, float] | None:
    """(frames, minutes) at a run's first evaluation with 100 % success, None if it had none."""
    elapsed = dict(_scalars(run_dir, "eval/elapsed_s"))
    first = next((frames for frames, rate in _scalars(run_dir, "eval/success_rate") if rate >= 1.0), None)
    return None if first is None else (first, elapsed[first] / 60)


def _spread(values: list[float], fmt: str) -> str:
    return f"{statistics.median(values):{fmt}} ({min(values):{fmt}}-{max(values):{fmt}})"


def vectorized_seeds(args: argparse.Namespace, scratch: Path) -> list[str]:
    """`rip-train train.vectorized_seeds=K` (seeds 0..K-1) on one core while the same seeds run one by one as
    separate `rip-train seed=N` on the other, each with one thread."""
    seeds = list(range(args.agents))
    bench = " ".join(
        [
            "python benchmarks/bench_train.py seeds",
            f"--agents {args.agents}",
            f"--max-frames {args.max_frames}",
            *(["--overrides", *args.overrides] if args.overrides else []),
        ]
    )

    common = [f"train.max_frames={args.max_frames}", "train.eval_episodes=100",
              f"train.eval_every_frames={args.eval_every}", "train.stop_success_rate=1.0", *args.overrides]  # fmt: skip
    stacked_dir = scratch / "stacked"
    command = [sys.executable, "-m", "rip_torchrl.train", f"hydra.run.dir={stacked_dir}", "seed=0",
               f"train.vectorized_seeds={len(seeds)}", *common]  # fmt: skip
    stacked = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    for seed in seeds:
        train_run(scratch / f"alone-{seed}", [f"seed={seed}", *common])
    if stacked.wait():
        raise RuntimeError(f"{' '.join(command)} failed:\n{stacked.stderr.read()[-3000:]}")
    together = {seed: _first_full_success(stacked_dir / f"seed_{seed}") for seed in seeds}
    alone = {seed: _first_full_success(scratch / f"alone-{seed}") for seed in seeds}
    settings = " ".join(args.overrides) or "the defaults"
    what = f"seeds {seeds[0]}-{seeds[-1]}, {settings}, up to {args.max_frames:,} frames"

    def described(results: dict[int, tuple[int, float] | None]) -> str:
        return ", ".join(f"{seed}: {'none' if r is None else f'{r[0] // 1000}k'}" for seed, r in results.items())

    rows = [_row(f"frames to the first 100 % evaluation per seed, {what}",
                 f"in one process: {described(together)}; alone: {described(alone)}", bench)]  # fmt: skip
    reached_together = [r for r in together.values() if r is not None]
    reached_alone = [r for r in alone.values() if r is not None]
    if reached_together and reached_alone:
        frames_together, frames_alone = ([r[0] for r in rs] for rs in (reached_together, reached_alone))
        rows.append(_row(f"frames to the first 100 %, {what}",
                         f"in one process {_spread(frames_together, ',.0f')} ({len(frames_together)} of "
                         f"{len(seeds)}); alone {_spread(frames_alone, ',.0f')} "
                         f"({len(frames_alone)} of {len(seeds)})", bench))  # fmt: skip
        single = statistics.median(r[1] for r in reached_alone)
        if len(reached_together) == len(seeds):
            every = max(r[1] for r in reached_together)
            rows.append(_row(f"wall time until all {len(seeds)} seeds in one process had their first 100 % / a "
                             f"single seed's run to it (median of the separate runs), {what} (issue 22's goal <= 2.5x)",
                             f"{every:.1f} min / {single:.1f} min = **{every / single:.2f}x**", bench))  # fmt: skip
        per_frame = [together[s][1] / together[s][0] / (alone[s][1] / alone[s][0]) for s in seeds
                     if together[s] and alone[s]]  # fmt: skip
        rows.append(_row(f"wall time per frame, one process of {len(seeds)} seeds / one seed alone, {what}",
                         f"{_spread(per_frame, '.2f')}x over the seeds that reached 100 % in both", bench))  # fmt: skip
    for row in rows:
        print(row, flush=True)
    return rows


def torchrl_steps_per_second(run_dir: Path, frames: int) -> float:
    """Steady-state env-steps/s of `rip-train`: the logged intervals after the warm-up and the compile."""
    # One gradient step per env step, as SB3's run (the default config takes collector.updates_per_frame
    # 2). The averaged actor stays on: it is rip-train's own per-update cost, which SB3 does not pay.
    train_run(run_dir, [f"train.max_frames={RANDOM_FRAMES + frames}", "collector.updates_per_frame=1",
                        "train.eval_every_frames=10000000",
                        "train.checkpoint_every_frames=10000000", "logger.log_every_frames=1000"])  # fmt: skip
    fps = [rate for step, rate in _scalars(run_dir, "train/fps") if step > RANDOM_FRAMES + 2000]
    return statistics.median(fps)


def sb3_steps_per_second(frames: int) -> float:
    """Env-steps/s of SB3 TD3 on `rip_torchrl/SwingUp-v0` over `frames` steps after learning_starts."""
    import gymnasium
    import numpy as np
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    import rip_torchrl  # noqa: F401  (registers the env)

    torch.set_num_threads(1)

    class Clock(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.start = 0.0

        def _on_step(self) -> bool:
            if self.num_timesteps == RANDOM_FRAMES + 1000:  # past learning_starts and SB3's first updates
                self.start = time.perf_counter()
            return True

    env = gymnasium.make("rip_torchrl/SwingUp-v0")
    model = TD3("MlpPolicy", env, learning_rate=1e-3, buffer_size=1_000_000, learning_starts=RANDOM_FRAMES,
                batch_size=128, train_freq=1, gradient_steps=1, policy_delay=2, target_policy_noise=0.2,
                action_noise=NormalActionNoise(np.zeros(1), np.full(1, 0.1)),
                policy_kwargs={"net_arch": [64, 64]}, device="cpu", seed=0)  # fmt: skip
    clock = Clock()
    model.learn(total_timesteps=RANDOM_FRAMES + 1000 + frames, callback=clock)
    return frames / (time.perf_counter() - clock.start)


def throughput(args: argparse.Namespace, scratch: Path) -> list[str]:
    # Alternating runs: this machine's speed drifts by up to 1.7x over minutes (shared host), so each
    # rip-train run is paired with the SB3 run right after it and the ratio is taken per pair.
    ours, theirs = [], []
    for i in range(args.repeats):
        ours.append(torchrl_steps_per_second(scratch / f"throughput-{i}", args.throughput_frames))
        result = subprocess.run([sys.executable, __file__, "sb3-once", "--throughput-frames",
                                 str(args.throughput_frames)], capture_output=True, text=True, check=True)  # fmt: skip
        theirs.append(float(result.stdout.strip().splitlines()[-1]))
    rows = [
        _row(
            f"{what}: env-steps/s, 1 gradient step per env step, batch 128, 64-64",
            f"{statistics.median(rates):,.0f} ({min(rates):,.0f}-{max(rates):,.0f}), N={len(rates)}",
        )
        for what, rates in (
            (f"rip-train (TD3, {NUM_ENVS} batched envs with the compiled RK4 period, compiled update)", ours),
            ("Stable-Baselines3 TD3 on the gymnasium adapter", theirs),
        )
    ]
    ratios = [a / b for a, b in zip(ours, theirs, strict=True)]
    rows.append(
        _row(
            "rip-train / SB3 throughput (goal: median >= 3x, every pair >= 2.5x)",
            f"{statistics.median(ratios):.2f}x ({min(ratios):.2f}-{max(ratios):.2f}) over {len(ratios)} "
            "back-to-back pairs",
        )
    )
    for row in rows:
        print(row, flush=True)
    return rows


def _alternated_ms(first, second, blocks: int, updates_per_block: int) -> tuple[list[float], list[float]]:
    """ms per update of two blocks of updates, alternated `blocks` times after two warm-up rounds (which
    compile both branches of each and settle the caches)."""

    def timed(block) -> float:
        start = time.perf_counter()
        block()
        return (time.perf_counter() - start) / updates_per_block * 1e3

    for block in (first, second, first, second):
        block()
    times: tuple[list[float], list[float]] = ([], [])
    for _ in range(blocks):
        times[0].append(timed(first))
        times[1].append(timed(second))
    return times


def _update_samples(settings, env, count: int, agents: int = 0) -> list:
    """`count` mini-batches of transitions from a rollout of the training env (stacks of `agents` if > 0)."""
    from rip_torchrl.train import transition_keys

    with torch.no_grad():
        transitions = env.rollout(64, break_when_any_done=False).reshape(-1).select(*transition_keys(settings.algo))
    size = settings.replay_buffer.batch_size

    def draw():
        return transitions[torch.randint(transitions.numel(), (size,))]

    return [torch.stack([draw() for _ in range(agents)]).contiguous() if agents else draw() for _ in range(count)]


def update_floor(args: argparse.Namespace) -> list[str]:
    """ms per update of rip-train's `Learner.update` and of `PlainTD3.update`, alternated in blocks of
    `--update-block` updates over `--update-blocks` pairs in this process (the ratio is taken per pair)."""
    from plain_td3 import PlainTD3, flat_batch, forward_matches

    from rip_torchrl.rl.learner import make_learner
    from rip_torchrl.rl.settings import Settings
    from rip_torchrl.train import make_training_env

    cfg = compose_config()
    settings = Settings.from_config(cfg)
    torch.manual_seed(0)
    env = make_training_env(cfg, num_envs=NUM_ENVS, seed=0)
    batch_size = settings.replay_buffer.batch_size
    samples = _update_samples(settings, env, args.update_block)
    learner = make_learner(settings, env.action_spec_unbatched)
    plain = PlainTD3(learner)
    difference = forward_matches(plain, learner, samples[0])
    if difference > 1e-5:
        raise RuntimeError(f"the plain networks differ from rip-train's by {difference}: not the same networks")
    flat = [flat_batch(sample) for sample in samples]
    delay = settings.algo.policy_delay
    counter = {"learner": 0, "plain": 0}

    def run_learner() -> None:
        for sample in samples:
            counter["learner"] += 1
            learner.update(sample, counter["learner"], frames=10**9)

    def run_plain() -> None:
        for batch in flat:
            counter["plain"] += 1
            plain.update(batch, counter["plain"] % delay == 0)

    ours, floor = _alternated_ms(run_learner, run_plain, args.update_blocks, len(samples))
    ratios = [a / b for a, b in zip(ours, floor, strict=True)]
    what = (
        f"one TD3 gradient step (batch {batch_size}, policy delay {delay}, LayerNorm privileged critics, "
        f"smoothness penalties), {args.update_blocks} alternated blocks of {len(samples)}, one process"
    )
    rows = [
        _row(f"rip-train's compiled `Learner.update`: {what}", f"{statistics.median(ours):.3f} ms "
             f"({min(ours):.3f}-{max(ours):.3f})"),
        _row(f"minimal plain-torch TD3 update (`benchmarks/plain_td3.py`, compiled): {what}",
             f"{statistics.median(floor):.3f} ms ({min(floor):.3f}-{max(floor):.3f})"),
        _row("rip-train's update / the plain-torch floor (goal <= 1.3)",
             f"{statistics.median(ratios):.2f}x ({min(ratios):.2f}-{max(ratios):.2f}) over {len(ratios)} pairs"),
    ]  # fmt: skip
    for row in rows:
        print(row, flush=True)
    return rows


def _seeded_learners(settings, env, seeds) -> list:
    """One fresh `Learner` per seed, its networks drawn after `torch.manual_seed(seed)`."""
    from rip_torchrl.rl.learner import make_learner

    learners = []
    for seed in seeds:
        torch.manual_seed(seed)
        learners.append(make_learner(settings, env.action_spec_unbatched))
    return learners


def update_flops(stacked, stack) -> tuple[float, float]:
    """The arithmetic of one stacked update without and with the actor's step (policy delay), in FLOP: the
    matrix products torch's own FLOP formulas count (`torch.utils.flop_counter`), run eagerly."""
    from torch.utils._python_dispatch import TorchDispatchMode
    from torch.utils._pytree import tree_map
    from torch.utils.flop_counter import flop_registry

    def shape(value):
        return value.shape if isinstance(value, torch.Tensor) else value

    class Counter(TorchDispatchMode):
        # FlopCounterMode itself also tracks modules, which fails on TensorDict parameters
        total = 0

        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            out = func(*args, **(kwargs or {}))
            formula = flop_registry.get(func._overloadpacket)
            if formula is not None:
                Counter.total += formula(*tree_map(shape, args), **tree_map(shape, kwargs or {}),
                                         out_val=tree_map(shape, out))  # fmt: skip
            return out

    flops = []
    for update_index in (1, 2):  # the critics alone, then the critics and the actor
        Counter.total = 0
        with Counter():
            stacked.update(stack, update_index)
        flops.append(float(Counter.total))
    return flops[0], flops[1]


def bmm_gflops(agents: int, batch: int, width: int, repeats: int = 2000) -> float:
    """GFLOP/s of torch.bmm on the stacked hidden layer's shape [agents, batch, width] @ [agents, width, width]:
    what this core's matrix products reach on the update's largest product."""
    a, b = torch.randn(agents, batch, width), torch.randn(agents, width, width)
    for _ in range(100):
        torch.bmm(a, b)
    start = time.perf_counter()
    for _ in range(repeats):
        torch.bmm(a, b)
    return 2 * agents * batch * width * width * repeats / (time.perf_counter() - start) / 1e9


def stacked_update(args: argparse.Namespace) -> list[str]:
    """ms per update of `--agents` stacked agents (`StackedTD3`) and of one `Learner.update`, alternated in
    blocks of `--update-block` updates over `--update-blocks` pairs in this process."""
    from rip_torchrl.rl.settings import Settings
    from rip_torchrl.rl.stacked import StackedTD3, matches_learners
    from rip_torchrl.train import make_training_env

    # The same maths as separate learners, where no noise is drawn (a vmap draws per agent).
    exact = compose_config(["algo.policy_noise=0.0", "algo.smoothness_spatial_weight=0.0"])
    exact_settings = Settings.from_config(exact)
    env = make_training_env(exact, num_envs=NUM_ENVS, seed=0)
    checked, copies = (_seeded_learners(exact_settings, env, range(3)) for _ in range(2))
    samples = _update_samples(exact_settings, env, 6, agents=3)
    difference = matches_learners(StackedTD3(checked), checked, samples, copies)
    if difference > 1e-5:
        raise RuntimeError(f"the stacked update differs from separate learners by {difference}")

    cfg = compose_config()
    settings = Settings.from_config(cfg)
    env = make_training_env(cfg, num_envs=NUM_ENVS, seed=0)
    learners = _seeded_learners(settings, env, range(args.agents))
    stacked, single = StackedTD3(learners[:]), learners[0]
    stacks = _update_samples(settings, env, args.update_block, agents=args.agents)
    samples = [stack[0] for stack in stacks]
    # counted on an eager copy of the stack before anything steps (a stack needs equal Adam step counts)
    critic_flops, both_flops = update_flops(StackedTD3(learners, compile_update=False), stacks[0])
    counter = {"stacked": 0, "single": 0}

    def run_stacked() -> None:
        for stack in stacks:
            counter["stacked"] += 1
            stacked.update(stack, counter["stacked"])

    def run_single() -> None:
        for sample in samples:
            counter["single"] += 1
            single.update(sample, counter["single"], frames=10**9)

    ours, one = _alternated_ms(run_stacked, run_single, args.update_blocks, len(samples))
    ratios = [a / b for a, b in zip(ours, one, strict=True)]
    batch = settings.replay_buffer.batch_size
    mean_flops = (critic_flops * (settings.algo.policy_delay - 1) + both_flops) / settings.algo.policy_delay
    width = max(settings.algo.critic_hidden_sizes or settings.algo.hidden_sizes)
    peak = bmm_gflops(args.agents, batch, width)
    what = f"{args.update_blocks} alternated blocks of {len(samples)} updates (batch {batch})"
    rows = [
        _row(f"{args.agents} TD3 agents stacked into one compiled vmapped update (`rl/stacked.py`, "
             f"equal to {len(checked)} separate learners within {difference:.1e}): {what}",
             f"{statistics.median(ours):.3f} ms ({min(ours):.3f}-{max(ours):.3f}) per update of all {args.agents}"),
        _row(f"one agent's compiled `Learner.update`: {what}",
             f"{statistics.median(one):.3f} ms ({min(one):.3f}-{max(one):.3f})"),
        _row(f"{args.agents} stacked agents' update / one agent's",
             f"{statistics.median(ratios):.2f}x ({min(ratios):.2f}-{max(ratios):.2f}) over {len(ratios)} pairs: "
             f"{statistics.median(ratios) / args.agents:.2f}x per agent"),
        _row(f"the arithmetic of that update of all {args.agents} (matrix products, torch's FLOP formulas; policy "
             f"delay {settings.algo.policy_delay}) against torch.bmm on its {batch} x {width} x {width} layer",
             f"{critic_flops / 1e6:.0f} MFLOP with the critics alone, {both_flops / 1e6:.0f} with the actor, "
             f"{mean_flops / 1e6:.0f} on average: {mean_flops / statistics.median(ours) / 1e6:.1f} GFLOP/s at the "
             f"median; bmm {peak:.0f} GFLOP/s, so the products alone take >= {mean_flops / peak / 1e6:.2f} ms"),
    ]  # fmt: skip
    for row in rows:
        print(row, flush=True)
    return rows


def stacked_evaluation(args: argparse.Namespace) -> list[str]:
    """Seconds for the evaluations of `--agents` agents (100 episodes each, the training's evaluation env):
    one stacked rollout against one `evaluate` per agent, alternated `--repeats` times after a warm-up pair."""
    from rip_torchrl.envs.factory import make_env
    from rip_torchrl.rl.settings import Settings
    from rip_torchrl.rl.stacked import StackedTD3
    from rip_torchrl.train import evaluate, evaluate_stacked, make_training_env

    cfg = compose_config(args.overrides)
    settings = Settings.from_config(cfg)
    env = make_training_env(cfg, num_envs=NUM_ENVS, seed=0)
    learners = _seeded_learners(settings, env, range(args.agents))
    stacked = StackedTD3(learners, compile_update=False)  # only its averaged actors act here
    episodes = cfg.train.eval_episodes
    alone_env, stacked_env = make_env(cfg, batch_size=(episodes,)), make_env(cfg, batch_size=(args.agents * episodes,))
    seeds = [10_000 + agent for agent in range(args.agents)]

    def separately() -> None:
        for learner, seed in zip(learners, seeds, strict=True):
            evaluate(alone_env, learner.averaged_actor.module, seed)

    def together() -> None:
        evaluate_stacked(stacked_env, stacked, seeds)

    alone_ms, together_ms = _alternated_ms(separately, together, args.repeats, 1)
    ratios = [a / b for a, b in zip(alone_ms, together_ms, strict=True)]
    what = f"{args.agents} agents' evaluations, {episodes} episodes each ({' '.join(args.overrides) or 'the defaults'})"
    bench = f"python benchmarks/bench_train.py evaluation --agents {args.agents} --repeats {args.repeats}" + (
        f" --overrides {' '.join(args.overrides)}" if args.overrides else ""
    )
    rows = [
        _row(f"{what}: one stacked rollout (`train.evaluate_stacked`)",
             f"{_spread([t / 1e3 for t in together_ms], '.1f')} s", bench),
        _row(f"{what}: one `train.evaluate` per agent", f"{_spread([t / 1e3 for t in alone_ms], '.1f')} s", bench),
        _row(f"{what}: separate / stacked", f"{_spread(ratios, '.2f')}x over {len(ratios)} pairs", bench),
    ]  # fmt: skip
    for row in rows:
        print(row, flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    modes = ["learn", "throughput", "update", "stacked", "evaluation", "seeds", "all", "sb3-once"]
    parser.add_argument("mode", choices=modes)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--other-algos", nargs="*", default=["ddpg", "sac"])
    parser.add_argument("--max-frames", type=int, default=100_000)
    parser.add_argument("--eval-every", type=int, default=5000)
    parser.add_argument("--throughput-frames", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--update-blocks", type=int, default=20)
    parser.add_argument("--update-block", type=int, default=64)
    parser.add_argument("--agents", type=int, default=8, help="stacked, evaluation, seeds: agents in one update")
    parser.add_argument("--overrides", nargs="*", default=[], help="seeds: rip-train overrides for every run")
    parser.add_argument("--update", type=Path, help="BENCHMARKS.md to rewrite")
    args = parser.parse_args()
    # Every timed run is a one-thread subprocess; the rows' machine column reads this process's count.
    torch.set_num_threads(1)
    if args.mode == "sb3-once":
        print(sb3_steps_per_second(args.throughput_frames))
        return
    if args.mode in ("update", "all"):
        rows = update_floor(args)
        if args.update:
            replace_block(args.update, "bench-train-update", rows)
        if args.mode == "update":
            return
    if args.mode == "evaluation":
        rows = stacked_evaluation(args)
        if args.update:
            replace_block(args.update, "bench-train-evaluation", rows)
        return
    if args.mode in ("stacked", "all"):
        rows = stacked_update(args)
        if args.update:
            replace_block(args.update, "bench-train-stacked", rows)
        if args.mode == "stacked":
            return
    with tempfile.TemporaryDirectory(prefix="bench_train_") as scratch:
        if args.mode in ("learn", "all"):
            rows = learn(args, Path(scratch))
            if args.update:
                replace_block(args.update, "bench-train-learn", rows)
        if args.mode == "seeds":
            rows = vectorized_seeds(args, Path(scratch))
            if args.update:
                replace_block(args.update, "bench-train-seeds", rows)
        if args.mode in ("throughput", "all"):
            rows = throughput(args, Path(scratch))
            if args.update:
                replace_block(args.update, "bench-train-throughput", rows)


if __name__ == "__main__":
    main()
