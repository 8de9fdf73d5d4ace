"""Calibration: the integer codes of `scheme.QuantizedMLP` chosen from the float actor and closed-loop observations.

Each layer's weights are rounded to nearest or by GPTQ after a ridge refit against the float network
(compensating the earlier layers' errors), with per-row scales coarsened until no int32 accumulator
can overflow; the hidden units may first be equalized (ReLU is positively homogeneous), and
`calibrate` keeps the equalization exponent with the smallest action error. `scheme.py`'s docstring
and `docs/export.md` give the derivation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rip_torchrl.export.int8.scheme import (
    CODE_DTYPES,
    HIDDEN_CODES,
    OUTPUT_FRACTION_BITS,
    QuantizationError,
    QuantizedLayer,
    QuantizedMLP,
    check_int32,
    quantize_inputs,
    quantize_multiplier,
    tanh_table,
)
from rip_torchrl.export.source import DenseLayer

ROUNDINGS = ("nearest", "gptq")
GPTQ_DAMPING = 0.01  # of the mean diagonal of the Gram matrix: keeps its inverse well conditioned
# Output-layer sample weights tanh'(z)^2 + this floor: saturated actions still keep the fit well posed.
OUTPUT_WEIGHT_FLOOR = 1e-3
ACCUMULATOR_LIMIT = 2**31 - 1  # every int32 accumulator of the C code stays within +-this, for any input


def equalize_hidden_ranges(
    layers: tuple[DenseLayer, ...], observations: np.ndarray, exponent: float = 1.0
) -> tuple[DenseLayer, ...]:
    """The same function with hidden units rescaled toward the largest unit's range on `observations`.

    Unit i of hidden layer k is divided by s_i = (range_i / max range)^exponent (row i and bias i of
    layer k), and column i of layer k + 1 is multiplied by s_i; ReLU(x / s) = ReLU(x) / s for s > 0.
    At exponent 1 every unit that fires spans the same range; at 0 nothing changes.
    """
    weights = [layer.weight.astype(np.float64) for layer in layers]
    biases = [layer.bias.astype(np.float64) for layer in layers]
    activation = np.asarray(observations, dtype=np.float64)
    for index in range(len(layers) - 1):
        activation = np.maximum(activation @ weights[index].T + biases[index], 0.0)
        unit_range = activation.max(axis=0)
        if unit_range.max() <= 0:
            continue
        # Units that never fire keep their scale: they carry nothing to equalize.
        factor = np.where(unit_range > 0, unit_range / unit_range.max(), 1.0) ** exponent
        weights[index] /= factor[:, None]
        biases[index] /= factor
        weights[index + 1] *= factor[None, :]
        activation /= factor
    return tuple(DenseLayer(weight=w, bias=b) for w, b in zip(weights, biases, strict=True))


def _gptq(weight: np.ndarray, scale: np.ndarray, code_max: int, hessian: np.ndarray, exact_columns: int = 0):
    """GPTQ codes (float64 [out, in]) of `weight` on the per-row `scale`, for the damped Hessian
    `hessian` ([in, in], shared by the rows, or [out, in, in], one per row).

    Columns are rounded in decreasing order of their Hessian diagonal (GPTQ's "act order": the inputs
    with the most energy first, while the most columns are left to absorb their error); each rounding
    error is spread over the columns not yet rounded with the upper Cholesky factor U of H^-1. The last
    `exact_columns` columns are not rounded, only compensated (the bias column of `_quantize_layer`):
    their codes are fractional.
    """
    columns = weight.shape[1]
    rounded = columns - exact_columns
    diagonal = np.diagonal(hessian, axis1=-2, axis2=-1)
    energy = diagonal.mean(axis=0) if hessian.ndim == 3 else diagonal
    order = np.concatenate([np.argsort(-energy[:rounded], kind="stable"), np.arange(rounded, columns)])
    permuted = hessian[..., order[:, None], order[None, :]]
    if hessian.ndim == 3:
        upper = np.stack([np.linalg.cholesky(np.linalg.inv(h)).T for h in permuted])
    else:
        upper = np.broadcast_to(np.linalg.cholesky(np.linalg.inv(permuted)).T, (len(weight), columns, columns))
    remaining = weight[:, order].astype(np.float64)
    codes = np.zeros_like(remaining)
    for column in range(columns):
        if column >= rounded:
            codes[:, column] = remaining[:, column] / scale
            continue
        codes[:, column] = np.clip(np.round(remaining[:, column] / scale), -code_max, code_max)
        error = (remaining[:, column] - codes[:, column] * scale) / upper[:, column, column]
        remaining[:, column + 1 :] -= error[:, None] * upper[:, column, column + 1 :]
    result = np.empty_like(codes)
    result[:, order] = codes
    return result


def _damped(gram: np.ndarray) -> np.ndarray:
    """`gram` + GPTQ_DAMPING * its mean diagonal on the diagonal (per matrix for a stack)."""
    mean = np.maximum(np.diagonal(gram, axis1=-2, axis2=-1).mean(axis=-1), 1e-12)
    return gram + GPTQ_DAMPING * np.asarray(mean)[..., None, None] * np.eye(gram.shape[-1])


def round_weights(
    weight: np.ndarray, scale: np.ndarray, code_max: int, inputs: np.ndarray, rounding: str
) -> np.ndarray:
    """Integer weight codes [out, in] for `weight` on the per-row `scale`, rounded to nearest or by GPTQ.

    GPTQ (Frantar et al. 2022): for each column j in turn (in decreasing order of input energy), round
    it, then spread its rounding error over the columns not yet rounded with the upper Cholesky factor
    U of H^-1, H = inputs^T inputs / N + damping, which minimizes ||inputs @ (codes * scale - weight).T||
    column by column.
    """
    if rounding == "nearest":
        return np.clip(np.round(weight / scale[:, None]), -code_max, code_max)
    return _gptq(weight, scale, code_max, _damped(inputs.T @ inputs / len(inputs)))


def accumulator_bound(weight_codes: np.ndarray, folded_bias: np.ndarray, code_range: tuple[int, int]) -> np.ndarray:
    """Largest |accumulator| [out] of each row over every input code in `code_range` (int64).

    The products w * q of the extreme codes (0 lies in every range) bound every partial sum of the C
    loop too, so a bound below 2^31 means the int32 accumulator cannot overflow for any observation.
    """
    codes = weight_codes.astype(np.int64)
    low, high = code_range
    upper = folded_bias + np.maximum(codes * low, codes * high).sum(axis=1)
    lower = folded_bias + np.minimum(codes * low, codes * high).sum(axis=1)
    return np.maximum(upper, -lower)


def _quantize_layer(
    weight: np.ndarray,
    bias: np.ndarray,
    inputs: np.ndarray,
    target: np.ndarray,
    code_max: int,
    code_range: tuple[int, int],
    zero_point: int,
    rounding: str,
    output_layer: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(weight codes [out, in], bias codes [out], accumulator scale [out]) of one layer.

    `weight` [out, in] and `bias` act on the integer input codes minus the zero point (`inputs`
    [N, in], what the already quantized layers produce on the calibration observations) and give the
    real pre-activation; `target` [N, out] is the float network's pre-activation on the same
    observations. GPTQ rounding first refits the layer (ridge least squares toward `weight`, damping
    GPTQ_DAMPING) so that it maps the quantized inputs onto the float network's pre-activation: the
    error of the earlier layers is compensated where a linear layer can. The output layer's samples are
    weighted by tanh'(z)^2, the linearized sensitivity of the action to z, so that saturated actions
    count for nothing. The bias is a last GPTQ column that is compensated, not rounded (an int32 bias is
    exact to the accumulator step). Each row's scale is `max |w| / code_max`, coarsened where the
    worst-case accumulator over every input code in `code_range` would leave int32 (accumulator-aware
    quantization); that only happens for 16-bit weights behind 16-bit codes.
    """
    if rounding == "gptq":
        # The bias column: a constant input of the inputs' RMS keeps the Hessian balanced.
        level = max(float(np.sqrt(np.mean(inputs**2))), 1e-12)
        augmented = np.hstack([inputs, np.full((len(inputs), 1), level)])
        start = np.hstack([weight, bias[:, None] / level])
        if output_layer:
            importance = (1.0 - np.tanh(target) ** 2) ** 2 + OUTPUT_WEIGHT_FLOOR  # [N, out]
            gram = np.einsum("no,ni,nj->oij", importance, augmented, augmented) / importance.sum(axis=0)[:, None, None]
            moment = np.einsum("no,ni,no->oi", importance, augmented, target) / importance.sum(axis=0)[:, None]
            hessian = _damped(gram)
            moment = moment + np.einsum("oij,oj->oi", hessian - gram, start)  # the ridge pulls toward `start`
            fitted = np.linalg.solve(hessian, moment[..., None])[..., 0]
        else:
            gram = augmented.T @ augmented / len(augmented)
            hessian = _damped(gram)
            fitted = np.linalg.solve(hessian, augmented.T @ target / len(augmented) + (hessian - gram) @ start.T).T
        body, fitted_bias = fitted[:, :-1], fitted[:, -1] * level
    else:
        body, fitted_bias = weight, bias
    weight_range = np.abs(body).max(axis=1)
    scale = np.where(weight_range > 0, weight_range / code_max, 1.0)
    code_abs = max(abs(code_range[0]), abs(code_range[1]))
    worst_real = np.abs(fitted_bias - zero_point * body.sum(axis=1)) + code_abs * np.abs(body).sum(axis=1)
    scale = np.maximum(scale, worst_real / (ACCUMULATOR_LIMIT * (1 - 2**-7)))
    for _ in range(16):
        if rounding == "gptq":
            codes = _gptq(fitted, scale, code_max, hessian, exact_columns=1)
            weight_codes, bias_codes = codes[:, :-1], np.round(codes[:, -1] * level)
        else:
            weight_codes = round_weights(body, scale, code_max, inputs, rounding)
            bias_codes = np.round(fitted_bias / scale)
        weight_codes = weight_codes.astype(np.int64)
        folded = bias_codes.astype(np.int64) - zero_point * weight_codes.sum(axis=1)
        worst = accumulator_bound(weight_codes, folded, code_range)
        if worst.max() <= ACCUMULATOR_LIMIT:
            return weight_codes, bias_codes, scale
        scale = np.where(worst > ACCUMULATOR_LIMIT, scale * (worst / ACCUMULATOR_LIMIT) * (1 + 2**-10), scale)
    raise QuantizationError(f"no weight scale keeps the int32 accumulator clear of overflow ({worst.max()})")


def quantize_mlp(
    layers: tuple[DenseLayer, ...],
    calibration_observations: np.ndarray,
    input_bits: int = 14,
    first_layer_weight_bits: int = 16,
    rounding: str = "gptq",
    equalization: float = 1.0,
    activation_bits: int = 16,
    last_layer_weight_bits: int | None = None,
) -> QuantizedMLP:
    """Post-training quantization of ReLU layers + final linear layer, calibrated on the given observations.

    Layers are quantized in order; each one's GPTQ inputs are the codes the already quantized layers
    produce and its target is the float network's pre-activation, so later layers compensate the
    earlier ones' errors where they can. The last layer's weights have `last_layer_weight_bits`
    (None: `first_layer_weight_bits`), the hidden layers' in between int8.
    """
    observations = np.asarray(calibration_observations, dtype=np.float64)
    if last_layer_weight_bits is None:
        last_layer_weight_bits = first_layer_weight_bits
    _check_settings(layers, observations, input_bits, first_layer_weight_bits, last_layer_weight_bits, rounding,
                    equalization, activation_bits)  # fmt: skip
    hidden_zero_point, hidden_code_max = HIDDEN_CODES[activation_bits]
    if equalization > 0:
        layers = equalize_hidden_ranges(layers, observations, equalization)
    weight_bits = [8] * len(layers)
    weight_bits[-1] = last_layer_weight_bits
    weight_bits[0] = first_layer_weight_bits
    input_code_max = (1 << (input_bits - 1)) - 1
    feature_range = np.abs(observations).max(axis=0)
    feature_range = np.where(feature_range > 0, feature_range, 1.0)
    input_inv_scale = (input_code_max / feature_range).astype(np.float32)
    # The scale the C code really applies is the inverse of the float32 constant it holds.
    feature_scale = 1.0 / input_inv_scale.astype(np.float64)

    activation = observations
    codes = quantize_inputs(observations, input_inv_scale, input_code_max).astype(np.int64)
    input_scale, input_zero_point = 1.0, 0
    code_range = (-input_code_max, input_code_max)
    quantized: list[QuantizedLayer] = []
    for index, layer in enumerate(layers):
        last = index == len(layers) - 1
        float_weight = layer.weight.astype(np.float64)
        pre_activation = activation @ float_weight.T + layer.bias.astype(np.float64)
        # The layer on integer inputs: the per-feature input scales (first layer) or the input
        # activation scale fold into the columns.
        column_scale = feature_scale if index == 0 else input_scale
        quantized.append(_quantized_layer(
            index, layer, float_weight * column_scale, codes, pre_activation, weight_bits[index], input_scale,
            input_zero_point, code_range, rounding, last, (hidden_zero_point, hidden_code_max),
        ))  # fmt: skip
        if not last:
            activation = np.maximum(pre_activation, 0.0)
            codes = quantized[-1].forward(codes, hidden_code_max)
            input_scale, input_zero_point = quantized[-1].output_scale, quantized[-1].output_zero_point
            code_range = (hidden_zero_point, hidden_code_max)
    model = QuantizedMLP(
        input_bits=input_bits,
        input_inv_scale=input_inv_scale,
        layers=tuple(quantized),
        tanh_table=tanh_table(),
        activation_bits=activation_bits,
    )
    model.check()
    return model


def _check_settings(layers: tuple[DenseLayer, ...], observations: np.ndarray, input_bits: int,
                    first_layer_weight_bits: int, last_layer_weight_bits: int, rounding: str, equalization: float,
                    activation_bits: int) -> None:  # fmt: skip
    """QuantizationError naming the first of `quantize_mlp`'s arguments that it cannot work with."""
    in_features = layers[0].weight.shape[1]
    if observations.ndim != 2 or observations.shape[1] != in_features or len(observations) == 0:
        raise QuantizationError(
            f"calibration observations must be [N, {in_features}] with N > 0, got {list(observations.shape)}"
        )
    if not np.isfinite(observations).all():
        raise QuantizationError("calibration observations hold NaN or inf")
    if rounding not in ROUNDINGS:
        raise QuantizationError(f"rounding = {rounding!r}: expected one of {', '.join(ROUNDINGS)}")
    for name, bits in (
        ("first_layer_weight_bits", first_layer_weight_bits),
        ("last_layer_weight_bits", last_layer_weight_bits),
    ):
        if bits not in CODE_DTYPES:
            raise QuantizationError(f"{name} = {bits}: expected 8 or 16")
    if not 2 <= input_bits <= 16:
        raise QuantizationError(f"input_bits = {input_bits}: expected 2..16")
    if activation_bits not in HIDDEN_CODES:
        raise QuantizationError(f"activation_bits = {activation_bits}: expected 8 or 16")
    if not 0.0 <= equalization <= 1.0:
        raise QuantizationError(f"equalization = {equalization}: expected an exponent in [0, 1]")


def _quantized_layer(index: int, layer: DenseLayer, scaled_weight: np.ndarray, codes: np.ndarray,
                     pre_activation: np.ndarray, bits: int, input_scale: float, input_zero_point: int,
                     code_range: tuple[int, int], rounding: str, last: bool,
                     hidden_codes: tuple[int, int]) -> QuantizedLayer:  # fmt: skip
    """Layer `index` on the integer `codes` of its input: weights of `bits`, its output requantized to the
    hidden activation codes (ReLU layers) or to the fixed-point output the tanh table reads (`last`)."""
    weight_codes, bias_codes, accumulator_scale = _quantize_layer(
        scaled_weight,
        layer.bias.astype(np.float64),
        (codes - input_zero_point).astype(np.float64),
        pre_activation,
        (1 << (bits - 1)) - 1,
        code_range,
        input_zero_point,
        rounding,
        output_layer=last,
    )
    check_int32(bias_codes, f"layer {index} bias")
    if last:
        output_scale, output_zero_point = None, None
        ratios = accumulator_scale * (1 << OUTPUT_FRACTION_BITS)
    else:
        hidden_zero_point, hidden_code_max = hidden_codes
        peak = np.maximum(pre_activation, 0.0).max()
        output_scale = float(peak / (hidden_code_max - hidden_zero_point)) if peak > 0 else 1.0
        output_zero_point = hidden_zero_point
        ratios = accumulator_scale / output_scale
    multipliers, shifts = zip(*(quantize_multiplier(float(r)) for r in ratios), strict=True)
    return QuantizedLayer(
        weight=weight_codes.astype(CODE_DTYPES[bits]),
        weight_scale=accumulator_scale / input_scale,
        bias=bias_codes.astype(np.int32),
        input_scale=input_scale,
        input_zero_point=input_zero_point,
        output_scale=output_scale,
        output_zero_point=output_zero_point,
        multiplier=np.asarray(multipliers, dtype=np.int32),
        shift=np.asarray(shifts, dtype=np.int32),
    )


def float_actions(layers: tuple[DenseLayer, ...], observations: np.ndarray) -> np.ndarray:
    """The float network's actions [N, 1] in float64: ReLU layers, tanh output."""
    activation = np.asarray(observations, dtype=np.float64)
    for index, layer in enumerate(layers):
        activation = activation @ layer.weight.astype(np.float64).T + layer.bias.astype(np.float64)
        if index < len(layers) - 1:
            activation = np.maximum(activation, 0.0)
    return np.tanh(activation)


def calibrate(
    layers: tuple[DenseLayer, ...],
    calibration_observations: np.ndarray,
    equalizations: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0),
    **settings: Any,
) -> tuple[QuantizedMLP, dict[str, Any]]:
    """`quantize_mlp` for each equalization exponent; the model with the smallest 99th-percentile
    |int8 - float| action error on the calibration observations, and the error of every candidate."""
    if not equalizations:
        raise QuantizationError("equalizations: give at least one exponent")
    reference = float_actions(layers, calibration_observations)
    candidates = []
    for exponent in equalizations:
        model = quantize_mlp(layers, calibration_observations, equalization=exponent, **settings)
        error = float(np.percentile(np.abs(model.act(calibration_observations) - reference), 99))
        candidates.append((error, exponent, model))
    _, chosen, best = min(candidates, key=lambda candidate: candidate[:2])  # ties: the smaller exponent
    errors = {str(exponent): error for error, exponent, _ in candidates}
    report = {
        "weight_bits_by_layer": [layer.weight_bits for layer in best.layers],
        "equalization": chosen,
        "calibration_p99_by_equalization": errors,
    }
    return best, report
