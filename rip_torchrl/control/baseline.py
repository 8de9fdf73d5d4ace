"""The classical answer: Astrom-Furuta energy swing-up, then LQR about upright.

Swing-up pumps the pendulum energy E = 1/2 Jp dphi^2 + m g l (cos phi - 1)
(0 upright at rest) toward 0: with our conventions dE/dt = -c cos(phi) dphi
ddtheta, so the arm is accelerated against sign(cos(phi) dphi) in proportion to
the energy deficit, while a PD term keeps the arm near the centre and inside its
travel. Near upright an LQR designed on the linearized, ZOH-discretized plant
takes over. The controller reads the true plant state (sim only).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from rip_torchrl.control.lqr import discrete_lqr, discretize_zoh
from rip_torchrl.plant.dynamics import coefficients, linearize_upright
from rip_torchrl.plant.params import PlantParams
from rip_torchrl.plant.simulator import Simulator
from rip_torchrl.task.reward import wrap_angle


@dataclass(frozen=True)
class BaselineGains:
    """energy: V per J of energy deficit; arm_position (V/rad) and arm_damping (V s/rad)
    centre the arm during swing-up; catch_angle: |phi| (rad) below which LQR takes
    over; swing_amplitude: how far (rad) the arm is sent to pump; lqr_state_weights / lqr_voltage_weight: Q diagonal and R of the LQR."""

    energy: float = 20.0
    swing_amplitude: float = 0.5
    arm_position: float = 6.0
    arm_damping: float = 0.5
    catch_angle: float = 0.35
    lqr_state_weights: tuple[float, ...] = (20.0, 50.0, 0.5, 0.5, 0.0)
    lqr_voltage_weight: float = 0.05


class EnergySwingUpLQR:
    """Maps true plant states [..., 5] to normalized actions [..., 1] in [-1, 1]."""

    def __init__(self, plant: PlantParams, period: float, simulator: Simulator, gains: BaselineGains | None = None):
        self.gains = gains or BaselineGains()
        self.plant = plant
        quasi_static = simulator.quasi_static
        a, b = linearize_upright(plant, quasi_static=quasi_static)
        ad, bd = discretize_zoh(a, b, period)
        n = a.shape[0]
        q = torch.diag(torch.tensor(self.gains.lqr_state_weights[:n], dtype=torch.float64))
        r = torch.tensor([[self.gains.lqr_voltage_weight]], dtype=torch.float64)
        self.lqr_gain = discrete_lqr(ad, bd, q, r)[0]
        k = coefficients(plant, dtype=torch.float64)
        self._pendulum_inertia = float(k.pendulum_pivot_inertia)
        self._gravity_torque = float(k.gravity_torque)

    def __call__(self, state: Tensor) -> Tensor:
        g = self.gains
        theta, phi, dtheta, dphi = state[..., 0], wrap_angle(state[..., 1]), state[..., 2], state[..., 3]
        energy = 0.5 * self._pendulum_inertia * dphi * dphi + self._gravity_torque * (torch.cos(phi) - 1.0)
        pump = torch.sign(torch.cos(phi) * dphi)
        pump = torch.where(pump == 0, torch.ones_like(pump), pump)
        arm_target = (g.energy * energy * pump).clamp(-g.swing_amplitude, g.swing_amplitude)
        swing_voltage = g.arm_position * (arm_target - theta) - g.arm_damping * dtheta
        x = torch.stack((theta, phi, dtheta, dphi, state[..., 4])[: self.lqr_gain.shape[0]], dim=-1)
        lqr_voltage = -(x.to(torch.float64) @ self.lqr_gain).to(state.dtype)
        voltage = torch.where(phi.abs() < g.catch_angle, lqr_voltage, swing_voltage)
        return (voltage / self.plant.motor.max_voltage).clamp(-1.0, 1.0).unsqueeze(-1)
