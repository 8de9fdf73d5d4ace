"""`rip-eval`: evaluate a policy over N seeded episodes (Table III, plots) or sweep its robustness.

    rip-eval policy=baseline plant=qube_servo2
    rip-eval policy=checkpoint path=<rip-train run dir | .pt>
    rip-eval policy=onnx path=actor.onnx episodes=20
    rip-eval path=actor.onnx             # without policy=: the kind follows the file (.pt / run dir, .onnx, .c)
    rip-eval sweep=robustness
    rip-eval recording=rec.npz           # a firmware recording (rip-hil --record, rip-monitor --record)

Writes to the Hydra run dir: `metrics.json`, `trajectories.png`, `swing_up.gif`,
`training_curve.png` (checkpoint runs that logged returns), or for a sweep
`robustness.csv` and `robustness.png`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from rip_torchrl.config import CONFIG_DIR, build_dataclass, compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.errors import RipError, quiet_on_broken_pipe
from rip_torchrl.evaluation import plots, robustness
from rip_torchrl.evaluation.files import run_hydra_cli, write_json
from rip_torchrl.evaluation.metrics import ARM_TRAVEL, aggregate
from rip_torchrl.evaluation.policies import infer_policy_kind, load_policy
from rip_torchrl.evaluation.recording import Recording
from rip_torchrl.evaluation.report import format_table, metrics_payload
from rip_torchrl.evaluation.rollout import Trajectories, run_episodes
from rip_torchrl.plant.params import PlantParams
from rip_torchrl.processes import end_with_launcher
from rip_torchrl.rl.run_directory import adopt_the_trained_plant


@dataclass(frozen=True)
class PlotConfig:
    trajectories: bool = True
    max_episodes: int = 20
    animation: bool = True
    training_run: str | None = None


@dataclass(frozen=True)
class EvalConfig:
    """The top-level keys of `conf/eval.yaml`."""

    policy: str | None  # None: inferred from `path` (infer_policy_kind)
    path: str | None
    episodes: int
    seed: int
    threads: int
    arm_travel: float
    plots: PlotConfig = field(default_factory=PlotConfig)
    recording: str | None = None

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError(f"episodes = {self.episodes}: must be >= 1")
        if not self.arm_travel > 0:
            raise ValueError(f"arm_travel = {self.arm_travel}: must be > 0 rad")

    @classmethod
    def from_config(cls, cfg: DictConfig) -> EvalConfig:
        top = {key: cfg[key] for key in ("policy", "path", "episodes", "seed", "threads", "arm_travel", "recording")}
        if top["arm_travel"] is None:
            top["arm_travel"] = ARM_TRAVEL
        if top["policy"] is None and top["recording"] is None:
            top["policy"] = infer_policy_kind(top["path"])
        return build_dataclass(cls, {**top, "plots": build_dataclass(PlotConfig, cfg.plots, "plots")}, "eval")


def compose_eval_config(overrides: Sequence[str] = ()) -> DictConfig:
    """`conf/eval.yaml` with Hydra overrides, outside a Hydra app (the Python API of `rip-eval`)."""
    return compose_config(overrides, config_name="eval")


def median_episode(swing_up_time: torch.Tensor) -> int:
    """The episode whose swing-up time is the median of those that swung up (0 if none did)."""
    defined = torch.nonzero(~torch.isnan(swing_up_time)).flatten()
    if not defined.numel():
        return 0
    order = defined[torch.argsort(swing_up_time[defined])]
    return int(order[(order.numel() - 1) // 2])


def summarize(overrides: Sequence[str]) -> dict[str, dict[str, float]]:
    """rip-eval's aggregates for `overrides` (policy, path, episodes, seed, env, ...), with nothing written:
    the one evaluation the benchmarks and the shipped actor's selection run per condition. A checkpoint is
    flown on the plant its run trained on (with any `plant.<key>=` of `overrides` on top) unless `overrides`
    choose one (`plant=<name>`), as on rip-eval's command line."""
    cfg = compose_eval_config(overrides)
    settings = EvalConfig.from_config(cfg)
    if settings.policy == "checkpoint" and settings.path is not None:
        adopt_the_trained_plant(cfg, Path(settings.path), overrides)
    torch.set_num_threads(settings.threads)
    env = make_env(cfg, batch_size=[settings.episodes], seed=settings.seed)
    trajectories = run_episodes(env, load_policy(settings.policy, settings.path, env), settings.seed)
    return aggregate(trajectories.metrics(settings.arm_travel))


def evaluate(cfg: DictConfig, out_dir: Path) -> dict:
    """The Table III evaluation (or the robustness sweep if `cfg.sweep` is set); returns the aggregates."""
    settings = EvalConfig.from_config(cfg)
    torch.set_num_threads(settings.threads)
    if settings.recording is not None:
        return evaluate_recording(cfg, settings, out_dir)
    sweep = build_dataclass(robustness.SweepConfig, cfg.sweep, "sweep") if cfg.get("sweep") else None
    episodes = sweep.episodes if sweep else settings.episodes
    env = make_env(cfg, batch_size=[episodes], seed=settings.seed)
    policy = load_policy(settings.policy, settings.path, env)
    plant = env.base_env.plant
    title = f"rip-eval: {policy.name} on {plant.name}, {episodes} episodes, seed {settings.seed}"
    if sweep:
        rows = robustness.run_sweep(sweep, cfg, policy, settings.seed, settings.arm_travel)
        robustness.write_csv(rows, out_dir / "robustness.csv")
        robustness.plot_heatmap(rows, out_dir / "robustness.png", title)
        print(f"wrote {out_dir / 'robustness.csv'} and {out_dir / 'robustness.png'}")
        return {"rows": rows}

    trajectories = run_episodes(env, policy, settings.seed)
    per_episode = trajectories.metrics(settings.arm_travel)
    summary = aggregate(per_episode)
    print(format_table(summary, title))
    header = {
        "policy": settings.policy,
        "policy_name": policy.name,
        "path": settings.path,
        "plant": plant.name,
        "episodes": episodes,
        "seed": settings.seed,
        "period": trajectories.period,
        "arm_travel": settings.arm_travel,
        "config": OmegaConf.to_container(cfg, resolve=True),
    }
    write_json(out_dir / "metrics.json", metrics_payload(per_episode, trajectories.states[:, 0], header))
    print(f"wrote {out_dir / 'metrics.json'}")
    _plot(settings, trajectories, per_episode["swing_up_time"], plant, out_dir)
    return summary


def evaluate_recording(cfg: DictConfig, settings: EvalConfig, out_dir: Path) -> dict:
    """Table III and the steady-state metrics of a firmware recording (what the firmware measured and
    commanded), written as the same `metrics.json` as a simulated evaluation."""
    recording = Recording.load(settings.recording)
    trajectories = recording.trajectories()
    per_episode = trajectories.metrics(settings.arm_travel)
    summary = aggregate(per_episode)
    runs = trajectories.states.shape[0]
    print(format_table(summary, f"rip-eval: recording {settings.recording} ({recording.source}), {runs} runs"))
    header = {
        "policy": "recording",
        "policy_name": f"recording ({recording.source})",
        "path": settings.recording,
        "plant": cfg.plant.get("name", "?"),
        "episodes": runs,
        "seed": None,
        "period": trajectories.period,
        "arm_travel": settings.arm_travel,
        "config": OmegaConf.to_container(cfg, resolve=True),
    }
    write_json(out_dir / "metrics.json", metrics_payload(per_episode, trajectories.states[:, 0], header))
    print(f"wrote {out_dir / 'metrics.json'}")
    if settings.plots.trajectories:
        highlight = median_episode(per_episode["swing_up_time"])
        plots.plot_trajectories(trajectories, out_dir / "trajectories.png", highlight, settings.plots.max_episodes)
    return summary


def _plot(
    settings: EvalConfig, trajectories: Trajectories, swing_up_time: torch.Tensor, plant: PlantParams, out_dir: Path
) -> None:
    highlight = median_episode(swing_up_time)
    if settings.plots.trajectories:
        plots.plot_trajectories(trajectories, out_dir / "trajectories.png", highlight, settings.plots.max_episodes)
    if settings.plots.animation:
        plots.animate_swing_up(trajectories.states[highlight], trajectories.period, plant.arm.length,
                               plant.pendulum.length, out_dir / "swing_up.gif")  # fmt: skip
    training_run = settings.plots.training_run
    if training_run is None and settings.policy == "checkpoint":
        run = Path(settings.path)
        run = run if run.is_dir() else run.parent
        training_run = str(run) if (run / plots.TRAIN_SCALARS / "episode_return.csv").is_file() else None
    if training_run is not None:
        plots.plot_training_curve(Path(training_run), out_dir / "training_curve.png")
    print(f"wrote plots to {out_dir}")


@hydra.main(config_path=str(CONFIG_DIR), config_name="eval", version_base="1.3")
def hydra_main(cfg: DictConfig) -> None:
    end_with_launcher()
    try:
        settings = EvalConfig.from_config(cfg)  # the policy kind, inferred from the path if not given
        if settings.policy == "checkpoint" and settings.path is not None:
            note = adopt_the_trained_plant(cfg, Path(settings.path), HydraConfig.get().overrides.task)
            if note:
                print(f"rip-eval: {note}", flush=True)
        evaluate(cfg, Path(HydraConfig.get().runtime.output_dir))
    except RipError as error:
        raise SystemExit(f"rip-eval: error: {error}") from None


@quiet_on_broken_pipe
def main() -> None:
    run_hydra_cli("rip-eval", hydra_main, config_name="eval")


if __name__ == "__main__":
    main()
