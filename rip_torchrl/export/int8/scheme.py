"""The int8 scheme of the exported actor (CMSIS-NN's and TFLite Micro's): the quantized model, its file form
and the integer arithmetic the C code repeats bit for bit (`calibration.py` chooses the codes, `qdq.py`
writes the model as QDQ ONNX).

The scheme, layer by layer (`docs/export.md` has the derivation and the measurements behind the choices):

- Input: each observation feature j is quantized symmetrically on its own scale,
  ``q_j = clamp(round_half_away(x_j * input_inv_scale_j), -Q, Q)`` with Q = 2^(input_bits - 1) - 1,
  the scale calibrated from the largest |x_j| seen in closed-loop rollouts and folded into the first
  layer's weight columns (velocities of tens of rad/s and sines of magnitude 1 share no common scale).
- Weights: symmetric per output channel (zero point 0, range +-(2^(bits-1) - 1)): int8 for the
  hidden layers, `first_layer_weight_bits` (16 by default) for the first layer, which carries the
  observation's wide dynamic range, and for the last one (`last_layer_weight_bits`, by default the
  same): a single output neuron with a large gain, where int8 weights cost as much action error as
  all the hidden ones. Biases int32 on the accumulator's scale ``input_scale * weight_scale[o]``.
  A row's scale is ``max |w| / (2^(bits-1) - 1)`` unless the int32 accumulator could then overflow
  for some input codes (16-bit weights behind 16-bit codes): the scale is coarsened until the
  worst case over every input code fits (accumulator-aware quantization), so no observation can
  overflow the C accumulators.
  The codes are rounded to nearest, or by GPTQ (``rounding="gptq"``): the layer is first refitted by
  ridge least squares to map the codes the already quantized layers produce onto the float network's
  pre-activation (compensating the earlier layers' errors; the output layer's samples weighted by
  tanh'(z)^2, the action's sensitivity), then rounded column by column in decreasing order of input
  energy, each rounding error compensated on the not yet rounded weights and on the bias through the
  inverse Gram matrix of the layer's calibration inputs.
- Hidden activations: int8 with zero point -128 and scale ``max(relu output) / 255`` (CMSIS-NN's
  s8 kernels), or with ``activation_bits=16`` int16 with zero point 0 and scale
  ``max(relu output) / 32767`` (TFLite's 16x8 mode, CMSIS-NN's s16 kernels: int8 weights, int16
  activations), for actors whose int8 activations cost more than the error budget. The float
  network may first be rescaled (ReLU is positively homogeneous: unit i of a hidden layer divided by
  s_i, the next layer's column i multiplied by s_i, s_i = (range_i / max range)^equalization): at 1
  every hidden unit spans the same range, so the per-tensor activation scale is as fine as a per-unit
  one, at the price of coarser int8 columns in the next layer; `calibrate` picks the exponent with the
  smallest error on the calibration observations. The zero point's contribution
  ``-zp * sum_j w[o, j]`` is folded into the bias, as CMSIS-NN's kernel sums do.
- Requantization: the real ratio ``input_scale * weight_scale[o] / output_scale`` as an int32
  multiplier in [2^30, 2^31) and a power-of-two shift; ``(acc * multiplier) >> (31 - shift)`` in
  64 bits with one rounding (half up), CMSIS-NN's ``arm_nn_requantize`` with
  ``CMSIS_NN_USE_SINGLE_ROUNDING``; ReLU is the clamp at the zero point.
- Output: the last accumulator is requantized to Q3.12 (``z * 4096``, clamped to +-32767, i.e.
  |z| < 8 where tanh is within 2.3e-7 of +-1) and tanh is a 129-entry Q15 table over [0, 8] with
  linear interpolation (CMSIS-NN's q15 tanh works the same way). The action is ``q15 / 32767``.

`QuantizedMLP.act` is the bit-exact reference of `rip_policy_q8.c`: every step is integer arithmetic
or a single correctly rounded float32 operation, which numpy and C99 compute identically.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rip_torchrl.errors import RipError
from rip_torchrl.evaluation.files import write_text

FORMAT = "rip_torchrl.int8_mlp/3"
CODE_DTYPES = {8: np.int8, 16: np.int16}  # integer codes (weights, activations) by bit width
# Hidden (ReLU) activation codes by bit width: (zero point, largest code). int8: real 0 is the lowest
# code; int16: symmetric as TFLite's 16x8 scheme, so ReLU outputs use the codes 0..32767.
HIDDEN_CODES = {8: (-128, 127), 16: (0, 32767)}
OUTPUT_FRACTION_BITS = 12  # Q3.12 pre-activation of the output layer
OUTPUT_CODE_MAX = 32767
TANH_STEP_BITS = 8  # table step 2^8 Q12 codes = 1/16
TANH_TABLE_SIZE = (OUTPUT_CODE_MAX >> TANH_STEP_BITS) + 2  # 129 points over [0, 8]
ACTION_CODE_MAX = 32767  # Q15 action


class QuantizationError(RipError, ValueError):
    """A layer cannot be represented in the integer scheme, or a quantized-model file is malformed."""


@dataclass(frozen=True)
class QuantizedLayer:
    """One layer. `output_scale`/`output_zero_point` are None for the last layer (Q3.12 output)."""

    weight: np.ndarray  # int8 (int16 for 16-bit first and last layers) [out, in]
    weight_scale: np.ndarray  # float64 [out]
    bias: np.ndarray  # int32 [out], on the scale input_scale * weight_scale, zero point not folded in
    input_scale: float
    input_zero_point: int
    output_scale: float | None
    output_zero_point: int | None
    multiplier: np.ndarray  # int32 [out], in [2^30, 2^31)
    shift: np.ndarray  # int32 [out]: real ratio = multiplier * 2^(shift - 31)

    @property
    def weight_bits(self) -> int:
        return 8 * self.weight.dtype.itemsize

    @property
    def folded_bias(self) -> np.ndarray:
        """The bias with the input zero point folded in: acc = folded_bias + sum_j w * q_j (int64 [out])."""
        return self.bias.astype(np.int64) - self.input_zero_point * self.weight.astype(np.int64).sum(axis=1)

    def forward(self, codes: np.ndarray, code_max: int) -> np.ndarray:
        """Input codes [N, in] -> output codes [N, out] (int64): hidden activation codes clamped to
        [zero point, `code_max`], or Q3.12 for the last layer."""
        accumulator = codes.astype(np.int64) @ self.weight.astype(np.int64).T + self.folded_bias
        check_int32(accumulator, "accumulator")
        requantized = requantize(accumulator, self.multiplier, self.shift)
        if self.output_zero_point is None:
            return np.clip(requantized, -OUTPUT_CODE_MAX, OUTPUT_CODE_MAX)
        return np.clip(requantized + self.output_zero_point, self.output_zero_point, code_max)


@dataclass(frozen=True)
class QuantizedMLP:
    """The quantized actor: per-feature input quantization, integer layers, Q3.12 tanh table, Q15 action."""

    input_bits: int
    input_inv_scale: np.ndarray  # float32 [in]
    layers: tuple[QuantizedLayer, ...]
    tanh_table: np.ndarray  # int32 [TANH_TABLE_SIZE], Q15 values of tanh(k / 16)
    activation_bits: int  # hidden activation codes: 8 (int8) or 16 (int16, TFLite's 16x8 scheme)

    @property
    def hidden_zero_point(self) -> int:
        return HIDDEN_CODES[self.activation_bits][0]

    @property
    def hidden_code_max(self) -> int:
        return HIDDEN_CODES[self.activation_bits][1]

    @property
    def input_code_max(self) -> int:
        return (1 << (self.input_bits - 1)) - 1

    @property
    def layer_sizes(self) -> tuple[int, ...]:
        return (self.layers[0].weight.shape[1], *(layer.weight.shape[0] for layer in self.layers))

    # ------------------------------------------------------------- reference arithmetic
    def quantize_observation(self, observation: np.ndarray) -> np.ndarray:
        """int32 [N, in] input codes: float32 product, NaN -> 0, clamp to +-Q, round half away from zero."""
        return quantize_inputs(observation, self.input_inv_scale, self.input_code_max)

    def output_codes(self, observation: np.ndarray) -> np.ndarray:
        """int32 [N, 1] Q15 action codes, exactly what `rip_policy_q8.c` computes."""
        codes = self.quantize_observation(observation)
        for layer in self.layers:
            codes = layer.forward(codes, self.hidden_code_max)
        return tanh_q15(codes, self.tanh_table).astype(np.int32)

    def act(self, observation: np.ndarray) -> np.ndarray:
        """float32 [N, 1] action in [-1, 1]: the Q15 code divided by 32767 in float32."""
        return self.output_codes(observation).astype(np.float32) / np.float32(ACTION_CODE_MAX)

    # ------------------------------------------------------------- file form
    def to_json(self) -> str:
        document = {
            "format": FORMAT,
            "input_bits": self.input_bits,
            "activation_bits": self.activation_bits,
            "input_inv_scale": [float(v) for v in self.input_inv_scale],
            "tanh_table_q15": [int(v) for v in self.tanh_table],
            "layers": [
                {
                    "weight": layer.weight.astype(int).tolist(),
                    "weight_bits": layer.weight_bits,
                    "weight_scale": [float(v) for v in layer.weight_scale],
                    "bias": layer.bias.astype(int).tolist(),
                    "input_scale": layer.input_scale,
                    "input_zero_point": layer.input_zero_point,
                    "output_scale": layer.output_scale,
                    "output_zero_point": layer.output_zero_point,
                    "multiplier": layer.multiplier.astype(int).tolist(),
                    "shift": layer.shift.astype(int).tolist(),
                }
                for layer in self.layers
            ],
        }
        return json.dumps(document, indent=1, sort_keys=True) + "\n"

    def save(self, path: Path) -> None:
        write_text(path, self.to_json())

    @classmethod
    def load(cls, path: Path) -> QuantizedMLP:
        """The model in a file written by `save`, with an error naming the file and the bad key."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such quantized-model file")
        try:
            document = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise QuantizationError(f"{path}: not a JSON file ({error})") from None
        if not isinstance(document, dict) or document.get("format") != FORMAT:
            raise QuantizationError(f"{path}: 'format' is not {FORMAT!r}")
        try:
            layers = tuple(_layer_from_mapping(entry) for entry in document["layers"])
            model = cls(
                input_bits=int(document["input_bits"]),
                activation_bits=int(document["activation_bits"]),
                input_inv_scale=np.asarray(document["input_inv_scale"], dtype=np.float32),
                layers=layers,
                tanh_table=np.asarray(document["tanh_table_q15"], dtype=np.int32),
            )
        except KeyError as error:
            raise QuantizationError(f"{path}: missing key {error}") from None
        except (TypeError, ValueError) as error:
            raise QuantizationError(f"{path}: {error}") from None
        try:
            model.check()
        except QuantizationError as error:
            raise QuantizationError(f"{path}: {error}") from None
        return model

    def check(self) -> None:
        """Shapes chain from layer to layer, the hidden zero points fit the activation width and the
        table has its fixed size."""
        if self.activation_bits not in HIDDEN_CODES:
            raise QuantizationError(f"activation_bits = {self.activation_bits}: expected 8 or 16")
        width = self.input_inv_scale.shape[0]
        for index, layer in enumerate(self.layers):
            out_features, in_features = layer.weight.shape
            if in_features != width:
                raise QuantizationError(f"layers[{index}].weight has {in_features} inputs, expected {width}")
            for name in ("weight_scale", "bias", "multiplier", "shift"):
                if getattr(layer, name).shape != (out_features,):
                    raise QuantizationError(f"layers[{index}].{name} must have {out_features} entries")
            last = index == len(self.layers) - 1
            if not last and layer.output_zero_point != self.hidden_zero_point:
                raise QuantizationError(
                    f"layers[{index}].output_zero_point = {layer.output_zero_point}: {self.activation_bits}-bit "
                    f"activations use {self.hidden_zero_point}"
                )
            width = out_features
        if self.tanh_table.shape != (TANH_TABLE_SIZE,):
            raise QuantizationError(f"tanh_table_q15 must have {TANH_TABLE_SIZE} entries")
        if not 2 <= self.input_bits <= 16:
            raise QuantizationError(f"input_bits = {self.input_bits}: expected 2..16")


def _layer_from_mapping(entry: dict[str, Any]) -> QuantizedLayer:
    bits = int(entry["weight_bits"])
    if bits not in CODE_DTYPES:
        raise ValueError(f"weight_bits = {bits}: expected one of {sorted(CODE_DTYPES)}")
    return QuantizedLayer(
        weight=np.asarray(entry["weight"], dtype=CODE_DTYPES[bits]),
        weight_scale=np.asarray(entry["weight_scale"], dtype=np.float64),
        bias=np.asarray(entry["bias"], dtype=np.int32),
        input_scale=float(entry["input_scale"]),
        input_zero_point=int(entry["input_zero_point"]),
        output_scale=None if entry["output_scale"] is None else float(entry["output_scale"]),
        output_zero_point=None if entry["output_zero_point"] is None else int(entry["output_zero_point"]),
        multiplier=np.asarray(entry["multiplier"], dtype=np.int32),
        shift=np.asarray(entry["shift"], dtype=np.int32),
    )


# ----------------------------------------------------------------- integer primitives
def quantize_multiplier(real: float) -> tuple[int, int]:
    """(multiplier, shift) with real = multiplier * 2^(shift - 31), multiplier in [2^30, 2^31) (TFLite's)."""
    if not (real > 0 and math.isfinite(real)):
        raise QuantizationError(f"requantization ratio {real!r} must be positive and finite")
    mantissa, exponent = math.frexp(real)
    multiplier = round(mantissa * (1 << 31))
    if multiplier == 1 << 31:
        multiplier //= 2
        exponent += 1
    if not 1 <= 31 - exponent <= 62:
        raise QuantizationError(f"requantization ratio {real!r} is outside the 64-bit shift range")
    return multiplier, exponent


def requantize(accumulator: np.ndarray, multiplier: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """``round_half_up(acc * multiplier / 2^(31 - shift))`` in int64, as CMSIS-NN's single-rounding requantize."""
    total_shift = 31 - shift.astype(np.int64)
    product = accumulator.astype(np.int64) * multiplier.astype(np.int64)
    return ((product >> (total_shift - 1)) + 1) >> 1


def quantize_inputs(observation: np.ndarray, inv_scale: np.ndarray, code_max: int) -> np.ndarray:
    """int32 codes of float32 observations, as the C code computes them (see `QuantizedMLP`)."""
    scaled = np.asarray(observation, dtype=np.float32) * inv_scale.astype(np.float32)
    scaled = np.where(np.isnan(scaled), np.float32(0.0), scaled)
    scaled = np.clip(scaled, np.float32(-code_max), np.float32(code_max))
    rounded = np.where(scaled >= 0, scaled + np.float32(0.5), scaled - np.float32(0.5))
    return rounded.astype(np.int32)  # the cast truncates toward zero, as C's


def tanh_table() -> np.ndarray:
    """Q15 tanh at k / 16, k = 0..128: the interpolation nodes over [0, 8]."""
    nodes = np.arange(TANH_TABLE_SIZE, dtype=np.float64) * (1 << TANH_STEP_BITS) / (1 << OUTPUT_FRACTION_BITS)
    return np.round(np.tanh(nodes) * ACTION_CODE_MAX).astype(np.int32)


def tanh_q15(codes: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Odd, linearly interpolated tanh of Q3.12 codes in [-32767, 32767] -> Q15 codes (int64)."""
    magnitude = np.abs(codes)
    index = magnitude >> TANH_STEP_BITS
    fraction = magnitude & ((1 << TANH_STEP_BITS) - 1)
    low = table[index].astype(np.int64)
    high = table[index + 1].astype(np.int64)
    value = low + (((high - low) * fraction + (1 << (TANH_STEP_BITS - 1))) >> TANH_STEP_BITS)
    return np.where(codes < 0, -value, value)


def check_int32(values: np.ndarray, what: str) -> None:
    info = np.iinfo(np.int32)
    if values.size and (values.min() < info.min or values.max() > info.max):
        raise QuantizationError(f"{what} leaves the int32 range ({values.min()}..{values.max()})")
