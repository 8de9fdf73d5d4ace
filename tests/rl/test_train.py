"""`rip-train` through its real CLI: smoke runs, config errors, checkpoints, kill-and-resume, SIGINT, determinism."""

import csv
import json
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from tensordict.nn import TensorDictModule

from rip_torchrl.config import build_dataclass, compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.evaluation import cli as rip_eval
from rip_torchrl.evaluation.policies import load_policy
from rip_torchrl.evaluation.selection import selected_seed_run
from rip_torchrl.resources import PLANT_CONFIG_DIR, REFERENCE_POLICY_DIR
from rip_torchrl.rl import checkpoint
from rip_torchrl.rl.agents import AlgoConfig, make_actor, make_critic, make_loss
from rip_torchrl.train import evaluate, make_training_env
from tests.conftest import built_once

NO_PLOTS = ["plots.trajectories=false", "plots.animation=false"]
TINY_UPDATES_PER_FRAME = 0.25
TINY = [
    "collector.num_envs=4",
    "collector.frames_per_batch=32",
    "collector.init_random_frames=128",
    "replay_buffer.capacity=10000",
    "train.eval_every_frames=256",
    "train.eval_episodes=2",
    "train.checkpoint_every_frames=128",
    "logger.log_every_frames=64",
    # 100-step episodes: each evaluation (2 episodes) costs a tenth of the default 5 s, and nothing here
    # depends on the episode's length
    "env.episode_time=0.5",
    # the compiled update is checked against eager in test_update.py, the compiled env step in
    # tests/envs/test_rotary_pendulum_env.py; here they would only add compile time
    "train.compile_update=false",
    "collector.compile_dynamics=false",
    # an eighth of the default's gradient steps: every run here still updates its actor and critics (nothing
    # here asserts learning), and the eager TD3 step is what makes these runs slow
    f"collector.updates_per_frame={TINY_UPDATES_PER_FRAME}",
]


def _command(run_dir: Path, *overrides: str) -> list[str]:
    return [sys.executable, "-m", "rip_torchrl.train", *TINY, f"hydra.run.dir={run_dir}", *overrides]


def _run(run_dir: Path, *overrides: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(_command(run_dir, *overrides), capture_output=True, text=True, timeout=timeout)


def _run_side_by_side(*runs: tuple[Path, Sequence[str]], timeout: float = 300) -> list[subprocess.CompletedProcess]:
    """Independent runs at once (each one torch thread, as the machine's two cores take them)."""
    processes = [
        subprocess.Popen(_command(run_dir, *overrides), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for run_dir, overrides in runs
    ]
    results = []
    for process in processes:
        stdout, stderr = process.communicate(timeout=timeout)
        results.append(subprocess.CompletedProcess(process.args, process.returncode, stdout, stderr))
    return results


@pytest.mark.parametrize("algo", ["td3", "ddpg", "sac"])
def test_smoke_training_through_the_cli(tmp_path, algo):
    result = _run(tmp_path, f"algo={algo}", "train.max_frames=384")
    assert result.returncode == 0, result.stderr[-3000:]
    assert "stopped: reached max_frames = 384" in result.stdout
    train_log = (tmp_path / "train.log").read_text()  # Hydra's log file of the run, with a time on each line
    assert "evaluation success" in train_log and "stopped: reached max_frames = 384" in train_log
    for name in ("last.pt", "best.pt", "actor.pt", "agent.pt", ".hydra/config.yaml"):
        assert (tmp_path / name).is_file(), name
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["stop_reason"] == "reached max_frames = 384" and summary["frames"] == 384
    assert summary["versions"]["torchrl"] and summary["minutes"] > 0
    losses = list((tmp_path / "logs" / "scalars" / "train").glob("loss_*.csv"))
    assert losses, "no loss logged"
    values = [float(row[1]) for path in losses for row in csv.reader(path.open())]
    assert all(torch.isfinite(torch.tensor(values)))


def _tracked_scalars(backend: str, run_dir: Path) -> set[str]:
    """The scalar names `backend`'s tracker recorded for the run in `run_dir` (read back from its files)."""
    if backend == "tensorboard":
        from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

        (events,) = (run_dir / "logs").glob("events.out.tfevents.*")
        return set(EventAccumulator(str(events)).Reload().Tags()["scalars"])
    if backend == "mlflow":
        from mlflow.tracking import MlflowClient

        client = MlflowClient(f"sqlite:///{run_dir / 'mlflow.db'}")
        (run,) = client.search_runs([client.get_experiment_by_name("rip_torchrl").experiment_id])
        assert run.data.params["seed"] == "0" and run.data.params["algo.name"] == "td3"  # the run's config
        return set(run.data.metrics)
    # wandb keeps its offline runs in a binary log that only its service reads; the names are in it verbatim
    (record,) = (run_dir / "wandb").glob("offline-run-*/run-*.wandb")
    data = record.read_bytes()
    return {name for name in ("eval/success_rate", "train/loss_qvalue", "train/episodes") if name.encode() in data}


@pytest.mark.parametrize("backend", ["tensorboard", "mlflow", "wandb"])
def test_a_tracker_logs_beside_the_csv_files_that_rip_eval_and_rip_export_read(tmp_path, backend):
    result = _run(tmp_path, f"logger={backend}", "train.max_frames=256", "logger.log_every_frames=128")
    assert result.returncode == 0, result.stderr[-3000:]
    assert (tmp_path / "logs" / "scalars" / "eval" / "success_rate.csv").is_file()
    assert {"eval/success_rate", "train/loss_qvalue", "train/episodes"} <= _tracked_scalars(backend, tmp_path)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("+optim.actor_lrr=1e-3",
         "optim: unknown key(s) actor_lrr (did you mean actor_lr?) (known: actor_lr, critic_lr, grad_clip)"),
        ("replay_buffer.batch_size=big", "replay_buffer.batch_size = 'big': expected int, got str"),
        ("replay_buffer.batch_size=0", "replay_buffer: batch_size = 0: expected an integer >= 1"),
        ("plant.motor.max_voltage=1e308", f"{PLANT_CONFIG_DIR / 'seed_rip.yaml'}: key 'motor.max_voltage' = "
         "1e+308 must be <= 1e+06 (SI units: larger is no bench-top rig, and overflows the float32 simulation)"),
        ("+max_framez=5", "unknown top-level key(s) max_framez (known: "),
        ("algo.gama=0.9", "algo: unknown key(s) gama (did you mean gamma?) (known: "),  # not Hydra's 5 lines
        ("resume=/nonexistent/run", "resume = /nonexistent/run: not a run directory"),
        ("hydra.run.dir=/proc/rip-run", "hydra.run.dir = /proc/rip-run: cannot write there (/proc: "),
        ("train.vectorized_seeds=0", "train: vectorized_seeds = 0: expected an integer >= 1"),
        ("algo=ddpg train.vectorized_seeds=2", "algo.name = ddpg: train.vectorized_seeds = 2 stacks fresh TD3 "
         "agents (algo=td3, no init_from, no actor_hold_frames)"),
        ("algo.gamma=0.995", "reward.termination = -150.0: leaving the arm's travel pays more than hanging for "
         "ever at algo.gamma = 0.995 (-194.8), so an agent that cannot swing up learns to crash the arm; set "
         "reward.termination below -194.8"),
    ],
)  # fmt: skip
def test_a_config_mistake_is_one_line_before_training_and_leaves_no_run_directory(tmp_path, override, message):
    run_dir = tmp_path / "run"
    result = _run(run_dir, *override.split(), timeout=120)
    assert result.returncode != 0
    assert "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith(f"rip-train: error: {message}"), result.stderr[-2000:]
    assert not run_dir.exists(), "a run directory was left behind by a run that never started"


def _wait_for_checkpoint(process: subprocess.Popen, path: Path, timeout: float = 240) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert process.poll() is None, process.communicate()[1][-3000:]
        assert time.monotonic() < deadline, "no checkpoint written"
        time.sleep(0.2)


def _csv_steps(run_dir: Path) -> dict[str, list[int]]:
    return {str(path.relative_to(run_dir)): [int(row[0]) for row in csv.reader(path.open())]
            for path in (run_dir / "logs" / "scalars").rglob("*.csv")}  # fmt: skip


def test_a_killed_run_resumes_its_counters_logs_each_step_once_and_evaluates_on_schedule(tmp_path):
    """SIGKILLed after its first checkpoint and a log row after it (rows logged after the checkpoint are lost with
    the process and logged again), then resumed: the counters continue from the checkpoint, every log has
    strictly increasing steps, and evaluations fall on multiples of eval_every_frames as in an uninterrupted run
    (tests/reliability/test_kill_resume.py kills one ten times)."""
    command = _command(tmp_path, "train.max_frames=100000", "train.checkpoint_every_frames=384")
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_checkpoint(process, tmp_path / "last.pt")
    deadline = time.monotonic() + 120
    while max(_csv_steps(tmp_path).get("logs/scalars/train/fps.csv", [0])) <= 384 and time.monotonic() < deadline:
        time.sleep(0.2)  # a row after the checkpoint
    process.send_signal(signal.SIGKILL)
    process.wait()
    saved = checkpoint.load(tmp_path / "last.pt")["progress"]
    assert saved["frames"] % 384 == 0 and 0 < saved["frames"] < 1280, saved["frames"]
    result = _run(tmp_path, f"resume={tmp_path}", "train.max_frames=1280")
    assert result.returncode == 0, result.stderr[-3000:]
    assert "stopped: reached max_frames = 1280" in result.stdout
    resumed = checkpoint.load(tmp_path / "last.pt")["progress"]
    assert resumed["frames"] == 1280
    assert resumed["updates"] == saved["updates"] + round((1280 - saved["frames"]) * TINY_UPDATES_PER_FRAME)
    for name, steps in _csv_steps(tmp_path).items():
        assert steps == sorted(set(steps)), f"{name}: {steps}"
    assert _csv_steps(tmp_path)["logs/scalars/eval/return.csv"] == [256, 512, 768, 1024, 1280]


def test_resume_without_a_checkpoint_and_a_second_run_in_a_used_directory_are_refused(tmp_path):
    process = subprocess.Popen(_command(tmp_path, "train.max_frames=100000", "train.checkpoint_every_frames=100000"),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        _wait_for_checkpoint(process, tmp_path / "logs" / "scalars" / "train" / "fps.csv")
        second = _run(tmp_path, "train.max_frames=256", timeout=120)
        assert second.returncode != 0
        assert second.stderr.strip().splitlines()[-1] == (
            f"rip-train: error: {tmp_path}: in use by another run (pid {process.pid}); wait for it, or use another "
            "directory"
        )
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
    rows_before = _csv_steps(tmp_path)
    resumed = _run(tmp_path, f"resume={tmp_path}", timeout=120)
    assert resumed.returncode != 0
    assert resumed.stderr.strip().splitlines()[-1] == (
        f"rip-train: error: resume = {tmp_path}: no last.pt there (the run never checkpointed); start a new run instead"
    )
    assert _csv_steps(tmp_path) == rows_before, "a refused resume must not touch the run's logs"


def test_sigint_writes_a_checkpoint_and_exits_cleanly(tmp_path):
    process = subprocess.Popen(_command(tmp_path, "train.max_frames=100000", "train.checkpoint_every_frames=100000"),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    _wait_for_checkpoint(process, tmp_path / "logs" / "scalars" / "train" / "fps.csv")
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 0, stderr[-3000:]
    assert "interrupted (SIGINT)" in stdout
    assert checkpoint.load(tmp_path / "last.pt")["progress"]["frames"] > 0


def test_saved_actor_reproduces_the_trained_actions(tmp_path):
    # actor_average_tau = 1: the saved actor is the trained one (the average is tested below)
    assert _run(tmp_path, "train.max_frames=384", "algo.actor_average_tau=1.0").returncode == 0
    cfg = compose_config()
    algo = build_dataclass(AlgoConfig, cfg.algo, "algo")
    env = make_training_env(cfg, 4, seed=0)
    spec = env.action_spec_unbatched
    fresh = make_actor(algo, spec)
    fresh.load_state_dict(checkpoint.load(tmp_path / "actor.pt")["actor"])
    trained_loss, _ = make_loss(algo, make_actor(algo, spec), make_critic(algo), spec)
    trained_loss.load_state_dict(checkpoint.load(tmp_path / "last.pt")["loss"])
    observations = env.rollout(50, break_when_any_done=False)["observation"].reshape(-1, 7)
    untrained = make_actor(algo, spec)
    with torch.no_grad():
        td = TensorDict({"observation": observations}, batch_size=[observations.shape[0]])
        with trained_loss.actor_network_params.to_module(trained_loss.actor_network):
            expected = trained_loss.actor_network(td.clone())["action"]
        torch.testing.assert_close(fresh(td.clone())["action"], expected, rtol=0, atol=0)
        assert not torch.allclose(untrained(td.clone())["action"], expected)


def _distance(first: dict[str, torch.Tensor], second: dict[str, torch.Tensor]) -> float:
    return sum((first[key] - second[key]).square().sum().item() for key in first) ** 0.5


def test_the_saved_actor_is_the_average_and_a_resume_keeps_it(tmp_path):
    # So slow an average that it stays near the initial weights while the trained actor moves away.
    assert _run(tmp_path, "train.max_frames=384", "algo.actor_average_tau=1e-6").returncode == 0
    last = checkpoint.load(tmp_path / "last.pt")
    averaged, trained = last["actor"], last["loss"]
    final = checkpoint.load(tmp_path / "actor.pt")["actor"]
    assert all(torch.equal(value, final[key]) for key, value in averaged.items()), "actor.pt is the average"
    distance = max((averaged[key] - trained[f"actor_network_params.{key}"]).abs().max().item() for key in averaged)
    assert distance > 1e-3, "the trained actor moved away from the average"
    best = checkpoint.load(tmp_path / "best.pt")["actor"]  # saved at an earlier evaluation
    assert max((best[key] - averaged[key]).abs().max().item() for key in averaged) < distance / 100, "best.pt too"
    assert _run(tmp_path, f"resume={tmp_path}", "train.max_frames=512").returncode == 0
    saved_config = OmegaConf.load(tmp_path / ".hydra" / "config.yaml")
    assert saved_config.algo.actor_average_tau == 1e-6, "resuming into the run dir kept the run's own config"
    resumed = checkpoint.load(tmp_path / "actor.pt")["actor"]
    drift = max((resumed[key] - averaged[key]).abs().max().item() for key in averaged)
    assert drift < distance / 100, "the resumed run continued the saved average, not a copy of the trained actor"
    # Resumed with the trained actor itself as the saved actor (tau 1), it goes on from the trained weights.
    prefix = "actor_network_params."
    trained = {
        k[len(prefix) :]: v for k, v in checkpoint.load(tmp_path / "last.pt")["loss"].items() if k.startswith(prefix)
    }
    assert _run(tmp_path, f"resume={tmp_path}", "train.max_frames=640", "algo.actor_average_tau=1.0").returncode == 0
    final = checkpoint.load(tmp_path / "actor.pt")["actor"]
    assert _distance(final, trained) < _distance(final, resumed), "the saved average did not replace the trained actor"


def test_same_seed_same_frames_and_losses(tmp_path):
    runs = [tmp_path / "a", tmp_path / "b"]
    for result in _run_side_by_side(*((run, ["train.max_frames=640", "seed=5"]) for run in runs)):
        assert result.returncode == 0, result.stderr[-3000:]
    for name in ("loss_qvalue.csv", "loss_actor.csv"):
        first, second = ((run / "logs" / "scalars" / "train" / name).read_text() for run in runs)
        assert first == second and first
    frames = [checkpoint.load(run / "last.pt")["replay_buffer"] for run in runs]
    assert torch.equal(
        frames[0]["_storage"]["_storage"]["observation"][:640], frames[1]["_storage"]["_storage"]["observation"][:640]
    )


def _tensors(state) -> list[torch.Tensor]:
    """Every tensor in a checkpoint's nested dicts, in a fixed order."""
    if isinstance(state, torch.Tensor):
        return [state]
    if isinstance(state, TensorDict):
        return [state.get(key) for key in sorted(state.keys(True, True), key=str)]
    if isinstance(state, dict):
        return [tensor for key in sorted(state, key=str) for tensor in _tensors(state[key])]
    return []


def test_vectorized_seeds_are_each_the_run_it_would_be_alone_until_the_first_update(tmp_path):
    """Three batches of random actions (96 frames, before init_random_frames): seed 4 of a run of seeds 3 and 4
    holds, bit for bit, the initial agent, the replay buffer and the RNG state of `rip-train seed=4` alone."""
    together, alone = tmp_path / "together", tmp_path / "alone"
    results = _run_side_by_side((together, ["seed=3", "train.vectorized_seeds=2", "train.max_frames=96"]),
                                (alone, ["seed=4", "train.max_frames=96"]))  # fmt: skip
    for result in results:
        assert result.returncode == 0, result.stderr[-3000:]
    ours, theirs = (checkpoint.load(path / "last.pt") for path in (together / "seed_4", alone))
    for counter in ("frames", "episodes", "updates", "recent_returns"):
        assert ours["progress"][counter] == theirs["progress"][counter], counter
    assert ours["progress"]["frames"] == 96
    for key in ("actor", "loss", "replay_buffer", "torch_rng"):
        pairs = list(zip(_tensors(ours[key]), _tensors(theirs[key]), strict=True))
        # the buffer's storage past its 96 transitions was never written
        pairs = [(a[:96], b[:96]) if key == "replay_buffer" and a.dim() else (a, b) for a, b in pairs]
        assert pairs and all(torch.equal(a, b) for a, b in pairs), key
    seed_config = OmegaConf.load(together / "seed_4" / ".hydra" / "config.yaml")
    assert seed_config.seed == 4 and seed_config.train.vectorized_seeds == 1
    summary = json.loads((together / "summary.json").read_text())
    assert sorted(summary["seeds"]) == ["3", "4"] and summary["seeds"]["3"]["frames"] == 96


def test_vectorized_seeds_learn_side_by_side_and_resume_as_one_run(tmp_path):
    """Two seeds past their first updates, then resumed with more frames: each seed's counters continue, it
    logs each step once, and its run directory is one that rip-eval loads and a single-seed resume continues."""
    first = _run(tmp_path, "seed=3", "train.vectorized_seeds=2", "train.max_frames=160")
    assert first.returncode == 0, first.stderr[-3000:]
    saved = {seed: checkpoint.load(tmp_path / f"seed_{seed}" / "last.pt") for seed in (3, 4)}
    assert saved[3]["progress"]["updates"] > 0
    assert not torch.equal(_tensors(saved[3]["actor"])[0], _tensors(saved[4]["actor"])[0])
    result = _run(tmp_path, f"resume={tmp_path}", "train.max_frames=224")
    assert result.returncode == 0, result.stderr[-3000:]
    env = make_env(compose_config(), batch_size=(2,))
    for seed in (3, 4):
        seed_dir = tmp_path / f"seed_{seed}"
        resumed = checkpoint.load(seed_dir / "last.pt")["progress"]
        assert resumed["frames"] == 224
        assert resumed["updates"] == saved[seed]["progress"]["updates"] + round(64 * TINY_UPDATES_PER_FRAME)
        for name, steps in _csv_steps(seed_dir).items():
            assert steps == sorted(set(steps)), f"{name}: {steps}"
        assert load_policy("checkpoint", seed_dir / "actor.pt", env) is not None
    alone = _run(tmp_path / "seed_4", "resume=" + str(tmp_path / "seed_4"), "train.max_frames=256")
    assert alone.returncode == 0, alone.stderr[-3000:]
    assert "seed 4, resuming at frame 224" in alone.stderr + alone.stdout


def test_multirun_sweeps_seeds_through_the_joblib_launcher(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "rip_torchrl.train", "-m", "seed=0,1", *TINY, "train.max_frames=128",
         f"hydra.sweep.dir={tmp_path}"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    assert "Joblib" in result.stdout + result.stderr
    for job in ("0", "1"):
        assert (tmp_path / job / "actor.pt").is_file()


def test_collector_compile_dynamics_compiles_the_training_envs_alone():
    cfg = compose_config([])
    assert make_training_env(cfg, num_envs=2, seed=0).base_env.compile_dynamics, "the default training env"
    assert not make_env(cfg, batch_size=(2,)).base_env.compile_dynamics, "the evaluation env keeps env.compile_dynamics"
    eager = compose_config(["collector.compile_dynamics=false"])
    assert not make_training_env(eager, num_envs=2, seed=0).base_env.compile_dynamics


def _prefixed(state: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    return {key[len(prefix) :]: value for key, value in state.items() if key.startswith(prefix)}


def _train_source_run(source: Path) -> None:
    result = _run(source, "train.max_frames=384")
    assert result.returncode == 0, result.stderr[-3000:]


@pytest.fixture(scope="module")
def source_run(tmp_path_factory) -> Path:
    """One finished 384-frame run that the init_from tests start from (they only read it)."""
    return built_once(tmp_path_factory, "init_from/source", _train_source_run)


def test_init_from_a_run_starts_a_new_run_from_every_piece_of_its_agent(tmp_path, source_run):
    source, tuned, with_buffer = source_run, tmp_path / "tuned", tmp_path / "with_buffer"
    # No update in the new runs (their first update would come after 10k frames): what they save is what they loaded.
    # Onto another plant, as a fine-tune onto an identified rig is; the source's actor has no zero-at-upright
    # fold, which qube_servo2's plant_training turns on, so the new run says so (the mismatch test shows the error).
    no_updates = (
        "train.max_frames=32",
        "collector.init_random_frames=10000",
        "plant=qube_servo2",
        "algo.actor_zero_at_upright=false",
    )
    result = _run(tuned, f"init_from={source}", *no_updates)
    assert result.returncode == 0, result.stderr[-3000:]
    before, after = checkpoint.load(source / "last.pt"), checkpoint.load(tuned / "last.pt")
    for key, value in before["loss"].items():  # both critics and their targets as trained
        if "actor_network_params." not in key:
            assert torch.equal(after["loss"][key], value), key
    for key, value in before["actor"].items():  # the actor and its target start from the averaged actor
        assert torch.equal(after["loss"][f"actor_network_params.{key}"], value), key
        assert torch.equal(after["loss"][f"target_actor_network_params.{key}"], value), key
    assert all(torch.equal(after["actor"][key], value) for key, value in before["actor"].items()), "averaged actor"
    assert after["actor_optimizer"]["state"][0]["step"] == before["actor_optimizer"]["state"][0]["step"]
    assert after["progress"]["frames"] == 32, "a new run: its own counters"
    assert len(after["replay_buffer"]["_storage"]["_storage"]["observation"]) >= 32
    assert OmegaConf.load(tuned / ".hydra" / "config.yaml").init_from == str(source)
    agent = checkpoint.load(source / "agent.pt")  # the whole agent without the buffer: what a release ships
    assert "replay_buffer" not in agent
    assert all(torch.equal(agent["loss"][key], value) for key, value in before["loss"].items())
    assert _run(with_buffer, f"init_from={source}", "init_from_replay_buffer=true", *no_updates).returncode == 0
    buffer = checkpoint.load(with_buffer / "last.pt")["replay_buffer"]
    assert int(buffer["_storage"]["_len"]) == int(before["replay_buffer"]["_storage"]["_len"]) + 32


def test_init_from_an_actor_file_loads_the_actor_and_fresh_critics(tmp_path, source_run):
    source, tuned = source_run, tmp_path / "tuned"
    result = _run(tuned, f"init_from={source / 'best.pt'}", "train.max_frames=32", "collector.init_random_frames=10000")
    assert result.returncode == 0, result.stderr[-3000:]
    best = checkpoint.load(source / "best.pt")["actor"]
    loaded = checkpoint.load(tuned / "last.pt")["loss"]
    for key, value in best.items():
        assert torch.equal(_prefixed(loaded, "actor_network_params.")[key], value), key
        assert torch.equal(_prefixed(loaded, "target_actor_network_params.")[key], value), key
    trained_critics = _prefixed(checkpoint.load(source / "last.pt")["loss"], "qvalue_network_params.")
    fresh_critics = _prefixed(loaded, "qvalue_network_params.")
    assert not all(torch.equal(fresh_critics[key], value) for key, value in trained_critics.items())


def test_the_anchor_keeps_a_fine_tuned_actor_near_the_one_it_started_from(tmp_path, source_run):
    source = source_run
    started_from = checkpoint.load(source / "agent.pt")["actor"]  # the averaged actor a fine-tune starts at
    observations = checkpoint.load(source / "last.pt")["replay_buffer"]["_storage"]["_storage"]["observation"]
    algo = build_dataclass(AlgoConfig, compose_config([]).algo, "algo")
    spec = make_env(compose_config([])).action_spec_unbatched

    def actions(weights: dict) -> torch.Tensor:
        actor = make_actor(algo, spec)
        actor.load_state_dict(weights)
        return actor.module(observations[:384]).detach()

    weights = (0.0, 1000.0)
    runs = {weight: tmp_path / f"anchor_{weight:g}" for weight in weights}
    results = _run_side_by_side(*(
        (run, [f"init_from={source}", f"algo.anchor_weight={weight}", "train.max_frames=512",
               "algo.actor_average_tau=1.0"])  # the saved actor is the trained one
        for weight, run in runs.items()
    ))  # fmt: skip
    drift = {}
    for (weight, run), result in zip(runs.items(), results, strict=True):
        assert result.returncode == 0, result.stderr[-3000:]
        drift[weight] = (actions(checkpoint.load(run / "actor.pt")["actor"]) - actions(started_from)).abs().mean()
    anchored = checkpoint.load(tmp_path / "anchor_1000" / "last.pt")
    assert all(torch.equal(anchored["anchor"][key], value) for key, value in started_from.items())
    assert (tmp_path / "anchor_1000" / "logs" / "scalars" / "train" / "loss_anchor.csv").is_file()
    assert drift[1000.0] < 0.2 * drift[0.0], drift


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["init_from={tmp}/nowhere"], "{tmp}/nowhere: no such checkpoint file"),
        (["init_from={tmp}"], "init_from = {tmp}: a directory without last.pt, agent.pt, best.pt"),
        (["init_from={tmp}/source", "algo.hidden_sizes=[32,32]"],
         "init_from = {tmp}/source/last.pt: its agent does not fit this run's algo"),
        (["init_from={tmp}/source", "algo.actor_zero_at_upright=true"],  # the actor's weights are the trunk's
         "init_from = {tmp}/source/last.pt: its agent does not fit this run's algo (another algo.hidden_sizes, "
         "algo.actor_zero_at_upright or algorithm?)"),
        (["+experiment=fine_tune"],  # the fine-tuning preset, which anchors the actor, without an agent to tune
         "algo.anchor_weight = 1.0: pulls the actor toward the one it started from, so it needs init_from="),
    ],
)  # fmt: skip
def test_init_from_a_missing_or_mismatched_agent_is_one_line(tmp_path, source_run, overrides, message):
    tmp = source_run.parent  # holds source/ and no agent of its own
    result = _run(tmp_path / "run", *(override.format(tmp=tmp) for override in overrides))
    assert result.returncode == 1
    assert result.stderr.strip().splitlines()[-1].startswith("rip-train: error: " + message.format(tmp=tmp))
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "run").exists()


def test_the_training_evaluation_scores_an_actor_as_rip_eval_does(tmp_path):
    """rip-train's evaluation (the averaged actor, seeded resets of the training's env) gives the success rate
    `rip-eval` gives the same actor on the same resets: one rule, held from the swing-up to the end."""
    best = selected_seed_run(REFERENCE_POLICY_DIR / "training_run") / "best.pt"
    env = make_env(compose_config(["env=sim2real"]), batch_size=(20,))
    eval_return, success = evaluate(env, load_policy("checkpoint", best, env).actor, seed=7)
    overrides = ["policy=checkpoint", f"path={best}", "env=sim2real", "episodes=20", "seed=7"]
    summary = rip_eval.evaluate(rip_eval.compose_eval_config([*overrides, *NO_PLOTS]), tmp_path)
    rate = summary["success"]["rate"]
    print(f"training evaluation: success {success:.2f}, return {eval_return:.1f}; rip-eval: {rate:.2f}")
    assert success == pytest.approx(rate)
    assert 0.5 < success < 1.0, "the reference fails a few realistic resets: both rules are exercised"


def test_the_training_evaluation_holds_every_plant_to_rip_evals_arm_travel():
    """rip-eval's success keeps the arm inside +-pi/3 (`arm_travel`, Table III) on every plant; qube_servo2's
    hardware allows 1.96 rad. A pendulum left still upright over an arm parked at 1.2 rad: a success inside the
    QUBE's travel, a failure by rip-eval's rule, so a failure for the training's evaluation too."""
    parked = ["plant=qube_servo2", "env=default", "env.reset.arm_angle=[1.2,1.2]", "env.reset.pendulum_angle=[0,0]"]
    env = make_env(compose_config(parked), batch_size=(2,))
    still = TensorDictModule(lambda observation: torch.zeros(*observation.shape[:-1], 1), ["observation"], ["action"])
    _, success = evaluate(env, still, seed=0)
    assert compose_config(parked).plant.arm.limit > 1.2
    assert success == 0.0


def test_edge_weighted_randomization_changes_the_training_envs_alone():
    cfg = compose_config(["collector.edge_weighted_randomization=true", "collector.compile_dynamics=false"])
    assert make_training_env(cfg, num_envs=2, seed=0).base_env.randomization.edge_weighted
    assert not make_env(cfg, batch_size=(2,)).base_env.randomization.edge_weighted, "evaluation: the uniform law"


def test_a_run_records_the_frames_of_its_first_evaluation_that_succeeded_every_time():
    from rip_torchrl.train import Progress

    progress = Progress()
    for frames, success_rate in ((10_000, 0.4), (20_000, 1.0), (30_000, 0.9), (40_000, 1.0)):
        progress.frames = frames
        progress.record_success(success_rate)
    assert progress.first_full_success_frames == 20_000
    assert progress.last_eval_success == 1.0


def test_a_default_run_goes_on_past_the_seeds_window_return_and_the_paper_preset_stops_there():
    """The window of 10 training episodes on randomized plants reads 500 while the realistic evaluation still
    rises (BENCHMARKS.md), so by default only the evaluation, max_episodes and max_frames stop a run."""
    from rip_torchrl.rl.settings import Settings
    from rip_torchrl.train import Progress, stop_reason

    progress = Progress(frames=100_000, episodes=200, recent_returns=[900.0] * 10)
    progress.record_success(0.9)
    default = Settings.from_config(compose_config())
    assert stop_reason(default, progress, False, Path("run")) == ""
    turned_on = Settings.from_config(compose_config(["train.stop_return=500"]))
    assert stop_reason(turned_on, progress, False, Path("run")).startswith("window mean return 900.0 >= 500")
    paper = Settings.from_config(compose_config(["+experiment=paper"]))
    assert stop_reason(paper, progress, False, Path("run")).startswith("window mean return 900.0 >= 860.0")
    progress.record_success(1.0)
    assert stop_reason(default, progress, False, Path("run")).startswith("evaluation success rate 1.00")


def test_a_sweep_runs_on_submitits_local_launcher_as_on_slurm(tmp_path):
    """The cluster path (README): `hydra/launcher=submitit_slurm` replaces the joblib launcher whole; its local
    twin runs the same job in a submitit subprocess here."""
    result = subprocess.run([sys.executable, "-m", "rip_torchrl.train", "-m", "hydra/launcher=submitit_local",
                             "hydra.launcher.timeout_min=10", "seed=0", *TINY, "train.max_frames=256",
                             f"hydra.sweep.dir={tmp_path / 'sweep'}"],
                            capture_output=True, text=True, timeout=600, cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    summary = json.loads((tmp_path / "sweep" / "0" / "summary.json").read_text())
    assert summary["frames"] >= 256 and summary["stop_reason"].startswith("reached max_frames")


def test_an_optuna_search_minimizes_the_frames_to_a_full_success(tmp_path):
    """`hydra/sweeper=optuna`: each trial's objective is rip-train's return value, the frames to its first
    evaluation at 100 % success, or twice train.max_frames for a trial that never got there (as here)."""
    result = subprocess.run([sys.executable, "-m", "rip_torchrl.train", "-m", "hydra/sweeper=optuna",
                             "hydra.sweeper.direction=minimize", "hydra.sweeper.n_trials=2", "hydra.sweeper.n_jobs=1",
                             "hydra.sweeper.sampler.seed=0", "optim.actor_lr=interval(1e-4,3e-3)", *TINY,
                             "train.max_frames=256", f"hydra.sweep.dir={tmp_path / 'sweep'}"],
                            capture_output=True, text=True, timeout=600, cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    best = OmegaConf.load(tmp_path / "sweep" / "optimization_results.yaml")
    assert best.best_value == 512.0, "no trial reached 100 %: the objective is 2 x train.max_frames"
    assert 1e-4 <= best.best_params["optim.actor_lr"] <= 3e-3
    for trial in ("0", "1"):
        summary = json.loads((tmp_path / "sweep" / trial / "summary.json").read_text())
        assert summary["first_full_success_frames"] is None
