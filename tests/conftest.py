import os

import pytest
import torch

from rip_torchrl.plant.params import PlantParams, load_plant

if os.environ.get("PYTEST_XDIST_WORKER"):
    # make test runs a worker per core (two here): one torch thread each (torch's small ops slow
    # down many times over when two processes each take two); the CLIs the tests start take one already.
    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def seed_plant() -> PlantParams:
    return load_plant("seed_rip")


@pytest.fixture(scope="session")
def qube_plant() -> PlantParams:
    return load_plant("qube_servo2")


@pytest.fixture(autouse=True)
def _deterministic_torch():
    torch.manual_seed(0)
