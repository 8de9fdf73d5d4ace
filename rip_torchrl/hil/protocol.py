"""The serial protocol of `firmware/PROTOCOL.md`, host side: COBS framing, CRC-16/CCITT-FALSE, messages.

A frame on the wire is COBS(version, type, body, crc16_le) followed by one 0x00 delimiter; the CRC covers
version, type and body. Every message type has a fixed body size. `FrameDecoder` drops corrupt, truncated,
oversized and unknown frames and counts them, exactly as the firmware's `rip_frame_decoder` does.
The messages and enumerations are built from the protocol table (`rip_torchrl.interface.messages`), the
one the firmware's generated `rip_messages.h` comes from; the framing mirrors `firmware/core/rip_protocol.c`,
and `tests/hil/test_protocol.py` checks both agree.
"""

from __future__ import annotations

import dataclasses
import enum
import struct
from dataclasses import dataclass, field
from typing import ClassVar

from rip_torchrl.errors import RipError
from rip_torchrl.interface.messages import (
    ENUMERATION_BY_NAME,
    FRAME_OVERHEAD,
    MAX_BODY,
    MESSAGE_BY_NAME,
    MESSAGES,
    PROTOCOL_VERSION,
    Enumeration,
    MessageSpec,
)

MAX_PAYLOAD = MAX_BODY + FRAME_OVERHEAD
MAX_ENCODED = MAX_PAYLOAD + MAX_PAYLOAD // 254 + 1


class ProtocolError(RipError, ValueError):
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


def _enumeration(enumeration: Enumeration) -> type[enum.IntEnum]:
    base = enum.IntFlag if enumeration.flags else enum.IntEnum
    return base(enumeration.name, [(name, value) for name, value, _ in enumeration.members], module=__name__)


MessageType = enum.IntEnum("MessageType", [(spec.name, spec.code) for spec in MESSAGES], module=__name__)
State = _enumeration(ENUMERATION_BY_NAME["State"])
Fault = _enumeration(ENUMERATION_BY_NAME["Fault"])
Command = _enumeration(ENUMERATION_BY_NAME["Command"])
Mode = _enumeration(ENUMERATION_BY_NAME["Mode"])
Excitation = _enumeration(ENUMERATION_BY_NAME["Excitation"])
Board = _enumeration(ENUMERATION_BY_NAME["Board"])


class MessageBase:
    """A message of the table: a frozen dataclass with one attribute per field (a tuple for an array)."""

    SPEC: ClassVar[MessageSpec]
    TYPE: ClassVar[int]
    FORMAT: ClassVar[str]

    def fields(self) -> tuple:
        """The flat values `struct.pack(FORMAT, ...)` takes."""
        values: list = []
        for spec in self.SPEC.fields:
            value = getattr(self, spec.name)
            values.extend(value) if spec.count > 1 else values.append(value)
        return tuple(values)

    @classmethod
    def from_fields(cls, values: tuple) -> MessageBase:
        """The message of the flat values `struct.unpack(FORMAT, ...)` returns."""
        arguments, index = [], 0
        for spec in cls.SPEC.fields:
            arguments.append(tuple(values[index : index + spec.count]) if spec.count > 1 else values[index])
            index += spec.count
        return cls(*arguments)


def message_class(class_name: str, spec: MessageSpec) -> type[MessageBase]:
    """The dataclass of one message of the table, fields in wire order."""
    annotations = [(field.name, tuple if field.count > 1 else float if field.kind == "f32" else int)
                   for field in spec.fields]  # fmt: skip
    receiver = "host" if spec.sender == "firmware" else "firmware"
    namespace = {"SPEC": spec, "TYPE": spec.code, "FORMAT": spec.struct_format,
                 "__doc__": f"{spec.sender} -> {receiver}: {spec.doc}."}  # fmt: skip
    return dataclasses.make_dataclass(class_name, annotations, bases=(MessageBase,), frozen=True, namespace=namespace)


Ready = message_class("Ready", MESSAGE_BY_NAME["READY"])
Sensor = message_class("Sensor", MESSAGE_BY_NAME["SENSOR"])
Action = message_class("Action", MESSAGE_BY_NAME["ACTION"])
Telemetry = message_class("Telemetry", MESSAGE_BY_NAME["TELEMETRY"])
Status = message_class("Status", MESSAGE_BY_NAME["STATUS"])
FaultReport = message_class("FaultReport", MESSAGE_BY_NAME["FAULT"])
Record = message_class("Record", MESSAGE_BY_NAME["RECORD"])
Excite = message_class("Excite", MESSAGE_BY_NAME["EXCITE"])
_CommandFields = message_class("CommandMessage", MESSAGE_BY_NAME["COMMAND"])


@dataclass(frozen=True)
class CommandMessage(_CommandFields):
    """Host -> firmware: one of `Command`, with an argument for MODE (a `Mode`) and TELEMETRY (the rate)."""

    argument: int = 0


Message = MessageBase
MESSAGE_CLASSES: dict[int, type[MessageBase]] = {
    cls.TYPE: cls for cls in (Ready, Sensor, Action, Telemetry, CommandMessage, Status, FaultReport, Record, Excite)
}
BODY_SIZES: dict[int, int] = {type_: cls.SPEC.body_size for type_, cls in MESSAGE_CLASSES.items()}


def encode_frame(message: Message) -> bytes:
    """The wire bytes of one message: COBS(version, type, body, crc16) + 0x00."""
    try:
        body = struct.pack(message.FORMAT, *message.fields())
    except (struct.error, OverflowError, TypeError) as error:  # out of range, beyond float32, a missing field
        raise ProtocolError(f"{type(message).__name__}: cannot encode {message}: {error}") from None
    return encode_payload(message.TYPE, body)


def encode_payload(type_: int, body: bytes, version: int = PROTOCOL_VERSION) -> bytes:
    """A frame of any type and body (the fuzz tests use it for frames the firmware must reject)."""
    payload = bytes([version, type_]) + body
    return cobs_encode(payload + struct.pack("<H", crc16(payload))) + b"\x00"


def decode_body(type_: int, body: bytes) -> Message:
    cls = MESSAGE_CLASSES[type_]
    return cls.from_fields(struct.unpack(cls.FORMAT, body))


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
