"""A run directory kept whole: one run at a time, resumes cut the logs back to their checkpoint and refuse
overrides that change what it holds."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest
from omegaconf import OmegaConf

from rip_torchrl.rl.run_directory import RunDirectoryError, RunLock, check_resume_overrides, truncate_csv_logs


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
