"""The int8 scheme (`export/int8/scheme.py`): the integer primitives, per-channel weights, and the file form."""

import json
import math
from fractions import Fraction

import numpy as np
import pytest

from rip_torchrl.export.int8.scheme import (
    QuantizationError,
    QuantizedMLP,
    quantize_multiplier,
    requantize,
    tanh_q15,
    tanh_table,
)
from rip_torchrl.export.runtime import Int8Actor


def test_multiplier_and_shift_represent_the_ratio_to_31_bits():
    for ratio in (1e-6, 3.7e-3, 0.5, 0.999999, 1.0, 2.75, 4096.0 * 1.3e-4):
        multiplier, shift = quantize_multiplier(ratio)
        assert 2**30 <= multiplier < 2**31
        assert math.isclose(multiplier * 2.0 ** (shift - 31), ratio, rel_tol=2**-30), ratio


def test_requantize_rounds_half_up_exactly():
    rng = np.random.default_rng(0)
    accumulators = rng.integers(-(2**21), 2**21, size=2000)
    multipliers = rng.integers(2**30, 2**31, size=2000)
    shifts = rng.integers(-12, 3, size=2000)
    result = requantize(accumulators, multipliers, shifts)
    for acc, multiplier, shift, value in zip(accumulators, multipliers, shifts, result, strict=True):
        exact = Fraction(int(acc) * int(multiplier), 2 ** (31 - int(shift)))
        assert value == math.floor(exact + Fraction(1, 2)), (acc, multiplier, shift)


def test_table_tanh_is_monotonic_and_within_5e_4_of_tanh():
    codes = np.arange(-32767, 32768)
    values = tanh_q15(codes, tanh_table()) / 32767.0
    error = float(np.abs(values - np.tanh(codes / 4096.0)).max())
    assert error < 5e-4, f"max |table tanh - tanh| = {error}"
    assert np.all(np.diff(values) >= 0), "the table tanh must be monotonic"


def test_weights_are_symmetric_per_output_channel_16_bit_at_both_ends_int8_between_biases_int32(exported):
    model = Int8Actor(exported).model
    assert model.layers[0].weight.dtype == np.int16, "default: 16-bit first layer (conf/export.yaml)"
    assert model.layers[-1].weight.dtype == np.int16, "default: 16-bit last layer (first_layer_weight_bits)"
    assert all(layer.weight.dtype == np.int8 for layer in model.layers[1:-1])
    for layer in model.layers:
        code_max = np.iinfo(layer.weight.dtype).max
        assert layer.bias.dtype == np.int32
        assert layer.weight.min() >= -code_max
        assert layer.weight_scale.shape == (layer.weight.shape[0],)
        assert np.all((layer.multiplier >= 2**30) & (layer.multiplier.astype(np.int64) < 2**31))
    hidden = model.layers[:-1]
    assert model.activation_bits == 16, "default: int16 hidden activations (conf/export.yaml)"
    assert all(layer.output_zero_point == 0 for layer in hidden), "int16 ReLU outputs use zero point 0"


def test_int8_reference_reads_the_json_file_or_its_directory(exported, closed_loop_obs):
    from_file = Int8Actor(exported / "actor_int8.json")(closed_loop_obs[:500])
    from_directory = Int8Actor(exported)(closed_loop_obs[:500])
    assert np.array_equal(from_file, from_directory)


def test_a_malformed_int8_file_names_the_file_and_the_key(exported, tmp_path):
    document = json.loads((exported / "actor_int8.json").read_text())
    del document["layers"][1]["multiplier"]
    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps(document))
    with pytest.raises(QuantizationError, match=r"broken\.json: missing key 'multiplier'"):
        QuantizedMLP.load(broken)
    document = json.loads((exported / "actor_int8.json").read_text())
    document["layers"][1]["weight"] = [[0] * 10] * 64
    broken.write_text(json.dumps(document))
    with pytest.raises(QuantizationError, match=r"layers\[1\].weight has 10 inputs, expected 64"):
        QuantizedMLP.load(broken)
    with pytest.raises(FileNotFoundError, match=r"nothing\.json"):
        Int8Actor(tmp_path / "nothing.json")
