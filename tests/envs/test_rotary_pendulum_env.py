"""The TorchRL environment: specs, seeding, partial resets, episodes, bad input, sim-to-real options."""

import math

import pytest
import torch
from torchrl.envs import check_env_specs

from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_base_env, make_env
from rip_torchrl.envs.rotary_pendulum import PRIVILEGED_DIM, TRUE_STATE_KEYS
from rip_torchrl.interface.observation import OBSERVATION_KEYS
from rip_torchrl.plant.dynamics import PHYSICAL_KEYS
from rip_torchrl.plant.simulator import StepTerms, rk4_advance

SIM2REAL = ["env=sim2real", "env.sensors.angle_noise_std=0.001"]


def _env(overrides=(), batch_size=(), seed=0, transformed=True):
    """The env from `overrides` on top of env=default (the seed's ideal, nominal env) unless they pick one."""
    overrides = list(overrides)
    if not any(override.startswith("env=") for override in overrides):
        overrides.insert(0, "env=default")
    cfg = compose_config(overrides)
    return (make_env if transformed else make_base_env)(cfg, batch_size=batch_size, seed=seed)


@pytest.mark.parametrize("batch_size", [(), (1,), (16,)])
@pytest.mark.parametrize("overrides", [[], SIM2REAL, ["plant=qube_servo2"]], ids=["default", "sim2real", "qube"])
def test_check_env_specs(batch_size, overrides):
    env = _env(overrides, batch_size)
    check_env_specs(env, seed=1)
    assert env.observation_spec["observation"].shape == (*batch_size, 7)


def test_observation_is_eq_16_in_order():
    env = _env(batch_size=(4,))
    rollout = env.rollout(20, break_when_any_done=False)
    obs = rollout["next", "observation"]
    theta, phi = rollout["next", "arm_angle"], rollout["next", "pendulum_angle"]
    expected = torch.cat(
        (
            torch.sin(theta),
            torch.cos(theta),
            rollout["next", "arm_velocity"],
            torch.sin(phi),
            torch.cos(phi),
            rollout["next", "pendulum_velocity"],
            rollout["action"].clamp(-1, 1),
        ),
        dim=-1,
    )
    torch.testing.assert_close(obs, expected)
    assert OBSERVATION_KEYS[-1] == "previous_action"
    # At reset u_prev is zero and the sin/cos entries exist.
    first = rollout["observation"][:, 0]
    assert (first[:, 6] == 0).all()
    torch.testing.assert_close(first[:, 0] ** 2 + first[:, 1] ** 2, torch.ones(4))


def test_raw_state_stays_available():
    rollout = _env(batch_size=(2,)).rollout(5)
    assert rollout["next", "state"].shape == (2, 5, 5)
    torch.testing.assert_close(rollout["next", "state"][..., 0:1], rollout["next", "arm_angle"])


def _random_rollout(env, steps, seed):
    generator = torch.Generator().manual_seed(seed)
    td = env.reset()
    states = []
    for _ in range(steps):
        td["action"] = torch.rand(env.action_spec.shape, generator=generator) * 2 - 1
        td = env.step(td)["next"]
        states.append(td["state"])
    return torch.stack(states)


@pytest.mark.parametrize("overrides", [[], SIM2REAL], ids=["default", "sim2real"])
def test_same_seed_same_trajectory(overrides):
    first = _random_rollout(_env(overrides, (8,), seed=7), 50, seed=3)
    second = _random_rollout(_env(overrides, (8,), seed=7), 50, seed=3)
    other = _random_rollout(_env(overrides, (8,), seed=8), 50, seed=3)
    torch.testing.assert_close(first, second, rtol=0, atol=0)
    assert not torch.allclose(first, other)


@pytest.mark.parametrize("overrides", [[], SIM2REAL], ids=["default", "sim2real"])
def test_partial_reset_changes_only_masked_rows(overrides):
    env = _env(overrides, (4,), seed=2)
    td = env.reset()
    for _ in range(10):
        td["action"] = torch.full((4, 1), 0.3)
        td = env.step(td)["next"]
    before = td.clone()
    coefficients_before = env.base_env.coefficients
    mask = torch.tensor([[True], [False], [True], [False]])
    td["_reset"] = mask
    after = env.reset(td)
    rows = mask.squeeze(-1)
    for key in ("state", "observation", "step_count", "previous_action"):
        torch.testing.assert_close(after[key][~rows], before[key][~rows], rtol=0, atol=0)
    assert (after["step_count"][rows] == 0).all()
    assert (after["previous_action"][rows] == 0).all()
    assert not torch.allclose(after["state"][rows], before["state"][rows])
    for old, new in zip(coefficients_before, env.base_env.coefficients, strict=True):
        if old.dim():
            torch.testing.assert_close(new[~rows], old[~rows], rtol=0, atol=0)


def _blocked_rollout(env, actions, reset_rows):
    """States, observations and privileged inputs of `env` driven by `actions` [steps, rows], with a partial
    reset of `reset_rows` ([rows] bool) halfway (none if no row is set)."""
    td, records = env.reset(), []
    for step, action in enumerate(actions):
        if step == len(actions) // 2 and reset_rows.any():
            td["_reset"] = reset_rows.unsqueeze(-1)
            td = env.reset(td)
        td["action"] = action.unsqueeze(-1)
        td = env.step(td)["next"]
        records.append(torch.cat((td["state"], td["observation"], td["privileged"]), -1))
    return torch.stack(records)


def test_seeded_blocks_run_as_separate_envs_each_with_its_seed():
    """One env of 6 rows seeded as blocks (11, 12) is, block by block and bit for bit, an env of 3 rows seeded
    11 and one seeded 12: resets, parameters, latency, sensor noise, and a partial reset that only touches the
    first block."""
    generator = torch.Generator().manual_seed(0)
    actions = torch.rand(40, 3, generator=generator) * 2 - 1
    reset_rows = torch.tensor([True, False, True])
    blocked = _env(SIM2REAL, (6,))
    blocked.base_env.seed_blocks([11, 12])
    together = _blocked_rollout(blocked, actions.repeat(1, 2), torch.cat((reset_rows, torch.zeros(3, dtype=bool))))
    first = _blocked_rollout(_env(SIM2REAL, (3,), seed=11), actions, reset_rows)
    second = _blocked_rollout(_env(SIM2REAL, (3,), seed=12), actions, torch.zeros(3, dtype=bool))
    torch.testing.assert_close(together, torch.cat((first, second), 1), rtol=0, atol=0)
    assert not torch.equal(first, second)


def test_seed_blocks_that_do_not_split_the_batch_are_a_clear_error():
    with pytest.raises(ValueError, match=r"seed_blocks: 4 seeds do not split batch_size \(6,\) into equal blocks"):
        _env(SIM2REAL, (6,)).base_env.seed_blocks([1, 2, 3, 4])


def test_episode_truncates_after_tf_and_termination_is_distinct():
    env = _env(["env.reset.arm_angle=[0,0]", "env.reset.pendulum_angle=[3.14159265,3.14159265]"], (2,))
    rollout = env.rollout(2000, policy=lambda td: td.set("action", torch.zeros(2, 1)), break_when_any_done=True)
    assert rollout.shape == (2, 1000)
    assert rollout["next", "truncated"][:, -1].all()
    assert not rollout["next", "terminated"].any()
    assert not rollout["next", "truncated"][:, :-1].any()

    pushed = env.rollout(2000, policy=lambda td: td.set("action", torch.ones(2, 1)), break_when_any_done=True)
    assert pushed["next", "terminated"][:, -1].all()
    assert not pushed["next", "truncated"].any()
    assert pushed["next", "state"][:, -1, 0].abs().min() > math.pi / 3


def test_non_finite_action_or_state_is_an_error_that_names_it():
    env = _env(batch_size=(2,))
    td = env.reset()
    td["action"] = torch.tensor([[0.0], [float("nan")]])
    with pytest.raises(ValueError, match="'action'"):
        env.step(td)
    td = env.reset()
    td["action"] = torch.zeros(2, 1)
    td["state"][0, 3] = float("inf")
    with pytest.raises(ValueError, match="'state'"):
        env.step(td)


def test_an_action_of_the_wrong_shape_is_an_error_that_names_it():
    env = _env(batch_size=(4,), transformed=False)
    for shape in [(4,), (4, 1, 1)]:  # (a wrong batch dimension TensorDict itself refuses)
        td = env.reset()
        td["action"] = torch.zeros(shape)
        expected = rf"'action' has shape \[{', '.join(map(str, shape))}\]: expected \[4, 1\]"
        with pytest.raises(ValueError, match=expected):
            env.step(td)


def test_a_state_the_simulator_cannot_advance_is_an_error_at_that_step():
    env = _env(batch_size=(2,), transformed=False)
    td = env.reset()
    td["action"] = torch.zeros(2, 1)
    td["state"][1, 3] = 1e20  # finite, but no RK4 step survives it
    with pytest.raises(ValueError, match="non-finite next state from a finite one"):
        env.step(td)


def test_an_empty_batch_is_a_clear_error():
    with pytest.raises(ValueError, match=r"batch_size = \(0,\): every dimension must be >= 1"):
        _env(batch_size=(0,), transformed=False)


def test_action_outside_unit_interval_is_clipped():
    env = _env(batch_size=(1,), seed=5, transformed=False)
    td = env.reset()
    big = env.step(td.clone().set("action", torch.full((1, 1), 7.0)))["next"]
    one = env.step(td.clone().set("action", torch.ones(1, 1)))["next"]
    torch.testing.assert_close(big["state"], one["state"])
    assert big["voltage"].item() == pytest.approx(24.0)
    assert big["previous_action"].item() == 1.0


def test_encoder_quantization_and_velocity_estimate():
    env = _env(["env.sensors.counts_per_revolution=2048"], (3,), transformed=False)
    resolution = 2 * math.pi / 2048
    td = env.reset()
    previous = td["sensor_angles"]
    td["action"] = torch.full((3, 1), 0.5)
    nxt = env.step(td)["next"]
    counts = nxt["sensor_angles"] / resolution
    torch.testing.assert_close(counts, counts.round(), rtol=0, atol=1e-3)
    assert (nxt["sensor_angles"] - nxt["state"][:, :2]).abs().max() <= resolution
    a = math.exp(-2 * math.pi * 50.0 * 0.005)
    expected = (1 - a) * (nxt["sensor_angles"] - previous) / 0.005
    torch.testing.assert_close(nxt["sensor_velocities"], expected)
    torch.testing.assert_close(nxt["arm_velocity"], expected[:, 0:1])


def test_action_delay_applies_actions_k_steps_late():
    env = _env(["env.action_delay=2"], (1,), transformed=False)
    td = env.reset()
    voltages = []
    for action in (0.1, 0.2, 0.3, 0.4):
        td["action"] = torch.tensor([[action]])
        td = env.step(td)["next"]
        voltages.append(td["voltage"].item())
    assert voltages == pytest.approx([0.0, 0.0, 0.1 * 24, 0.2 * 24])


def test_domain_randomization_gives_each_env_its_own_plant():
    env = _env(["env.randomization.relative_range=0.2"], (64,), transformed=False)
    env.reset()
    k = env.coefficients
    assert k.coupling.shape == (64,)
    nominal = make_base_env(compose_config(), batch_size=(1,)).coefficients
    ratio = k.gravity_torque / nominal.gravity_torque
    assert ratio.std() > 0.05
    assert ((k.resistance / nominal.resistance - 1).abs() <= 0.2 + 1e-6).all()


def test_each_episode_draws_its_coulomb_friction_as_a_fraction_of_its_plants_torques_and_keeps_it_in_a_partial_reset():
    env = _env(["env.randomization.relative_range=0.2", "env.randomization.coulomb_friction.arm=[0.01,0.02]",
                "env.randomization.coulomb_friction.pendulum=[0.0,0.015]"], (256,), transformed=False)  # fmt: skip
    td = env.reset()
    k = env.coefficients
    arm = k.arm_coulomb_friction / (k.torque_constant * k.max_voltage / k.resistance)  # of the stall torque
    pendulum = k.pendulum_coulomb_friction / k.gravity_torque  # of m g l
    assert arm.shape == (256,) and arm.min() >= 0.01 - 1e-6 and arm.max() <= 0.02 + 1e-6 and arm.std() > 2e-3
    assert pendulum.min() >= 0.0 and pendulum.max() <= 0.015 + 1e-6 and pendulum.std() > 2e-3
    before = k.arm_coulomb_friction
    td["_reset"] = (torch.arange(256) < 128).unsqueeze(-1)
    env.reset(td)
    assert torch.equal(env.coefficients.arm_coulomb_friction[128:], before[128:])
    assert not torch.equal(env.coefficients.arm_coulomb_friction[:128], before[:128])
    nominal = _env(batch_size=(4,), transformed=False)
    nominal.reset()
    assert not nominal.coefficients.arm_coulomb_friction.any(), "the plant YAML has none: zero unless drawn"


def test_a_coulomb_friction_range_that_is_not_a_fraction_from_low_to_high_is_a_clear_error():
    with pytest.raises(ValueError, match=r"^env.randomization: coulomb_friction.arm = \[0.04, 0.01\]: need 0 <= "
                                         r"low <= high < 1 \(a fraction of the stall torque\)$"):  # fmt: skip
        _env(["env.randomization.coulomb_friction.arm=[0.04,0.01]"])
    with pytest.raises(ValueError, match=r"coulomb_friction: unknown .*motor.*\(known: arm, pendulum\)"):
        _env(["+env.randomization.coulomb_friction.motor=[0.0,0.001]"])


def test_unknown_env_key_is_a_clear_error():
    with pytest.raises(ValueError, match=r"env\.sensors: unknown key\(s\) count"):
        _env(["+env.sensors.count=3"])


def test_compiled_step_matches_the_eager_step():
    eager = _random_rollout(_env(batch_size=(4,), seed=3), 200, seed=1)
    compiled = _random_rollout(_env(["env.compile_dynamics=true"], (4,), seed=3), 200, seed=1)
    gap = (compiled - eager).abs().max().item()
    print(f"compiled vs eager env: max state gap {gap:.1e} over 200 steps")
    torch.testing.assert_close(compiled, eager, rtol=1e-4, atol=1e-4)


def _voltage_steps(env, actions):
    td = env.reset()
    states = []
    for action in actions:
        td["action"] = torch.tensor([[action]])
        td = env.step(td)["next"]
        states.append(td["state"])
    return torch.cat(states)


def test_a_latency_of_one_period_is_one_step_of_action_delay():
    actions = (0.5, -0.3, 0.8, 0.1, -0.6)
    period = ["env.latency=[0.005,0.005]"]
    delayed = _voltage_steps(_env(["env.action_delay=1"], (1,), transformed=False), actions)
    late = _voltage_steps(_env(period, (1,), transformed=False), actions)
    torch.testing.assert_close(late, delayed, rtol=0, atol=1e-6)
    on_time = _voltage_steps(_env(["env.latency=[0.0,0.0]"], (1,), transformed=False), actions)
    assert (on_time - late).abs().max() > 1e-3


def test_a_latency_holds_the_previous_voltage_for_its_substeps():
    env = _env(["env.latency=[0.0025,0.0025]"], (1,), transformed=False)  # 2 of the 4 substeps
    td = env.reset()
    start = td["state"].clone()
    td["action"] = torch.tensor([[0.5]])
    reached = env.step(td)["next", "state"]
    k, half = env.coefficients, env.period / 2
    zero_volts = rk4_advance(start, torch.zeros(1), k, half, 2, env.simulator.quasi_static)
    expected = rk4_advance(zero_volts, torch.full((1,), 12.0), k, half, 2, env.simulator.quasi_static)
    torch.testing.assert_close(reached, expected)


def test_each_episode_draws_its_latency_in_whole_substeps():
    env = _env(["env.latency=[0.0,0.005]"], (256,), transformed=False)
    privileged = env.reset()["privileged"]
    latency = privileged[:, -1] * env.simulator.substeps
    assert set(latency.round().tolist()) == {0.0, 1.0, 2.0, 3.0, 4.0}
    torch.testing.assert_close(latency, latency.round())


RANDOM_PHASE = ["env.sensors.counts_per_revolution=2048", "env.sensors.random_count_phase=true"]


def test_each_episode_draws_its_encoders_count_phases_and_reads_at_them():
    """A rig powered up anew zeroes its encoders anywhere within a count: each episode (row) draws both phases
    from U[0, 1), a partial reset redraws only its rows, and every reading is floor(angle / count + phase)."""
    env = _env(RANDOM_PHASE, (256,), transformed=False)
    td = env.reset()
    phase = env.count_phase_per_episode.clone()
    assert phase.shape == (256, 2) and bool(((phase >= 0) & (phase < 1)).all())
    assert phase.std(0).min() > 0.25  # U[0, 1) has std 0.29; a fixed phase 0
    count = env.sensors.resolution
    for tensordict in (td, env.rand_step(td)["next"]):
        true_angles = tensordict["state"][:, 0:2].double()
        expected = torch.floor(true_angles / count + phase.double()) * count
        measured = torch.cat((tensordict["arm_angle"], tensordict["pendulum_angle"]), -1).double()
        torch.testing.assert_close(measured, expected, atol=1e-5, rtol=0)
    rows = torch.zeros(256, 1, dtype=torch.bool)
    rows[:8] = True
    env.reset(td.set("_reset", rows))
    redrawn = env.count_phase_per_episode
    assert bool((redrawn[:8] != phase[:8]).all()) and torch.equal(redrawn[8:], phase[8:])


def test_without_random_phases_every_episode_reads_at_the_fixed_phase_and_draws_the_same_resets():
    fixed = _env(["env.sensors.counts_per_revolution=2048", "env.sensors.count_phase=0.25"], (16,), seed=3)
    random = _env(RANDOM_PHASE, (16,), seed=3)
    assert bool((fixed.base_env.count_phase_per_episode == 0.25).all())
    ideal = _env([], (16,), seed=3, transformed=False)
    torch.testing.assert_close(fixed.reset()["state"], ideal.reset()["state"])
    assert not torch.equal(random.reset()["observation"], fixed.reset()["observation"])


def test_a_latency_longer_than_a_period_is_a_clear_error():
    with pytest.raises(ValueError, match=r"env: latency = \[0.0, 0.01\] s: need 0 <= low <= high <= the period"):
        _env(["env.latency=[0.0,0.01]"])


def test_privileged_holds_the_true_state_parameters_and_latency():
    env = _env(["env=sim2real"], (32,), transformed=False)
    td = env.rollout(3, break_when_any_done=False)
    privileged, state = td["next", "privileged"][:, -1], td["next", "state"][:, -1]
    assert privileged.shape == (32, PRIVILEGED_DIM)
    theta, phi = state[:, 0], state[:, 1]
    expected = torch.stack((theta.sin(), theta.cos(), state[:, 2], phi.sin(), phi.cos(), state[:, 3], state[:, 4]), -1)
    width = len(TRUE_STATE_KEYS)
    torch.testing.assert_close(privileged[:, :width], expected)
    nominal = make_base_env(compose_config(["env=default"]), batch_size=(1,)).coefficients
    mass_offset = privileged[:, width + PHYSICAL_KEYS.index("pendulum.mass")]
    torch.testing.assert_close(env.coefficients.coupling / nominal.coupling, (1 + mass_offset) * (
        1 + privileged[:, width + PHYSICAL_KEYS.index("pendulum.com")]) * (
        1 + privileged[:, width + PHYSICAL_KEYS.index("arm.length")]), rtol=1e-5, atol=1e-6)  # fmt: skip
    assert privileged[:, width + PHYSICAL_KEYS.index("g")].abs().max() == 0  # g is known in the realistic model


def test_each_reset_tells_the_simulator_which_terms_the_episodes_need():
    # the nominal plant: one motor model and no Coulomb terms in every step (the fast path)
    nominal = _env(batch_size=(4,), transformed=False)
    nominal.reset()
    assert nominal.step_terms == StepTerms(quasi_static=False, coulomb_friction=False)
    rubbing = _env(["env.randomization.coulomb_friction.arm=[0.01,0.02]"], (4,), transformed=False)
    rubbing.reset()
    assert rubbing.step_terms.coulomb_friction
    # half of sim2real's inductances log-uniform from 2.5 mH: rows either side of the substep, each its own
    realistic = make_base_env(compose_config(["env=sim2real"]), batch_size=(64,))
    realistic.reset()
    k = realistic.coefficients
    assert torch.equal(realistic.step_terms.quasi_static, k.inductance < realistic.simulator.substep * k.resistance)


def test_replayed_plants_fly_their_own_motor_model_and_latency():
    # a replay (benchmarks/feasibility.py) of recorded 2.5 mH episodes on an env built for Table I's slow motor
    recorded = make_base_env(compose_config(["env=sim2real", "plant.motor.inductance=0.0025"]), batch_size=(4,))
    recorded.reset()
    replay = make_base_env(compose_config(["env=sim2real"]), batch_size=(4,))
    replay.reset()
    latency = torch.tensor([0, 1, 2, 3])
    replay.replay_plants(recorded.coefficients, latency)
    assert replay.coefficients is recorded.coefficients
    assert replay.step_terms == recorded.step_terms
    assert replay.step_terms.quasi_static is True  # every row quasi-static, where the nominal runs explicit
    assert torch.equal(replay.latency_per_episode, latency)
