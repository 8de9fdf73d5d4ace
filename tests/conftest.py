import pytest
import torch

from rip_torchrl.plant.params import PlantParams, load_plant


@pytest.fixture(scope="session")
def seed_plant() -> PlantParams:
    return load_plant("seed_rip")


@pytest.fixture(scope="session")
def qube_plant() -> PlantParams:
    return load_plant("qube_servo2")


@pytest.fixture(autouse=True)
def _deterministic_torch():
    torch.manual_seed(0)
