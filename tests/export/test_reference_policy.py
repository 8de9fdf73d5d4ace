"""The shipped reference policies (INTERFACES.md): `export/reference/` for seed_rip and
`export/reference_qube_servo2/`, each complete, current, and it swings up.

`make reference` (REFERENCE_PLANT=<plant>: train, select, export, eval) writes these files; until a plant's
are shipped its tests skip.
"""

import json

import pytest

from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.evaluation.policies import ArrayPolicy
from rip_torchrl.export.rollouts import closed_loop_summary
from rip_torchrl.export.runtime import CActor, OnnxActor
from rip_torchrl.interface.manifest import header_defines
from rip_torchrl.plant.params import load_plant
from rip_torchrl.resources import reference_policy_dir

# Per plant, the lower of the realistic-model success rates measured on these 20 resets (onnx, q8) when its
# reference was shipped: qube_servo2 holds all 20 with both; the goal is 0.99 for both.
# seed_rip: 17 of these 20 resets through the int8 C policy since env=sim2real draws the encoders' count phases
# (18 before; 86-87 % over 100 resets either way, export/reference/README.md)
REALISTIC_SUCCESS_FLOOR = {"seed_rip": 0.85, "qube_servo2": 1.0}
SHIPPED = ("actor.onnx", "rip_policy.h", "rip_policy_f32.c", "rip_policy_q8.c", "manifest.json")


def _shipped(plant: str):
    directory = reference_policy_dir(plant)
    return pytest.param(
        plant,
        marks=pytest.mark.skipif(
            not (directory / "actor.onnx").is_file(), reason=f"{directory}/actor.onnx is not shipped yet"
        ),
    )


PLANTS = [_shipped(plant) for plant in REALISTIC_SUCCESS_FLOOR]


@pytest.mark.parametrize("plant", PLANTS)
def test_reference_holds_every_file_and_its_export_checks_passed(plant):
    reference = reference_policy_dir(plant)
    missing = [name for name in SHIPPED if not (reference / name).is_file()]
    assert not missing, f"{reference} lacks {missing}"
    manifest = json.loads((reference / "manifest.json").read_text())
    assert manifest["source"]["plant"] == plant
    failed = [check for check in manifest["checks"] if not check["passed"]]
    assert not failed, failed


@pytest.mark.parametrize("plant", PLANTS)
def test_reference_constants_match_the_plant_file(plant):
    reference = reference_policy_dir(plant)
    header = (reference / "rip_policy.h").read_text()
    scale = float(header_defines(header)["RIP_POLICY_VOLTAGE_SCALE"].rstrip("f"))
    assert scale == load_plant(plant).motor.max_voltage, f"regenerate {reference} (make reference)"
    assert float(OnnxActor(reference / "actor.onnx").metadata["voltage_scale"]) == scale


def _success_rate(plant: str, variant: str, env_preset: str) -> dict:
    reference = reference_policy_dir(plant)
    actor = OnnxActor(reference / variant) if variant.endswith(".onnx") else CActor(reference / variant)
    env = make_env(compose_config([f"plant={plant}", f"env={env_preset}"]), batch_size=(20,), seed=0)
    summary = closed_loop_summary(env, ArrayPolicy(actor, variant), seed=0)
    print(f"{plant} reference {variant} on env={env_preset}: {summary}")
    return summary


@pytest.mark.parametrize("variant", ["actor.onnx", "rip_policy_q8.c"])
@pytest.mark.parametrize("plant", PLANTS)
def test_reference_policy_succeeds_on_20_seeded_resets_with_ideal_sensors(plant, variant):
    summary = _success_rate(plant, variant, "default")
    assert summary["success_rate"] == 1.0, summary


@pytest.mark.parametrize("variant", ["actor.onnx", "rip_policy_q8.c"])
@pytest.mark.parametrize("plant", PLANTS)
def test_reference_policy_on_20_resets_of_the_realistic_model(plant, variant):
    """The goal is >= 99 % on the realistic model (env=sim2real); the seed_rip reference is not there yet
    (its README has its measured rate over 100 resets). This holds each to what it does."""
    summary = _success_rate(plant, variant, "sim2real")
    assert summary["success_rate"] >= REALISTIC_SUCCESS_FLOOR[plant], summary
