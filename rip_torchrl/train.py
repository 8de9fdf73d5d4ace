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
import inspect
import math
import platform
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import ExplorationType, InitTracker, RewardSum, TransformedEnv, set_exploration_type
from torchrl.record.loggers import CSVLogger, Logger, TensorboardLogger
from tqdm import tqdm

from rip_torchrl.config import CONFIG_DIR, ConfigError, build_dataclass
from rip_torchrl.envs.factory import make_base_env, make_env
from rip_torchrl.errors import RipError
from rip_torchrl.evaluation.files import write_json
from rip_torchrl.rl import checkpoint, fine_tune
from rip_torchrl.rl.agents import (
    AlgoConfig,
    actor_parameters,
    critic_in_keys,
    critic_loss_keys,
    critic_parameters,
    make_actor,
    make_critic,
    make_critic_loss,
    make_exploration_policy,
    make_loss,
)
from rip_torchrl.rl.averaging import AveragedActor
from rip_torchrl.rl.n_step import NStepTransitions
from rip_torchrl.rl.run_directory import RunDirectoryError, RunLock, check_resume_overrides, truncate_csv_logs
from rip_torchrl.rl.settings import CollectorConfig, Settings
from rip_torchrl.rl.smoothness import make_smoothness_penalty
from rip_torchrl.task.reset import UprightCurriculum
from rip_torchrl.task.success import swing_up_success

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
    env.append_transform(RewardSum())
    env.append_transform(InitTracker())
    return env


class UprightEpisodes:
    """Per collector env, whether its current episode is one of the upright curriculum's."""

    def __init__(self, reset: UprightCurriculum, num_envs: int) -> None:
        self.reset = reset
        self.upright = torch.zeros(num_envs, dtype=torch.bool)

    def started_upright(self, batch: TensorDictBase) -> Tensor:
        """[num_envs, T] bool: the step's episode started near upright (`is_init` marks the starts)."""
        is_init, state = batch["is_init"].squeeze(-1), batch["state"]
        marks = torch.empty_like(is_init)
        for step in range(is_init.shape[1]):
            fresh = self.reset.is_upright_start(state[:, step])
            self.upright = torch.where(is_init[:, step], fresh, self.upright)
            marks[:, step] = self.upright
        return marks


def transition_keys(algo: AlgoConfig) -> tuple:
    """The entries of a one-step transition that the losses of `algo` read."""
    return TRANSITION_KEYS + (PRIVILEGED_KEYS if "privileged" in critic_in_keys(algo) else ())


def make_replay_buffer(settings: Settings) -> TensorDictReplayBuffer:
    return TensorDictReplayBuffer(
        storage=LazyTensorStorage(settings.replay_buffer.capacity), batch_size=settings.replay_buffer.batch_size
    )


def make_logger(settings: Settings, run_dir: Path) -> Logger:
    if settings.logger.backend == "tensorboard":
        return TensorboardLogger(exp_name="logs", log_dir=str(run_dir))
    return CSVLogger(exp_name="logs", log_dir=str(run_dir))


def evaluate(env: TransformedEnv, actor, seed: int) -> tuple[float, float]:
    """(mean return, success rate) of the deterministic actor, one episode per env row, from seeded resets."""
    env.set_seed(seed)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(env.base_env.max_steps, actor, break_when_any_done=False)
    # After a termination the rollout continues from a fresh reset; count rewards up to the first done.
    done = rollout["next", "done"].squeeze(-1)
    alive = torch.cumsum(done.int(), dim=-1) - done.int() == 0
    returns = (rollout["next", "reward"].squeeze(-1) * alive).sum(-1)
    terminated = (rollout["next", "terminated"].squeeze(-1) & alive).any(-1)
    success = swing_up_success(rollout["next", "state"], env.base_env.plant.arm.limit) & ~terminated
    return returns.mean().item(), success.float().mean().item()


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
    saved = run_dir / ".hydra" / "config.yaml"
    if not saved.is_file():
        raise RunDirectoryError(f"resume = {cfg.resume}: not a run directory ({saved} is missing)")
    if not (run_dir / LAST_CHECKPOINT).is_file():
        raise RunDirectoryError(
            f"resume = {cfg.resume}: no {LAST_CHECKPOINT} there (the run never checkpointed); start a new run instead"
        )
    resumed = OmegaConf.load(saved)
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


def train(cfg: DictConfig) -> str:
    """Train until the seed's criterion, max episodes or max frames; returns why it stopped. The run
    directory is locked for the run's duration."""
    run_dir, cfg = run_directory(cfg)
    check_config(cfg)
    with RunLock(run_dir):
        return _train(cfg, run_dir)


def _train(cfg: DictConfig, run_dir: Path) -> str:
    settings = Settings.from_config(cfg)
    # The networks are small: one intra-op thread is fastest, and more threads
    # spin against each other on a loaded 2-core machine (40x slower updates).
    torch.set_num_threads(settings.train.threads)
    torch.manual_seed(cfg.seed)
    env = make_training_env(cfg, settings.collector.num_envs, seed=cfg.seed)
    action_spec = env.action_spec_unbatched
    actor = make_actor(settings.algo, action_spec)
    initial = fine_tune.load_initial_agent(cfg.init_from) if cfg.get("init_from") and not cfg.resume else None
    if initial is not None and not initial.full:  # an actor alone: before the loss copies it into its targets
        fine_tune.load_into(actor, initial.state["actor"], "actor", initial.path)
    critic = make_critic(settings.algo)
    loss, target_updater = make_loss(settings.algo, actor, critic, action_spec)
    actor_optimizer = torch.optim.Adam(actor_parameters(loss), lr=settings.optim.actor_lr)
    critic_optimizer = torch.optim.Adam(critic_parameters(settings.algo, loss), lr=settings.optim.critic_lr)
    buffer = make_replay_buffer(settings)
    progress = Progress()

    last = run_dir / LAST_CHECKPOINT
    saved_average = None
    if initial is not None:
        saved_average = initial.state["actor"]
        if initial.full:
            fine_tune.load_into(loss, fine_tune.from_averaged_actor(initial.state), "agent", initial.path)
            actor_optimizer.load_state_dict(initial.state["actor_optimizer"])
            critic_optimizer.load_state_dict(initial.state["critic_optimizer"])
            if cfg.get("init_from_replay_buffer"):
                if "replay_buffer" not in initial.state:
                    raise checkpoint.CheckpointError(f"init_from_replay_buffer: {initial.path} holds no replay "
                                                     "buffer (only last.pt does)")  # fmt: skip
                buffer.load_state_dict(initial.state["replay_buffer"])
    if cfg.resume:
        state = checkpoint.load(last)
        loss.load_state_dict(state["loss"])
        actor_optimizer.load_state_dict(state["actor_optimizer"])
        critic_optimizer.load_state_dict(state["critic_optimizer"])
        buffer.load_state_dict(state["replay_buffer"])
        progress = Progress(**state["progress"])
        torch.set_rng_state(state["torch_rng"])
        env.base_env.set_seed(int(state["env_seed"]))
        saved_average = state.get("actor")
        # Rows logged after the checkpoint were lost with the process that wrote them; they come again.
        truncate_csv_logs(run_dir / "logs", progress.frames)
    # Made after loading, so that a checkpoint without the average (older runs) starts it at the trained actor.
    averaged_actor = AveragedActor(actor, settings.algo.actor_average_tau)
    if saved_average is not None:
        averaged_actor.load_state_dict(saved_average)

    # The three files a run writes nest: actor.pt/best.pt (the averaged actor) in agent.pt (and the critics,
    # targets, optimizers) in last.pt (and the buffer, counters and RNG a resume continues from).
    def actor_state() -> dict:
        return {"actor": averaged_actor.module.state_dict(), "algo": vars(settings.algo), "frames": progress.frames}

    def agent_state() -> dict:
        return {**actor_state(), "loss": loss.state_dict(), "actor_optimizer": actor_optimizer.state_dict(),
                "critic_optimizer": critic_optimizer.state_dict()}  # fmt: skip

    def save_last() -> None:
        checkpoint.atomic_save(
            {
                **agent_state(),
                "replay_buffer": buffer.state_dict(),
                "progress": vars(progress),
                "torch_rng": torch.get_rng_state(),
                # A resumed run reseeds the env from the counters: new episodes, no repeats.
                "env_seed": cfg.seed + 1 + progress.frames,
                "config": OmegaConf.to_container(cfg, resolve=True),
            },
            last,
        )

    interrupted = False

    def on_sigint(signum, frame) -> None:
        nonlocal interrupted
        interrupted = True

    previous_handler = signal.signal(signal.SIGINT, on_sigint)
    exploration_policy = make_exploration_policy(settings.algo, actor, action_spec)
    collector = Collector(
        env,
        exploration_policy,
        frames_per_batch=settings.collector.frames_per_batch,
        total_frames=-1,
        # A run from a trained agent explores with it (and its noise) from the first frame.
        init_random_frames=0 if initial else max(0, settings.collector.init_random_frames - progress.frames),
    )
    logger = make_logger(settings, run_dir)
    eval_env = make_env(cfg, batch_size=(settings.train.eval_episodes,))
    bar = tqdm(
        total=settings.train.max_frames, initial=progress.frames, unit="frames", file=sys.stdout, mininterval=2.0
    )
    started, frames_at_start = time.perf_counter(), progress.frames
    tick, last_log = started, (started, progress.frames)
    # On absolute multiples of each interval, so a resumed run evaluates, checkpoints and logs at the frames an
    # uninterrupted one would (a run preempted more often than it evaluates still evaluates).
    next_eval = next_multiple(progress.frames, settings.train.eval_every_frames)
    next_checkpoint = next_multiple(progress.frames, settings.train.checkpoint_every_frames)
    next_log = next_multiple(progress.frames, settings.logger.log_every_frames)
    losses: dict[str, Tensor] = {}
    returns_since_log: list[float] = []
    reason = ""
    update = make_update(loss, actor_optimizer, critic_optimizer, critic_loss_keys(settings.algo),
                         settings.optim.grad_clip, settings.train.compile_update,
                         make_smoothness_penalty(settings.algo, actor.module),
                         critic_loss=make_critic_loss(settings.algo, loss))  # fmt: skip
    to_transitions = NStepTransitions(settings.replay_buffer.n_steps, settings.algo.gamma)
    stored_keys = transition_keys(settings.algo) + to_transitions.added_keys
    upright_episodes = UprightEpisodes(env.base_env.reset_distribution, settings.collector.num_envs)
    for batch in collector:
        transitions = to_transitions(batch)
        if transitions is not None:
            buffer.extend(transitions.select(*stored_keys))
        finished = batch["next", "done"].squeeze(-1)
        progress.episodes += int(finished.sum())
        # The stopping rule's window counts only episodes from the seed's reset, not the upright curriculum's.
        from_seed_reset = (finished & ~upright_episodes.started_upright(batch)).reshape(-1)
        batch = batch.reshape(-1)
        progress.frames += batch.numel()
        new_returns = batch["next", "episode_reward"][from_seed_reset].flatten().tolist()
        returns_since_log.extend(new_returns)
        progress.recent_returns = (progress.recent_returns + new_returns)[-settings.train.window :]

        updates = round(batch.numel() * settings.collector.updates_per_frame)
        if progress.frames >= settings.collector.init_random_frames and updates > 0:
            # One draw for all of this batch's mini-batches: the buffer does not change between them, so
            # this is the distribution of `updates` separate draws without their per-call overhead.
            batch_size = settings.replay_buffer.batch_size
            for sample in buffer.sample(updates * batch_size).reshape(updates, batch_size).unbind(0):
                progress.updates += 1
                update_actor = (
                    progress.updates % settings.algo.policy_delay == 0
                    and progress.frames >= settings.train.actor_hold_frames
                )
                losses.update(update(sample, update_actor))
                if update_actor:
                    target_updater.step()
                    averaged_actor.step()

        now = time.perf_counter()
        progress.elapsed_s += now - tick
        tick = now
        window_mean = progress.window_mean(settings.train.window)
        if progress.frames >= next_eval:
            next_eval = next_multiple(progress.frames, settings.train.eval_every_frames)
            eval_return, progress.last_eval_success = evaluate(eval_env, averaged_actor.module, seed=cfg.seed + 10_000)
            logger.log_scalar("eval/return", eval_return, step=progress.frames)
            logger.log_scalar("eval/success_rate", progress.last_eval_success, step=progress.frames)
            logger.log_scalar("eval/elapsed_s", progress.elapsed_s, step=progress.frames)
            if eval_return > progress.best_eval_return:
                progress.best_eval_return = eval_return
                checkpoint.atomic_save(actor_state(), run_dir / BEST_CHECKPOINT)
        steps_per_second = (progress.frames - frames_at_start) / (time.perf_counter() - started)
        if progress.frames >= next_log:
            next_log = next_multiple(progress.frames, settings.logger.log_every_frames)
            for name, value in losses.items():
                logger.log_scalar(f"train/{name}", value.item(), step=progress.frames)
            if returns_since_log:
                mean_return = sum(returns_since_log) / len(returns_since_log)
                logger.log_scalar("train/episode_return", mean_return, step=progress.frames)
                returns_since_log.clear()
            logger.log_scalar("train/window_mean_return", max(window_mean, -1e9), step=progress.frames)
            logger.log_scalar("train/episodes", progress.episodes, step=progress.frames)
            # env steps per second since the previous log line (the compile warm-up stays in its own interval)
            logger.log_scalar("train/fps", (progress.frames - last_log[1]) / (now - last_log[0]), step=progress.frames)
            last_log = (now, progress.frames)
        bar.update(batch.numel())
        bar.set_postfix(
            episodes=progress.episodes,
            window_return=f"{window_mean:.1f}",
            eval_success=f"{progress.last_eval_success:.2f}",
            steps_s=f"{steps_per_second:.0f}",
        )

        if window_mean >= settings.train.stop_return:
            reason = f"window mean return {window_mean:.1f} >= {settings.train.stop_return} (the seed's criterion)"
        elif progress.last_eval_success >= settings.train.stop_success_rate:
            reason = f"evaluation success rate {progress.last_eval_success:.2f} >= {settings.train.stop_success_rate}"
        elif progress.episodes >= settings.train.max_episodes:
            reason = f"reached max_episodes = {settings.train.max_episodes}"
        elif progress.frames >= settings.train.max_frames:
            reason = f"reached max_frames = {settings.train.max_frames}"
        elif interrupted:
            reason = "interrupted (SIGINT); resume with resume=" + str(run_dir)
        if reason or progress.frames >= next_checkpoint:
            next_checkpoint = next_multiple(progress.frames, settings.train.checkpoint_every_frames)
            save_last()
        if reason:
            break
    collector.shutdown()
    bar.close()
    signal.signal(signal.SIGINT, previous_handler)
    checkpoint.atomic_save(actor_state(), run_dir / FINAL_ACTOR)
    checkpoint.atomic_save(agent_state(), run_dir / FINAL_AGENT)
    write_json(run_dir / SUMMARY, run_summary(reason, progress))
    print(f"stopped: {reason} after {progress.frames} frames, {progress.episodes} episodes; run dir {run_dir}")
    return reason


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
        "versions": {
            "python": platform.python_version(),
            "torch": torch.__version__,
            "torchrl": importlib.metadata.version("torchrl"),
            "tensordict": importlib.metadata.version("tensordict"),
        },
        "commit": git.stdout.strip() if git.returncode == 0 else None,
    }


def make_update(loss, actor_optimizer, critic_optimizer, critic_keys: tuple[str, ...], grad_clip: float,
                compile_update: bool, actor_penalty: Callable[[TensorDictBase], Tensor] | None = None, *,
                critic_loss: Callable[[TensorDictBase], dict[str, Tensor]],
                ) -> Callable[[TensorDictBase, bool], dict[str, Tensor]]:  # fmt: skip
    """`update(sample, update_actor)`: one critic step, and with `update_actor` one actor step too.

    `loss(sample)` gives every term; `critic_loss(sample)` (`make_critic_loss`) only the
    `critic_keys` terms, which is all a step without the actor needs. `actor_penalty(sample)` (the
    smoothness terms) is added to the actor's loss and logged as `loss_smoothness`.

    TorchRL's losses detach the critic inside the actor loss and the actor
    inside the critic target, so one backward pass gives each network its own
    gradient; stepping before the second backward would invalidate the graph.
    With `compile_update` the whole step (losses, backward, clipping, Adam)
    goes through torch.compile: the networks are tiny, so Python and
    tensordict overhead, not arithmetic, set the speed. Dynamo splits it at
    `backward()` into two graphs, and each piece costs a guarded cache lookup;
    `_in_graph_step` keeps the optimizer steps from splitting it further.
    """
    critic_params = [p for group in critic_optimizer.param_groups for p in group["params"]]
    actor_params = [p for group in actor_optimizer.param_groups for p in group["params"]]
    all_params = critic_params + actor_params
    step_critics, step_actor = (
        (_in_graph_step(critic_optimizer), _in_graph_step(actor_optimizer))
        if compile_update
        else (critic_optimizer.step, actor_optimizer.step)
    )

    def update(sample: TensorDictBase, update_actor: bool) -> dict[str, Tensor]:
        if update_actor:
            loss_values = loss(sample)
            logged = {key: loss_values[key] for key in (*critic_keys, "loss_actor")}
        else:
            logged = critic_loss(sample)
        if update_actor and actor_penalty is not None:
            logged["loss_smoothness"] = actor_penalty(sample)
        total = sum(logged.values())
        for parameter in all_params:  # Optimizer.zero_grad is not traced: it would split the graph twice more
            parameter.grad = None
        total.backward()
        torch.nn.utils.clip_grad_norm_(critic_params, grad_clip)
        step_critics()
        if update_actor:
            torch.nn.utils.clip_grad_norm_(actor_params, grad_clip)
            step_actor()
        return {key: value.detach() for key, value in logged.items()}

    if not compile_update:
        return update
    # The loss modules and optimizers keep their structure for the whole run (only tensor values change),
    # so the guards on them are skipped: evaluating them was a fifth of the compiled step's time.
    return torch.compile(update, options={"guard_filter_fn": torch.compiler.skip_guard_on_all_nn_modules_unsafe})


def _in_graph_step(optimizer: torch.optim.Optimizer) -> Callable[[], None]:
    """`optimizer.step()` for use inside torch.compile, without the graph breaks around it.

    `Optimizer.step` is wrapped so that it runs with grad disabled behind a graph break on each
    side (torch/optim/optimizer.py `_use_grad_for_differentiable`, pytorch#104053); with two
    optimizers that cut the post-backward graph into five pieces. The undecorated step under our
    own `no_grad` is the same arithmetic in one piece: 7 % less time per update (in-process A/B).
    """
    undecorated = inspect.unwrap(type(optimizer).step)

    def step() -> None:
        with torch.no_grad():
            undecorated(optimizer)

    return step


@hydra.main(config_path=str(CONFIG_DIR), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    try:
        train(cfg)
    except RipError as error:
        remove_unused_run_directory(cfg)
        raise SystemExit(f"rip-train: error: {error}") from None


if __name__ == "__main__":
    main()
