"""A run directory kept whole: one run at a time, resumes cut the logs back to their checkpoint and refuse
overrides that change what it holds."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest
from omegaconf import OmegaConf

from rip_torchrl.config import compose_config
from rip_torchrl.plant.params import PlantConfigError
from rip_torchrl.rl.run_directory import (
    RunDirectoryError,
    RunLock,
    adopt_the_trained_plant,
    check_resume_overrides,
    truncate_csv_logs,
)


def test_a_live_owner_keeps_the_directory_and_a_dead_one_does_not(tmp_path):
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / ".lock").write_text(f"{sleeper.pid}\n")
        with pytest.raises(RunDirectoryError, match=f"in use by another run \\(pid {sleeper.pid}\\)"):
            RunLock(tmp_path).__enter__()
    finally:
        sleeper.kill()
        sleeper.wait()
    with RunLock(tmp_path):  # the owner is gone: its lock is stale
        assert (tmp_path / ".lock").read_text().strip() == str(os.getpid())
    assert not (tmp_path / ".lock").exists()


def test_logs_are_cut_back_to_the_checkpoint_frame(tmp_path):
    log = tmp_path / "scalars" / "train" / "fps.csv"
    log.parent.mkdir(parents=True)
    log.write_text("64,1.0\n128,2.0\n192,3.0\n256,4.0\n")
    assert truncate_csv_logs(tmp_path, 128) == 2
    assert log.read_text() == "64,1.0\n128,2.0\n"


REFUSED = ["algo=ddpg", "plant=qube_servo2", "algo.hidden_sizes=[32,32]", "+env.latency=[0,0]",
           "replay_buffer.capacity=10",
           "seed=3"]  # fmt: skip
ALLOWED = ["train.max_frames=450000", "train.eval_every_frames=5000", "algo.exploration_sigma=0.15",
           "optim.actor_lr=1e-4", "logger.log_every_frames=1"]  # fmt: skip


SAVED = OmegaConf.create({"seed": 0, "algo": {"name": "td3", "hidden_sizes": [64, 64]},
                          "env": {"latency": [0.0, 0.005]}, "replay_buffer": {"capacity": 10000}})  # fmt: skip
CHOICES = {"algo": "td3", "plant": "seed_rip", "env": "sim2real"}


@pytest.mark.parametrize("override", REFUSED)
def test_a_resume_refuses_overrides_that_change_the_checkpoint(tmp_path, override):
    expected = re.escape(f"'{override}' changes what its checkpoint was trained with")
    with pytest.raises(RunDirectoryError, match=expected):
        check_resume_overrides(tmp_path, [override], SAVED, CHOICES)


def test_a_resume_may_change_length_evaluation_logging_and_exploration_and_repeat_its_own_values(tmp_path):
    repeated = ["algo=td3", "plant=seed_rip", "algo.hidden_sizes=[64,64]", "replay_buffer.capacity=10000", "seed=0"]
    check_resume_overrides(tmp_path, ALLOWED + repeated, SAVED, CHOICES)


def qube_run(run_dir):
    (run_dir / ".hydra").mkdir(parents=True)
    OmegaConf.save(compose_config(["plant=qube_servo2"]), run_dir / ".hydra" / "config.yaml")
    (run_dir / "best.pt").write_bytes(b"")
    return run_dir


@pytest.mark.parametrize("checkpoint", ["", "best.pt"])
def test_evaluating_or_exporting_a_run_takes_the_plant_it_trained_on(tmp_path, checkpoint):
    run = qube_run(tmp_path / "run")
    cfg = compose_config()  # rip-eval / rip-export's default plant: seed_rip
    note = adopt_the_trained_plant(cfg, run / checkpoint, overrides=["policy=checkpoint", f"path={run}"])
    assert cfg.plant.name == "qube_servo2"
    assert OmegaConf.to_container(cfg.plant) == OmegaConf.to_container(compose_config(["plant=qube_servo2"]).plant)
    assert note == f"plant 'qube_servo2': the one the run trained on ({run / '.hydra' / 'config.yaml'})"


def test_a_plant_named_on_the_command_line_is_kept(tmp_path):
    run = qube_run(tmp_path / "run")
    cfg = compose_config(["plant=seed_rip"])
    assert adopt_the_trained_plant(cfg, run, overrides=["plant=seed_rip"]) is None
    assert cfg.plant.name == "seed_rip"


def test_a_plant_value_on_the_command_line_changes_the_trained_plant(tmp_path):
    # `rip-eval path=<a qube_servo2 run> plant.motor.inductance=0.005` flies the QUBE with a 5 mH motor, not
    # seed_rip with one.
    run = qube_run(tmp_path / "run")
    overrides = ["plant.motor.inductance=0.005", "++plant.pendulum.damping=0.0001"]
    cfg = compose_config(overrides)
    note = adopt_the_trained_plant(cfg, run, overrides=["policy=checkpoint", *overrides])
    expected = compose_config(["plant=qube_servo2", *overrides]).plant
    assert OmegaConf.to_container(cfg.plant) == OmegaConf.to_container(expected)
    assert cfg.plant.name == "qube_servo2"
    assert (cfg.plant.motor.inductance, cfg.plant.pendulum.damping) == (0.005, 0.0001)
    assert note == (
        f"plant 'qube_servo2': the one the run trained on ({run / '.hydra' / 'config.yaml'}), "
        "with the command line's plant.motor.inductance, plant.pendulum.damping"
    )


def test_a_bad_plant_value_on_the_command_line_names_the_run_and_the_key(tmp_path):
    run = qube_run(tmp_path / "run")
    cfg = compose_config(["plant.motor.inductance=-1"])
    expected = (f"{run / '.hydra' / 'config.yaml'}, with the command line's plant.motor.inductance: "
                "key 'motor.inductance' = -1.0 must be >= 0.0")  # fmt: skip
    with pytest.raises(PlantConfigError, match=re.escape(expected)):
        adopt_the_trained_plant(cfg, run, overrides=["plant.motor.inductance=-1"])


def test_a_checkpoint_outside_a_run_directory_keeps_the_config_plant(tmp_path):
    (tmp_path / "actor.pt").write_bytes(b"")
    cfg = compose_config()
    assert adopt_the_trained_plant(cfg, tmp_path / "actor.pt", overrides=[]) is None
    assert cfg.plant.name == "seed_rip"
