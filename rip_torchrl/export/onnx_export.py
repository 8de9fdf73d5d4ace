"""The float actor as one ONNX file: `observation` float32 [N, 7] -> `action` float32 [N, 1], with metadata."""

from __future__ import annotations

import contextlib
import io
import logging
import warnings

import onnx
import torch
from onnx import helper
from torch import nn

from rip_torchrl.interface.observation import OBSERVATION_DIM

MIN_OPSET = 17


def export_float_onnx(network: nn.Module, opset: int, metadata: dict[str, str]) -> onnx.ModelProto:
    """torch.onnx (dynamo) export of `network`, dynamic batch, weights inside the file, checked by onnx.checker."""
    if opset < MIN_OPSET:
        raise ValueError(f"opset = {opset}: must be >= {MIN_OPSET}")
    network = network.eval()
    example = torch.zeros(2, OBSERVATION_DIM)
    exporter_logs = [logging.getLogger(name) for name in ("torch.onnx", "onnxscript", "onnx_ir")]
    levels = [log.level for log in exporter_logs]
    for log in exporter_logs:
        log.setLevel(logging.ERROR)
    # The exporter reports optional torchvision ops, pytree internals and its optimizer passes, none of which
    # concern this graph; onnx.checker below is the check that counts.
    try:
        with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore", FutureWarning)
            program = torch.onnx.export(
                network,
                (example,),
                dynamo=True,
                input_names=["observation"],
                output_names=["action"],
                dynamic_shapes=({0: torch.export.Dim("N")},),
                opset_version=opset,
                external_data=False,
                optimize=True,
                verbose=False,
            )
    finally:
        for log, level in zip(exporter_logs, levels, strict=True):
            log.setLevel(level)
    proto = program.model_proto
    helper.set_model_props(proto, metadata)
    onnx.checker.check_model(proto, full_check=True)
    return proto
