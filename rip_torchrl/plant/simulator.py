"""Fixed-step RK4 integration of the plant over one control period.

The voltage is held constant over the period (zero-order hold, as a PWM
amplifier driven at 200 Hz does). The period is split into `substeps` RK4 steps.

Motor models:
- `dynamic`: the armature current is an integrated state. Needed when L/R is
  comparable to or longer than the control period (the seed's 0.2509 H /
  6.8357 ohm = 36.7 ms delays the torque by several periods).
- `quasi_static`: L di/dt is neglected, i = (V - k_e dtheta) / R. Right when
  L/R is far below the substep, where the current ODE is stiff and explicit RK4
  would need sub-0.4 ms steps to stay stable (QUBE-Servo 2: 1.16 mH / 8.4 ohm
  = 0.14 ms).
- `auto`: `dynamic` when the substep resolves L/R (substep <= L/R), else
  `quasi_static`, decided per row from each row's own coefficients: a
  randomized inductance (the seed's 0.2509 H may be a slip for mH) puts rows
  either side of the substep in one batch.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import torch
from torch import Tensor

from rip_torchrl.plant.dynamics import (
    Coefficients,
    has_coulomb_friction,
    quasi_static_current,
    saturate_voltage,
    state_derivative,
)
from rip_torchrl.plant.params import PlantParams

MotorModel = Literal["auto", "dynamic", "quasi_static"]

# Explicit RK4 is stable for h * lambda down to about -2.785 on the real axis.
_RK4_STABILITY_LIMIT = 2.785


def rk4_advance(
    state: Tensor,
    voltage: Tensor,
    k: Coefficients,
    period: float,
    substeps: int,
    quasi_static: bool | Tensor,
    held_voltage: Tensor | None = None,
    held_substeps: Tensor | None = None,
    coulomb_friction: bool = True,
) -> Tensor:
    """State after `period` seconds of `voltage` (V, saturated here), in `substeps` RK4 steps.

    With `held_voltage` and `held_substeps` ([...], int) the first `held_substeps` substeps still apply
    `held_voltage` (the previous period's): a measurement-to-actuation latency of that many substeps.
    `quasi_static` is one motor model for every row or a bool tensor [...] of each row's;
    `coulomb_friction=False` leaves out the Coulomb terms of a `k` that has none.
    """
    new_voltage = saturate_voltage(voltage, k)
    if held_voltage is not None:
        held_voltage = saturate_voltage(held_voltage, k)
    h = period / substeps
    for substep in range(substeps):
        voltage = (
            new_voltage if held_voltage is None else torch.where(substep < held_substeps, held_voltage, new_voltage)
        )
        k1 = state_derivative(state, voltage, k, quasi_static, coulomb_friction)
        k2 = state_derivative(state + (0.5 * h) * k1, voltage, k, quasi_static, coulomb_friction)
        k3 = state_derivative(state + (0.5 * h) * k2, voltage, k, quasi_static, coulomb_friction)
        k4 = state_derivative(state + h * k3, voltage, k, quasi_static, coulomb_friction)
        state = state + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
    if isinstance(quasi_static, Tensor):
        current = torch.where(quasi_static, quasi_static_current(state[..., 2], voltage, k), state[..., 4])
        state = torch.cat((state[..., :4], current.unsqueeze(-1)), dim=-1)
    elif quasi_static:
        current = quasi_static_current(state[..., 2], voltage, k)
        state = torch.cat((state[..., :4], current.unsqueeze(-1)), dim=-1)
    return state


class StepTerms(NamedTuple):
    """Which terms a step of coefficients `k` needs (`Simulator.terms`): `quasi_static` one motor model
    for every row or a bool tensor [...] of each row's, `coulomb_friction` whether any row has one."""

    quasi_static: bool | Tensor
    coulomb_friction: bool


class Simulator:
    """Advances batched plant states by one control period.

    Args:
        params: the nominal plant; its motor model is `motor_model` under `auto` (what
            the baseline and sysid read), while `step` decides per row.
        period: control period Ts (s).
        substeps: RK4 steps per period.
        motor_model: see the module docstring.
        compile: run `rk4_advance` through `torch.compile` (one fused kernel per
            period; the first call per batch shape and dtype compiles, tens of s).
    """

    def __init__(
        self,
        params: PlantParams,
        period: float = 0.005,
        substeps: int = 4,
        motor_model: MotorModel = "auto",
        compile: bool = False,
    ) -> None:
        if substeps < 1:
            raise ValueError(f"substeps = {substeps}: must be >= 1")
        if period <= 0:
            raise ValueError(f"period = {period}: must be > 0 s")
        substep = period / substeps
        time_constant = params.electrical_time_constant
        per_row = motor_model == "auto"
        if motor_model == "auto":
            motor_model = "dynamic" if substep <= time_constant else "quasi_static"
        if motor_model == "dynamic" and substep >= _RK4_STABILITY_LIMIT * time_constant:
            raise ValueError(
                f"motor_model = 'dynamic' with substep {substep * 1e3:.3g} ms is unstable for the "
                f"electrical time constant L/R = {time_constant * 1e3:.3g} ms of plant '{params.name}' "
                f"(RK4 needs substep < {_RK4_STABILITY_LIMIT * time_constant * 1e3:.3g} ms): use "
                "motor_model = 'quasi_static' or more substeps"
            )
        if motor_model not in ("dynamic", "quasi_static"):
            raise ValueError(f"motor_model = {motor_model!r}: expected 'auto', 'dynamic' or 'quasi_static'")
        self.params = params
        self.period = period
        self.substeps = substeps
        self.per_row_motor_model = per_row
        self.motor_model: MotorModel = motor_model
        self._advance = torch.compile(rk4_advance, fullgraph=True, dynamic=False) if compile else rk4_advance

    @property
    def quasi_static(self) -> bool:
        return self.motor_model == "quasi_static"

    @property
    def substep(self) -> float:
        """One RK4 step (s): the resolution of a latency."""
        return self.period / self.substeps

    def step(
        self,
        state: Tensor,
        voltage: Tensor,
        k: Coefficients,
        held_voltage: Tensor | None = None,
        held_substeps: Tensor | None = None,
        terms: StepTerms | None = None,
    ) -> Tensor:
        """State [..., 5] after one period of `voltage` [...] (V) with coefficients `k`; with
        `held_voltage` [...] (V) applied for the first `held_substeps` [...] substeps (a latency).
        `terms`: `self.terms(k)`, read once where `k` changes (else every term, each row's motor model)."""
        if terms is None:
            terms = StepTerms(self._quasi_static_rows(k), coulomb_friction=True)
        return self._advance(state, voltage, k, self.period, self.substeps, terms.quasi_static, held_voltage,
                             held_substeps, terms.coulomb_friction)  # fmt: skip

    def terms(self, k: Coefficients) -> StepTerms:
        """The terms every step with `k` needs: one motor model where all rows share it (a mixed batch
        computes both current forms), the Coulomb terms only where a row has friction. It reads the
        tensors (a host sync), so call it when `k` changes, not per step."""
        quasi_static = self._quasi_static_rows(k)
        if isinstance(quasi_static, Tensor) and bool((quasi_static == quasi_static.flatten()[0]).all()):
            quasi_static = bool(quasi_static.flatten()[0])
        return StepTerms(quasi_static, has_coulomb_friction(k))

    def _quasi_static_rows(self, k: Coefficients) -> bool | Tensor:
        return (k.inductance < self.substep * k.resistance) if self.per_row_motor_model else self.quasi_static
