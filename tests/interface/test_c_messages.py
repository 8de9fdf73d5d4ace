"""The firmware's `rip_messages.h` is generated from the same table as the Python codec: the C pack functions
write the bytes Python encodes for every message, a field added to the table reaches both, and an observation
wider than the firmware's builder or the exported policy fails the firmware build with a message that says so."""

from __future__ import annotations

import dataclasses
import shutil
import struct
import subprocess
from pathlib import Path

import pytest

from rip_torchrl.hil.constants import FirmwareConstants, firmware_config
from rip_torchrl.hil.protocol import message_class
from rip_torchrl.interface.c_messages import header
from rip_torchrl.interface.messages import MESSAGES, Field, MessageSpec
from rip_torchrl.interface.observation import OBSERVATION_KEYS
from rip_torchrl.resources import FIRMWARE_DIR, REFERENCE_POLICY_DIR

CC = shutil.which("cc")
pytestmark = pytest.mark.skipif(CC is None, reason="no host C compiler")
CORE = FIRMWARE_DIR / "core"
REFERENCE_POLICY = REFERENCE_POLICY_DIR


def sample_values(spec: MessageSpec) -> tuple:
    """Distinct, exactly representable values for every field element of a message, flat."""
    values = []
    for index, field in enumerate(spec.fields):
        for element in range(field.count):
            seed = 37 * index + 11 * element + 3
            by_kind = {"u8": seed % 256, "i8": -(seed % 128), "u16": 257 * seed % 65536, "i16": -(257 * seed % 32768),
                       "u32": 16843009 * seed % 2**32, "i32": -(16843009 * seed % 2**31),
                       "f32": (index + 1) * 0.5 + element * 0.25}  # fmt: skip
            values.append(by_kind[field.kind])
    return tuple(values)


def c_program(messages) -> str:
    """Packs each message from `sample_values`, prints the body in hex, and unpacks it back."""
    lines = ["#include <stdio.h>", "#include <string.h>", '#include "rip_messages.h"',
             "static void dump(const uint8_t *body, size_t size)",
             "{ for (size_t i = 0; i < size; ++i) printf(\"%02x\", body[i]); printf(\"\\n\"); }",
             "int main(void)", "{"]  # fmt: skip
    for spec in messages:
        name, values = spec.name.lower(), iter(sample_values(spec))
        lines += ["    {", f"        rip_{name}_message message, back;", "        memset(&message, 0, sizeof message);",
                  "        memset(&back, 0, sizeof back);"]  # fmt: skip
        for field in spec.fields:
            for element in range(field.count):
                target = f"message.{field.name}" + (f"[{element}]" if field.count > 1 else "")
                lines.append(f"        {target} = {next(values)!r}{'f' if field.kind == 'f32' else ''};")
        lines += [f"        uint8_t body[RIP_{spec.name}_BODY];", f"        rip_{name}_pack(&message, body);",
                  "        dump(body, sizeof body);", f"        rip_{name}_unpack(body, &back);",
                  '        printf("%d\\n", memcmp(&message, &back, sizeof message) == 0);', "    }"]  # fmt: skip
    return "\n".join([*lines, "    return 0;", "}", ""])


def run_c(messages, workdir: Path) -> list[str]:
    (workdir / "rip_messages.h").write_text(header(messages=messages))
    (workdir / "program.c").write_text(c_program(messages))
    binary = workdir / "program"
    compile_ = [CC, "-std=c11", "-Wall", "-Werror", f"-I{workdir}", f"-I{CORE}", "-o", str(binary),
                str(workdir / "program.c"), str(CORE / "rip_protocol.c")]  # fmt: skip
    result = subprocess.run(compile_, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return subprocess.run([str(binary)], capture_output=True, text=True, check=True).stdout.split()


def python_bodies(messages) -> list[str]:
    bodies = []
    for spec in messages:
        message = message_class(spec.name.title(), spec).from_fields(sample_values(spec))
        bodies += [struct.pack(message.FORMAT, *message.fields()).hex(), "1"]
    return bodies


def test_c_packs_the_bytes_python_encodes_for_every_message(tmp_path):
    assert run_c(MESSAGES, tmp_path) == python_bodies(MESSAGES)


def test_a_field_added_to_the_table_reaches_c_and_python_together(tmp_path):
    telemetry = next(spec for spec in MESSAGES if spec.name == "TELEMETRY")
    wider = dataclasses.replace(telemetry, fields=(*telemetry.fields, Field("motor_current", "f32", "A")))
    messages = tuple(wider if spec is telemetry else spec for spec in MESSAGES)
    outputs = run_c(messages, tmp_path)
    assert outputs == python_bodies(messages)
    assert len(bytes.fromhex(outputs[2 * messages.index(wider)])) == telemetry.body_size + 4
    assert f"#define RIP_TELEMETRY_BODY {telemetry.body_size + 4}u" in header(messages=messages)


def compile_control(workdir: Path, observation_keys) -> subprocess.CompletedProcess:
    """rip_control.c against a generated rip_messages.h for `observation_keys` and the shipped policy header."""
    (workdir / "rip_messages.h").write_text(header(observation_keys=observation_keys))
    (workdir / "rip_constants.h").write_text(FirmwareConstants.from_config(firmware_config()).header())
    command = [CC, "-std=c11", "-fsyntax-only", f"-I{workdir}", f"-I{CORE}", f"-I{REFERENCE_POLICY}",
               str(CORE / "rip_control.c")]  # fmt: skip
    return subprocess.run(command, capture_output=True, text=True)


def test_the_firmware_builds_with_the_tables_observation(tmp_path):
    result = compile_control(tmp_path, OBSERVATION_KEYS)
    assert result.returncode == 0, result.stderr


def test_a_wider_observation_fails_the_firmware_build_naming_both_consumers(tmp_path):
    result = compile_control(tmp_path, (*OBSERVATION_KEYS, "motor_current"))
    assert result.returncode != 0
    assert "rip_policy.h was exported for another observation width than rip_messages.h" in result.stderr
    assert "rip_build_observation writes 7 observation entries" in result.stderr
