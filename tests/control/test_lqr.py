"""LQR on the ZOH-discretized linearization balances the nonlinear plant."""

import pytest
import torch

from rip_torchrl.control.lqr import discrete_lqr, discretize_zoh
from rip_torchrl.plant.dynamics import coefficients, linearize_upright
from rip_torchrl.plant.simulator import Simulator

f64 = torch.float64


def test_zoh_discretization_of_a_double_integrator():
    a = torch.tensor([[0.0, 1.0], [0.0, 0.0]], dtype=f64)
    b = torch.tensor([[0.0], [1.0]], dtype=f64)
    ad, bd = discretize_zoh(a, b, 0.1)
    torch.testing.assert_close(ad, torch.tensor([[1.0, 0.1], [0.0, 1.0]], dtype=f64))
    torch.testing.assert_close(bd, torch.tensor([[0.005], [0.1]], dtype=f64))


@pytest.mark.parametrize("plant_name", ["seed_plant", "qube_plant"])
def test_lqr_balances_from_a_tilt(request, plant_name):
    plant = request.getfixturevalue(plant_name)
    simulator = Simulator(plant)
    a, b = linearize_upright(plant, quasi_static=simulator.quasi_static)
    ad, bd = discretize_zoh(a, b, 0.005)
    n = a.shape[0]
    gain = discrete_lqr(ad, bd, torch.diag(torch.tensor([20.0, 50.0, 0.5, 0.5, 0.0][:n], dtype=f64)),
                        torch.tensor([[0.05]], dtype=f64))[0]  # fmt: skip
    closed_loop = torch.linalg.eigvals(ad - bd @ gain.unsqueeze(0)).abs()
    assert closed_loop.max() < 1.0
    k = coefficients(plant, f64)
    state = torch.tensor([0.0, 0.1, 0.0, 0.0, 0.0], dtype=f64)
    for _ in range(600):
        voltage = -(state[:n] @ gain)
        state = simulator.step(state, voltage, k)
    print(f"{plant.name}: state after 3 s of LQR from phi = 0.1 rad: {state.numpy().round(5)}")
    assert state[:4].abs().max() < 1e-3
