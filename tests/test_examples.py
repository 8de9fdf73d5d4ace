"""The examples run as documented (short runs: they train, they do not have to learn here)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import torch

EXAMPLES = Path(__file__).parents[1] / "examples"


def test_the_cleanrl_style_td3_trains_on_the_gymnasium_adapter_and_writes_its_actor(tmp_path):
    command = [sys.executable, str(EXAMPLES / "cleanrl_td3.py"), "--total-timesteps", "600", "--learning-starts",
               "300", "--out", str(tmp_path / "run")]  # fmt: skip
    result = subprocess.run(command, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "600 steps in" in result.stdout
    state = torch.load(tmp_path / "run" / "actor.pt", weights_only=True)
    assert state["0.0.weight"].shape == (64, 7)  # the seed's 7-value observation into 64 ReLU units


def test_the_stable_baselines3_td3_trains_on_the_gymnasium_adapter_and_writes_its_model(tmp_path):
    command = [sys.executable, str(EXAMPLES / "sb3_td3.py"), "--total-timesteps", "600", "--learning-starts", "300",
               "--eval-episodes", "1", "--out", str(tmp_path / "run")]  # fmt: skip
    result = subprocess.run(command, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "600 steps in" in result.stdout and "deterministic return over 1 episodes" in result.stdout
    assert (tmp_path / "run" / "td3.zip").is_file()
    state = torch.load(tmp_path / "run" / "actor.pt", weights_only=True)
    assert state["0.weight"].shape == (64, 7)  # SB3's actor: the seed's 7-value observation into 64 ReLU units
