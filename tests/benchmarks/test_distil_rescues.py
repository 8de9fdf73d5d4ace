"""The rescue distillation (benchmarks/distil_rescues.py) flies an actor on the plant its run trained on."""

import subprocess
import sys
from pathlib import Path

from omegaconf import OmegaConf

from rip_torchrl.config import compose_config

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from distil_rescues import env_config


def test_an_actor_of_a_qube_run_is_distilled_on_the_qube(tmp_path):
    run = tmp_path / "run"
    (run / ".hydra").mkdir(parents=True)
    OmegaConf.save(compose_config(["plant=qube_servo2"]), run / ".hydra" / "config.yaml")
    cfg = env_config("stress", run / "best.pt")
    assert cfg.plant.name == "qube_servo2" and cfg.env.action_delay == compose_config(["env=stress"]).env.action_delay
    assert env_config("sim2real", tmp_path / "elsewhere" / "best.pt").plant.name == "seed_rip"


def test_fewer_than_one_round_is_one_line_before_anything_runs(tmp_path):
    script = Path(__file__).resolve().parents[2] / "benchmarks" / "distil_rescues.py"
    result = subprocess.run([sys.executable, str(script), "--path", str(tmp_path / "best.pt"), "--rounds", "0"],
                            capture_output=True, text=True, timeout=120)  # fmt: skip
    assert result.returncode != 0 and "Traceback" not in result.stderr, result.stderr
    assert "distil_rescues.py: error: --rounds = 0: must be >= 1" in result.stderr, result.stderr
