"""actor.onnx: one checked file with the contract of INTERFACES.md, and onnxruntime agrees with PyTorch."""

import numpy as np
import onnx
import pytest

from rip_torchrl.export.runtime import OnnxActor
from rip_torchrl.interface.observation import OBSERVATION_KEYS
from rip_torchrl.plant.params import load_plant


@pytest.fixture(scope="module")
def model(exported) -> onnx.ModelProto:
    return onnx.load(exported / "actor.onnx")


def test_checker_accepts_a_single_file_with_opset_17_or_newer(exported, model):
    onnx.checker.check_model(str(exported / "actor.onnx"), full_check=True)
    assert not [p for p in exported.iterdir() if p.suffix == ".data"], "weights must be inside actor.onnx"
    assert all(not init.external_data for init in model.graph.initializer)
    opset = {entry.domain: entry.version for entry in model.opset_import}[""]
    assert opset >= 17, f"opset {opset}"


def test_observation_in_action_out_float32_with_dynamic_batch(model):
    (graph_input,), (graph_output,) = model.graph.input, model.graph.output
    assert (graph_input.name, graph_output.name) == ("observation", "action")
    for value, width in ((graph_input, 7), (graph_output, 1)):
        tensor = value.type.tensor_type
        assert tensor.elem_type == onnx.TensorProto.FLOAT
        batch, features = tensor.shape.dim
        assert batch.dim_param and not batch.dim_value, "batch dimension must be symbolic"
        assert features.dim_value == width


def test_metadata_names_plant_period_order_scale_and_source(exported, model, actor_checkpoint):
    metadata = {prop.key: prop.value for prop in model.metadata_props}
    plant = load_plant("seed_rip")
    assert metadata["plant"] == "seed_rip"
    assert float(metadata["period_s"]) == 0.005
    assert metadata["observation_order"].split(",") == list(OBSERVATION_KEYS)
    assert float(metadata["voltage_scale"]) == plant.motor.max_voltage
    assert metadata["source_checkpoint"].endswith(str(actor_checkpoint.name))
    assert len(metadata["checkpoint_sha256"]) == 64 and len(metadata["config_hash"]) == 64
    assert OnnxActor(exported / "actor.onnx").metadata == metadata


def test_onnxruntime_matches_pytorch_on_closed_loop_observations(exported, closed_loop_obs, torch_actions):
    actions = OnnxActor(exported / "actor.onnx")(closed_loop_obs)
    assert actions.shape == (len(closed_loop_obs), 1) and actions.dtype == np.float32
    difference = float(np.abs(actions - torch_actions).max())
    print(f"onnxruntime vs PyTorch on {len(closed_loop_obs)} closed-loop observations: max |diff| = {difference:.3g}")
    assert difference <= 1e-5, f"max |onnx - torch| = {difference}"


def test_any_batch_size_runs(exported, closed_loop_obs, torch_actions):
    actor = OnnxActor(exported / "actor.onnx")
    np.testing.assert_allclose(actor(closed_loop_obs[:1]), torch_actions[:1], atol=1e-5)
    np.testing.assert_allclose(actor(closed_loop_obs[:333]), torch_actions[:333], atol=1e-5)


def test_a_wrong_observation_shape_is_refused_with_its_shape(exported):
    with pytest.raises(ValueError, match=r"float32 \[N, 7\], got shape \[4, 6\]"):
        OnnxActor(exported / "actor.onnx")(np.zeros((4, 6), np.float32))
