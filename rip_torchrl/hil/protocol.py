"""The serial protocol of `firmware/PROTOCOL.md`, host side: COBS framing, CRC-16/CCITT-FALSE, messages.

A frame on the wire is COBS(version, type, body, crc16_le) followed by one 0x00 delimiter; the CRC covers
version, type and body. Every message type has a fixed body size. `FrameDecoder` drops corrupt, truncated,
oversized and unknown frames and counts them, exactly as the firmware's `rip_frame_decoder` does.
This module mirrors `firmware/core/rip_protocol.h`; `tests/hil/test_protocol.py` checks both agree.
"""

from __future__ import annotations

import dataclasses
import enum
import struct
from dataclasses import dataclass, field
from typing import ClassVar

PROTOCOL_VERSION = 2  # 2: COMMAND READY, fault RESTART (firmware/PROTOCOL.md)
MAX_BODY = 56
FRAME_OVERHEAD = 4  # version, type, crc16
MAX_PAYLOAD = MAX_BODY + FRAME_OVERHEAD
MAX_ENCODED = MAX_PAYLOAD + MAX_PAYLOAD // 254 + 1
OBSERVATION_DIM = 7


class ProtocolError(ValueError):
    """A message that cannot be encoded (a field out of range)."""


def _crc16_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
        table.append(crc)
    return tuple(table)


_CRC16_TABLE = _crc16_table()


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE: polynomial 0x1021, initial value 0xFFFF, no reflection, no final xor."""
    crc = 0xFFFF
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC16_TABLE[(crc >> 8) ^ byte]
    return crc


def cobs_encode(data: bytes) -> bytes:
    """Consistent overhead byte stuffing, byte for byte what `rip_cobs_encode` writes (no delimiter)."""
    out = bytearray([0])
    code_index, code = 0, 1
    for byte in data:
        if byte == 0:
            out[code_index] = code
            code_index, code = len(out), 1
            out.append(0)
            continue
        out.append(byte)
        code += 1
        if code == 0xFF:
            out[code_index] = code
            code_index, code = len(out), 1
            out.append(0)
    out[code_index] = code
    return bytes(out)


def cobs_decode(data: bytes) -> bytes | None:
    """The decoded bytes, or None if `data` is not valid COBS (a zero byte, or a block running past the end)."""
    out = bytearray()
    index = 0
    while index < len(data):
        code = data[index]
        index += 1
        end = index + code - 1
        if code == 0 or end > len(data):
            return None
        block = data[index:end]
        if 0 in block:
            return None
        out += block
        index = end
        if code != 0xFF and index < len(data):
            out.append(0)
    return bytes(out)


class MessageType(enum.IntEnum):
    READY = 0x01
    SENSOR = 0x02
    ACTION = 0x03
    TELEMETRY = 0x04
    COMMAND = 0x05
    STATUS = 0x06
    FAULT = 0x07


class State(enum.IntEnum):
    IDLE = 0
    RUN = 1
    FAULT = 2


class Fault(enum.IntFlag):
    ARM_LIMIT = 1 << 0
    DEADLINE = 1 << 1
    WATCHDOG = 1 << 2
    LINK_LOSS = 1 << 3
    POLICY = 1 << 4
    RESTART = 1 << 5


class Command(enum.IntEnum):
    ARM = 1
    DISARM = 2
    RESET = 3
    MODE = 4
    PING = 5
    TELEMETRY = 6
    READY = 7


class Mode(enum.IntEnum):
    LOCAL = 0
    SUPERVISED = 1
    HIL = 2


class Board(enum.IntEnum):
    HOST = 0
    QEMU = 1
    STM32F4 = 2


@dataclass(frozen=True)
class Ready:
    """Firmware -> host once at boot: what the image was built for."""

    board: int
    policy_kind: int  # 0 float32, 1 int8
    state: int
    faults: int
    config_id: int  # CRC-32 of the generated constants (rip_torchrl.hil.constants)
    counts_per_revolution: int
    period_us: int
    max_voltage: float
    arm_limit: float

    TYPE: ClassVar[MessageType] = MessageType.READY
    FORMAT: ClassVar[str] = "<BBBBIHHff"


@dataclass(frozen=True)
class Sensor:
    """Host -> firmware: raw encoder counts of control step `step` (count = floor(angle / resolution))."""

    step: int
    arm_count: int
    pendulum_count: int

    TYPE: ClassVar[MessageType] = MessageType.SENSOR
    FORMAT: ClassVar[str] = "<Iii"


@dataclass(frozen=True)
class Action:
    """Firmware -> host: the applied action for the sample of `step`."""

    step: int
    action: float  # normalized, [-1, 1]; 0 outside RUN
    voltage: float  # V
    duty: int  # signed PWM compare value
    state: int
    faults: int

    TYPE: ClassVar[MessageType] = MessageType.ACTION
    FORMAT: ClassVar[str] = "<IffhBB"


@dataclass(frozen=True)
class Telemetry:
    """Firmware -> host every n-th step (Command.TELEMETRY sets n)."""

    step: int
    observation: tuple[float, ...]
    action: float
    voltage: float
    step_us: int  # duration of the previous control step on the target (us)
    state: int
    faults: int
    mode: int
    direction: int
    dropped_frames: int

    TYPE: ClassVar[MessageType] = MessageType.TELEMETRY
    FORMAT: ClassVar[str] = "<I7fffIBBBbH"

    def fields(self) -> tuple:
        return (self.step, *self.observation, self.action, self.voltage, self.step_us, self.state, self.faults,
                self.mode, self.direction, self.dropped_frames)  # fmt: skip

    @classmethod
    def from_fields(cls, values: tuple) -> Telemetry:
        step, *rest = values
        return cls(step, tuple(rest[:7]), *rest[7:])


@dataclass(frozen=True)
class CommandMessage:
    """Host -> firmware: one of `Command`, with an argument for MODE (a `Mode`) and TELEMETRY (the rate)."""

    command: int
    argument: int = 0

    TYPE: ClassVar[MessageType] = MessageType.COMMAND
    FORMAT: ClassVar[str] = "<BB"


@dataclass(frozen=True)
class Status:
    """Firmware -> host, the reply to every command, with the firmware's link counters."""

    state: int
    faults: int
    mode: int
    accepted: int
    frames_ok: int
    crc_errors: int
    truncated: int
    oversized: int
    unknown: int

    TYPE: ClassVar[MessageType] = MessageType.STATUS
    FORMAT: ClassVar[str] = "<BBBBIIIII"


@dataclass(frozen=True)
class FaultReport:
    """Firmware -> host when a fault is latched: all latched fault bits, the step, the arm angle (rad)."""

    faults: int
    step: int
    arm_angle: float

    TYPE: ClassVar[MessageType] = MessageType.FAULT
    FORMAT: ClassVar[str] = "<BIf"


Message = Ready | Sensor | Action | Telemetry | CommandMessage | Status | FaultReport
MESSAGE_CLASSES: dict[int, type] = {
    cls.TYPE: cls for cls in (Ready, Sensor, Action, Telemetry, CommandMessage, Status, FaultReport)
}
BODY_SIZES: dict[int, int] = {type_: struct.calcsize(cls.FORMAT) for type_, cls in MESSAGE_CLASSES.items()}


def _fields(message: Message) -> tuple:
    if isinstance(message, Telemetry):
        return message.fields()
    return tuple(getattr(message, item.name) for item in dataclasses.fields(message))


def encode_frame(message: Message) -> bytes:
    """The wire bytes of one message: COBS(version, type, body, crc16) + 0x00."""
    try:
        body = struct.pack(message.FORMAT, *_fields(message))
    except (struct.error, OverflowError, TypeError) as error:  # out of range, beyond float32, a missing field
        raise ProtocolError(f"{type(message).__name__}: cannot encode {message}: {error}") from None
    return encode_payload(message.TYPE, body)


def encode_payload(type_: int, body: bytes, version: int = PROTOCOL_VERSION) -> bytes:
    """A frame of any type and body (the fuzz tests use it for frames the firmware must reject)."""
    payload = bytes([version, type_]) + body
    return cobs_encode(payload + struct.pack("<H", crc16(payload))) + b"\x00"


def decode_body(type_: int, body: bytes) -> Message:
    cls = MESSAGE_CLASSES[type_]
    values = struct.unpack(cls.FORMAT, body)
    return Telemetry.from_fields(values) if cls is Telemetry else cls(*values)


@dataclass
class LinkCounters:
    frames_ok: int = 0
    crc_errors: int = 0
    truncated: int = 0  # invalid COBS, shorter than the header, or a body of the wrong size
    oversized: int = 0  # more than MAX_ENCODED bytes before a delimiter
    unknown: int = 0  # unknown type or protocol version
    foreign_version: int | None = None  # the last other protocol version seen in a frame with a valid CRC

    @property
    def dropped(self) -> int:
        return self.crc_errors + self.truncated + self.oversized + self.unknown


@dataclass
class FrameDecoder:
    """Streaming decoder: feed bytes, get the valid messages; everything else is dropped and counted."""

    counters: LinkCounters = field(default_factory=LinkCounters)
    _buffer: bytearray = field(default_factory=bytearray)
    _overflow: bool = False

    def feed(self, data: bytes) -> list[Message]:
        messages = []
        for byte in data:
            if byte != 0:
                if len(self._buffer) < MAX_ENCODED:
                    self._buffer.append(byte)
                else:
                    self._overflow = True
                continue
            if self._overflow:
                self.counters.oversized += 1
            elif self._buffer:
                message = self._finish(bytes(self._buffer))
                if message is not None:
                    messages.append(message)
            self._buffer.clear()
            self._overflow = False
        return messages

    def _finish(self, encoded: bytes) -> Message | None:
        payload = cobs_decode(encoded)
        if payload is None or len(payload) < FRAME_OVERHEAD:
            self.counters.truncated += 1
            return None
        (received_crc,) = struct.unpack("<H", payload[-2:])
        if received_crc != crc16(payload[:-2]):
            self.counters.crc_errors += 1
            return None
        version, type_, body = payload[0], payload[1], payload[2:-2]
        if version != PROTOCOL_VERSION or type_ not in BODY_SIZES:
            self.counters.unknown += 1
            if version != PROTOCOL_VERSION:
                self.counters.foreign_version = version
            return None
        if len(body) != BODY_SIZES[type_]:
            self.counters.truncated += 1
            return None
        self.counters.frames_ok += 1
        return decode_body(type_, body)
