"""The model a fit adjusts: the project's simulator (`plant.simulator`) with some plant parameters free,
each as a log-scale on its prior value, so a fitted value stays positive and steps are relative."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from rip_torchrl.plant.dynamics import PHYSICAL_KEYS, coefficients_from_physical, physical_vector
from rip_torchrl.plant.params import PlantParams
from rip_torchrl.plant.simulator import MotorModel, Simulator
from rip_torchrl.sysid.data import SysidError


class PlantModel:
    """The prior plant with the parameters `free` scaled by exp(log_scale). An entry of `free` may tie
    keys with '+' to one scale: `motor.torque_constant+motor.back_emf_constant` (equal in SI units for a
    DC motor) scales both by the same factor."""

    def __init__(self, prior: PlantParams, free: Sequence[str], period: float, substeps: int = 4,
                 motor_model: MotorModel = "auto") -> None:  # fmt: skip
        groups = [entry.split("+") for entry in free]
        keys = [key for group in groups for key in group]
        unknown = [key for key in keys if key not in PHYSICAL_KEYS]
        if unknown:
            raise SysidError(f"free: unknown plant parameter(s) {', '.join(unknown)} "
                             f"(known: {', '.join(PHYSICAL_KEYS)})")  # fmt: skip
        if len(set(keys)) != len(keys) or not free:
            raise SysidError(f"free = {list(free)}: name each parameter to fit once, at least one")
        zero = [key for key in keys if prior.value(key) <= 0.0]
        if zero:
            raise SysidError(f"free: {', '.join(zero)} is 0 in the prior plant '{prior.name}'; a fit scales the "
                             "prior value, so give it a non-zero estimate")  # fmt: skip
        try:
            self.simulator = Simulator(prior, period=period, substeps=substeps, motor_model=motor_model)
        except ValueError as error:
            raise SysidError(str(error)) from None
        self.prior = prior
        self.free = tuple(free)
        self.prior_physical = physical_vector(prior, dtype=torch.float64)
        # log of the physical vector = log prior + selection @ log_scale
        self.selection = torch.zeros(len(PHYSICAL_KEYS), len(free), dtype=torch.float64)
        for column, group in enumerate(groups):
            for key in group:
                self.selection[PHYSICAL_KEYS.index(key), column] = 1.0
        self.keys = tuple(keys)

    @property
    def state_dim(self) -> int:
        """The plant state a window starts from: angles and velocities, and the current of a dynamic motor."""
        return 4 if self.simulator.quasi_static else 5

    def physical(self, log_scale: Tensor) -> Tensor:
        """The parameters of `PHYSICAL_KEYS` [..., len(PHYSICAL_KEYS)] for `log_scale` [..., len(free)]."""
        return self.prior_physical * torch.exp(log_scale @ self.selection.T)

    def predict(self, log_scale: Tensor, initial_state: Tensor, voltages: Tensor) -> Tensor:
        """Angles [..., N, W, 2] after each of W periods of `voltages` [N, W] (V) from `initial_state`
        [..., N, state_dim]; a batch of parameter sets `log_scale` [..., len(free)] runs side by side."""
        k = coefficients_from_physical(self.physical(log_scale))
        k = type(k)(*(value.unsqueeze(-1) for value in k))  # broadcast over the N windows
        state = initial_state
        if self.state_dim == 4:
            state = torch.cat((state, torch.zeros_like(state[..., :1])), dim=-1)
        angles = []
        for step in range(voltages.shape[-1]):
            state = self.simulator.step(state, voltages[..., step], k)
            angles.append(state[..., :2])
        return torch.stack(angles, dim=-2)

    def plant(self, log_scale: Tensor, name: str) -> PlantParams:
        """The prior plant with the fitted values (and `name`)."""
        physical = self.physical(log_scale)
        values = {key: float(physical[PHYSICAL_KEYS.index(key)]) for key in self.keys}
        return self.prior.replace(name=name, **values)
