import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import built_once
from tests.rl.test_train import TINY


def run_eval(run_dir: Path, *overrides: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """`rip-eval` through its real CLI (`python -m` so the test venv's interpreter runs it)."""
    command = [sys.executable, "-m", "rip_torchrl.evaluation.cli", f"hydra.run.dir={run_dir}", *overrides]
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout)


def _train_tiny_run(run_dir: Path, *overrides: str) -> None:
    command = [sys.executable, "-m", "rip_torchrl.train", *TINY, "train.max_frames=384", "env.episode_time=0.25",
               f"hydra.run.dir={run_dir}", *overrides]  # fmt: skip
    result = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]


@pytest.fixture(scope="session")
def tiny_training_run(tmp_path_factory) -> Path:
    """A finished `rip-train` run of 384 frames on 0.25 s episodes, so it logs episode returns (tests copy what
    they change)."""
    return built_once(tmp_path_factory, "tiny_training_run", _train_tiny_run)


@pytest.fixture(scope="session")
def tiny_zero_at_upright_run(tmp_path_factory) -> Path:
    """The same run with the actor that outputs 0 V at the goal (`algo.actor_zero_at_upright`)."""
    return built_once(
        tmp_path_factory,
        "tiny_zero_at_upright_run",
        lambda run_dir: _train_tiny_run(run_dir, "algo.actor_zero_at_upright=true"),
    )
