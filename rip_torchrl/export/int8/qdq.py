"""The quantized actor as an ONNX QDQ graph (QuantizeLinear / DequantizeLinear around float layers), which
onnxruntime runs: the export's third check of the int8 model, beside the numpy reference and the C code."""

from __future__ import annotations

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from rip_torchrl.export.int8.scheme import CODE_DTYPES, QuantizedMLP

QDQ_INT16_OPSET = 21  # QuantizeLinear/DequantizeLinear on int16


def qdq_onnx(model: QuantizedMLP, opset: int, metadata: dict[str, str]) -> onnx.ModelProto:
    """The quantized graph in ONNX QDQ form: float in, float out, integer tensors between Quantize/Dequantize.

    It holds the same weight codes, int32 biases and activation scales as `model`; onnxruntime rounds
    QuantizeLinear half to even, saturates input codes at the int8/int16 limits (the integer model at
    +-(2^(input_bits-1) - 1)), computes the layers in float on dequantized values and applies float
    tanh, so its actions differ from `QuantizedMLP.act` by up to a few int8 steps. int16 tensors
    (inputs above 8 bits, a 16-bit first layer, int16 activations) need opset 21, which the file then declares.
    """
    wide = model.input_bits > 8 or model.activation_bits > 8 or any(layer.weight_bits > 8 for layer in model.layers)
    opset = max(opset, QDQ_INT16_OPSET) if wide else opset
    nodes: list[onnx.NodeProto] = []
    initializers: list[onnx.TensorProto] = []

    def constant(name: str, value: np.ndarray) -> str:
        initializers.append(numpy_helper.from_array(np.ascontiguousarray(value), name))
        return name

    inv_scale = constant("input_inv_scale", model.input_inv_scale.astype(np.float32))
    nodes.append(helper.make_node("Mul", ["observation", inv_scale], ["observation_scaled"]))
    unit = constant("unit_scale", np.asarray(1.0, dtype=np.float32))
    zero = constant("input_zero", np.asarray(0, dtype=np.int16 if model.input_bits > 8 else np.int8))
    nodes.append(helper.make_node("QuantizeLinear", ["observation_scaled", unit, zero], ["observation_q"]))
    nodes.append(helper.make_node("DequantizeLinear", ["observation_q", unit, zero], ["layer0_input"]))
    current = "layer0_input"
    for index, layer in enumerate(model.layers):
        out_features = layer.weight.shape[0]
        weight_scale = constant(f"layer{index}_weight_scale", layer.weight_scale.astype(np.float32))
        weight_zero = constant(f"layer{index}_weight_zero", np.zeros(out_features, dtype=layer.weight.dtype))
        weight_q = constant(f"layer{index}_weight_q", layer.weight)
        nodes.append(
            helper.make_node(
                "DequantizeLinear", [weight_q, weight_scale, weight_zero], [f"layer{index}_weight"], axis=0
            )
        )
        bias_scale = constant(f"layer{index}_bias_scale", (layer.input_scale * layer.weight_scale).astype(np.float32))
        bias_zero = constant(f"layer{index}_bias_zero", np.zeros(out_features, dtype=np.int32))
        bias_q = constant(f"layer{index}_bias_q", layer.bias)
        nodes.append(
            helper.make_node("DequantizeLinear", [bias_q, bias_scale, bias_zero], [f"layer{index}_bias"], axis=0)
        )
        nodes.append(
            helper.make_node(
                "Gemm", [current, f"layer{index}_weight", f"layer{index}_bias"], [f"layer{index}_linear"], transB=1
            )
        )
        if layer.output_scale is None:
            nodes.append(helper.make_node("Tanh", [f"layer{index}_linear"], ["action"]))
            continue
        nodes.append(helper.make_node("Relu", [f"layer{index}_linear"], [f"layer{index}_relu"]))
        scale = constant(f"layer{index}_output_scale", np.asarray(layer.output_scale, dtype=np.float32))
        zero_point = constant(
            f"layer{index}_output_zero",
            np.asarray(layer.output_zero_point, dtype=CODE_DTYPES[model.activation_bits]),
        )
        nodes.append(helper.make_node("QuantizeLinear", [f"layer{index}_relu", scale, zero_point], [f"layer{index}_q"]))
        current = f"layer{index + 1}_input"
        nodes.append(helper.make_node("DequantizeLinear", [f"layer{index}_q", scale, zero_point], [current]))
    in_features, out_features = model.layer_sizes[0], model.layer_sizes[-1]
    graph = helper.make_graph(
        nodes,
        "rip_policy_int8_qdq",
        [helper.make_tensor_value_info("observation", TensorProto.FLOAT, ["N", in_features])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["N", out_features])],
        initializer=initializers,
    )
    proto = helper.make_model(graph, opset_imports=[helper.make_opsetid("", opset)], producer_name="rip-export")
    proto.ir_version = min(proto.ir_version, 10)  # onnxruntime releases lag the newest IR version
    helper.set_model_props(proto, metadata)
    onnx.checker.check_model(proto, full_check=True)
    return proto
