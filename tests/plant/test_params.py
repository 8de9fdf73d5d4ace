"""Plant files: the shipped ones load, bad ones fail with the key and the file named."""

import math
from pathlib import Path

import pytest
import yaml

from rip_torchrl.plant.params import PLANT_CONFIG_DIR, PlantConfigError, load_plant


@pytest.mark.parametrize("name", ["seed_rip", "qube_servo2"])
def test_shipped_plants_load(name):
    plant = load_plant(name)
    assert plant.name == name
    assert plant.arm.limit > 0 and plant.motor.max_voltage > 0


def test_seed_plant_keeps_table_one(seed_plant):
    assert seed_plant.g == 9.8665
    assert seed_plant.pendulum.mass == 0.05138
    assert seed_plant.motor.inductance == 0.2509
    assert seed_plant.motor.resistance == 6.8357
    assert seed_plant.motor.max_voltage == 24.0
    assert seed_plant.arm.limit == pytest.approx(math.pi / 3)
    assert seed_plant.electrical_time_constant == pytest.approx(0.0367, abs=1e-4)


def _write(tmp_path: Path, mutate) -> Path:
    data = yaml.safe_load((PLANT_CONFIG_DIR / "seed_rip.yaml").read_text())
    mutate(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d["pendulum"].pop("mass"), "missing key 'pendulum.mass'"),
        (lambda d: d.pop("motor"), "missing key 'motor'"),
        (lambda d: d["pendulum"].update(mass=-0.1), "'pendulum.mass' = -0.1 must be >= 0"),
        (lambda d: d["motor"].update(resistance=float("nan")), "'motor.resistance' = nan is not finite"),
        (lambda d: d["arm"].update(length=float("inf")), "'arm.length' = inf is not finite"),
        (lambda d: d["arm"].update(damping="low"), "'arm.damping' = 'low' is not a number"),
        (lambda d: d["pendulum"].update(com=1.0), "'pendulum.com' = 1.0 lies beyond"),
        (lambda d: d["motor"].update(max_voltage=0.0), "'motor.max_voltage' = 0.0 must be > 0"),
    ],
)
def test_bad_plant_file_names_key_and_file(tmp_path, mutate, message):
    path = _write(tmp_path, mutate)
    with pytest.raises(PlantConfigError) as error:
        load_plant(path)
    assert message in str(error.value)
    assert str(path) in str(error.value)


def test_extra_keys_are_allowed(tmp_path):
    path = _write(tmp_path, lambda d: d.update(notes="measured on rig 2") or d["arm"].update(colour="red"))
    assert load_plant(path).name == "seed_rip"


def test_unknown_plant_name_lists_shipped_plants():
    with pytest.raises(PlantConfigError, match="seed_rip"):
        load_plant("no_such_plant")
