"""The host's protocol codec (rip_torchrl.hil.protocol) and pyserial link: the wire format of
firmware/PROTOCOL.md, drop-and-count of bad frames, a 100k-frame fuzz, and a loop:// round trip."""

from __future__ import annotations

import random
import struct

import pytest

from rip_torchrl.hil.link import LinkError, SerialLink
from rip_torchrl.hil.protocol import (
    MAX_ENCODED,
    PROTOCOL_VERSION,
    Action,
    CommandMessage,
    FaultReport,
    FrameDecoder,
    MessageType,
    ProtocolError,
    Ready,
    Sensor,
    Status,
    Telemetry,
    cobs_decode,
    cobs_encode,
    crc16,
    encode_frame,
    encode_payload,
)

EXAMPLES = [
    Ready(1, 0, 0, 0, 0xB3F59AA3, 2048, 5000, 24.0, 1.0471975803375244),
    Sensor(7, -12, 1024),
    Action(7, -0.5, -12.0, -500, 1, 0),
    Telemetry(9, (0.0, 1.0, -2.5, 0.5, -0.75, 3.0, 0.25), 0.5, 12.0, 412, 1, 0, 2, 1, 3),
    CommandMessage(4, 2),
    Status(2, 1, 2, 0, 10, 1, 2, 3, 4),
    FaultReport(1, 130, -1.0625),
]


def test_crc_and_cobs_match_the_firmware_vectors():
    # The same vectors as firmware/tests/test_core.c.
    assert crc16(b"123456789") == 0x29B1
    assert cobs_encode(bytes([0x11, 0x22, 0x00, 0x33])) == bytes([0x03, 0x11, 0x22, 0x02, 0x33])
    assert cobs_encode(b"\x00") == b"\x01\x01"
    assert cobs_decode(bytes([0x03, 0x11, 0x22, 0x02, 0x33])) == bytes([0x11, 0x22, 0x00, 0x33])
    assert cobs_decode(bytes([0x05, 0x11])) is None


@pytest.mark.parametrize("message", EXAMPLES, ids=lambda message: type(message).__name__)
def test_every_message_round_trips(message):
    wire = encode_frame(message)
    assert wire.endswith(b"\x00") and 0 not in wire[:-1]
    decoder = FrameDecoder()
    assert decoder.feed(wire) == [message]
    assert decoder.counters.frames_ok == 1


@pytest.mark.parametrize(
    "message",
    [
        Sensor(-1, 0, 0),
        Action(step=0, action=1e300, voltage=0.0, duty=0, state=0, faults=0),  # beyond float32
        Telemetry(0, None, 0.0, 0.0, 0, 0, 0, 0, 0, 0),  # no observation
    ],
    ids=["negative step", "float32 overflow", "missing observation"],
)
def test_a_field_out_of_range_is_a_clear_error(message):
    with pytest.raises(ProtocolError, match=f"^{type(message).__name__}: cannot encode"):
        encode_frame(message)


def test_the_longest_frame_fits_and_one_byte_more_is_oversized():
    """MAX_ENCODED bytes before the delimiter are a frame; one more is oversized (PROTOCOL.md's limit)."""
    decoder = FrameDecoder()
    decoder.feed(b"\x55" * MAX_ENCODED + b"\x00")
    assert decoder.counters.oversized == 0 and decoder.counters.dropped == 1  # a frame, with a bad CRC
    decoder.feed(b"\x55" * (MAX_ENCODED + 1) + b"\x00")
    assert decoder.counters.oversized == 1


def test_bad_frames_are_dropped_and_counted_and_the_stream_resynchronises():
    good = encode_frame(Sensor(1, 2, 3))
    corrupt = bytearray(good)
    corrupt[3] ^= 0x10
    truncated = good[:4] + b"\x00"
    oversized = b"\x55" * (MAX_ENCODED + 10) + b"\x00"
    unknown = encode_payload(0x7E, b"\x01\x02")
    old_version = encode_payload(MessageType.SENSOR, struct.pack("<Iii", 1, 2, 3), version=0)
    wrong_size = encode_payload(MessageType.SENSOR, b"\x01\x02\x03")
    decoder = FrameDecoder()
    stream = bytes(corrupt) + truncated + oversized + unknown + old_version + wrong_size + b"\x00\x00" + good
    assert decoder.feed(stream) == [Sensor(1, 2, 3)]
    counters = decoder.counters
    assert (counters.crc_errors, counters.oversized, counters.unknown) == (1, 1, 2)
    assert counters.truncated == 2  # the cut frame and the body of the wrong size
    assert counters.dropped == 6


def test_a_firmware_of_another_protocol_version_is_named_rather_than_timed_out():
    link = SerialLink.open("loop://")
    link.write_raw(encode_payload(MessageType.READY, bytes(20), version=PROTOCOL_VERSION - 1))
    old, new = PROTOCOL_VERSION - 1, PROTOCOL_VERSION
    expected = f"speaks protocol version {old}, this host version {new}: rebuild and flash"
    with pytest.raises(LinkError, match=expected):
        link.wait_for(Ready, timeout=0.3)


def test_fuzzed_frames_never_pass_with_a_bad_crc():
    """100k random and mutated frames: every accepted frame is the exact encoding of a message
    whose CRC is right; every other frame is counted once."""
    rng = random.Random(11)
    decoder = FrameDecoder()
    fed = accepted = 0
    for _ in range(100_000):
        wire = bytearray(encode_frame(rng.choice(EXAMPLES))[:-1])
        mutation = rng.randrange(6)
        if mutation == 0:
            wire = bytearray(rng.randrange(1, 256) for _ in range(rng.randrange(1, 2 * MAX_ENCODED)))
        elif mutation == 1:
            wire[rng.randrange(len(wire))] ^= 1 << rng.randrange(8)
        elif mutation == 2:
            wire = wire[: rng.randrange(len(wire))]
        elif mutation == 3:
            wire[rng.randrange(len(wire))] = rng.randrange(256)
        elif mutation == 4:
            wire = bytearray(encode_payload(rng.randrange(256), rng.randbytes(rng.randrange(40)))[:-1])
        wire = wire.split(b"\x00")[0]
        if not wire:
            continue
        fed += 1
        messages = decoder.feed(bytes(wire) + b"\x00")
        if messages:
            accepted += 1
            (message,) = messages
            payload = cobs_decode(bytes(wire))
            assert struct.unpack("<H", payload[-2:])[0] == crc16(payload[:-2])
            assert encode_frame(message) == bytes(wire) + b"\x00"
    counters = decoder.counters
    print(f"python fuzz: {fed} frames fed, {accepted} accepted, {counters}")
    assert fed >= 90_000
    assert counters.frames_ok == accepted
    assert counters.frames_ok + counters.dropped == fed
    assert min(counters.crc_errors, counters.truncated, counters.oversized, counters.unknown) > 100


def test_loop_url_round_trip_through_pyserial():
    with SerialLink.open("loop://") as link:
        link.write_raw(b"\x13\x37\x00")  # line noise before the frames: dropped and counted
        for message in EXAMPLES:
            link.send(message)
        received = [link.receive(timeout=2.0) for _ in EXAMPLES]
        assert received == EXAMPLES
        assert link.counters.truncated == 1
        link.send(Sensor(3, 4, 5))
        assert link.wait_for(Sensor, timeout=2.0) == Sensor(3, 4, 5)
        with pytest.raises(LinkError, match="no Status frame"):
            link.wait_for(Status, timeout=0.2)


def test_unreachable_port_is_a_clear_error():
    with pytest.raises(LinkError, match=r"socket://127\.0\.0\.1:9"):
        SerialLink.open("socket://127.0.0.1:9")
