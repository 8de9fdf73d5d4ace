"""`rip-export`: one trained actor -> `actor.onnx`, an int8 model, C sources and a manifest.

Modules, in pipeline order: `source` (the actor from a rip-train checkpoint),
`rollouts` (closed-loop observations and success metrics), `onnx_export`
(float ONNX with metadata), `quantize` (int8 post-training quantization, the
numpy integer reference and its QDQ ONNX form), `c_codegen` (`rip_policy.h`,
`rip_policy_f32.c`, `rip_policy_q8.c`), `toolchain` (host and Cortex-M4
compilers, flash/RAM), `runtime` (`OnnxActor`, `Int8Actor`, `CActor`), `cli`.
"""

from rip_torchrl.export.runtime import CActor, Int8Actor, OnnxActor

__all__ = ["CActor", "Int8Actor", "OnnxActor"]
