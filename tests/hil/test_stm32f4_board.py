"""The NUCLEO-F446RE board layer (firmware/boards/stm32f4) executed: its own image in QEMU's netduinoplus2
(STM32F405), the same code that is flashed, with the plant on the host in lock-step.

It boots supervised and says so in its READY frame; it flies the shipped reference exactly as the QEMU board
does (same actions, bit for bit); it latches the arm-limit fault with 0 V; a silent host faults a run while
rip-monitor's keep-alive holds it; rip-hil attaches over a port to a board that booted earlier; the UART's
receive interrupt outranks the control tick (read from the NVIC); and an NMI, a HardFault, a stack overflow
or a stray interrupt put the bridge off at the pins: the handler's writes to TIM1 and GPIOB, which
netduinoplus2 does not model, are read from QEMU's log of unimplemented-device writes.
"""

from __future__ import annotations

import io
import json
import re
import subprocess
import time

import pytest
import torch

from rip_torchrl.hil.build import build_image
from rip_torchrl.hil.cli import main, run_fault_demo, seeded_resets
from rip_torchrl.hil.link import SerialLink
from rip_torchrl.hil.loop import HilSession
from rip_torchrl.hil.monitor import Recorder, stream_port
from rip_torchrl.hil.protocol import (
    Action,
    Board,
    Command,
    CommandMessage,
    Fault,
    FaultReport,
    Mode,
    Ready,
    Sensor,
    State,
    Status,
    encode_frame,
)
from rip_torchrl.hil.qemu import QemuFirmware, free_tcp_port, qemu_command, symbol_addresses
from rip_torchrl.resources import REFERENCE_POLICY_DIR
from tests.hil.gdb_remote import assemble, boot_with_gdbstub

NVIC_IPR = 0xE000E400
IRQ_USART2, IRQ_TIM6 = 38, 54
SCB_ICSR, ICSR_NMIPENDSET = 0xE000ED04, 1 << 31
NVIC_ISER0, NVIC_ISPR0 = 0xE000E100, 0xE000E200
TIM1, GPIOB = "timer[1]", "GPIOB"
BDTR, CCR1, EGR, BSRR = 0x44, 0x34, 0x14, 0x18
UNIMPLEMENTED_WRITE = re.compile(
    r"^(\S+): unimplemented device write \(size \d+, offset 0x([0-9a-f]+), value 0x([0-9a-f]+)\)"
)


@pytest.fixture(scope="module")
def stm32_image(hil_config):
    return build_image("stm32f4", "f32")


@pytest.fixture
def stm32(stm32_image):
    with QemuFirmware(stm32_image, board="stm32f4") as running:
        yield running


def test_boots_supervised_and_sends_ready(stm32, constants):
    assert stm32.ready.board == Board.STM32F4
    assert stm32.ready.config_id == constants.config_id
    status = stm32.link.command(Command.PING)
    assert status.mode == Mode.SUPERVISED and status.state == State.IDLE and status.faults == 0


@pytest.mark.skipif(not (REFERENCE_POLICY_DIR / "rip_policy.h").is_file(), reason="export/reference not shipped")
def test_flies_the_reference_exactly_as_the_qemu_board(hil_config, stm32, qemu_image, plant_env):
    initial = seeded_resets(hil_config, 1, 0)[0]
    stm32_run = HilSession(stm32.link, stm32.ready, plant_env, seed=0).run_episode(initial)
    with QemuFirmware(qemu_image) as qemu:
        qemu_run = HilSession(qemu.link, qemu.ready, plant_env, seed=0).run_episode(initial)
    assert stm32_run.steps == plant_env.max_steps and not stm32_run.terminated
    assert stm32_run.faults == [] and stm32.link.counters.dropped == 0
    assert torch.equal(stm32_run.actions, qemu_run.actions)
    upright = torch.cos(stm32_run.states[-200:, 1]) > 0.99
    assert upright.all(), "the reference must end balanced"


def test_arm_limit_fault_latches_with_zero_volts(stm32, plant_env, capsys):
    run_fault_demo(HilSession(stm32.link, stm32.ready, plant_env, seed=0))
    printed = capsys.readouterr().out
    assert "FAULT <Fault.ARM_LIMIT: 1>" in printed and "max |voltage| since 0 V" in printed


def test_a_silent_host_faults_a_supervised_run(stm32):
    assert stm32.link.command(Command.ARM).accepted
    # 100 ms of guest time; QEMU's instruction-counted clock lags the wall's on a loaded machine (20 s did not
    # suffice beside a training run), so the wait only guards against a hang, as the QEMU board's test does.
    report = stm32.link.wait_for(FaultReport, timeout=120.0)
    assert report.faults == Fault.LINK_LOSS
    assert stm32.link.command(Command.PING).state == State.FAULT


def test_the_monitor_keeps_a_supervised_run_alive_and_disarms_on_exit(stm32):
    out = io.StringIO()
    stream_port(stm32.link, Recorder(out), duration=3.0, rate=0, arm=True)
    lines = out.getvalue().strip().splitlines()
    assert not any("FAULT" in line for line in lines)
    assert lines[-1].startswith("# STATUS state=IDLE") and "accepted=1" in lines[-1], "DISARM, accepted"
    assert stm32.link.command(Command.PING).state == State.IDLE, "the monitor disarms when it stops"


def test_uart_receive_outranks_the_control_tick(stm32_image, tmp_path):
    firmware, gdb = boot_with_gdbstub(stm32_image, "stm32f4", tmp_path / "qemu.log")
    try:
        usart2, tick = gdb.read_memory(NVIC_IPR + IRQ_USART2, 1)[0], gdb.read_memory(NVIC_IPR + IRQ_TIM6, 1)[0]
    finally:
        gdb.close()
        firmware.stop()
    assert 0 < usart2 < tick, f"NVIC priorities: USART2 {usart2:#x}, TIM6 {tick:#x} (lower number = higher)"


def unimplemented_writes(log: str) -> list[tuple[str, int, int]]:
    return [(m[1], int(m[2], 16), int(m[3], 16)) for m in map(UNIMPLEMENTED_WRITE.match, log.splitlines()) if m]


# Faults are injected as the firmware would meet them: code run by the core itself (the debugger's own writes
# to the NVIC are not a privileged access in QEMU), placed in free RAM, the core sent there from wherever
# it was halted.
SCRATCH_RAM = 0x2001_F000
TRIGGERS = {
    "nmi": "ldr r0, =0xE000ED04\n ldr r1, =0x80000000\n str r1, [r0]",  # ICSR.NMIPENDSET
    # IRQ 0 (WWDG), which has no handler of its own: enabled, then pended
    "stray_interrupt": "ldr r0, =0xE000E100\n movs r1, #1\n str r1, [r0]\n ldr r0, =0xE000E200\n str r1, [r0]",
    # a stack pointer below RAM (the handler must not use it), then a jump into the never-executable system region
    "hard_fault": "ldr r0, =0x1FFFFF00\n mov sp, r0\n ldr r0, =0xE0000101\n bx r0",
    # the stack 8 bytes above its MPU guard, then 64 bytes pushed: without the guard they would land in .bss
    "stack_overflow": "ldr r0, =_sstack + 40\n mov sp, r0\n push {r0-r7}\n push {r0-r7}",
}


@pytest.mark.parametrize("trigger", TRIGGERS)
def test_a_fault_in_the_run_state_turns_the_bridge_off_at_the_pins(stm32_image, tmp_path, trigger):
    code = assemble(TRIGGERS[trigger], tmp_path, stm32_image)
    log_path = tmp_path / "qemu.log"
    firmware, gdb = boot_with_gdbstub(stm32_image, "stm32f4", log_path)
    handler = symbol_addresses(stm32_image, ["Default_Handler"])["Default_Handler"] & ~1
    try:
        gdb.resume()
        assert firmware.link.command(Command.ARM).accepted  # RUN, the bridge enabled
        gdb.interrupt()
        gdb.write_memory(SCRATCH_RAM, code)
        gdb.write_core_registers({15: SCRATCH_RAM})
        gdb.resume()
        time.sleep(1.0)
        gdb.interrupt()
        pc = gdb.core_registers()[15]
    finally:
        gdb.close()
        firmware.stop()
    writes = unimplemented_writes(log_path.read_text())
    bridge_off = [i for i, write in enumerate(writes) if write == (TIM1, BDTR, 0xC00)]
    assert len(bridge_off) == 1, "exactly one MOE-off write (OSSI | OSSR, MOE clear): the handler's"
    after = writes[bridge_off[0] :]
    assert (TIM1, CCR1, 0) in after and (TIM1, EGR, 1) in after, "compare 0, moved in by an update event"
    assert (GPIOB, BSRR, (1 << 20) | (1 << 21)) in after, "INA (PB4) and INB (PB5) low"
    assert handler <= pc < handler + 16, f"the core must spin in the fault handler (pc {pc:#x})"


def test_rip_hil_attaches_over_a_port_to_a_board_that_booted_earlier(stm32_image, tmp_path):
    """`rip-hil --port` against firmware that sent its READY to an earlier host: it asks for READY again
    and runs the same lock-step loop (here QEMU serves the board's UART on a TCP port, as a pyserial URL)."""
    port = free_tcp_port()
    qemu = subprocess.Popen(qemu_command(stm32_image, port, board="stm32f4"), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        with SerialLink.open(f"socket://127.0.0.1:{port}", connect_timeout=30.0) as earlier_host:
            earlier_host.wait_for(Ready, timeout=30.0)
        out = tmp_path / "hil"
        main(["--port", f"socket://127.0.0.1:{port}", "--episodes", "1", "--out", str(out)])
    finally:
        qemu.terminate()
        qemu.wait(timeout=10)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["board"] == "stm32f4" and metrics["path"] == f"socket://127.0.0.1:{port}"
    assert metrics["aggregate"]["success"]["rate"] == 1.0
    assert metrics["link"]["dropped"] == 0


def test_no_frame_is_lost_when_commands_arrive_back_to_back_with_the_steps(stm32, plant_env):
    """300 lock-step HIL steps with a PING written in the same burst as every SENSOR frame (the host does not
    wait between them): every step is answered by its ACTION and every PING by a STATUS, and both decoders
    count 0 dropped frames. (QEMU's USART has no byte timing, so this shows the frame handling with commands
    interleaved with steps, not the interrupt priority that keeps a real UART's byte from being overwritten.)"""
    link = stm32.link
    session = HilSession(link, stm32.ready, plant_env, seed=0)  # RESET, MODE HIL, TELEMETRY 1
    assert link.command(Command.ARM).accepted
    state = torch.tensor([0.0, torch.pi, 0.0, 0.0, 0.0])
    ping = encode_frame(CommandMessage(int(Command.PING), 0))
    statuses, actions = [], []
    for step in range(300):
        arm, pendulum = session.counts(state)
        link.write_raw(encode_frame(Sensor(step, arm, pendulum)) + ping)
        while len(actions) <= step or len(statuses) <= step:
            message = link.receive(10.0)
            assert message is not None, f"step {step}: a reply is missing"
            if isinstance(message, Action):
                actions.append(message)
            elif isinstance(message, Status):
                statuses.append(message)
        state = plant_env.simulator.step(state, torch.tensor(actions[-1].voltage), plant_env.coefficients)
    assert [action.step for action in actions] == list(range(300))
    assert all(status.state == State.RUN for status in statuses)
    final = link.command(Command.DISARM)
    assert final.frames_ok >= 600 + 4
    assert (final.crc_errors, final.truncated, final.oversized, final.unknown) == (0, 0, 0, 0)
    assert link.counters.dropped == 0
