"""The protocol table is the one source of the Python codec: every message class, body size and enumeration
of `rip_torchrl.hil.protocol` is the table's, and a table that breaks the wire format is refused."""

from __future__ import annotations

import dataclasses

import pytest

from rip_torchrl.hil import protocol
from rip_torchrl.interface.messages import ENUMERATIONS, MAX_BODY, MESSAGES, Field, MessageSpec, check_table
from rip_torchrl.interface.observation import OBSERVATION_DIM, OBSERVATION_KEYS


def test_the_python_messages_are_the_tables_fields_in_wire_order():
    for spec in MESSAGES:
        cls = protocol.MESSAGE_CLASSES[spec.code]
        assert [field.name for field in dataclasses.fields(cls)] == [field.name for field in spec.fields]
        assert protocol.BODY_SIZES[spec.code] == spec.body_size
        assert protocol.MessageType[spec.name] == spec.code


def test_the_python_enumerations_are_the_tables():
    for enumeration in ENUMERATIONS:
        python = getattr(protocol, enumeration.name)
        assert {member.name: member.value for member in python} == {
            name: value for name, value, _ in enumeration.members
        }


def test_telemetry_carries_the_whole_observation():
    (observation,) = [field for field in protocol.Telemetry.SPEC.fields if field.name == "observation"]
    assert observation.count == OBSERVATION_DIM == len(OBSERVATION_KEYS)


def test_a_body_beyond_the_frame_limit_is_refused():
    too_long = MessageSpec("BLOB", 0x20, "host", "too long", (Field("data", "f32", "", MAX_BODY // 4 + 1),))
    with pytest.raises(ValueError, match=f"message BLOB: body {4 * (MAX_BODY // 4 + 1)} bytes > MAX_BODY {MAX_BODY}"):
        check_table((*MESSAGES, too_long), ENUMERATIONS)


def test_a_repeated_message_code_is_refused():
    twin = dataclasses.replace(MESSAGES[0], name="TWIN")
    with pytest.raises(ValueError, match="message codes must be distinct"):
        check_table((*MESSAGES, twin), ENUMERATIONS)


def test_an_unknown_field_kind_is_refused():
    with pytest.raises(ValueError, match="field 'x': kind 'f64' is not one of"):
        Field("x", "f64", "")
