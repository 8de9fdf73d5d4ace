"""`rip-train`: TD3 (or DDPG, SAC) swing-up and balance, configured by Hydra.

One training step, top to bottom: the collector steps `collector.num_envs`
envs with the exploration policy and hands over a batch; the batch goes into
the replay buffer; for each collected frame `collector.updates_per_frame`
mini-batches are sampled and the critics take a gradient step on each; every
`algo.policy_delay` steps the actor takes one, and the target networks and the
averaged actor (`algo.actor_average_tau`: the actor that is evaluated, saved and
exported) follow by a soft update. Finished episodes that started from the
seed's reset (not from the upright curriculum) feed the window mean that the
seed's stopping rule reads.
"""

from __future__ import annotations

import importlib.metadata
import logging
import math
import platform
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import InitTracker, RewardSum, TransformedEnv
from tqdm import tqdm

from rip_torchrl.config import CONFIG_DIR, ConfigError, build_dataclass
from rip_torchrl.envs.factory import make_base_env, make_env
from rip_torchrl.errors import RipError, quiet_on_broken_pipe
from rip_torchrl.evaluation.files import run_hydra_cli, write_json
from rip_torchrl.evaluation.policies import ActorPolicy
from rip_torchrl.evaluation.rollout import run_episodes
from rip_torchrl.processes import end_with_launcher
from rip_torchrl.rl import checkpoint, fine_tune
from rip_torchrl.rl.agents import AlgoConfig, critic_in_keys, make_exploration_policy
from rip_torchrl.rl.learner import Learner, make_learner
from rip_torchrl.rl.n_step import NStepTransitions
from rip_torchrl.rl.run_directory import (
    RunDirectoryError,
    RunLock,
    check_resume_overrides,
    saved_run_config,
    truncate_csv_logs,
)
from rip_torchrl.rl.settings import CollectorConfig, Settings
from rip_torchrl.rl.tracking import LOG_DIR_NAME, RunLogger, make_logger
from rip_torchrl.task.reset import UprightCurriculum

# What the losses read; everything else the env emits stays out of the buffer.
TRANSITION_KEYS = (
    "observation",
    "action",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
)
# What an asymmetric critic reads beyond them (algo.critic_privileged).
PRIVILEGED_KEYS = ("privileged", ("next", "privileged"))
LAST_CHECKPOINT = "last.pt"
BEST_CHECKPOINT = "best.pt"
FINAL_ACTOR = "actor.pt"
FINAL_AGENT = "agent.pt"  # last.pt without the replay buffer: small enough to ship, what init_from starts from
SUMMARY = "summary.json"  # why and where the run stopped, in how long, with which versions
# conf/config.yaml's hydra.output_subdir: no .hydra/ for a resumed run, whose run dir already has its own.
# Hydra sends this to the console and to the run's train.log (with the time of each line).
log = logging.getLogger("rip-train")
OmegaConf.register_new_resolver("hydra_subdir_unless_resume", lambda resume: None if resume else ".hydra", replace=True)


@dataclass
class Progress:
    """Counters that a resumed run continues from."""

    frames: int = 0
    episodes: int = 0
    updates: int = 0
    recent_returns: list[float] = field(default_factory=list)
    best_eval_return: float = -math.inf
    last_eval_success: float = float("nan")
    elapsed_s: float = 0.0  # wall-clock time spent training, over all resumed segments
    first_full_success_frames: int | None = None  # frames at the first evaluation that succeeded every time

    def record_success(self, success_rate: float) -> None:
        self.last_eval_success = success_rate
        if success_rate >= 1.0 and self.first_full_success_frames is None:
            self.first_full_success_frames = self.frames

    def window_mean(self, window: int) -> float:
        returns = self.recent_returns[-window:]
        return sum(returns) / len(returns) if len(returns) == window else -math.inf


def make_training_env(cfg: DictConfig, num_envs: int, seed: int) -> TransformedEnv:
    """The training env with `episode_reward` (a running episode return) for the stopping rule.

    Its resets follow `collector.upright_start_fraction` (the upright curriculum); `is_init`
    marks each episode's first step, where OU exploration noise restarts. With
    `collector.compile_dynamics` its RK4 period is compiled whatever `env.compile_dynamics` says:
    that option stays off for the evaluation env and every other `make_env`, where a ~15 s
    compile per batch shape would cost more than it saves.
    """
    collector = build_dataclass(CollectorConfig, cfg.collector, "collector")
    if collector.compile_dynamics:
        cfg = OmegaConf.merge(cfg, {"env": {"compile_dynamics": True}})
    env = make_env(cfg, batch_size=(num_envs,), seed=seed)
    env.base_env.reset_distribution = UprightCurriculum(
        env.base_env.reset_distribution,
        collector.upright_start_fraction,
        collector.upright_start_pendulum_angle,
        collector.upright_start_arm_velocity,
        collector.upright_start_pendulum_velocity,
    )
    if collector.edge_weighted_randomization:
        env.base_env.randomization = replace(env.base_env.randomization, edge_weighted=True)
    env.append_transform(RewardSum())
    env.append_transform(InitTracker())
    return env


def transition_keys(algo: AlgoConfig) -> tuple:
    """The entries of a one-step transition that the losses of `algo` read."""
    return TRANSITION_KEYS + (PRIVILEGED_KEYS if "privileged" in critic_in_keys(algo) else ())


def make_replay_buffer(settings: Settings) -> TensorDictReplayBuffer:
    # No batch_size here: the loop draws all of a batch's mini-batches in one `sample(n)` call, which a
    # constructor batch_size would answer with a UserWarning on every run.
    return TensorDictReplayBuffer(storage=LazyTensorStorage(settings.replay_buffer.capacity))


def evaluate(env: TransformedEnv, actor, seed: int) -> tuple[float, float]:
    """(mean return, success rate) of the deterministic actor, one episode per env row, from seeded resets;
    success is rip-eval's rule (`evaluation.metrics.episode_metrics`: held from the swing-up to the end)."""
    trajectories = run_episodes(env, ActorPolicy(actor, "the averaged actor"), seed)
    success = trajectories.metrics(env.base_env.plant.arm.limit)["success"]
    return trajectories.returns.mean().item(), success.float().mean().item()


def next_multiple(frames: int, every: int) -> int:
    """The first multiple of `every` after `frames`."""
    return (frames // every + 1) * every


def run_directory(cfg: DictConfig) -> tuple[Path, DictConfig]:
    """The run directory and its config: Hydra's output dir, or the one named by `resume`.

    A resumed run takes the config it was started with; overrides given with
    `resume=` (e.g. a larger `train.max_frames`) apply on top of it.
    """
    if not cfg.resume:
        return Path(HydraConfig.get().runtime.output_dir), cfg
    run_dir = Path(cfg.resume)
    saved = saved_run_config(run_dir)
    if saved is None:
        raise RunDirectoryError(
            f"resume = {cfg.resume}: not a run directory ({run_dir / '.hydra' / 'config.yaml'} is missing)"
        )
    if not (run_dir / LAST_CHECKPOINT).is_file():
        raise RunDirectoryError(
            f"resume = {cfg.resume}: no {LAST_CHECKPOINT} there (the run never checkpointed); start a new run instead"
        )
    resumed = saved[0]
    overrides = [o for o in HydraConfig.get().overrides.task if not o.startswith(("resume=", "hydra."))]
    choices = OmegaConf.load(run_dir / ".hydra" / "hydra.yaml").hydra.runtime.choices
    check_resume_overrides(run_dir, overrides, resumed, choices)
    resumed = OmegaConf.merge(resumed, OmegaConf.from_dotlist([o.lstrip("+") for o in overrides]))
    resumed.resume = str(run_dir)
    return run_dir, resumed


# conf/config.yaml's groups and keys: anything else (`+max_framez=...`) is a typo that would be ignored.
ROOT_KEYS = ("plant", "reward", "env", "algo", "collector", "replay_buffer", "optim", "logger", "seed", "resume",
             "init_from", "init_from_replay_buffer", "train")  # fmt: skip


def check_config(cfg: DictConfig) -> None:
    """Every config mistake as a ConfigError or PlantConfigError, before the run directory is used."""
    unknown = sorted(set(cfg.keys()) - set(ROOT_KEYS))
    if unknown:
        raise ConfigError(f"unknown top-level key(s) {', '.join(unknown)} (known: {', '.join(ROOT_KEYS)})")
    Settings.from_config(cfg)
    make_base_env(cfg)
    if cfg.get("init_from") and not cfg.get("resume"):
        fine_tune.initial_agent_file(cfg.init_from)  # read once, in _train
    if cfg.algo.get("anchor_weight") and not cfg.get("init_from"):
        raise ConfigError(f"algo.anchor_weight = {cfg.algo.anchor_weight}: pulls the actor toward the one it "
                          "started from, so it needs init_from=<run dir | .pt>")  # fmt: skip


def remove_unused_run_directory(cfg: DictConfig) -> None:
    """A run that stopped on its config leaves no directory: Hydra made it, nothing else wrote there (for a
    resume, Hydra's directory is the resumed run's, which stays, or one Hydra made beside it)."""
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    if cfg.get("resume") and run_dir.resolve() == Path(cfg.resume).resolve():
        return
    if run_dir.is_dir() and {entry.name for entry in run_dir.iterdir()} <= {
        ".hydra",
        f"{HydraConfig.get().job.name}.log",
    }:
        shutil.rmtree(run_dir, ignore_errors=True)


def train(cfg: DictConfig) -> dict:
    """Train until the seed's criterion, max episodes or max frames; returns the run's `summary.json`
    (why it stopped among it). The run directory is locked for the run's duration."""
    run_dir, cfg = run_directory(cfg)
    check_config(cfg)
    with RunLock(run_dir):
        return _train(cfg, run_dir)


def _train(cfg: DictConfig, run_dir: Path) -> dict:
    settings = Settings.from_config(cfg)
    # The networks are small: one intra-op thread is fastest, and more threads
    # spin against each other on a loaded 2-core machine (40x slower updates).
    torch.set_num_threads(settings.train.threads)
    torch.manual_seed(cfg.seed)
    env = make_training_env(cfg, settings.collector.num_envs, seed=cfg.seed)
    initial = fine_tune.load_initial_agent(cfg.init_from) if cfg.get("init_from") and not cfg.resume else None
    learner = make_learner(settings, env.action_spec_unbatched, initial)
    buffer = make_replay_buffer(settings)
    if initial is not None and cfg.get("init_from_replay_buffer"):
        fine_tune.load_replay_buffer(buffer, initial)
    progress = resume_from_last_checkpoint(run_dir, learner, buffer, env) if cfg.resume else Progress()
    source = f"resuming at frame {progress.frames:,}" if cfg.resume else f"from {initial.path}" if initial else "fresh"
    log.info(f"run dir {run_dir}: {cfg.algo.name} on plant {cfg.plant.name}, seed {cfg.seed}, {source}, "
             f"up to {settings.train.max_frames:,} frames")  # fmt: skip
    collector = Collector(
        env,
        make_exploration_policy(settings.algo, learner.actor, env.action_spec_unbatched),
        frames_per_batch=settings.collector.frames_per_batch,
        total_frames=-1,
        # A run from a trained agent explores with it (and its noise) from the first frame.
        init_random_frames=0 if initial else max(0, settings.collector.init_random_frames - progress.frames),
    )
    logger = make_logger(settings.logger, run_dir, OmegaConf.to_container(cfg, resolve=True))
    eval_env = make_env(cfg, batch_size=(settings.train.eval_episodes,))
    to_transitions = NStepTransitions(settings.replay_buffer.n_steps, settings.algo.gamma)
    stored_keys = transition_keys(settings.algo) + to_transitions.added_keys
    schedule = Schedule(progress.frames, settings)
    meter = TrainingMeter(settings, progress)
    losses: dict[str, Tensor] = {}
    reason = ""
    with sigint_flag() as interrupted:
        for batch in collector:
            # 1. Store the batch; count its frames and the finished episodes' returns.
            transitions = to_transitions(batch)
            if transitions is not None:
                buffer.extend(transitions.select(*stored_keys))
            meter.add_batch(batch)
            # 2. Learn: updates_per_frame gradient steps per collected frame, after the random frames.
            updates = round(batch.numel() * settings.collector.updates_per_frame)
            if progress.frames >= settings.collector.init_random_frames and updates > 0:
                # One draw for all of this batch's mini-batches: the buffer does not change between them, so
                # this is the distribution of `updates` separate draws without their per-call overhead.
                batch_size = settings.replay_buffer.batch_size
                for sample in buffer.sample(updates * batch_size).reshape(updates, batch_size).unbind(0):
                    progress.updates += 1
                    losses.update(learner.update(sample, progress.updates, progress.frames))
            # 3. Evaluate the averaged actor, log, decide whether to stop, checkpoint.
            meter.tick()
            if schedule.due("eval", progress.frames):
                eval_return, success_rate = evaluate(eval_env, learner.averaged_actor.module, seed=cfg.seed + 10_000)
                progress.record_success(success_rate)
                meter.log_evaluation(logger, eval_return)
                log.info(
                    f"frames {progress.frames:,}: evaluation success {progress.last_eval_success:.2f}, "
                    f"return {eval_return:.1f} (best so far {max(eval_return, progress.best_eval_return):.1f})"
                )
                if eval_return > progress.best_eval_return:
                    progress.best_eval_return = eval_return
                    checkpoint.atomic_save(learner.actor_state(progress.frames), run_dir / BEST_CHECKPOINT)
            if schedule.due("log", progress.frames):
                meter.log_training(logger, losses)
            meter.show(batch.numel())
            reason = stop_reason(settings, progress, interrupted.raised, run_dir)
            if reason or schedule.due("checkpoint", progress.frames):
                save_last_checkpoint(run_dir, cfg, learner, buffer, progress)
            if reason:
                break
    collector.shutdown()
    meter.close()
    logger.close()
    checkpoint.atomic_save(learner.actor_state(progress.frames), run_dir / FINAL_ACTOR)
    checkpoint.atomic_save(learner.agent_state(progress.frames), run_dir / FINAL_AGENT)
    summary = run_summary(reason, progress)
    write_json(run_dir / SUMMARY, summary)
    log.info(f"stopped: {reason} after {progress.frames} frames, {progress.episodes} episodes; run dir {run_dir}")
    return summary


def resume_from_last_checkpoint(run_dir: Path, learner: Learner, buffer: TensorDictReplayBuffer,
                                env: TransformedEnv) -> Progress:  # fmt: skip
    """Continue `run_dir`'s run exactly: networks, optimizers, buffer, counters, RNG, and its logs cut back."""
    state = checkpoint.load(run_dir / LAST_CHECKPOINT)
    learner.load_agent_state(state)
    buffer.load_state_dict(state["replay_buffer"])
    progress = Progress(**state["progress"])
    torch.set_rng_state(state["torch_rng"])
    env.base_env.set_seed(int(state["env_seed"]))
    # Rows logged after the checkpoint were lost with the process that wrote them; they come again.
    truncate_csv_logs(run_dir / LOG_DIR_NAME, progress.frames)
    return progress


def save_last_checkpoint(run_dir: Path, cfg: DictConfig, learner: Learner, buffer: TensorDictReplayBuffer,
                         progress: Progress) -> None:  # fmt: skip
    """last.pt: the agent, and the buffer, counters and RNG a resume continues from."""
    checkpoint.atomic_save(
        {
            **learner.agent_state(progress.frames),
            "replay_buffer": buffer.state_dict(),
            "progress": vars(progress),
            "torch_rng": torch.get_rng_state(),
            # A resumed run reseeds the env from the counters: new episodes, no repeats.
            "env_seed": cfg.seed + 1 + progress.frames,
            "config": OmegaConf.to_container(cfg, resolve=True),
        },
        run_dir / LAST_CHECKPOINT,
    )


class Schedule:
    """When to evaluate, log and checkpoint: on absolute multiples of each interval, so a resumed run does
    so at the frames an uninterrupted one would (a run preempted more often than it evaluates still does)."""

    def __init__(self, frames: int, settings: Settings) -> None:
        self.every = {"eval": settings.train.eval_every_frames, "log": settings.logger.log_every_frames,
                      "checkpoint": settings.train.checkpoint_every_frames}  # fmt: skip
        self.next = {name: next_multiple(frames, every) for name, every in self.every.items()}

    def due(self, name: str, frames: int) -> bool:
        """Whether `name` is due at `frames`; if so, the next one is scheduled."""
        if frames < self.next[name]:
            return False
        self.next[name] = next_multiple(frames, self.every[name])
        return True


class TrainingMeter:
    """The counters of `Progress` a batch moves, the wall time, the progress bar and the logged scalars."""

    def __init__(self, settings: Settings, progress: Progress) -> None:
        self.settings, self.progress = settings, progress
        self.started = self.last_tick = time.perf_counter()
        self.frames_at_start = progress.frames
        self.last_log = (self.started, progress.frames)
        self.returns_since_log: list[float] = []
        self.bar = tqdm(total=settings.train.max_frames, initial=progress.frames, unit="frames", file=sys.stdout,
                        mininterval=2.0)  # fmt: skip

    def add_batch(self, batch: TensorDictBase) -> None:
        """Count a collector batch [num_envs, T]. The stopping rule's window counts only episodes from the
        seed's reset: the env marks the curriculum's (`curriculum_start`)."""
        progress = self.progress
        finished = batch["next", "done"].squeeze(-1)
        progress.episodes += int(finished.sum())
        from_seed_reset = (finished & ~batch["curriculum_start"].squeeze(-1)).reshape(-1)
        progress.frames += batch.numel()
        new_returns = batch["next", "episode_reward"].reshape(-1)[from_seed_reset].tolist()
        self.returns_since_log.extend(new_returns)
        progress.recent_returns = (progress.recent_returns + new_returns)[-self.settings.train.window :]

    def tick(self) -> None:
        now = time.perf_counter()
        self.progress.elapsed_s += now - self.last_tick
        self.last_tick = now

    def log_evaluation(self, logger: RunLogger, eval_return: float) -> None:
        progress = self.progress
        logger.log_scalar("eval/return", eval_return, step=progress.frames)
        logger.log_scalar("eval/success_rate", progress.last_eval_success, step=progress.frames)
        logger.log_scalar("eval/elapsed_s", progress.elapsed_s, step=progress.frames)

    def log_training(self, logger: RunLogger, losses: dict[str, Tensor]) -> None:
        progress, frames = self.progress, self.progress.frames
        for name, value in losses.items():
            logger.log_scalar(f"train/{name}", value.item(), step=frames)
        if self.returns_since_log:
            mean_return = sum(self.returns_since_log) / len(self.returns_since_log)
            logger.log_scalar("train/episode_return", mean_return, step=frames)
            self.returns_since_log.clear()
        window_mean = progress.window_mean(self.settings.train.window)
        logger.log_scalar("train/window_mean_return", max(window_mean, -1e9), step=frames)
        logger.log_scalar("train/episodes", progress.episodes, step=frames)
        # env steps per second since the previous log line (the compile warm-up stays in its own interval)
        logger.log_scalar("train/fps", (frames - self.last_log[1]) / (self.last_tick - self.last_log[0]), step=frames)
        self.last_log = (self.last_tick, frames)

    def show(self, frames: int) -> None:
        progress = self.progress
        self.bar.update(frames)
        self.bar.set_postfix(
            episodes=progress.episodes,
            window_return=f"{progress.window_mean(self.settings.train.window):.1f}",
            eval_success=f"{progress.last_eval_success:.2f}",
            steps_s=f"{(progress.frames - self.frames_at_start) / (time.perf_counter() - self.started):.0f}",
        )

    def close(self) -> None:
        self.bar.close()


def stop_reason(settings: Settings, progress: Progress, interrupted: bool, run_dir: Path) -> str:
    """Why the run stops after this batch ("" to go on): the seed's window criterion first, as in Table II."""
    train_settings = settings.train
    window_mean = progress.window_mean(train_settings.window)
    if window_mean >= train_settings.stop_return:
        return f"window mean return {window_mean:.1f} >= {train_settings.stop_return} (the seed's criterion)"
    if progress.last_eval_success >= train_settings.stop_success_rate:
        return f"evaluation success rate {progress.last_eval_success:.2f} >= {train_settings.stop_success_rate}"
    if progress.episodes >= train_settings.max_episodes:
        return f"reached max_episodes = {train_settings.max_episodes}"
    if progress.frames >= train_settings.max_frames:
        return f"reached max_frames = {train_settings.max_frames}"
    if interrupted:
        return "interrupted (SIGINT); resume with resume=" + str(run_dir)
    return ""


class _Flag:
    raised = False


@contextmanager
def sigint_flag() -> Iterator[_Flag]:
    """Ctrl-C sets `flag.raised` instead of raising: the run stops after its batch and checkpoints first."""
    flag = _Flag()

    def on_sigint(signum, frame) -> None:
        flag.raised = True

    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


def run_summary(reason: str, progress: Progress) -> dict:
    """`summary.json`: the stop reason and counters, the wall time, the best evaluation, versions, commit."""
    source = Path(__file__).resolve().parent
    git = subprocess.run(["git", "-C", str(source), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return {
        "stop_reason": reason,
        "frames": progress.frames,
        "episodes": progress.episodes,
        "updates": progress.updates,
        "minutes": progress.elapsed_s / 60.0,
        "best_eval_return": progress.best_eval_return,
        "last_eval_success": progress.last_eval_success,
        "first_full_success_frames": progress.first_full_success_frames,
        "versions": {
            "python": platform.python_version(),
            "torch": torch.__version__,
            "torchrl": importlib.metadata.version("torchrl"),
            "tensordict": importlib.metadata.version("tensordict"),
        },
        "commit": git.stdout.strip() if git.returncode == 0 else None,
    }


@hydra.main(config_path=str(CONFIG_DIR), config_name="config", version_base="1.3")
def hydra_main(cfg: DictConfig) -> float:
    """Returns the run's frames to its first evaluation that succeeded on every episode (twice
    train.max_frames if it never did): the objective a hyperparameter search minimizes (README: Optuna)."""
    end_with_launcher()
    try:
        summary = train(cfg)
    except RipError as error:
        remove_unused_run_directory(cfg)
        raise SystemExit(f"rip-train: error: {error}") from None
    frames = summary["first_full_success_frames"]
    return float(frames if frames is not None else 2 * cfg.train.max_frames)


@quiet_on_broken_pipe
def main() -> None:
    run_hydra_cli("rip-train", hydra_main, config_name="config")


if __name__ == "__main__":
    main()
