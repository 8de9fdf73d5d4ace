"""The classical answer: Astrom-Furuta energy swing-up, then LQR about upright.

Swing-up commands an arm acceleration and turns it into a voltage through the
plant model; a braking look-ahead keeps the arm inside its travel; near upright
an LQR takes over. The controller reads the true plant state (sim only).

Pumping. The pendulum energy E = 1/2 Jp dphi^2 + m g l (cos phi - 1) (0 upright
at rest) changes as dE/dt = -c s ddtheta with s = cos(phi) dphi (c = m r l), so
the commanded arm acceleration is

    ddtheta* = -a_pump sat(k_E (e_target - E / (2 m g l))) tanh(s / s_0)   pumping
               + w (k_x (theta_ref - theta) - k_d dtheta) - k_p theta       arm placement

The pumping term pushes hardest where |s| is large (the pendulum passing the
bottom), which is where arm travel buys the most energy. The normalized
target e_target sits well above 0: the pendulum bearing takes a large share
of the energy on every pass (on seed_rip about half of 2 m g l on a pass
through the bottom to upright), so the pump stays saturated until the
pendulum enters the catch region; a signed deficit removes energy after an
overshoot. The placement terms act mostly while the pump rests
(w = 1 - tanh^2(s / s_0)): they put the arm at
theta_ref = L tanh((s + T ds/dt) / s_1), on the side from which the next push
starts (s is predicted T seconds ahead with the free-pendulum ds/dt), so each
push can use the whole travel; k_p is a weak always-on centring.

Acceleration to voltage. The torque for ddtheta* comes from inverting the arm
row of the nonlinear equations of motion (pendulum reaction, centrifugal and
Coriolis terms, friction included). The armature lags the voltage by L/R
(36.7 ms on seed_rip), so the voltage is the one that brings the measured
current to the required current within `current_horizon`, back-EMF included;
on a quasi-static motor this is V = R i* + k_e dtheta.

Arm travel. Every period the controller predicts where the arm would stop
under full reverse voltage, including the current's lag before the braking
torque builds up; if that point lies beyond the travel minus a margin, it
brakes at full voltage instead, in either mode (the LQR can also run the arm
out while catching).

Catch. Inside |phi| < catch_angle the LQR designed on the linearized,
ZOH-discretized plant (the 5-state model with the current on a dynamic motor)
balances the pendulum.

The pumping and placement gains are per plant: `BaselineGains.for_plant`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import torch
from torch import Tensor

from rip_torchrl.control.lqr import discrete_lqr, discretize_zoh
from rip_torchrl.plant.dynamics import coefficients, linearize_upright, pendulum_energy
from rip_torchrl.plant.params import PlantParams
from rip_torchrl.plant.simulator import Simulator
from rip_torchrl.task.reward import wrap_angle


@dataclass(frozen=True)
class BaselineGains:
    """Tunables of `EnergySwingUpLQR`; the defaults are tuned for `seed_rip`.

    Energies are normalized by 2 m g l (the hanging-to-upright gap); s is
    cos(phi) dphi (rad/s).

    pump_acceleration (rad/s^2): commanded arm acceleration at full deficit and |s| >> pump_rate.
    energy_gain (1): gain on the normalized deficit; the product saturates at 1.
    energy_target (1): normalized energy pumped toward; well above 0 so the pump stays on until
        the catch (see the module docstring).
    pump_rate (rad/s): s_0, the |s| at which pumping is ~76 % on.
    arm_position (1/s^2): k_p, always-on centring stiffness.
    arm_damping (1/s): k_d, arm damping while the pump rests.
    preposition_stiffness (1/s^2): k_x, pull toward theta_ref while the pump rests.
    preposition_amplitude (rad): L, how far out theta_ref sits.
    preposition_rate (rad/s): s_1, the s scale of theta_ref.
    preposition_lead (s): T, how far ahead s is predicted for theta_ref.
    current_horizon (s): time in which the voltage brings the current to the required value.
    arm_travel (rad): the controller keeps |theta| inside min(arm_travel, arm.limit).
    limit_margin (rad): brake when the predicted stop lies within this of the travel.
    braking_fraction (1): share of the full-voltage deceleration the look-ahead counts on.
    catch_angle (rad): |phi| below which the LQR balances.
    lqr_state_weights / lqr_voltage_weight: Q diagonal (state units) and R (1/V^2) of the LQR.
    """

    pump_acceleration: float = 57.72
    energy_gain: float = 9.977
    energy_target: float = 0.2498
    pump_rate: float = 5.767
    arm_position: float = 1.861
    arm_damping: float = 2.501
    preposition_stiffness: float = 13.17
    preposition_amplitude: float = 0.3254
    preposition_rate: float = 2.125
    preposition_lead: float = 0.159
    current_horizon: float = 0.01
    arm_travel: float = math.pi / 3
    limit_margin: float = 0.05776
    braking_fraction: float = 0.7576
    catch_angle: float = 0.4516
    lqr_state_weights: tuple[float, ...] = (20.0, 50.0, 0.5, 0.5, 0.0)
    lqr_voltage_weight: float = 0.05

    @classmethod
    def for_plant(cls, plant: PlantParams) -> BaselineGains:
        """The gains tuned for `plant` (by name); `seed_rip`'s defaults for any other plant.

        Both sets come from a random search on the default reset
        distribution. seed_rip's heavily damped pendulum and 36.7 ms current
        lag want hard pushes; its set also swings the QUBE up, but runs that
        arm closer to pi/3 than the QUBE's gentler set. Rescaling seed_rip's
        set by the pendulum frequency does not carry over to the QUBE.
        """
        return dataclasses.replace(cls(), **_TUNED.get(plant.name, {}))


_TUNED: dict[str, dict[str, float]] = {
    "seed_rip": {},
    "qube_servo2": {
        "pump_acceleration": 41.5,
        "energy_gain": 2.176,
        "energy_target": 0.4889,
        "pump_rate": 3.797,
        "arm_position": 5.456,
        "arm_damping": 2.66,
        "preposition_stiffness": 33.43,
        "preposition_amplitude": 0.1351,
        "preposition_rate": 1.15,
        "preposition_lead": 0.03147,
        "limit_margin": 0.07709,
        "braking_fraction": 0.4012,
        "catch_angle": 0.3545,
    },
}


class EnergySwingUpLQR:
    """Maps true plant states [..., 5] to normalized actions [..., 1] in [-1, 1].

    `gains=None` takes `BaselineGains.for_plant(plant)`.
    """

    def __init__(self, plant: PlantParams, period: float, simulator: Simulator, gains: BaselineGains | None = None):
        self.gains = gains or BaselineGains.for_plant(plant)
        self.plant = plant
        quasi_static = simulator.quasi_static
        a, b = linearize_upright(plant, quasi_static=quasi_static)
        ad, bd = discretize_zoh(a, b, period)
        n = a.shape[0]
        q = torch.diag(torch.tensor(self.gains.lqr_state_weights[:n], dtype=torch.float64))
        r = torch.tensor([[self.gains.lqr_voltage_weight]], dtype=torch.float64)
        self.lqr_gain = discrete_lqr(ad, bd, q, r)[0]
        k = coefficients(plant, dtype=torch.float64)
        self._coefficients = k
        self._arm_inertia = float(k.arm_side_inertia)
        self._pendulum_inertia = float(k.pendulum_pivot_inertia)
        self._coupling = float(k.coupling)
        self._gravity_torque = float(k.gravity_torque)
        self._arm_damping = float(k.arm_damping)
        self._pendulum_damping = float(k.pendulum_damping)
        self._torque_constant = float(k.torque_constant)
        self._back_emf_constant = float(k.back_emf_constant)
        self._resistance = float(k.resistance)
        self._max_voltage = plant.motor.max_voltage
        # The simulator ignores L on a quasi-static motor, so no lag to invert.
        self._lag = 0.0 if quasi_static else plant.electrical_time_constant
        # Share of the current gap left after current_horizon of constant voltage.
        self._current_decay = math.exp(-self.gains.current_horizon / self._lag) if self._lag > 0 else 0.0
        self._travel = min(self.gains.arm_travel, plant.arm.limit) - self.gains.limit_margin

    def __call__(self, state: Tensor) -> Tensor:
        theta, phi, dtheta, dphi, current = state.unbind(-1)
        phi = wrap_angle(phi)
        swing = self._swing_voltage(theta, phi, dtheta, dphi, current)
        x = torch.stack((theta, phi, dtheta, dphi, current)[: self.lqr_gain.shape[0]], dim=-1)
        lqr = -(x.to(torch.float64) @ self.lqr_gain).to(state.dtype)
        voltage = torch.where(phi.abs() < self.gains.catch_angle, lqr, swing)
        brake = self._stopping_point(theta, phi, dtheta, current).abs() > self._travel
        voltage = torch.where(brake, -self._max_voltage * torch.sign(dtheta), voltage)
        return (voltage / self._max_voltage).clamp(-1.0, 1.0).unsqueeze(-1)

    def _swing_voltage(self, theta: Tensor, phi: Tensor, dtheta: Tensor, dphi: Tensor, current: Tensor) -> Tensor:
        """Voltage (V) of the pumping + arm-placement law."""
        g = self.gains
        sin, cos = torch.sin(phi), torch.cos(phi)
        deficit = (g.energy_target - 0.5 * pendulum_energy(phi, dphi, self._coefficients)) * g.energy_gain
        s = cos * dphi
        # ds/dt of the free pendulum (arm at rest, no damping): enough to see a push coming.
        s_rate = -sin * dphi * dphi + cos * sin * self._gravity_torque / self._pendulum_inertia
        pump = torch.tanh(s / g.pump_rate)
        rest = 1.0 - pump * pump
        target = g.preposition_amplitude * torch.tanh((s + g.preposition_lead * s_rate) / g.preposition_rate)
        acceleration = (
            -g.pump_acceleration * deficit.clamp(-1.0, 1.0) * pump
            + rest * (g.preposition_stiffness * (target - theta) - g.arm_damping * dtheta)
            - g.arm_position * theta
        )
        torque = self._torque_for(acceleration, sin, cos, dtheta, dphi)
        required = torque / self._torque_constant
        decay = self._current_decay
        # Constant V over the horizon gives i = i_ss + (i0 - i_ss) decay, i_ss = (V - k_e dtheta) / R.
        return self._back_emf_constant * dtheta + self._resistance * (required - decay * current) / (1.0 - decay)

    def _torque_for(self, acceleration: Tensor, sin: Tensor, cos: Tensor, dtheta: Tensor, dphi: Tensor) -> Tensor:
        """Motor torque (N m) giving arm `acceleration` (rad/s^2), from the equations of motion of `dynamics`."""
        jp, c = self._pendulum_inertia, self._coupling
        pendulum_force = -self._pendulum_damping * dphi + jp * sin * cos * dtheta * dtheta + self._gravity_torque * sin
        pendulum_acceleration = (pendulum_force - c * cos * acceleration) / jp
        return (
            (self._arm_inertia + jp * sin * sin) * acceleration
            + c * cos * pendulum_acceleration
            + self._arm_damping * dtheta
            + 2.0 * jp * sin * cos * dtheta * dphi
            - c * sin * dphi * dphi
        )

    def _stopping_point(self, theta: Tensor, phi: Tensor, dtheta: Tensor, current: Tensor) -> Tensor:
        """Where the arm would stop (rad) under full reverse voltage from now on.

        The deceleration is the stall torque over the arm's effective inertia
        with the pendulum free (J0 + Jp sin^2 - c^2 cos^2 / Jp), scaled by
        braking_fraction. On a dynamic motor the torque first has to swing
        from its present value: with first-order lag L/R that costs a dead
        time of L/R (1 + a_now / a_brake), a_now the present outward
        acceleration.
        """
        sin, cos = torch.sin(phi), torch.cos(phi)
        jp, c = self._pendulum_inertia, self._coupling
        inertia = self._arm_inertia + jp * sin * sin - (c * cos) ** 2 / jp
        direction = torch.sign(dtheta)
        braking_current = (self._max_voltage + self._back_emf_constant * dtheta.abs()) / self._resistance
        deceleration = self.gains.braking_fraction * self._torque_constant * braking_current / inertia
        outward = self._torque_constant * current * direction / inertia
        dead_time = self._lag * (1.0 + outward / deceleration).clamp(min=0.0)
        return theta + dtheta * dead_time + direction * dtheta * dtheta / (2.0 * deceleration)
