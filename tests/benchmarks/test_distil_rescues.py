"""The rescue distillation (benchmarks/distil_rescues.py) flies an actor on the plant its run trained on."""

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
