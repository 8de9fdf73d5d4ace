"""The residual search's replay (benchmarks/feasibility.py): a replayed failure flies its own plant."""

import sys
from pathlib import Path

import torch

from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.plant.dynamics import Coefficients

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from feasibility import Failures, replica_env


def test_a_replayed_fast_motor_runs_the_quasi_static_motor_model_its_episode_ran():
    cfg = compose_config(["env=sim2real", "plant.motor.inductance=0.0025"])  # L/R 0.37 ms, below a substep
    env = make_env(cfg, batch_size=(4,), seed=0)
    env.reset()
    base = env.base_env
    rows = torch.arange(2)
    failures = Failures(
        rows=rows,
        initial=torch.zeros(2, 5),  # hanging at rest
        coefficients=Coefficients(*(value[rows] for value in base.coefficients)),
        latency=base.latency_per_episode[rows],
        offsets=torch.zeros(2, 1),
    )
    assert base.simulator.terms(failures.coefficients).quasi_static is True
    replica = replica_env(compose_config(["env=sim2real"]), env, failures, copies=2)  # Table I's slow nominal
    replica.reset()
    assert replica.base_env.step_terms.quasi_static is True
