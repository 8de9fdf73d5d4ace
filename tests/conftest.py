import os
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
import torch
from filelock import FileLock

from rip_torchrl.plant.params import PlantParams, load_plant

if os.environ.get("PYTEST_XDIST_WORKER"):
    # make test runs a worker per core (two here): one torch thread each (torch's small ops slow
    # down many times over when two processes each take two); the CLIs the tests start take one already.
    torch.set_num_threads(1)


def built_once(tmp_path_factory: pytest.TempPathFactory, name: str, build: Callable[[Path], None]) -> Path:
    """Directory `name`, filled by `build(path)` once per test session and shared by make test's xdist workers
    (a session fixture is per worker: each would train its own copy of the same run). Only for what its tests
    read and never change."""
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # the session's directory, above every worker's own
    path = root / name
    path.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(f"{path}.lock"):
        if not (path / ".built").is_file():
            shutil.rmtree(path, ignore_errors=True)  # a build that failed half-way
            build(path)
            (path / ".built").touch()
    return path


@pytest.fixture(scope="session")
def seed_plant() -> PlantParams:
    return load_plant("seed_rip")


@pytest.fixture(scope="session")
def qube_plant() -> PlantParams:
    return load_plant("qube_servo2")


@pytest.fixture(autouse=True)
def _deterministic_torch():
    torch.manual_seed(0)
