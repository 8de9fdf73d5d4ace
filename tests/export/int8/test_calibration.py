"""Calibration (`export/int8/calibration.py`): the codes chosen from the float actor stay within the error
budget, bit-exact in C, and no observation can overflow an accumulator."""

from pathlib import Path

import numpy as np
import pytest

from rip_torchrl.export.c_codegen import (
    HEADER_NAME,
    INT8_SOURCE_NAME,
    PolicyConstants,
    render_header,
    render_int8_source,
)
from rip_torchrl.export.int8.calibration import (
    accumulator_bound,
    calibrate,
    equalize_hidden_ranges,
    float_actions,
    quantize_mlp,
    round_weights,
)
from rip_torchrl.export.runtime import CActor, Int8Actor
from rip_torchrl.export.source import DenseLayer, dense_layers


def test_int8_action_is_within_0_03_of_the_float_action_at_the_99th_percentile(
    exported, closed_loop_obs, torch_actions
):
    actions = Int8Actor(exported)(closed_loop_obs)
    error = np.abs(actions - torch_actions)
    p99, worst = float(np.percentile(error, 99)), float(error.max())
    print(f"int8 vs float on {len(closed_loop_obs)} closed-loop observations: p99 {p99:.4f}, max {worst:.4f}")
    assert p99 <= 0.03, f"p99 |int8 - float| = {p99} (max {worst})"
    assert np.all(np.abs(actions) <= 1.0)


@pytest.fixture(scope="module")
def float_layers(actor_network):
    return dense_layers(actor_network, Path("actor.pt"))


def test_plain_int8_scheme_uses_the_full_symmetric_range_of_every_row(float_layers, closed_loop_obs):
    model = quantize_mlp(float_layers, closed_loop_obs, input_bits=8, first_layer_weight_bits=8, activation_bits=8,
                         rounding="nearest", equalization=0.0)  # fmt: skip
    assert model.quantize_observation(closed_loop_obs).max() == 127
    for index, layer in enumerate(model.layers):
        assert layer.weight.dtype == np.int8
        assert np.all(np.abs(layer.weight.astype(int)).max(axis=1) == 127), f"layer {index}: a row misses +-127"


def test_equalization_keeps_the_function_and_gives_every_hidden_unit_the_same_range(float_layers, closed_loop_obs):
    equalized = equalize_hidden_ranges(float_layers, closed_loop_obs)
    original, rescaled = closed_loop_obs.astype(np.float64), closed_loop_obs.astype(np.float64)
    for index, (before, after) in enumerate(zip(float_layers, equalized, strict=True)):
        original = original @ before.weight.T.astype(np.float64) + before.bias
        rescaled = rescaled @ after.weight.T + after.bias
        if index < len(float_layers) - 1:
            original, rescaled = np.maximum(original, 0), np.maximum(rescaled, 0)
            ranges = rescaled.max(axis=0)
            firing = ranges > 0
            np.testing.assert_allclose(ranges[firing], ranges.max(), rtol=1e-9)
    np.testing.assert_allclose(rescaled, original, atol=1e-9)


def test_gptq_rounding_has_a_smaller_layer_output_error_than_nearest(float_layers, closed_loop_obs):
    inputs = np.maximum(closed_loop_obs.astype(np.float64) @ float_layers[0].weight.T + float_layers[0].bias, 0)
    weight = float_layers[1].weight.astype(np.float64)
    scale = np.abs(weight).max(axis=1) / 127
    errors = {}
    for rounding in ("nearest", "gptq"):
        codes = round_weights(weight, scale, 127, inputs, rounding)
        assert np.abs(codes).max() <= 127 and np.array_equal(codes, np.round(codes))
        errors[rounding] = float(np.sqrt(np.mean((inputs @ (codes * scale[:, None] - weight).T) ** 2)))
    print(f"layer 1 output RMS error: nearest {errors['nearest']:.3g}, gptq {errors['gptq']:.3g}")
    assert errors["gptq"] < 0.8 * errors["nearest"], errors


@pytest.mark.parametrize(
    "settings",
    [
        {
            "input_bits": 8,
            "first_layer_weight_bits": 8,
            "activation_bits": 8,
            "rounding": "nearest",
            "equalization": 0.0,
        },
        {"input_bits": 16, "first_layer_weight_bits": 8, "activation_bits": 8, "rounding": "gptq", "equalization": 1.0},
        # 16-bit inputs behind 16-bit weights: only the accumulator-aware scales keep int32 clear of overflow
        {
            "input_bits": 16,
            "first_layer_weight_bits": 16,
            "activation_bits": 16,
            "rounding": "gptq",
            "equalization": 0.5,
        },
        {"input_bits": 12, "activation_bits": 8, "last_layer_weight_bits": 16, "rounding": "gptq", "equalization": 0.0},
        {
            "input_bits": 8,
            "first_layer_weight_bits": 16,
            "activation_bits": 16,
            "rounding": "nearest",
            "equalization": 0.0,
        },
    ],
)
def test_other_integer_settings_stay_bit_exact_in_c(tmp_path, float_layers, closed_loop_obs, settings):
    model = quantize_mlp(float_layers, closed_loop_obs, **settings)
    constants = PolicyConstants("seed_rip", 0.005, 24.0, "0" * 64)
    (tmp_path / HEADER_NAME).write_text(render_header(model.layer_sizes, constants))
    (tmp_path / INT8_SOURCE_NAME).write_text(render_int8_source(model, constants))
    c_actions = CActor(tmp_path / INT8_SOURCE_NAME, cache_dir=tmp_path / "cache")(closed_loop_obs)
    assert np.array_equal(c_actions, model.act(closed_loop_obs)), settings


def test_default_scheme_keeps_a_high_gain_actor_within_0_03(float_layers, closed_loop_obs):
    """Trained TD3 actors are steep (a 60k-frame one measured 0.23 with the plain scheme, 0.028 with the
    default); doubling every layer of the random actor gives a comparable network."""
    steep = tuple(DenseLayer(weight=layer.weight * 2, bias=layer.bias * 2) for layer in float_layers)
    reference = closed_loop_obs.astype(np.float64)
    for index, layer in enumerate(steep):
        reference = reference @ layer.weight.T.astype(np.float64) + layer.bias
        reference = np.maximum(reference, 0) if index < len(steep) - 1 else np.tanh(reference)
    plain = quantize_mlp(steep, closed_loop_obs, input_bits=8, first_layer_weight_bits=8, activation_bits=8,
                         rounding="nearest", equalization=0.0)  # fmt: skip
    p99 = {
        name: float(np.percentile(np.abs(model.act(closed_loop_obs) - reference), 99))
        for name, model in (("plain", plain), ("default", quantize_mlp(steep, closed_loop_obs)))
    }
    print(f"steep actor, p99 |int8 - float|: {p99}")
    assert p99["default"] <= 0.03, p99
    assert p99["default"] < 0.5 * p99["plain"], p99


def test_calibration_keeps_the_equalization_with_the_smallest_error(float_layers, closed_loop_obs):
    steep = tuple(DenseLayer(weight=layer.weight * 2, bias=layer.bias * 2) for layer in float_layers)
    model, report = calibrate(steep, closed_loop_obs, (0.0, 0.5, 1.0))
    errors = report["calibration_p99_by_equalization"]
    assert set(errors) == {"0.0", "0.5", "1.0"}
    assert errors[str(report["equalization"])] == min(errors.values()), report
    achieved = np.percentile(np.abs(model.act(closed_loop_obs) - float_actions(steep, closed_loop_obs)), 99)
    assert achieved == pytest.approx(min(errors.values()), rel=1e-12)


def _extreme_observations(in_features: int) -> np.ndarray:
    """Every corner of the input box (each feature far beyond its calibration range, either sign)."""
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * in_features)).reshape(in_features, -1).T
    return (corners * 1e6).astype(np.float32)


@pytest.mark.parametrize("input_bits", [14, 16])
def test_no_observation_can_overflow_an_int32_accumulator(tmp_path, float_layers, closed_loop_obs, input_bits):
    """16-bit weights behind 16-bit codes (the last layer; the first one with 16-bit inputs) could sum past
    2^31; their scales are coarsened until the worst case over every input code fits."""
    model = quantize_mlp(float_layers, closed_loop_obs, input_bits=input_bits)
    code_max = model.input_code_max
    ranges = [(-code_max, code_max)] + [(model.hidden_zero_point, model.hidden_code_max)] * (len(model.layers) - 1)
    for index, (layer, code_range) in enumerate(zip(model.layers, ranges, strict=True)):
        bound = accumulator_bound(layer.weight, layer.folded_bias, code_range)
        assert bound.max() <= 2**31 - 1, f"layer {index}: worst-case accumulator {bound.max()}"
    assert model.layers[-1].weight.dtype == np.int16 and np.abs(model.layers[-1].weight).max() > 127
    extreme = _extreme_observations(model.layer_sizes[0])
    actions = model.act(extreme)  # the reference checks every accumulator against int32
    constants = PolicyConstants("seed_rip", 0.005, 24.0, "0" * 64)
    (tmp_path / HEADER_NAME).write_text(render_header(model.layer_sizes, constants))
    (tmp_path / INT8_SOURCE_NAME).write_text(render_int8_source(model, constants))
    c_actions = CActor(tmp_path / INT8_SOURCE_NAME, cache_dir=tmp_path / "cache")(extreme)
    assert np.array_equal(c_actions, actions)


def test_default_scheme_keeps_an_actor_whose_int8_last_layer_dominates_within_0_03(float_layers):
    """Trained actors end in one output neuron with a large gain over sparse hidden units (a fresh TD3 actor:
    p99 0.033 with an int8 last layer, the hidden layer's int8 weights 0.026 of it, the last layer's 0.028).
    The random actor made so: each hidden unit fires on 20 % of the observations (an observation box
    sampled uniformly) and the output is amplified to a steep switch around its median."""
    rng = np.random.default_rng(0)
    arm, pendulum = rng.uniform(-1, 1, 10_000), rng.uniform(-np.pi, np.pi, 10_000)
    velocity = rng.uniform(-1, 1, (10_000, 2)) * [8.0, 18.0]
    observations = np.stack(
        [np.sin(arm), np.cos(arm), velocity[:, 0], np.sin(pendulum), np.cos(pendulum), velocity[:, 1],
         rng.uniform(-1, 1, 10_000)], axis=1,
    ).astype(np.float32)  # fmt: skip
    activation, layers = observations.astype(np.float64), []
    for layer in float_layers[:-1]:
        pre_activation = activation @ layer.weight.T.astype(np.float64) + layer.bias
        bias = layer.bias - np.percentile(pre_activation, 80, axis=0)
        layers.append(DenseLayer(weight=layer.weight.astype(np.float64), bias=bias))
        activation = np.maximum(pre_activation - np.percentile(pre_activation, 80, axis=0), 0)
    output = activation @ float_layers[-1].weight.T.astype(np.float64)
    gain = 24 / output.std()
    layers.append(DenseLayer(weight=float_layers[-1].weight * gain, bias=-gain * np.median(output, axis=0)))
    layers = tuple(layers)
    reference = float_actions(layers, observations)
    p99 = {}
    for name, settings in (("default", {}), ("int8 last layer", {"last_layer_weight_bits": 8})):
        model, report = calibrate(layers, observations, **settings)
        p99[name] = float(np.percentile(np.abs(model.act(observations) - reference), 99))
        assert report["weight_bits_by_layer"] == [16, 8, settings.get("last_layer_weight_bits", 16)]
    print(f"high-gain actor, p99 |int8 - float|: {p99}")
    assert p99["default"] <= 0.03 < p99["int8 last layer"], p99
