"""The windowed prediction-error fit: it finds known parameters, says which it cannot, and its Jacobian."""

import math

import pytest
import torch

from rip_torchrl.evaluation.recording import Recording
from rip_torchrl.sysid import data
from rip_torchrl.sysid.fit import FitSettings, _first_states, _Problem, fit
from rip_torchrl.sysid.model import PlantModel

from .conftest import PERIOD

FREE = ("arm.inertia", "arm.damping", "pendulum.inertia", "pendulum.damping", "motor.inductance",
        "motor.torque_constant+motor.back_emf_constant")  # fmt: skip


def _windows(path, steps=100):
    recording = Recording.load(path)
    fit_part, _ = data.split(data.segments(recording, str(path)), 0.2)
    return data.windows(fit_part, steps), recording.resolution


def test_the_fit_recovers_every_unmeasured_parameter_of_a_hidden_plant(prior, hidden, excitation_file):
    windows, resolution = _windows(excitation_file)
    model = PlantModel(prior, FREE, PERIOD)
    result = fit(model, windows, resolution, PERIOD, FitSettings())
    fitted = model.plant(result.log_scale, "fitted")
    assert result.kept_prior == ()
    for key in model.keys:
        assert fitted.value(key) == pytest.approx(hidden.value(key), rel=0.03), key
    assert result.rms_counts < 0.35  # the quantization alone: 0.289


def test_parameters_that_move_together_are_named_and_one_keeps_its_prior(prior, hidden, excitation_file):
    """R, L and k_t scaled together leave the angles unchanged (the current's scale): the report names that
    direction; the resistance keeps its prior, and k_t / R and L / R come out right."""
    windows, resolution = _windows(excitation_file)
    free = ("arm.inertia", "pendulum.inertia", "pendulum.damping", "motor.resistance", "motor.inductance",
            "motor.torque_constant", "motor.back_emf_constant", "arm.damping")  # fmt: skip
    model = PlantModel(prior.replace(**{"motor.resistance": prior.motor.resistance * 1.2}), free, PERIOD)
    # 15 iterations per fit (the default 50 crawl along the undetermined directions for the same answer)
    result = fit(model, windows, resolution, PERIOD, FitSettings(max_iterations=15, fix_order=("motor.resistance",)))
    assert "motor.resistance" in result.kept_prior
    current_scale = [d for d in result.undetermined if {"motor.resistance", "motor.inductance",
                                                         "motor.torque_constant"} <= set(d.weights)]  # fmt: skip
    assert current_scale, result.undetermined
    weights = current_scale[0].weights
    assert weights["motor.resistance"] == pytest.approx(weights["motor.torque_constant"], abs=0.1)
    fitted = model.plant(result.log_scale, "fitted")
    assert fitted.motor.torque_constant / fitted.motor.resistance == pytest.approx(
        hidden.motor.torque_constant / hidden.motor.resistance, rel=0.03
    )
    assert fitted.electrical_time_constant == pytest.approx(hidden.electrical_time_constant, rel=0.03)


def test_the_finite_difference_jacobian_matches_forward_mode_autograd(prior, excitation_file):
    windows, resolution = _windows(excitation_file, steps=20)
    windows = data.Windows(windows.angles[:4].contiguous(), windows.voltages[:4].contiguous())
    model = PlantModel(prior, FREE, PERIOD)
    states = _first_states(model, windows, PERIOD)
    z = torch.cat((torch.full((len(FREE),), 0.1, dtype=torch.float64), states.reshape(-1)))
    jacobians = [_Problem(model, windows, resolution, 1.0, range(len(FREE)), jacobian=method).jacobian(z)
                 for method in ("finite_difference", "autograd")]  # fmt: skip
    scale = jacobians[1].abs().max()
    assert (jacobians[0] - jacobians[1]).abs().max() < 1e-6 * scale


def test_a_prediction_runs_parameter_sets_side_by_side(prior):
    model = PlantModel(prior, ("pendulum.damping",), PERIOD)
    state = torch.tensor([[0.0, math.pi - 0.3, 0.0, 0.0, 0.0]], dtype=torch.float64)
    voltages = torch.zeros(1, 50, dtype=torch.float64)
    batched = model.predict(torch.tensor([[0.0], [1.0]], dtype=torch.float64), state.expand(2, 1, 5), voltages)
    alone = model.predict(torch.tensor([1.0], dtype=torch.float64), state, voltages)
    assert torch.equal(batched[1], alone)
    swing = lambda angles: (angles[..., 1] - math.pi).abs()[..., -10:].max()  # noqa: E731
    assert swing(batched[1]) < swing(batched[0])  # e times the damping: the swing decays faster
