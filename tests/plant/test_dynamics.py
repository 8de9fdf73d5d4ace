"""Physics of the Furuta model: invariants, conventions, integrator order, linearization."""

import math

import pytest
import torch

from rip_torchrl.plant.dynamics import (
    COULOMB_SMOOTHING_SPEED,
    coefficients,
    linearize_upright,
    magnetic_energy,
    mechanical_energy,
    state_derivative,
)
from rip_torchrl.plant.simulator import Simulator, StepTerms

f64 = torch.float64


def _simulate(plant, state, voltage, seconds, substeps=4, motor_model="auto", period=0.005):
    simulator = Simulator(plant, period=period, substeps=substeps, motor_model=motor_model)
    k = coefficients(plant, dtype=state.dtype)
    trajectory = [state]
    for _ in range(round(seconds / period)):
        state = simulator.step(state, voltage, k)
        trajectory.append(state)
    return torch.stack(trajectory)


def _conservative(plant):
    """Friction and motor coupling removed: a free, lossless double pendulum."""
    return plant.replace(
        **{
            "arm.damping": 0.0,
            "pendulum.damping": 0.0,
            "motor.torque_constant": 0.0,
            "motor.back_emf_constant": 0.0,
        }
    )


def test_energy_is_conserved_without_friction_and_motor(seed_plant):
    plant = _conservative(seed_plant)
    state = torch.tensor([0.3, 2.0, 4.0, -3.0, 0.0], dtype=f64)
    trajectory = _simulate(plant, state, torch.tensor(0.0, dtype=f64), seconds=5.0, substeps=5)
    energy = mechanical_energy(trajectory, coefficients(plant, f64))
    drift = ((energy - energy[0]).abs().max() / energy[0].abs()).item()
    print(f"relative mechanical energy drift over 5 s: {drift:.2e}")
    assert drift < 1e-6


def test_power_balance_with_motor_and_friction(seed_plant):
    """d/dt (mechanical + 1/2 L i^2) = V i - R i^2 - b_r dtheta^2 - b_p dphi^2 (+ (k_t - k_e) i dtheta)."""
    k = coefficients(seed_plant, f64)
    generator = torch.Generator().manual_seed(1)
    states = torch.randn(64, 5, generator=generator, dtype=f64) * torch.tensor([1.0, 3.0, 5.0, 10.0, 1.0], dtype=f64)
    voltage = torch.randn(64, generator=generator, dtype=f64) * 10
    states.requires_grad_(True)
    total = (mechanical_energy(states, k) + magnetic_energy(states, k)).sum()
    (gradient,) = torch.autograd.grad(total, states)
    rates = state_derivative(states.detach(), voltage, k, quasi_static=False)
    power = (gradient * rates).sum(-1)
    _, _, dtheta, dphi, current = states.detach().unbind(-1)
    expected = (
        voltage * current
        - k.resistance * current**2
        - k.arm_damping * dtheta**2
        - k.pendulum_damping * dphi**2
        + (k.torque_constant - k.back_emf_constant) * current * dtheta
    )
    error = ((power - expected).abs() / (expected.abs() + 1e-3)).max().item()
    print(f"max relative power-balance error: {error:.2e}")
    assert error < 1e-9


def test_coulomb_friction_dissipates_its_torque_times_the_speed(seed_plant):
    """A bearing's Coulomb friction tau_c (the plant YAML has none; the env draws it) takes tau_c tanh(v / v_s) |v|
    from the mechanical energy, about tau_c |v| above the smoothing speed v_s: the power balance above, plus it."""
    friction = {"arm_coulomb_friction": torch.tensor(0.004, dtype=f64),
                "pendulum_coulomb_friction": torch.tensor(0.0008, dtype=f64)}  # fmt: skip
    k = coefficients(seed_plant, f64)._replace(**friction)
    generator = torch.Generator().manual_seed(2)
    states = torch.randn(64, 5, generator=generator, dtype=f64) * torch.tensor([1.0, 3.0, 5.0, 10.0, 1.0], dtype=f64)
    voltage = torch.randn(64, generator=generator, dtype=f64) * 10
    rates = state_derivative(states, voltage, k, quasi_static=False)
    without = state_derivative(states, voltage, coefficients(seed_plant, f64), quasi_static=False)
    states.requires_grad_(True)
    (gradient,) = torch.autograd.grad((mechanical_energy(states, k) + magnetic_energy(states, k)).sum(), states)
    _, _, dtheta, dphi, _ = states.detach().unbind(-1)
    lost = (gradient * (without - rates)).sum(-1)
    smooth_sign = lambda speed: torch.tanh(speed / COULOMB_SMOOTHING_SPEED)  # noqa: E731
    expected = (friction["arm_coulomb_friction"] * smooth_sign(dtheta) * dtheta
                + friction["pendulum_coulomb_friction"] * smooth_sign(dphi) * dphi)  # fmt: skip
    assert torch.allclose(lost, expected, rtol=1e-9, atol=1e-12)
    assert bool((lost >= 0).all())


def test_coulomb_friction_stops_a_swinging_pendulum_in_finite_time_where_viscous_damping_only_slows_it(seed_plant):
    # The arm held by a shorted, massive motor is not needed: the pendulum's own bearing decides. Linear decay
    # (Coulomb) against exponential decay (viscous): after the same time the Coulomb amplitude is near zero.
    plant = seed_plant.replace(**{"pendulum.damping": 0.0, "arm.damping": 0.0})
    simulator = Simulator(plant)
    k = coefficients(plant, f64)._replace(pendulum_coulomb_friction=torch.tensor(0.002, dtype=f64))
    state = torch.tensor([0.0, math.pi - 0.3, 0.0, 0.0, 0.0], dtype=f64)
    for _ in range(round(20.0 / 0.005)):
        state = simulator.step(state, torch.tensor(0.0, dtype=f64), k)
    assert abs(state[3].item()) < 0.05 and abs(state[1].item() - math.pi) < 0.05


def test_arm_coast_down_time_constant_quasi_static(seed_plant):
    # A massless pendulum (inertia only) decouples: the arm coasts against
    # bearing friction and the back-EMF braking of the shorted motor.
    plant = seed_plant.replace(**{"pendulum.mass": 0.0})
    inertia = plant.arm.inertia + plant.motor.rotor_inertia
    motor = plant.motor
    tau = inertia / (plant.arm.damping + motor.torque_constant * motor.back_emf_constant / motor.resistance)
    state = torch.tensor([0.0, math.pi, 10.0, 0.0, 0.0], dtype=f64)
    period = 0.005
    trajectory = _simulate(plant, state, torch.tensor(0.0, dtype=f64), 1.0, motor_model="quasi_static")
    times = torch.arange(trajectory.shape[0], dtype=f64) * period
    expected = 10.0 * torch.exp(-times / tau)
    error = ((trajectory[:, 2] - expected).abs().max() / 10.0).item()
    print(f"coast-down tau = {tau:.4f} s, max relative error {error:.2e}")
    assert error < 1e-8


def test_rk4_error_falls_sixteenfold_when_substep_halves(seed_plant):
    state = torch.tensor([0.2, 2.5, 1.0, 2.0, 0.1], dtype=f64)
    voltage = torch.tensor(12.0, dtype=f64)
    # 64 substeps: its own error is 16^-4 of the 4-substep one's (the ratios agree with 256 substeps' to 1e-3)
    reference = _simulate(seed_plant, state, voltage, 0.5, substeps=64)[-1]
    errors = [(_simulate(seed_plant, state, voltage, 0.5, substeps=n)[-1] - reference).norm().item() for n in (1, 2, 4)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    print(f"RK4 errors at 1, 2, 4 substeps: {errors}, ratios {ratios}")
    for ratio in ratios:
        assert 12.0 < ratio < 20.0


@pytest.mark.parametrize("quasi_static", [False, True])
@pytest.mark.parametrize("plant_name", ["seed_plant", "qube_plant"])
def test_linearization_matches_finite_differences_and_has_one_unstable_pole(request, plant_name, quasi_static):
    plant = request.getfixturevalue(plant_name)
    a, b = linearize_upright(plant, quasi_static=quasi_static)
    n = a.shape[0]
    k = coefficients(plant, f64)

    def rates(x_and_u):
        state = torch.cat((x_and_u[:n], torch.zeros(5 - n, dtype=f64)))
        return state_derivative(state, x_and_u[n], k, quasi_static)[:n]

    epsilon = 1e-6
    jacobian = torch.zeros(n, n + 1, dtype=f64)
    for column in range(n + 1):
        step = torch.zeros(n + 1, dtype=f64)
        step[column] = epsilon
        jacobian[:, column] = (rates(step) - rates(-step)) / (2 * epsilon)
    torch.testing.assert_close(jacobian[:, :n], a, rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(jacobian[:, n:], b, rtol=1e-6, atol=1e-6)
    poles = torch.linalg.eigvals(a)
    unstable = poles[poles.real > 1e-9]
    print(f"{plant.name} quasi_static={quasi_static} poles {poles.numpy().round(3)}")
    assert len(unstable) == 1
    assert abs(unstable[0].imag) < 1e-12


def test_mirror_symmetry(seed_plant):
    state = torch.tensor([0.3, 2.6, -1.0, 4.0, 0.2], dtype=f64)
    voltage = torch.tensor(7.0, dtype=f64)
    forward = _simulate(seed_plant, state, voltage, 1.0)
    mirrored = _simulate(seed_plant, -state, -voltage, 1.0)
    torch.testing.assert_close(mirrored, -forward, rtol=0, atol=1e-12)


@pytest.mark.parametrize("pendulum_angle", [0.0, math.pi])
def test_positive_voltage_from_rest_accelerates_arm_toward_positive_theta(seed_plant, pendulum_angle):
    state = torch.tensor([0.0, pendulum_angle, 0.0, 0.0, 0.0], dtype=f64)
    after = _simulate(seed_plant, state, torch.tensor(5.0, dtype=f64), 0.005)[-1]
    assert after[2] > 0 and after[0] > 0
    # The pendulum is left behind: it tilts against the arm tip's motion when
    # upright (phi < 0), and lags behind it when hanging (phi > pi).
    if pendulum_angle == 0.0:
        assert after[1] < 0
    else:
        assert after[1] > math.pi


def test_small_oscillations_about_hanging_have_the_analytic_frequency(seed_plant):
    plant = _conservative(seed_plant)
    k = coefficients(plant, f64)
    j0, jp, c, mgl = (float(v) for v in (k.arm_side_inertia, k.pendulum_pivot_inertia, k.coupling, k.gravity_torque))
    # With the arm free, hanging: (jp - c^2/j0) ddphi = -mgl dphi.
    omega = math.sqrt(mgl * j0 / (j0 * jp - c * c))
    state = torch.tensor([0.0, math.pi + 0.01, 0.0, 0.0, 0.0], dtype=f64)
    trajectory = _simulate(plant, state, torch.tensor(0.0, dtype=f64), 5.0, period=0.001, substeps=1)
    deviation = trajectory[:, 1] - math.pi
    crossings = torch.nonzero((deviation[:-1] > 0) & (deviation[1:] <= 0)).flatten().double()
    # Linear interpolation of the downward zero crossings.
    fraction = deviation[crossings.long()] / (deviation[crossings.long()] - deviation[crossings.long() + 1])
    times = (crossings + fraction) * 0.001
    measured_period = ((times[-1] - times[0]) / (len(times) - 1)).item()
    print(f"hanging oscillation period {measured_period:.6f} s, analytic {2 * math.pi / omega:.6f} s")
    assert measured_period == pytest.approx(2 * math.pi / omega, rel=1e-4)


def test_voltage_saturates_at_max_voltage(seed_plant):
    state = torch.tensor([0.0, math.pi, 0.0, 0.0, 0.0], dtype=f64)
    at_limit = _simulate(seed_plant, state, torch.tensor(24.0, dtype=f64), 0.1)
    beyond = _simulate(seed_plant, state, torch.tensor(100.0, dtype=f64), 0.1)
    torch.testing.assert_close(beyond, at_limit)


def test_batched_over_any_leading_shape_and_dtype(seed_plant):
    generator = torch.Generator().manual_seed(0)
    states = torch.randn(2, 3, 5, generator=generator, dtype=f64)
    voltages = torch.randn(2, 3, generator=generator, dtype=f64) * 10
    batched = _simulate(seed_plant, states, voltages, 0.2)[-1]
    single = _simulate(seed_plant, states[1, 2], voltages[1, 2], 0.2)[-1]
    torch.testing.assert_close(batched[1, 2], single)
    single32 = _simulate(seed_plant, states.float(), voltages.float(), 0.2)[-1]
    assert single32.dtype == torch.float32
    torch.testing.assert_close(single32.double(), batched, rtol=1e-4, atol=1e-4)


class TestMotorModels:
    def test_auto_picks_dynamic_for_the_seed_and_quasi_static_for_the_qube(self, seed_plant, qube_plant):
        assert Simulator(seed_plant).motor_model == "dynamic"
        assert Simulator(qube_plant).motor_model == "quasi_static"

    def test_dynamic_motor_refuses_an_unstable_substep(self, qube_plant):
        with pytest.raises(ValueError, match="quasi_static"):
            Simulator(qube_plant, substeps=4, motor_model="dynamic")

    def test_quasi_static_qube_matches_fully_resolved_current(self, qube_plant):
        # The QUBE's 0.14 ms L/R: integrating the current with 100 us substeps (stable, and resolved: 25 us
        # substeps give the same gap to 1e-11) agrees with the quasi-static model at 1.25 ms.
        state = torch.tensor([0.1, 3.0, 0.0, 0.0, 0.0], dtype=f64)
        voltage = torch.tensor(3.0, dtype=f64)
        resolved = _simulate(qube_plant, state, voltage, 1.0, substeps=50, motor_model="dynamic")
        quasi = _simulate(qube_plant, state, voltage, 1.0, substeps=4, motor_model="quasi_static")
        scale = resolved[:, :4].abs().amax(dim=0)
        gap = ((resolved[:, :4] - quasi[:, :4]).abs().amax(dim=0) / scale).max().item()
        print(f"QUBE quasi-static vs resolved current: max gap {gap:.2e} of each state's range over 1 s")
        assert gap < 5e-3

    def test_auto_picks_the_motor_model_per_row_from_each_rows_own_inductance(self, seed_plant):
        """A randomized batch can hold a 0.25 H row beside a 2.5 mH one (L/R 37 ms and 0.37 ms, either side of
        the 1.25 ms substep): under `auto` each row advances as a simulator of its own motor model would, and
        the fast row neither blows up in explicit RK4 nor waits for a current it should not have."""
        fast = seed_plant.replace(**{"motor.inductance": 0.0025})
        k_slow, k_fast = coefficients(seed_plant, f64), coefficients(fast, f64)
        k_rows = type(k_slow)(*(torch.stack((a, b)) for a, b in zip(k_slow, k_fast, strict=True)))
        states = torch.tensor([[0.1, 3.0, 1.0, -2.0, 0.3], [0.1, 3.0, 1.0, -2.0, 0.3]], dtype=f64)
        voltages = torch.tensor([12.0, 12.0], dtype=f64)
        rows = Simulator(seed_plant)
        slow_alone = Simulator(seed_plant, motor_model="dynamic")
        fast_alone = Simulator(fast, motor_model="quasi_static")
        slow_state, fast_state = states[0], states[1]
        for _ in range(200):
            states = rows.step(states, voltages, k_rows)
            slow_state = slow_alone.step(slow_state, voltages[0], k_slow)
            fast_state = fast_alone.step(fast_state, voltages[1], k_fast)
        assert torch.equal(states[0], slow_state) and torch.equal(states[1], fast_state)
        assert rows.motor_model == "dynamic", "the nominal plant's model, for what reads one (the baseline, sysid)"

    def test_seed_inductance_delays_torque(self, seed_plant):
        # With L/R = 37 ms the quasi-static shortcut would be wrong for the seed.
        state = torch.tensor([0.0, math.pi, 0.0, 0.0, 0.0], dtype=f64)
        voltage = torch.tensor(24.0, dtype=f64)
        dynamic = _simulate(seed_plant, state, voltage, 0.02, motor_model="dynamic")[-1]
        quasi = _simulate(seed_plant, state, voltage, 0.02, motor_model="quasi_static")[-1]
        current_ratio = (dynamic[4] / quasi[4]).item()
        print(f"seed current after 20 ms: {current_ratio:.3f} of its quasi-static value")
        assert current_ratio == pytest.approx(1 - math.exp(-0.02 / seed_plant.electrical_time_constant), rel=0.05)


def test_a_step_told_which_terms_its_rows_need_is_the_full_step_bit_for_bit(seed_plant):
    """`Simulator.terms(k)` reads the coefficients once (at a reset) and says which terms every step needs:
    one motor model when all rows share it, the per-row choice only for a mixed batch, and the Coulomb terms
    only where a row has friction. A step told so is the full step's value, bit for bit."""
    simulator = Simulator(seed_plant)
    k_slow = coefficients(seed_plant, f64)
    k_fast = coefficients(seed_plant.replace(**{"motor.inductance": 0.0025}), f64)
    slow, fast = (type(k_slow)(*(value.expand(3).clone() for value in k)) for k in (k_slow, k_fast))
    mixed = type(k_slow)(*(torch.stack((a, b, a)) for a, b in zip(k_slow, k_fast, strict=True)))
    rubbing = mixed._replace(pendulum_coulomb_friction=torch.tensor([0.0, 0.0, 0.001], dtype=f64))
    assert simulator.terms(slow) == StepTerms(quasi_static=False, coulomb_friction=False)
    assert simulator.terms(fast) == StepTerms(quasi_static=True, coulomb_friction=False)
    assert torch.equal(simulator.terms(mixed).quasi_static, torch.tensor([False, True, False]))
    assert simulator.terms(rubbing).coulomb_friction
    states = torch.tensor([[0.1, 3.0, 1.0, -2.0, 0.3]], dtype=f64).expand(3, 5)
    voltages = torch.tensor([12.0, -7.0, 3.0], dtype=f64)
    for k in (slow, fast, mixed, rubbing):
        told, full = states, states
        for _ in range(50):
            told = simulator.step(told, voltages, k, terms=simulator.terms(k))
            full = simulator.step(full, voltages, k)
        assert torch.equal(told, full)
