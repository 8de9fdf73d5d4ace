"""The serial protocol's table (`firmware/PROTOCOL.md`): message types and their fields, and the enumerations
the messages carry. The one source of both sides: `rip_torchrl.hil.protocol` builds its codec from it and
`rip_torchrl.interface.c_messages` generates the firmware's `rip_messages.h` (the enums, body sizes, message
structs and their pack/unpack functions), so a field added here reaches C and Python together.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

from rip_torchrl.interface.observation import OBSERVATION_DIM

# 4: EXCITE's arm centring, fault ENCODER; 3: RECORD, EXCITE; 2: COMMAND READY, fault RESTART.
# Any change to the table below changes it (PROTOCOL.md).
PROTOCOL_VERSION = 4
MAX_BODY = 56  # bytes; the largest body below must fit
FRAME_OVERHEAD = 4  # version, type, crc16

# kind -> (struct code, C type)
KINDS: dict[str, tuple[str, str]] = {
    "u8": ("B", "uint8_t"),
    "i8": ("b", "int8_t"),
    "u16": ("H", "uint16_t"),
    "i16": ("h", "int16_t"),
    "u32": ("I", "uint32_t"),
    "i32": ("i", "int32_t"),
    "f32": ("f", "float"),
}


@dataclass(frozen=True)
class Field:
    """One field of a message body: `count` > 1 is an array (a tuple in Python)."""

    name: str
    kind: str
    doc: str
    count: int = 1

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"field '{self.name}': kind '{self.kind}' is not one of {', '.join(KINDS)}")

    @property
    def size(self) -> int:
        return struct.calcsize("<" + KINDS[self.kind][0]) * self.count


@dataclass(frozen=True)
class MessageSpec:
    """A message type: its code on the wire, who sends it, and its body, packed little-endian in order."""

    name: str
    code: int
    sender: str  # "firmware" or "host"
    doc: str
    fields: tuple[Field, ...]

    @property
    def struct_format(self) -> str:
        return "<" + "".join(f"{field.count if field.count > 1 else ''}{KINDS[field.kind][0]}" for field in self.fields)

    @property
    def body_size(self) -> int:
        return struct.calcsize(self.struct_format)

    def offsets(self) -> dict[str, int]:
        """Byte offset of each field in the body."""
        offsets, position = {}, 0
        for field in self.fields:
            offsets[field.name] = position
            position += field.size
        return offsets


@dataclass(frozen=True)
class Enumeration:
    """Named values a field carries; `flags` values are bits that combine."""

    name: str
    doc: str
    members: tuple[tuple[str, int, str], ...]  # (name, value, what it means)
    flags: bool = False


MESSAGES: tuple[MessageSpec, ...] = (
    MessageSpec("READY", 0x01, "firmware", "at boot and on COMMAND READY: what the image was built for", (
        Field("board", "u8", "a Board"),
        Field("policy_kind", "u8", "0 float32, 1 int8"),
        Field("state", "u8", "a State"),
        Field("faults", "u8", "the latched Fault bits"),
        Field("config_id", "u32", "CRC-32 of the generated constants (rip_torchrl.hil.constants)"),
        Field("counts_per_revolution", "u16", "encoder counts per revolution"),
        Field("period_us", "u16", "control period (us)"),
        Field("max_voltage", "f32", "amplifier saturation (V)"),
        Field("arm_limit", "f32", "arm travel +- (rad)"),
    )),
    MessageSpec("SENSOR", 0x02, "host", "HIL mode: the encoder counts of one control step (count = floor(angle / "
                "resolution))", (
        Field("step", "u32", "control step number"),
        Field("arm_count", "i32", "arm encoder count"),
        Field("pendulum_count", "i32", "pendulum encoder count (0 upright)"),
    )),
    MessageSpec("ACTION", 0x03, "firmware", "the applied action for the SENSOR frame of `step`", (
        Field("step", "u32", "the SENSOR frame's step"),
        Field("action", "f32", "normalized, [-1, 1]; 0 outside RUN"),
        Field("voltage", "f32", "V"),
        Field("duty", "i16", "signed PWM compare value"),
        Field("state", "u8", "a State"),
        Field("faults", "u8", "the latched Fault bits"),
    )),
    MessageSpec("TELEMETRY", 0x04, "firmware", "every n-th control step (COMMAND TELEMETRY sets n)", (
        Field("step", "u32", "control step number"),
        Field("observation", "f32", "the policy's input (rip_torchrl.interface.observation)", OBSERVATION_DIM),
        Field("action", "f32", "normalized, [-1, 1]"),
        Field("voltage", "f32", "V"),
        Field("step_us", "u32", "duration of the previous control step on the target (us)"),
        Field("state", "u8", "a State"),
        Field("faults", "u8", "the latched Fault bits"),
        Field("mode", "u8", "a Mode"),
        Field("direction", "i8", "H-bridge direction: +1, -1, 0 coasting"),
        Field("dropped_frames", "u16", "frames the firmware dropped, saturated at 65535"),
    )),
    MessageSpec("COMMAND", 0x05, "host", "a Command; every command is answered by STATUS", (
        Field("command", "u8", "a Command"),
        Field("argument", "u8", "MODE: a Mode; TELEMETRY: the rate n; else 0"),
    )),
    MessageSpec("STATUS", 0x06, "firmware", "the reply to every command, with the firmware's link counters", (
        Field("state", "u8", "a State"),
        Field("faults", "u8", "the latched Fault bits"),
        Field("mode", "u8", "a Mode"),
        Field("accepted", "u8", "1 if the command took effect"),
        Field("frames_ok", "u32", "valid frames received"),
        Field("crc_errors", "u32", "frames dropped: CRC mismatch"),
        Field("truncated", "u32", "frames dropped: invalid COBS, too short, or a body of the wrong size"),
        Field("oversized", "u32", "frames dropped: too long before a delimiter"),
        Field("unknown", "u32", "frames dropped: unknown type or protocol version"),
    )),
    MessageSpec("FAULT", 0x07, "firmware", "a fault was latched", (
        Field("faults", "u8", "all latched Fault bits"),
        Field("step", "u32", "control step number"),
        Field("arm_angle", "f32", "measured arm angle (rad)"),
    )),
    MessageSpec("RECORD", 0x08, "firmware", "every control step while COMMAND RECORD is on: what a recording keeps "
                "(small enough for 200 Hz at 115200 baud)", (
        Field("step", "u32", "control step number"),
        Field("arm_count", "i32", "arm encoder count the step used"),
        Field("pendulum_count", "i32", "pendulum encoder count the step used (0 upright)"),
        Field("voltage", "f32", "the voltage the step commanded (V), 0 outside RUN"),
        Field("step_us", "u16", "this step's duration on the target (us), saturated at 65535"),
        Field("state", "u8", "a State, after the step"),
        Field("faults", "u8", "the latched Fault bits, after the step"),
    )),
    MessageSpec("EXCITE", 0x09, "host", "from IDLE: drive the motor open loop with an excitation signal for system "
                "identification (the arm-limit and watchdog faults stay armed; answered by STATUS)", (
        Field("signal", "u8", "an Excitation"),
        Field("amplitude", "f32", "V; the firmware clamps it to RIP_EXCITATION_MAX_FRACTION of max_voltage"),
        Field("duration_steps", "u32", "control steps to run, 1..RIP_EXCITATION_MAX_STEPS; then IDLE"),
        Field("hold_steps", "u16", "PRBS: steps each bit is held (>= 1)"),
        Field("seed", "u32", "PRBS: picks the sequence (the shift register starts at seed * 0x9E3779B1)"),
        Field("start_hz", "f32", "CHIRP: frequency at the start (Hz, > 0)"),
        Field("stop_hz", "f32", "CHIRP: frequency at the end (Hz, <= half the control rate)"),
        Field("centring_v_per_rad", "f32", "arm centring: V subtracted per rad of the arm's measured angle (>= 0)"),
        Field("centring_v_s_per_rad", "f32", "arm centring: V subtracted per rad/s of the arm's filtered velocity "
              "(>= 0)"),
    )),
)  # fmt: skip

ENUMERATIONS: tuple[Enumeration, ...] = (
    Enumeration("State", "the controller's state", (
        ("IDLE", 0, "motor off, waiting for ARM"),
        ("RUN", 1, "the policy drives the motor"),
        ("FAULT", 2, "latched, motor off, until RESET"),
    )),
    Enumeration("Fault", "fault bits, latched in the FAULT state until a RESET command", (
        ("ARM_LIMIT", 1 << 0, "|arm angle| beyond the hardware travel arm.limit"),
        ("DEADLINE", 1 << 1, "a control step did not finish within the period"),
        ("WATCHDOG", 1 << 2, "the main loop stopped (watchdog expired or reset by it)"),
        ("LINK_LOSS", 1 << 3, "the host (plant in HIL, or supervisor) went silent"),
        ("POLICY", 1 << 4, "the policy returned a non-finite action"),
        ("RESTART", 1 << 5, "a reset other than power-on: the encoders' zero is lost (RESET re-zeroes)"),
        ("ENCODER", 1 << 6, "the arm did not move a count under half the supply for 200 ms: an unplugged arm "
         "encoder, or a stalled motor"),
    ), flags=True),
    Enumeration("Command", "what a COMMAND frame asks", (
        ("ARM", 1, "IDLE -> RUN; refused in FAULT"),
        ("DISARM", 2, "RUN -> IDLE"),
        ("RESET", 3, "any -> IDLE, clears the latched faults; after RESTART also re-zeroes the encoders"),
        ("MODE", 4, "argument: a Mode; only outside RUN"),
        ("PING", 5, "keeps a supervised link alive"),
        ("TELEMETRY", 6, "argument: send telemetry every n-th step, 0 = off"),
        ("READY", 7, "send the READY frame again: a host attaching to a board that booted earlier"),
        ("RECORD", 8, "argument: 1 sends a RECORD frame every control step, 0 stops"),
    )),
    Enumeration("Mode", "where the samples come from, and whether host silence is a fault", (
        ("LOCAL", 0, "board encoders, no link supervision"),
        ("SUPERVISED", 1, "board encoders, FAULT when the host is silent for the link timeout"),
        ("HIL", 2, "encoder counts arrive in SENSOR frames; the host is the plant"),
    )),
    Enumeration("Excitation", "the signal of an EXCITE frame", (
        ("PRBS", 1, "pseudo-random binary sequence of +-amplitude (31-bit LFSR), a new bit every hold_steps"),
        ("CHIRP", 2, "amplitude * sin of a linear sweep from start_hz to stop_hz over the duration"),
    )),
    Enumeration("Board", "which board layer the image was built with", (
        ("HOST", 0, "the host build (tests)"),
        ("QEMU", 1, "QEMU mps2-an386"),
        ("STM32F4", 2, "STM32F446 (NUCLEO-F446RE), or netduinoplus2 in QEMU"),
    )),
)  # fmt: skip


def check_table(messages: Sequence[MessageSpec], enumerations: Sequence[Enumeration]) -> None:
    """Raise ValueError where a table breaks the wire format: a repeated or out-of-range code, a body
    beyond MAX_BODY, or enumeration values that do not fit the u8 fields that carry them."""
    codes = [message.code for message in messages]
    if len(set(codes)) != len(codes) or not all(0 < code < 0x100 for code in codes):
        raise ValueError(f"message codes must be distinct bytes > 0: {codes}")
    for message in messages:
        if message.body_size > MAX_BODY:
            raise ValueError(f"message {message.name}: body {message.body_size} bytes > MAX_BODY {MAX_BODY}")
    for enumeration in enumerations:
        values = [value for _, value, _ in enumeration.members]
        if len(set(values)) != len(values) or not all(0 <= value < 0x100 for value in values):
            raise ValueError(f"enumeration {enumeration.name}: values must be distinct bytes: {values}")


check_table(MESSAGES, ENUMERATIONS)
MESSAGE_BY_NAME = {message.name: message for message in MESSAGES}
ENUMERATION_BY_NAME = {enumeration.name: enumeration for enumeration in ENUMERATIONS}
