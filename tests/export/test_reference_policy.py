"""The shipped reference policy in `export/reference/` (INTERFACES.md): complete, current, and it swings up.

`make reference` (train, export, eval) writes these files; until they are shipped the tests skip.
"""

import json
import re

import pytest

from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.evaluation.policies import ArrayPolicy
from rip_torchrl.export.rollouts import closed_loop_summary
from rip_torchrl.export.runtime import CActor, OnnxActor
from rip_torchrl.plant.params import load_plant
from rip_torchrl.resources import REFERENCE_POLICY_DIR

REFERENCE = REFERENCE_POLICY_DIR
REALISTIC_SUCCESS_FLOOR = 0.90  # measured on these 20 resets (onnx and q8) when the reference was shipped; goal 0.99
SHIPPED = ("actor.onnx", "rip_policy.h", "rip_policy_f32.c", "rip_policy_q8.c", "manifest.json")

pytestmark = pytest.mark.skipif(
    not (REFERENCE / "actor.onnx").is_file(), reason=f"{REFERENCE}/actor.onnx is not shipped yet (make reference)"
)


def test_reference_holds_every_file_and_its_export_checks_passed():
    missing = [name for name in SHIPPED if not (REFERENCE / name).is_file()]
    assert not missing, f"export/reference/ lacks {missing}"
    manifest = json.loads((REFERENCE / "manifest.json").read_text())
    assert manifest["source"]["plant"] == "seed_rip"
    failed = [check for check in manifest["checks"] if not check["passed"]]
    assert not failed, failed


def test_reference_constants_match_the_plant_file():
    header = (REFERENCE / "rip_policy.h").read_text()
    scale = float(re.search(r"#define RIP_POLICY_VOLTAGE_SCALE (\S+)f", header).group(1))
    assert scale == load_plant("seed_rip").motor.max_voltage, "regenerate export/reference (make reference)"
    assert float(OnnxActor(REFERENCE / "actor.onnx").metadata["voltage_scale"]) == scale


def _success_rate(variant: str, env_preset: str) -> dict:
    actor = OnnxActor(REFERENCE / variant) if variant.endswith(".onnx") else CActor(REFERENCE / variant)
    env = make_env(compose_config(["plant=seed_rip", f"env={env_preset}"]), batch_size=(20,), seed=0)
    summary = closed_loop_summary(env, ArrayPolicy(actor, variant), seed=0)
    print(f"reference {variant} on env={env_preset}: {summary}")
    return summary


@pytest.mark.parametrize("variant", ["actor.onnx", "rip_policy_q8.c"])
def test_reference_policy_succeeds_on_20_seeded_resets_with_ideal_sensors(variant):
    summary = _success_rate(variant, "default")
    assert summary["success_rate"] == 1.0, summary


@pytest.mark.parametrize("variant", ["actor.onnx", "rip_policy_q8.c"])
def test_reference_policy_on_20_resets_of_the_realistic_model(variant):
    """The goal is >= 99 % on the realistic model (env=sim2real); the shipped reference is not there yet
    (export/reference/README.md has its measured rate over 100 resets). This holds it to what it does."""
    summary = _success_rate(variant, "sim2real")
    assert summary["success_rate"] >= REALISTIC_SUCCESS_FLOOR, summary
