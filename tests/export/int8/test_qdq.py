"""The QDQ ONNX form (`export/int8/qdq.py`): the same integer tensors, run by onnxruntime."""

import numpy as np
import onnx

from rip_torchrl.export.runtime import Int8Actor, OnnxActor


def test_qdq_onnx_holds_the_same_int8_tensors_and_runs_close_to_the_integer_model(exported, closed_loop_obs):
    model = onnx.load(exported / "actor_int8_qdq.onnx")
    onnx.checker.check_model(model, full_check=True)
    weights = {init.name: onnx.numpy_helper.to_array(init) for init in model.graph.initializer}
    reference = Int8Actor(exported).model
    for index, layer in enumerate(reference.layers):
        assert np.array_equal(weights[f"layer{index}_weight_q"], layer.weight)
        assert np.array_equal(weights[f"layer{index}_bias_q"], layer.bias)
    qdq = OnnxActor(exported / "actor_int8_qdq.onnx")(closed_loop_obs)
    difference = np.abs(qdq - reference.act(closed_loop_obs))
    print(f"QDQ ONNX vs integer reference: max {difference.max():.4f}")
    assert float(np.percentile(difference, 99)) <= 0.01, "QDQ rounding should differ by a few int8 steps at most"
