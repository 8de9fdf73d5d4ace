"""Int8 post-training quantization of the actor: `scheme` (the model and its integer arithmetic),
`calibration` (choosing its codes), `qdq` (its ONNX QDQ form)."""
