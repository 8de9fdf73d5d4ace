"""Hardware-in-the-loop under QEMU: the firmware on an emulated Cortex-M4 and the Python plant in lock-step
over the serial link; the safety path (arm limit, link loss, a stuck main loop) latches FAULT with the motor off."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_base_env, make_env
from rip_torchrl.evaluation.metrics import episode_metrics
from rip_torchrl.evaluation.recording import Recording
from rip_torchrl.export.runtime import CActor
from rip_torchrl.hil.build import default_policy_dir
from rip_torchrl.hil.constants import FirmwareConstants, firmware_config
from rip_torchrl.hil.link import LinkError
from rip_torchrl.hil.loop import (
    EpisodeConditions,
    HilError,
    HilSession,
    check_firmware,
    seeded_conditions,
    trajectories,
)
from rip_torchrl.hil.protocol import (
    Board,
    Command,
    CommandMessage,
    Excitation,
    Excite,
    Fault,
    FaultReport,
    Mode,
    State,
)
from rip_torchrl.hil.qemu import symbol_addresses
from rip_torchrl.plant.dynamics import Coefficients, coefficients
from rip_torchrl.plant.params import load_plant
from rip_torchrl.sysid.cli import compose_sysid_config, identify
from rip_torchrl.task.reset import ResetDistribution
from tests.hil.gdb_remote import assemble, boot_with_gdbstub

STEPS = 150


def test_ready_frame_describes_the_build(firmware, constants):
    ready = firmware.ready
    assert ready.board == Board.QEMU and ready.state == State.IDLE and ready.faults == 0
    assert (ready.counts_per_revolution, ready.period_us) == (constants.counts_per_revolution, constants.period_us)
    assert ready.max_voltage == pytest.approx(constants.max_voltage)
    check_firmware(ready, constants)


def test_firmware_for_another_plant_is_refused(firmware):
    other = FirmwareConstants.from_config(firmware_config(["plant=qube_servo2"]))
    with pytest.raises(HilError, match="config id"):
        check_firmware(firmware.ready, other)


def test_session_refuses_a_firmware_for_other_sensors(firmware, hil_config):
    finer = make_base_env(firmware_config(["env.sensors.counts_per_revolution=4096"]))
    with pytest.raises(HilError, match="firmware reads 2048 counts/rev"):
        HilSession(firmware.link, firmware.ready, finer)


def test_lock_step_episodes_from_seeded_resets(firmware, plant_env):
    """Three seeded resets: every step the firmware answers the sample it was sent, its observation is the
    env's observation of the same counts, and its action is the exported C policy's for that observation."""
    session = HilSession(firmware.link, firmware.ready, plant_env, seed=0)
    generator = torch.Generator().manual_seed(42)
    initial_states, _ = ResetDistribution().sample(torch.Size([3]), generator, torch.float32)
    episodes = [session.run_episode(state, steps=STEPS) for state in initial_states]
    policy = CActor(default_policy_dir() / "rip_policy_f32.c")
    max_voltage = plant_env.plant.motor.max_voltage
    for episode in episodes:
        # Observations the env's sensor model gives for the states the plant went through.
        counts = torch.stack([torch.tensor(session.counts(state)) for state in episode.states[:-1]])
        angles = counts.to(torch.float32) * plant_env.sensors.resolution
        assert torch.allclose(episode.observations[:, 0], torch.sin(angles[:, 0]), atol=1e-6)
        assert torch.allclose(episode.observations[:, 4], torch.cos(angles[:, 1]), atol=1e-6)
        assert torch.equal(episode.observations[1:, 6], episode.actions[:-1]), "u_prev is the previous action"
        expected = torch.from_numpy(policy(episode.observations.numpy())[:, 0]).clamp(-1, 1)
        error = (episode.actions - expected).abs().max().item()
        assert error <= 1e-5, f"firmware action differs from the C policy by {error}"
        assert torch.allclose(episode.voltages, episode.actions * max_voltage)
        assert (episode.firmware_states == State.RUN).all() and not episode.faults
    trajectory = trajectories(episodes, plant_env.period, STEPS)
    metrics = episode_metrics(trajectory.states, trajectory.voltages, trajectory.period, trajectory.valid,
                              trajectory.terminated)  # fmt: skip
    print(
        f"HIL: {len(episodes)} episodes, lengths {[e.steps for e in episodes]}, "
        f"rms voltage {metrics['rms_voltage'].tolist()} V, host link {firmware.link.counters}"
    )
    assert firmware.link.counters.dropped == 0


def test_a_blocked_arm_under_full_drive_latches_the_encoder_fault(firmware, plant_env):
    """The arm a million times heavier (blocked, or an unplugged encoder reading a constant): the policy's
    swing-up drives at full voltage, the arm count never changes, and after 200 ms the firmware latches
    ENCODER and sends 0 V instead of driving on blind. The pendulum starts 0.3 rad from hanging, where a
    swing-up policy drives hard (at rest exactly hanging, the reference waits a moment)."""
    session = HilSession(firmware.link, firmware.ready, plant_env, seed=0)
    nominal = Coefficients(*(value.reshape(()) for value in plant_env.coefficients))
    blocked = EpisodeConditions(nominal._replace(arm_side_inertia=nominal.arm_side_inertia * 1e6))
    off_hanging = torch.tensor([0.0, np.pi - 0.3, 0.0, 0.0, 0.0])
    episode = session.run_episode(off_hanging, steps=120, conditions=blocked)
    assert [report.faults for report in episode.faults] == [Fault.ENCODER]
    faulted = int((episode.firmware_states == State.FAULT).nonzero()[0])
    assert 40 <= faulted <= 60, "RIP_STALL_STEPS (200 ms) after the drive reached half the supply"
    assert (episode.voltages[faulted:] == 0).all() and episode.voltages[:faulted].abs().max() > 12.0


def test_arm_past_its_limit_latches_fault_and_zero_volts(firmware, plant_env):
    """A disturbance (full voltage from the host, whatever the firmware says) drives the arm past its
    travel: the firmware reports ARM_LIMIT once, then answers every sample with 0 V in FAULT, also after
    the arm is back inside, until RESET."""
    session = HilSession(firmware.link, firmware.ready, plant_env, seed=1)
    limit = plant_env.plant.arm.limit
    max_voltage = plant_env.plant.motor.max_voltage
    start = torch.tensor([0.0, np.pi, 0.0, 0.0, 0.0])

    def disturbance(step: int, state: torch.Tensor) -> float | None:
        # Push out past the limit (step ~47 on seed_rip), pull back inside, then leave it to the firmware.
        return max_voltage if step < 30 else -max_voltage if step < 70 else None

    episode = session.run_episode(start, steps=200, stop_on_termination=False, voltage_override=disturbance)
    arm_counts = torch.tensor([session.counts(state)[0] for state in episode.states[:-1]])
    measured_arm = arm_counts.to(torch.float32) * plant_env.sensors.resolution
    beyond = (measured_arm.abs() > limit).nonzero()
    assert len(beyond), "the disturbance should drive the arm past its limit"
    first_beyond = int(beyond[0])
    assert [report.faults for report in episode.faults] == [Fault.ARM_LIMIT]
    assert episode.faults[0].step == first_beyond
    assert abs(episode.faults[0].arm_angle) > limit
    after = slice(first_beyond, None)
    assert (episode.firmware_states[after] == State.FAULT).all()
    assert (episode.actions[after] == 0).all()
    assert (episode.firmware_states[:first_beyond] == State.RUN).all()
    assert episode.states[-1, 0].abs() < limit, "the arm came back inside its travel"
    print(
        f"fault path: arm past {limit:.3f} rad at step {first_beyond}, FAULT latched for "
        f"{len(episode.actions) - first_beyond} steps at 0 V, arm back at {episode.states[-1, 0]:.3f} rad"
    )
    # Latched: ARM is refused until RESET.
    assert firmware.link.command(Command.ARM).accepted == 0
    status = firmware.link.command(Command.RESET)
    assert status.state == State.IDLE and status.faults == 0
    assert firmware.link.command(Command.ARM).state == State.RUN
    firmware.link.command(Command.DISARM)


def test_a_command_gets_its_own_reply_while_a_keepalive_reply_is_still_unread(firmware):
    """A PING sent without waiting (the monitor's keepalive) is answered first: the next command's STATUS is
    the one after it, or a DISARM on the way out would read the RUN state of the PING before it."""
    link = firmware.link
    before = Mode(link.command(Command.PING).mode)
    other = Mode.LOCAL if before != Mode.LOCAL else Mode.HIL
    link.send(CommandMessage(int(Command.PING), 0))
    try:
        assert Mode(link.command(Command.MODE, int(other)).mode) == other
        assert Mode(link.command(Command.PING).mode) == other
    finally:
        assert Mode(link.command(Command.MODE, int(before)).mode) == before


def test_silent_host_latches_link_loss(firmware, plant_env):
    session = HilSession(firmware.link, firmware.ready, plant_env)
    firmware.link.command(Command.RESET)
    session.exchange(0, torch.tensor([0.0, np.pi, 0.0, 0.0, 0.0]))
    assert firmware.link.command(Command.ARM).state == State.RUN
    report = firmware.link.wait_for(FaultReport, timeout=120.0)
    assert report.faults == Fault.LINK_LOSS
    action, _, _, _ = session.exchange(1, torch.tensor([0.0, np.pi, 0.0, 0.0, 0.0]))
    assert action.state == State.FAULT and action.voltage == 0.0
    firmware.link.command(Command.RESET)


# Free SSRAM2 far above the image's data and stack (mps2_an386.ld).
SCRATCH_RAM = 0x2030_0000


def test_a_stuck_main_loop_latches_the_watchdog_fault_and_reports_it(qemu_image, plant_env, tmp_path):
    """The main loop sent to an endless loop of its own (from where it polls, interrupts on): SysTick's
    watchdog latches WATCHDOG and sends the FAULT frame itself, as the STM32 board's interrupts do."""
    firmware, gdb = boot_with_gdbstub(qemu_image, "qemu", tmp_path / "qemu.log")
    poll = symbol_addresses(qemu_image, ["rip_app_poll"])["rip_app_poll"]
    try:
        gdb.resume()
        session = HilSession(firmware.link, firmware.ready, plant_env)
        firmware.link.command(Command.RESET)
        session.exchange(0, torch.tensor([0.0, np.pi, 0.0, 0.0, 0.0]))
        assert firmware.link.command(Command.ARM).state == State.RUN
        gdb.interrupt()
        gdb.run_to(poll)
        gdb.write_memory(SCRATCH_RAM, assemble("", tmp_path, qemu_image))
        gdb.write_core_registers({15: SCRATCH_RAM})
        gdb.resume()
        report = firmware.link.wait_for(FaultReport, timeout=60.0)
    finally:
        gdb.close()
        firmware.stop()
    assert report.faults == Fault.WATCHDOG


def test_a_dead_firmware_is_reported_not_waited_for(qemu_image, plant_env):
    from rip_torchrl.hil.qemu import QemuFirmware

    with QemuFirmware(qemu_image) as running:
        running.process.kill()
        running.process.wait()
        with pytest.raises((LinkError, OSError)):
            HilSession(running.link, running.ready, plant_env)


@pytest.mark.parametrize(
    "preset",
    [["env=sim2real"], ["env=stress"], ["env=sim2real", "env.sensors.random_count_phase=true"]],
    ids=["sim2real", "stress", "sim2real-random-count-phase"],
)
def test_per_episode_conditions_fly_through_the_firmware_as_in_the_env(firmware, preset):
    """rip-hil --env sim2real|stress: each episode's parameters, latency, action delay and encoder count
    phases are the ones the env draws for that seed, and the firmware in the loop follows the same trajectory
    as the env stepped with the exported C policy (until chaos separates them)."""
    cfg = compose_config(preset)
    batch = make_base_env(cfg, batch_size=(2,), seed=5)
    initial, conditions = seeded_conditions(batch)
    assert [c.action_delay for c in conditions] == [batch.action_delay] * 2
    policy = CActor(default_policy_dir() / "rip_policy_f32.c")
    env = make_env(cfg, batch_size=(2,), seed=5)

    def act(td):
        td["action"] = torch.from_numpy(policy(td["observation"].numpy())).clamp(-1, 1)
        return td

    with torch.no_grad():
        rollout = env.rollout(60, act, break_when_any_done=False)
    session = HilSession(firmware.link, firmware.ready, make_base_env(cfg, seed=5), seed=0)
    for row in range(2):
        episode = session.run_episode(initial[row], steps=60, conditions=conditions[row])
        expected = rollout["next", "state"][row]
        gap = (episode.states[1:] - expected).abs().max().item()
        assert gap < 1e-3, f"{preset} episode {row}: HIL and env states differ by {gap}"
    assert firmware.link.counters.dropped == 0


def test_an_excitation_drives_the_plant_open_loop_for_its_duration_then_idles(firmware, plant_env):
    """EXCITE instead of ARM: a PRBS of +-2 V for 100 steps, recorded at every step, then IDLE at 0 V; a
    request far above the firmware's clamp runs at half the supply."""
    session = HilSession(firmware.link, firmware.ready, plant_env, seed=0, record=True)
    hanging = torch.tensor([0.0, np.pi, 0.0, 0.0, 0.0])
    request = Excite(int(Excitation.PRBS), 2.0, 100, 2, 1, 0.0, 0.0, 0.0, 0.0)
    episode = session.run_episode(hanging, steps=120, excitation=request)
    voltages = [record.voltage for record in episode.records]
    states = [record.state for record in episode.records]
    assert len(episode.records) == 120 and not episode.faults
    assert set(voltages[:100]) == {-2.0, 2.0} and states[:100] == [State.RUN] * 100
    assert voltages[100:] == [0.0] * 20 and states[101:] == [State.IDLE] * 19
    assert all(voltages[step] == voltages[step + 1] for step in range(0, 100, 2))  # each bit held 2 steps
    assert episode.states[-1, 0].abs() > 0.01, "the arm did not move"
    far_above_the_clamp = Excite(int(Excitation.PRBS), 500.0, 3, 1, 1, 0.0, 0.0, 0.0, 0.0)
    clamped = session.run_episode(hanging, steps=3, excitation=far_above_the_clamp)
    assert {abs(record.voltage) for record in clamped.records} == {0.5 * plant_env.plant.motor.max_voltage}
    session.link.command(Command.RECORD, 0)


def test_a_centred_excitation_keeps_the_arm_in_its_travel_and_its_recording_identifies_the_plant(
    firmware, plant_env, tmp_path
):
    """10 s of PRBS at 3 V with the firmware's arm centring (10 V/rad, 0.5 V s/rad) on a plant the fit does not
    know: the arm stays well inside its travel, no fault, and rip-sysid on the recording finds the plant's
    unmeasured parameters within 3 % (open loop, the same PRBS leaves the travel within seconds)."""
    prior = plant_env.plant
    hidden = prior.replace(**{"arm.inertia": prior.arm.inertia * 0.85, "pendulum.inertia": prior.pendulum.inertia * 1.2,
                              "pendulum.damping": prior.pendulum.damping * 0.7,
                              "motor.torque_constant": prior.motor.torque_constant * 0.9,
                              "motor.back_emf_constant": prior.motor.back_emf_constant * 0.9})  # fmt: skip
    session = HilSession(firmware.link, firmware.ready, plant_env, seed=0, record=True)
    request = Excite(int(Excitation.PRBS), 3.0, 2000, 5, 3, 0.0, 0.0, 10.0, 0.5)
    hanging = torch.tensor([0.0, np.pi, 0.0, 0.0, 0.0])
    conditions = EpisodeConditions(coefficients(hidden, dtype=plant_env.state_dtype))
    episode = session.run_episode(hanging, steps=2000, excitation=request, conditions=conditions)
    session.link.command(Command.RECORD, 0)
    assert not episode.faults and len(episode.records) == 2000
    assert float(episode.states[:, 0].abs().max()) < 0.7 * prior.arm.limit
    path = tmp_path / "excitation.npz"
    ready = firmware.ready
    Recording.from_records([episode.records], ready.period_us * 1e-6, ready.counts_per_revolution, ready.board,
                           ready.config_id, "test").save(path)  # fmt: skip
    plant = load_plant(identify(compose_sysid_config([f"recordings=[{path}]"]), tmp_path / "sysid"))
    for key in ("arm.inertia", "pendulum.inertia", "pendulum.damping", "motor.torque_constant"):
        assert plant.value(key) == pytest.approx(hidden.value(key), rel=0.03), key
