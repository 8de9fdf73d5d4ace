"""Nonlinear Furuta-pendulum dynamics with a DC motor, from a Lagrangian derivation.

Conventions (INTERFACES.md): `theta` is the arm angle (0 centred, positive motor
voltage accelerates the arm toward +theta); `phi` is the pendulum angle (0
upright, pi hanging, +phi tilts the pendulum toward the direction the arm tip
moves when theta increases). The state vector is, in this order,

    [theta (rad), phi (rad), dtheta (rad/s), dphi (rad/s), current (A)]

Derivation (docs/model.md has it in full). With the pendulum a slender body
(inertia about its own long axis neglected) and

    J0  = arm.inertia + motor.rotor_inertia + m r^2   arm-side inertia (kg m^2)
    Jp  = pendulum.inertia + m l^2                    pendulum about its pivot
    c   = m r l                                       coupling
    mgl = m g l                                       gravity torque scale

the kinetic and potential energies are

    T = 1/2 (J0 + Jp sin^2 phi) dtheta^2 + c cos phi dtheta dphi + 1/2 Jp dphi^2
    V = mgl cos phi

and Lagrange's equations with viscous friction and motor torque k_t i give

    [J0 + Jp s^2   c cos phi] [ddtheta]   [k_t i - b_r dtheta - 2 Jp s co dtheta dphi + c s dphi^2]
    [c cos phi     Jp       ] [ddphi  ] = [-b_p dphi + Jp s co dtheta^2 + mgl s                  ]

with s = sin phi, co = cos phi; the armature obeys L di/dt = V - R i - k_e dtheta. A bearing's Coulomb
friction tau_c tanh(v / v_s) (v_s = `COULOMB_SMOOTHING_SPEED`, a smooth sign that RK4 can integrate) joins
each row's viscous term; the plant YAML has none (Table I gives viscous friction only), so it is zero
unless the env draws it per episode (`env.randomization.coulomb_friction`), an effect the model leaves out.
All functions here are batched over any leading shape and keep the dtype of
their inputs.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from rip_torchrl.plant.params import PlantParams

STATE_NAMES = ("arm_angle", "pendulum_angle", "arm_velocity", "pendulum_velocity", "motor_current")
STATE_DIM = len(STATE_NAMES)

# Physical parameters that enter the dynamics, in the order of
# `physical_vector`; domain randomization scales these.
PHYSICAL_KEYS = (
    "g",
    "arm.length",
    "arm.inertia",
    "arm.damping",
    "pendulum.mass",
    "pendulum.com",
    "pendulum.inertia",
    "pendulum.damping",
    "motor.resistance",
    "motor.inductance",
    "motor.torque_constant",
    "motor.back_emf_constant",
    "motor.rotor_inertia",
    "motor.max_voltage",
)


# Below this speed (rad/s) the Coulomb friction fades linearly to zero instead of jumping at v = 0 (1.5 %
# of the nominal upright balance's pendulum rates of ~0.7 rad/s, and RK4-stable at 1.25 ms substeps).
COULOMB_SMOOTHING_SPEED = 0.01


class Coefficients(NamedTuple):
    """The lumped constants of the equations of motion, each a tensor broadcastable to the batch."""

    arm_side_inertia: Tensor  # J0 (kg m^2)
    pendulum_pivot_inertia: Tensor  # Jp (kg m^2)
    coupling: Tensor  # c = m r l (kg m^2)
    gravity_torque: Tensor  # m g l (N m)
    arm_damping: Tensor  # b_r (N m s/rad)
    pendulum_damping: Tensor  # b_p (N m s/rad)
    torque_constant: Tensor  # k_t (N m/A)
    back_emf_constant: Tensor  # k_e (V s/rad)
    resistance: Tensor  # R (ohm)
    inductance: Tensor  # L (H)
    max_voltage: Tensor  # amplifier saturation (V)
    arm_coulomb_friction: Tensor  # tau_c of the arm's bearing and brushes (N m); 0 in every plant YAML
    pendulum_coulomb_friction: Tensor  # tau_c of the pendulum's bearing and encoder shaft (N m)


def physical_vector(params: PlantParams, dtype: torch.dtype = torch.float32) -> Tensor:
    """The parameters of `PHYSICAL_KEYS` as one tensor of shape [len(PHYSICAL_KEYS)]."""
    return torch.tensor([params.value(key) for key in PHYSICAL_KEYS], dtype=dtype)


def coefficients_from_physical(physical: Tensor) -> Coefficients:
    """Lump physical parameters [..., len(PHYSICAL_KEYS)] into `Coefficients` of shape [...]."""
    values = dict(zip(PHYSICAL_KEYS, physical.unbind(-1), strict=True))
    mass, com, arm_length = values["pendulum.mass"], values["pendulum.com"], values["arm.length"]
    return Coefficients(
        arm_side_inertia=values["arm.inertia"] + values["motor.rotor_inertia"] + mass * arm_length**2,
        pendulum_pivot_inertia=values["pendulum.inertia"] + mass * com**2,
        coupling=mass * arm_length * com,
        gravity_torque=mass * values["g"] * com,
        arm_damping=values["arm.damping"],
        pendulum_damping=values["pendulum.damping"],
        torque_constant=values["motor.torque_constant"],
        back_emf_constant=values["motor.back_emf_constant"],
        resistance=values["motor.resistance"],
        inductance=values["motor.inductance"],
        max_voltage=values["motor.max_voltage"],
        arm_coulomb_friction=torch.zeros_like(values["arm.damping"]),
        pendulum_coulomb_friction=torch.zeros_like(values["pendulum.damping"]),
    )


def coefficients(params: PlantParams, dtype: torch.dtype = torch.float32) -> Coefficients:
    """Scalar-tensor `Coefficients` of one plant (lumped in float64, then cast)."""
    lumped = coefficients_from_physical(physical_vector(params, dtype=torch.float64))
    return Coefficients(*(value.to(dtype) for value in lumped))


def saturate_voltage(voltage: Tensor, k: Coefficients) -> Tensor:
    """The amplifier output: `voltage` clipped to +-max_voltage (V)."""
    return torch.maximum(torch.minimum(voltage, k.max_voltage), -k.max_voltage)


def quasi_static_current(arm_velocity: Tensor, voltage: Tensor, k: Coefficients) -> Tensor:
    """Armature current with L di/dt neglected: (V - k_e dtheta) / R (A)."""
    return (voltage - k.back_emf_constant * arm_velocity) / k.resistance


def accelerations(
    pendulum_angle: Tensor,
    arm_velocity: Tensor,
    pendulum_velocity: Tensor,
    motor_torque: Tensor,
    k: Coefficients,
    coulomb_friction: bool = True,
) -> tuple[Tensor, Tensor]:
    """(ddtheta, ddphi) in rad/s^2 from the 2x2 mass-matrix solve (Cramer's rule). Without
    `coulomb_friction` the Coulomb terms are left out: right (and bit for bit the same) when `k` has none."""
    s = torch.sin(pendulum_angle)
    co = torch.cos(pendulum_angle)
    jp = k.pendulum_pivot_inertia
    m11 = k.arm_side_inertia + jp * s * s
    m12 = k.coupling * co
    rhs_arm = (
        motor_torque
        - k.arm_damping * arm_velocity
        - 2.0 * jp * s * co * arm_velocity * pendulum_velocity
        + k.coupling * s * pendulum_velocity * pendulum_velocity
    )
    rhs_pendulum = (
        -k.pendulum_damping * pendulum_velocity + jp * s * co * arm_velocity * arm_velocity + k.gravity_torque * s
    )
    if coulomb_friction:
        rhs_arm = rhs_arm - k.arm_coulomb_friction * torch.tanh(arm_velocity / COULOMB_SMOOTHING_SPEED)
        rhs_pendulum = rhs_pendulum - k.pendulum_coulomb_friction * torch.tanh(
            pendulum_velocity / COULOMB_SMOOTHING_SPEED
        )
    det = m11 * jp - m12 * m12
    arm_acceleration = (jp * rhs_arm - m12 * rhs_pendulum) / det
    pendulum_acceleration = (m11 * rhs_pendulum - m12 * rhs_arm) / det
    return arm_acceleration, pendulum_acceleration


def has_coulomb_friction(k: Coefficients) -> bool:
    """Whether any row of `k` has a Coulomb friction (reads the tensors: a host sync)."""
    return bool(k.arm_coulomb_friction.any()) or bool(k.pendulum_coulomb_friction.any())


def state_derivative(
    state: Tensor, voltage: Tensor, k: Coefficients, quasi_static: bool | Tensor, coulomb_friction: bool = True
) -> Tensor:
    """d(state)/dt for state [..., 5] and amplifier voltage [...] (already saturated).

    With `quasi_static` the current is the algebraic (V - k_e dtheta)/R and its
    derivative is reported as zero; the stored current component is ignored.
    A bool tensor [...] chooses that per row (a randomized batch whose rows'
    L/R fall either side of the integration substep). `coulomb_friction`: see `accelerations`.
    """
    _, phi, dtheta, dphi, current = state.unbind(-1)
    if isinstance(quasi_static, Tensor):
        # Both forms, then each row's: a row's values are exactly those of its own model.
        dynamic_rate = (voltage - k.resistance * current - k.back_emf_constant * dtheta) / k.inductance
        current = torch.where(quasi_static, quasi_static_current(dtheta, voltage, k), current)
        current_rate = torch.where(quasi_static, torch.zeros_like(dynamic_rate), dynamic_rate)
    elif quasi_static:
        current = quasi_static_current(dtheta, voltage, k)
        current_rate = torch.zeros_like(current)
    else:
        current_rate = (voltage - k.resistance * current - k.back_emf_constant * dtheta) / k.inductance
    ddtheta, ddphi = accelerations(phi, dtheta, dphi, k.torque_constant * current, k, coulomb_friction)
    return torch.stack((dtheta, dphi, ddtheta, ddphi, current_rate), dim=-1)


def mechanical_energy(state: Tensor, k: Coefficients) -> Tensor:
    """Kinetic + potential energy of arm and pendulum (J); potential zero at the pivot height."""
    _, phi, dtheta, dphi, _ = state.unbind(-1)
    s = torch.sin(phi)
    kinetic = (
        0.5 * (k.arm_side_inertia + k.pendulum_pivot_inertia * s * s) * dtheta * dtheta
        + k.coupling * torch.cos(phi) * dtheta * dphi
        + 0.5 * k.pendulum_pivot_inertia * dphi * dphi
    )
    return kinetic + k.gravity_torque * torch.cos(phi)


def pendulum_energy(pendulum_angle: Tensor, pendulum_velocity: Tensor, k: Coefficients) -> Tensor:
    """The pendulum's own energy in the arm's frame, 1/2 Jp dphi^2 + m g l (cos phi - 1), over m g l:
    0 upright at rest, -2 hanging at rest (1). What an energy swing-up pumps (Astrom-Furuta)."""
    kinetic = 0.5 * k.pendulum_pivot_inertia * pendulum_velocity * pendulum_velocity
    return kinetic / k.gravity_torque + torch.cos(pendulum_angle) - 1.0


def magnetic_energy(state: Tensor, k: Coefficients) -> Tensor:
    """1/2 L i^2 (J), the energy stored in the armature inductance."""
    current = state[..., 4]
    return 0.5 * k.inductance * current * current


def linearize_upright(params: PlantParams, quasi_static: bool) -> tuple[Tensor, Tensor]:
    """Analytic (A, B) of d(state)/dt = A state + B voltage about the upright equilibrium, float64.

    The state is [theta, phi, dtheta, dphi, current] for the dynamic motor and
    [theta, phi, dtheta, dphi] for the quasi-static one (the current is then
    algebraic).
    """
    k = coefficients(params, dtype=torch.float64)
    j0, jp, c, mgl = k.arm_side_inertia, k.pendulum_pivot_inertia, k.coupling, k.gravity_torque
    det = j0 * jp - c * c
    kt, ke, resistance = k.torque_constant, k.back_emf_constant, k.resistance
    # Generalized forces, linear in (dtheta, dphi, phi, torque): the mass matrix
    # at phi = 0 is [[j0, c], [c, jp]]; its inverse is [[jp, -c], [-c, j0]] / det.
    arm_force = {"dtheta": -k.arm_damping, "phi": 0.0, "dphi": 0.0}
    pendulum_force = {"dtheta": 0.0, "phi": mgl, "dphi": -k.pendulum_damping}
    n = 4 if quasi_static else 5
    a = torch.zeros(n, n, dtype=torch.float64)
    b = torch.zeros(n, 1, dtype=torch.float64)
    a[0, 2] = 1.0
    a[1, 3] = 1.0
    column = {"phi": 1, "dtheta": 2, "dphi": 3}
    for name, index in column.items():
        a[2, index] = (jp * arm_force[name] - c * pendulum_force[name]) / det
        a[3, index] = (j0 * pendulum_force[name] - c * arm_force[name]) / det
    # Motor torque enters the arm row only: tau = kt * i.
    arm_gain, pendulum_gain = jp / det, -c / det
    if quasi_static:
        # tau = kt (V - ke dtheta) / R
        a[2, 2] += arm_gain * (-kt * ke / resistance)
        a[3, 2] += pendulum_gain * (-kt * ke / resistance)
        b[2, 0] = arm_gain * kt / resistance
        b[3, 0] = pendulum_gain * kt / resistance
    else:
        a[2, 4] = arm_gain * kt
        a[3, 4] = pendulum_gain * kt
        a[4, 2] = -ke / k.inductance
        a[4, 4] = -resistance / k.inductance
        b[4, 0] = 1.0 / k.inductance
    return a, b
